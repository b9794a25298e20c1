// common::load_token: which source gives a program its token (a file, else the first variable
// set), and that each source's errors name it. The checks of a token's bytes are the hardening
// suite's (tests/server/hardening_test.cc, TokenFile.*).
#include "common/token_file.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>

namespace granrheo::common {
namespace {

constexpr const char* kFirst = "GRANRHEO_TEST_FIRST_TOKEN";
constexpr const char* kSecond = "GRANRHEO_TEST_SECOND_TOKEN";
constexpr const char* kFileToken = "file-token-0123456789abcdef";
constexpr const char* kFirstToken = "first-token-0123456789abcdef";
constexpr const char* kSecondToken = "second-token-0123456789abcdef";

class LoadToken : public ::testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/granrheo-token-XXXXXX";
    const int descriptor = mkstemp(pattern);
    ASSERT_GE(descriptor, 0);
    close(descriptor);
    path_ = pattern;
    std::ofstream(path_) << kFileToken << "\n";
    unsetenv(kFirst);
    unsetenv(kSecond);
  }
  void TearDown() override {
    std::remove(path_.c_str());
    unsetenv(kFirst);
    unsetenv(kSecond);
  }
  std::string path_;
};

TEST_F(LoadToken, AFileWinsOverTheEnvironment) {
  setenv(kFirst, kFirstToken, 1);
  EXPECT_EQ(load_token(path_, {kFirst, kSecond}).token, kFileToken);
}

TEST_F(LoadToken, WithoutAFileTheFirstVariableSetGivesTheToken) {
  setenv(kSecond, kSecondToken, 1);
  EXPECT_EQ(load_token("", {kFirst, kSecond}).token, kSecondToken);
  setenv(kFirst, kFirstToken, 1);
  EXPECT_EQ(load_token("", {kFirst, kSecond}).token, kFirstToken);
  // Set to nothing is set: no token, and the next variable is not read.
  setenv(kFirst, "", 1);
  EXPECT_EQ(load_token("", {kFirst, kSecond}).token, "");
}

TEST_F(LoadToken, NoSourceGivesNoTokenAndNoWarning) {
  const LoadedToken loaded = load_token("", {kFirst, kSecond});
  EXPECT_EQ(loaded.token, "");
  EXPECT_TRUE(loaded.warnings.empty());
}

TEST_F(LoadToken, AnUnusableSourceIsNamed) {
  try {
    load_token(path_ + ".missing", {kFirst});
    ADD_FAILURE() << "a missing token file was accepted";
  } catch (const TokenError& error) {
    EXPECT_EQ(std::string(error.what()), "cannot read token file " + path_ + ".missing");
  }
  setenv(kSecond, "two\nlines", 1);
  try {
    load_token("", {kFirst, kSecond});
    ADD_FAILURE() << "a token with a newline was accepted";
  } catch (const TokenError& error) {
    EXPECT_EQ(std::string(error.what()).rfind(std::string(kSecond) + ": holds a newline", 0), 0u)
        << error.what();
  }
}

}  // namespace
}  // namespace granrheo::common
