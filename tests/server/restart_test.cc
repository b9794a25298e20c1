// kill -9 of a granrheo-server process mid-sweep, then a restart on the same file: every
// acknowledged row is still there, the held lease still works, the sweep completes, and no
// job is computed twice (SERVICE.md "Reliability").
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <thread>

#include "server/sqlite.h"
#include "tests/server/grpc_support.h"

namespace granrheo::server {
namespace {

using testing::kClientToken;
using testing::kWorkerToken;

void write_file(const std::string& path, const std::string& content) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  ASSERT_NE(file, nullptr) << path;
  std::fputs(content.c_str(), file);
  std::fclose(file);
}

// A granrheo-server child process on an ephemeral loopback port.
class ServerProcess {
 public:
  explicit ServerProcess(const testing::ScratchDir& dir) {
    int out[2];
    if (pipe(out) != 0) std::abort();
    const std::string db = dir.file("granrheo.db");
    const std::string client = dir.file("client.token");
    const std::string worker = dir.file("worker.token");
    const std::string log = dir.file("server.log");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      const int log_fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
      dup2(log_fd, STDERR_FILENO);
      close(out[0]);
      execl(GRANRHEO_SERVER_BINARY, GRANRHEO_SERVER_BINARY, "--db", db.c_str(), "--listen",
            "127.0.0.1:0", "--client-token-file", client.c_str(), "--worker-token-file",
            worker.c_str(), "--lease-seconds", "30", static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    // "listening on port N" on stdout once it serves.
    std::string line;
    pollfd ready{out[0], POLLIN, 0};
    char c;
    while (line.find('\n') == std::string::npos && poll(&ready, 1, 20'000) == 1 &&
           read(out[0], &c, 1) == 1) {
      line += c;
    }
    close(out[0]);
    if (std::sscanf(line.c_str(), "listening on port %d", &port_) != 1) port_ = 0;
  }
  ~ServerProcess() { kill_now(); }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  int port() const { return port_; }
  // SIGTERM, then the exit status (-1 if it did not exit normally).
  int terminate() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = 0;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  void kill_now() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = 0;
  }

 private:
  pid_t pid_ = 0;
  int port_ = 0;
};

void write_tokens(const testing::ScratchDir& dir) {
  write_file(dir.file("client.token"), std::string(kClientToken) + "\n");
  write_file(dir.file("worker.token"), std::string(kWorkerToken) + "\n");
}

TEST(ServerProcessTest, SigtermShutsDownGracefullyAndKeepsTheData) {
  testing::ScratchDir dir;
  write_tokens(dir);
  std::string sweep;
  {
    ServerProcess server(dir);
    ASSERT_GT(server.port(), 0);
    testing::TestClient client(server.port());
    sweep = client.submit(testing::small_sweep({0.1}, {0.01}, 2));
    EXPECT_EQ(server.terminate(), 0);
  }
  ServerProcess again(dir);
  ASSERT_GT(again.port(), 0);
  EXPECT_EQ(testing::TestClient(again.port()).status(sweep).jobs_total(), 2);
}

TEST(ServerRestart, KillMinusNineLosesNoAcknowledgedRowAndTheSweepCompletes) {
  testing::ScratchDir dir;
  write_tokens(dir);
  constexpr int kCycles = 100'000;  // far more than the stream reaches before the kill
  auto server = std::make_unique<ServerProcess>(dir);
  ASSERT_GT(server->port(), 0) << "the server did not start; see its log";
  std::string sweep;
  std::vector<v1::LeaseResponse> jobs;
  {
    testing::TestClient client(server->port());
    sweep = client.submit(testing::small_sweep({0.1, 0.2}, {0.01}, 1, kCycles));
    jobs = {client.lease("w1"), client.lease("w2")};
  }
  // Two workers stream cycles as fast as acks come back; the server dies under them.
  std::atomic<int> acked[2] = {0, 0};
  std::vector<std::thread> workers;
  for (int w = 0; w < 2; ++w) {
    workers.emplace_back([&, w, port = server->port()] {
      testing::TestClient client(port);
      client.report_cycles(jobs[w], 1, kCycles, 1.0 + w, false, &acked[w]);
    });
  }
  // The kill comes once both streams have rows acknowledged (so that it lands mid-stream).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while ((acked[0] < 20 || acked[1] < 20) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  server->kill_now();
  for (auto& worker : workers) worker.join();
  ASSERT_GT(acked[0] + acked[1], 0) << "nothing was acknowledged before the kill";

  server = std::make_unique<ServerProcess>(dir);
  ASSERT_GT(server->port(), 0);
  testing::TestClient client(server->port());
  for (int w = 0; w < 2; ++w) {
    const auto cycles = client.cycles(sweep, 0.1 + 0.1 * w, 0.01, 0);
    // Every acknowledged cycle is stored; at most the one in flight at the kill is extra.
    EXPECT_GE(cycles.cycles_size(), acked[w]) << "acknowledged rows were lost";
    EXPECT_LE(cycles.cycles_size(), acked[w] + 1);
    // The lease survived the restart: the same worker finishes under it.
    const auto status = client.report_cycles(jobs[w], cycles.cycles_size() + 1,
                                             cycles.cycles_size() + 2, 1.0 + w, true);
    EXPECT_TRUE(status.ok()) << status.error_message();
  }
  const auto status = client.status(sweep);
  EXPECT_TRUE(status.finished());
  EXPECT_EQ(status.jobs_done(), 2);
  EXPECT_FALSE(client.lease("w3").has_job());
  sqlite::Database db(dir.file("granrheo.db"));
  sqlite::Statement attempts(db, "SELECT max(attempts) FROM jobs");
  ASSERT_TRUE(attempts.step());
  EXPECT_EQ(attempts.column_int(0), 1) << "a job was leased (computed) twice";
  std::printf("[ figure   ] kill -9 after %d + %d acknowledged cycle rows: all kept\n",
              acked[0].load(), acked[1].load());
}

}  // namespace
}  // namespace granrheo::server
