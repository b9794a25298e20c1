// common::random_hex: its length, its alphabet (the id rule's and gRPC metadata's), and that
// two calls differ.
#include "common/random_id.h"

#include <gtest/gtest.h>

#include <set>

#include "common/text.h"

namespace granrheo::common {
namespace {

TEST(RandomHex, GivesTwoLowerCaseHexDigitsPerByte) {
  for (size_t bytes : {0, 1, 3, 4, 5, 8, 16, 32}) {
    const std::string hex = random_hex(bytes);
    EXPECT_EQ(hex.size(), 2 * bytes) << bytes << " bytes: " << hex;
    EXPECT_EQ(hex.find_first_not_of("0123456789abcdef"), std::string::npos) << hex;
    if (bytes > 0) {
      EXPECT_EQ(id_problem(hex), "") << hex;
    }
  }
}

TEST(RandomHex, EveryDigitOccursAndNoTwoIdsAreEqual) {
  std::set<std::string> ids;
  std::set<char> digits;
  for (int i = 0; i < 1000; ++i) {
    const std::string id = random_hex(8);
    ids.insert(id);
    digits.insert(id.begin(), id.end());
  }
  EXPECT_EQ(ids.size(), 1000u);
  EXPECT_EQ(digits.size(), 16u);
}

}  // namespace
}  // namespace granrheo::common
