// Real processes on loopback for the end-to-end tests: granrheo-server, granrheo-worker and the
// granrheo CLI started as separate programs in a scratch folder, with their logs kept, plus
// read-only looks into the server's SQLite file (WAL lets them run beside the server).
//
// REQUIRES: the binaries' paths as the compile definitions GRANRHEO_SERVER_BINARY,
// GRANRHEO_WORKER_BINARY and GRANRHEO_CLI_BINARY (tests/e2e/CMakeLists.txt).
#pragma once

#include <gtest/gtest.h>
#include <sys/types.h>

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace granrheo::e2e {

struct CommandResult {
  int exit_code = -1;  // the exit status, or 128 + signal number when killed
  std::string out, err;
};

// A child process whose stdout and stderr go to files; killed with SIGKILL by the destructor
// if it is still running.
class Process {
 public:
  Process(const std::vector<std::string>& argv, const std::string& log_path,
          const std::map<std::string, std::string>& extra_environment = {},
          const std::string& working_folder = "");
  ~Process();
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  pid_t pid() const { return pid_; }
  void signal(int signal_number) const;
  // Waits for the exit; returns CommandResult::exit_code's encoding, or -1 on timeout.
  int wait(std::chrono::seconds timeout);
  bool running() const { return running_; }
  std::string output() const;  // what it wrote so far, stdout and stderr together

 private:
  pid_t pid_ = -1;
  bool running_ = false;
  std::string log_path_;
};

// Runs a program to its end (killed after `timeout`) and returns its exit code and output.
CommandResult run_command(const std::vector<std::string>& argv,
                          const std::map<std::string, std::string>& extra_environment = {},
                          const std::string& working_folder = "",
                          std::chrono::seconds timeout = std::chrono::seconds(120));

// Polls `condition` every 20 ms until it holds or `timeout` passes; returns whether it held.
bool wait_until(const std::function<bool()>& condition, std::chrono::seconds timeout);

int free_loopback_port();

// A scratch folder with token files, a server on its own SQLite file, workers, and the CLI
// pointed at them. The small protocol of every test: 64 disks, dt 0.05.
class ServiceTest : public testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;

  // Starts granrheo-server on the scratch database (again on the same port after a restart)
  // and waits until it listens.
  void start_server(int lease_seconds = 30, const std::vector<std::string>& extra = {});
  void kill_server();
  // Starts granrheo-worker `name` (its --worker-id and log name) running one job at a time.
  Process& start_worker(const std::string& name, const std::vector<std::string>& extra = {});

  // Serves TLS from a fresh self-signed certificate for 127.0.0.1 (made with the openssl
  // command; false when it cannot be made), which workers and the CLI then take as their CA.
  // An IP rather than "localhost": resolving a name goes through c-ares, whose one small leak
  // would fail the sanitizer build. REQUIRES: before start_server().
  bool use_tls();
  std::string server_address() const { return "127.0.0.1:" + std::to_string(port_); }

  // `granrheo ARGS --server ... --token-file ...`.
  CommandResult cli(std::vector<std::string> arguments) const;
  // `granrheo run` for one job of the small protocol, as JSON.
  std::string run_locally(double mu, double gamma0, uint64_t seed,
                          const std::vector<std::string>& protocol) const;

  // One integer from the database (e.g. a COUNT), read beside the running server.
  int64_t query_int(const std::string& sql) const;
  // Every row of a query, each row's columns as text.
  std::vector<std::vector<std::string>> query_rows(const std::string& sql) const;

  std::string folder_, db_path_, client_token_file_, worker_token_file_;
  int port_ = 0;
  int server_starts_ = 0;
  std::vector<std::string> server_tls_flags_,
      client_tls_flags_;  // each start logs to its own file: server-1.log, server-2.log, ...
  std::unique_ptr<Process> server_;
  std::map<std::string, std::unique_ptr<Process>> workers_;
};

}  // namespace granrheo::e2e
