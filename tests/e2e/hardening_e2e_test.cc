// Hostile input and broken surroundings of the real programs: a token file the programs
// cannot use (each once aborted with exit 134 and printed the token), a name stored with
// control characters reaching a terminal, a second server on one file, a database on a
// read-only file system.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <fstream>

#include "tests/e2e/harness.h"

namespace granrheo::e2e {
namespace {

constexpr const char* kSecret = "SECRET-part-0123456789";

class Hardening : public ServiceTest {
 protected:
  // A token file with a newline inside the token; returns its path.
  std::string malformed_token_file() {
    const std::string path = folder_ + "/malformed.token";
    std::ofstream(path) << "abc\n" << kSecret << "\n";
    chmod(path.c_str(), 0600);
    return path;
  }

  void expect_refused_naming_the_file(const CommandResult& result, const std::string& path,
                                      const char* program) {
    EXPECT_EQ(result.exit_code, 2) << program << ": " << result.err;
    EXPECT_NE((result.out + result.err).find(path), std::string::npos)
        << program << ": " << result.err;
    EXPECT_EQ((result.out + result.err).find(kSecret), std::string::npos)
        << program << " printed the token: " << result.err;
  }
};

TEST_F(Hardening, AMalformedTokenFileIsExit2NamingTheFileInEveryProgram) {
  start_server();
  const std::string path = malformed_token_file();
  expect_refused_naming_the_file(run_command({GRANRHEO_CLI_BINARY, "status", "--server",
                                              server_address(), "--token-file", path}),
                                 path, "granrheo");
  expect_refused_naming_the_file(run_command({GRANRHEO_WORKER_BINARY, "--server", server_address(),
                                              "--token-file", path, "--exit-when-idle"}),
                                 path, "granrheo-worker");
  expect_refused_naming_the_file(
      run_command({GRANRHEO_SERVER_BINARY, "--db", folder_ + "/other.db", "--listen", "127.0.0.1:0",
                   "--client-token-file", path, "--worker-token-file", worker_token_file_},
                  {}, "", std::chrono::seconds(10)),
      path, "granrheo-server");
  // The same token in the environment.
  const CommandResult from_environment =
      run_command({GRANRHEO_CLI_BINARY, "status", "--server", server_address()},
                  {{"GRANRHEO_TOKEN", std::string("abc\x1b") + kSecret}});
  EXPECT_EQ(from_environment.exit_code, 2) << from_environment.err;
  EXPECT_NE(from_environment.err.find("GRANRHEO_TOKEN"), std::string::npos);
  EXPECT_EQ(from_environment.err.find(kSecret), std::string::npos) << from_environment.err;
}

TEST_F(Hardening, ATokenFileOthersMayReadIsUsedWithAWarning) {
  start_server();
  chmod(client_token_file_.c_str(), 0644);
  const CommandResult result = cli({"status"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.err.find("chmod 600 " + client_token_file_), std::string::npos) << result.err;
}

TEST_F(Hardening, AWorkerIdOutsideTheSafeCharactersIsExit2) {
  const CommandResult result =
      run_command({GRANRHEO_WORKER_BINARY, "--server", "127.0.0.1:1", "--token-file",
                   worker_token_file_, "--worker-id", "node\n[fake] forged"},
                  {}, "", std::chrono::seconds(20));
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--worker-id: character 5 is not one of A-Z a-z 0-9 . _ : @ -"),
            std::string::npos)
      << result.err;
}

TEST_F(Hardening, ANameStoredWithControlCharactersReachesTheTerminalEscaped) {
  start_server();
  const CommandResult submitted = cli({"submit", "--mu", "0.1", "--gamma0", "0.01", "--N", "64",
                                       "--cycles", "1", "--name", "plain"});
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  // As an older server, which took any name, may have stored it.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(db_path_.c_str(), &db), SQLITE_OK);
  sqlite3_busy_timeout(db, 5000);
  EXPECT_EQ(sqlite3_exec(db,
                         "UPDATE sweeps SET name = 'old' || char(27) || '[2J' || char(10) || "
                         "'forged' || char(155)",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  for (const char* format : {"table", "csv", "json"}) {
    const CommandResult status = cli({"status", "--format", format});
    ASSERT_EQ(status.exit_code, 0) << status.err;
    EXPECT_EQ(status.out.find('\x1b'), std::string::npos) << format << ": " << status.out;
    EXPECT_EQ(status.out.find("\xc2\x9b"), std::string::npos) << format << ": " << status.out;
    EXPECT_EQ(status.out.find("\nforged"), std::string::npos) << format << ": " << status.out;
  }
  EXPECT_NE(cli({"status"}).out.find("old\\x1b[2J\\nforged\\u009b"), std::string::npos);
}

TEST_F(Hardening, ASecondServerOnTheSameFileRefusesToStartNamingTheFirst) {
  start_server();
  const CommandResult second = run_command(
      {GRANRHEO_SERVER_BINARY, "--db", db_path_, "--listen", "127.0.0.1:0", "--client-token-file",
       client_token_file_, "--worker-token-file", worker_token_file_},
      {}, "", std::chrono::seconds(10));
  EXPECT_EQ(second.exit_code, 1) << second.err;
  EXPECT_NE(second.err.find("is in use by another granrheo server (pid " +
                            std::to_string(server_->pid())),
            std::string::npos)
      << second.err;
  EXPECT_EQ(cli({"status"}).exit_code, 0) << "the first server was disturbed";
}

TEST_F(Hardening, AServerOnAReadOnlyFileSystemRefusesToStart) {
  // A database made here, then served from the same folder mounted read-only in a mount
  // namespace of the server's own (root, as in CI; skipped where namespaces are not allowed).
  start_server();
  kill_server();
  const std::string probe_command = "mount --bind " + folder_ + " " + folder_ +
                                    " && mount -o remount,bind,ro " + folder_ + " && ! touch " +
                                    folder_ + "/probe";
  if (run_command({"/usr/bin/unshare", "-m", "/bin/sh", "-c", probe_command}).exit_code != 0) {
    GTEST_SKIP() << "cannot mount a read-only folder in a mount namespace here (needs root)";
  }
  const std::string command = "mount --bind " + folder_ + " " + folder_ +
                              " && mount -o remount,bind,ro " + folder_ + " && exec " +
                              GRANRHEO_SERVER_BINARY + " --db " + db_path_ +
                              " --listen 127.0.0.1:0 --client-token-file " + client_token_file_ +
                              " --worker-token-file " + worker_token_file_;
  const CommandResult result = run_command({"/usr/bin/unshare", "-m", "/bin/sh", "-c", command}, {},
                                           "", std::chrono::seconds(10));
  EXPECT_EQ(result.exit_code, 1) << "it served (or hung) on a read-only file system: " << result.out
                                 << result.err;
  EXPECT_EQ(result.out.find("listening"), std::string::npos) << result.out;
  EXPECT_NE(result.err.find("Read-only file system"), std::string::npos) << result.err;
}

}  // namespace
}  // namespace granrheo::e2e
