#include "tests/e2e/harness.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace granrheo::e2e {
namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

int decode_status(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

// Starts argv with stdout and stderr sent to the given files (the same file for both is fine).
pid_t spawn(const std::vector<std::string>& argv, const std::string& out_path,
            const std::string& err_path, const std::map<std::string, std::string>& extra,
            const std::string& working_folder) {
  std::vector<std::string> environment;
  for (char** entry = environ; *entry; ++entry) {
    const std::string variable = *entry;
    if (!extra.count(variable.substr(0, variable.find('=')))) environment.push_back(variable);
  }
  for (const auto& [name, value] : extra) environment.push_back(name + "=" + value);
  std::vector<char*> env_pointers, arg_pointers;
  for (std::string& variable : environment) env_pointers.push_back(variable.data());
  env_pointers.push_back(nullptr);
  std::vector<std::string> arguments = argv;
  for (std::string& argument : arguments) arg_pointers.push_back(argument.data());
  arg_pointers.push_back(nullptr);

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, out_path.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (err_path == out_path) {
    posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  } else {
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, err_path.c_str(),
                                     O_WRONLY | O_CREAT | O_APPEND, 0644);
  }
  if (!working_folder.empty()) {
    posix_spawn_file_actions_addchdir_np(&actions, working_folder.c_str());
  }
  pid_t pid = -1;
  const int error = posix_spawn(&pid, arguments[0].c_str(), &actions, nullptr, arg_pointers.data(),
                                env_pointers.data());
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) throw std::runtime_error("cannot start " + argv[0]);
  return pid;
}

// waitpid with a timeout; returns the decoded status or -1.
int wait_for_exit(pid_t pid, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    int status = 0;
    const pid_t done = waitpid(pid, &status, WNOHANG);
    if (done == pid) return decode_status(status);
    if (std::chrono::steady_clock::now() > deadline) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

sqlite3* open_read_only(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close(db);
    throw std::runtime_error("cannot open " + path);
  }
  sqlite3_busy_timeout(db, 10000);
  return db;
}

}  // namespace

Process::Process(const std::vector<std::string>& argv, const std::string& log_path,
                 const std::map<std::string, std::string>& extra_environment,
                 const std::string& working_folder)
    : log_path_(log_path) {
  pid_ = spawn(argv, log_path, log_path, extra_environment, working_folder);
  running_ = true;
}

Process::~Process() {
  if (running_) {
    kill(pid_, SIGKILL);
    wait_for_exit(pid_, std::chrono::seconds(10));
  }
}

void Process::signal(int signal_number) const { kill(pid_, signal_number); }

int Process::wait(std::chrono::seconds timeout) {
  const int code = wait_for_exit(pid_, timeout);
  if (code != -1) running_ = false;
  return code;
}

std::string Process::output() const { return read_file(log_path_); }

CommandResult run_command(const std::vector<std::string>& argv,
                          const std::map<std::string, std::string>& extra_environment,
                          const std::string& working_folder, std::chrono::seconds timeout) {
  char out_template[] = "/tmp/granrheo-e2e-out-XXXXXX";
  char err_template[] = "/tmp/granrheo-e2e-err-XXXXXX";
  close(mkstemp(out_template));
  close(mkstemp(err_template));
  const pid_t pid = spawn(argv, out_template, err_template, extra_environment, working_folder);
  CommandResult result;
  result.exit_code = wait_for_exit(pid, timeout);
  if (result.exit_code == -1) {
    kill(pid, SIGKILL);
    wait_for_exit(pid, std::chrono::seconds(10));
  }
  result.out = read_file(out_template);
  result.err = read_file(err_template);
  unlink(out_template);
  unlink(err_template);
  return result;
}

bool wait_until(const std::function<bool()>& condition, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!condition()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

int free_loopback_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address);
  socklen_t length = sizeof address;
  getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
  close(fd);
  return ntohs(address.sin_port);
}

void ServiceTest::SetUp() {
  char folder_template[] = "/tmp/granrheo-e2e-XXXXXX";
  ASSERT_NE(mkdtemp(folder_template), nullptr);
  folder_ = folder_template;
  db_path_ = folder_ + "/granrheo.db";
  client_token_file_ = folder_ + "/client.token";
  worker_token_file_ = folder_ + "/worker.token";
  write_file(client_token_file_, "client-token-e2e-0123456789\n");
  write_file(worker_token_file_, "worker-token-e2e-9876543210\n");
  // As docs/service.md asks (the programs warn about token files others may read).
  chmod(client_token_file_.c_str(), 0600);
  chmod(worker_token_file_.c_str(), 0600);
}

void ServiceTest::TearDown() {
  workers_.clear();
  server_.reset();
  // Keep the folder of a failed test (or of any test with GRANRHEO_E2E_KEEP set) for its logs.
  if (!HasFailure() && std::getenv("GRANRHEO_E2E_KEEP") == nullptr) {
    run_command({"/bin/rm", "-rf", folder_});
  } else {
    std::fprintf(stderr, "logs kept in %s\n", folder_.c_str());
  }
}

bool ServiceTest::use_tls() {
  const std::string key = folder_ + "/server.key", certificate = folder_ + "/server.crt";
  const CommandResult made =
      run_command({"/usr/bin/openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days",
                   "1", "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1",
                   "-keyout", key, "-out", certificate});
  if (made.exit_code != 0) return false;
  server_tls_flags_ = {"--tls-cert", certificate, "--tls-key", key};
  client_tls_flags_ = {"--tls-ca", certificate};
  return true;
}

void ServiceTest::start_server(int lease_seconds, const std::vector<std::string>& extra) {
  const bool restart = port_ != 0;
  const std::string listen = "127.0.0.1:" + std::to_string(restart ? port_ : 0);
  std::vector<std::string> argv{GRANRHEO_SERVER_BINARY,
                                "--db",
                                db_path_,
                                "--listen",
                                listen,
                                "--client-token-file",
                                client_token_file_,
                                "--worker-token-file",
                                worker_token_file_,
                                "--lease-seconds",
                                std::to_string(lease_seconds),
                                "--max-attempts",
                                "5"};
  argv.insert(argv.end(), server_tls_flags_.begin(), server_tls_flags_.end());
  argv.insert(argv.end(), extra.begin(), extra.end());
  server_ = std::make_unique<Process>(
      argv, folder_ + "/server-" + std::to_string(++server_starts_) + ".log");
  const std::regex listening("listening on port ([0-9]+)");
  int bound_port = 0;
  ASSERT_TRUE(wait_until(
      [&] {
        // The match points into `log`: take the port out before `log` goes away.
        const std::string log = server_->output();
        std::smatch match;
        if (!std::regex_search(log, match, listening)) return false;
        bound_port = std::stoi(match[1]);
        return true;
      },
      std::chrono::seconds(30)))
      << server_->output();
  port_ = bound_port;
}

void ServiceTest::kill_server() {
  server_->signal(SIGKILL);
  server_->wait(std::chrono::seconds(10));
}

Process& ServiceTest::start_worker(const std::string& name, const std::vector<std::string>& extra) {
  std::vector<std::string> argv{GRANRHEO_WORKER_BINARY,
                                "--server",
                                server_address(),
                                "--token-file",
                                worker_token_file_,
                                "--jobs",
                                "1",
                                "--worker-id",
                                name};
  argv.insert(argv.end(), client_tls_flags_.begin(), client_tls_flags_.end());
  argv.insert(argv.end(), extra.begin(), extra.end());
  auto process = std::make_unique<Process>(argv, folder_ + "/" + name + ".log");
  Process& started = *process;
  workers_[name] = std::move(process);
  return started;
}

CommandResult ServiceTest::cli(std::vector<std::string> arguments) const {
  arguments.insert(arguments.begin(), GRANRHEO_CLI_BINARY);
  arguments.insert(arguments.end(),
                   {"--server", server_address(), "--token-file", client_token_file_});
  arguments.insert(arguments.end(), client_tls_flags_.begin(), client_tls_flags_.end());
  return run_command(arguments);
}

std::string ServiceTest::run_locally(double mu, double gamma0, uint64_t seed,
                                     const std::vector<std::string>& protocol) const {
  std::vector<std::string> argv{GRANRHEO_CLI_BINARY,
                                "run",
                                "--mu",
                                std::to_string(mu),
                                "--gamma0",
                                std::to_string(gamma0),
                                "--seed",
                                std::to_string(seed),
                                "--format",
                                "json",
                                "--quiet"};
  argv.insert(argv.end(), protocol.begin(), protocol.end());
  const CommandResult result = run_command(argv);
  EXPECT_EQ(result.exit_code, 0) << result.err;
  return result.out;
}

int64_t ServiceTest::query_int(const std::string& sql) const {
  const auto rows = query_rows(sql);
  if (rows.empty() || rows[0].empty()) return 0;
  return std::stoll(rows[0][0]);
}

std::vector<std::vector<std::string>> ServiceTest::query_rows(const std::string& sql) const {
  sqlite3* db = open_read_only(db_path_);
  sqlite3_stmt* statement = nullptr;
  std::vector<std::vector<std::string>> rows;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK) {
    const std::string message = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw std::runtime_error(sql + ": " + message);
  }
  while (sqlite3_step(statement) == SQLITE_ROW) {
    std::vector<std::string> row;
    for (int column = 0; column < sqlite3_column_count(statement); ++column) {
      const unsigned char* text = sqlite3_column_text(statement, column);
      row.push_back(text ? reinterpret_cast<const char*>(text) : "");
    }
    rows.push_back(std::move(row));
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  return rows;
}

}  // namespace granrheo::e2e
