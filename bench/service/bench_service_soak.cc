// bench_service_soak: a granrheo-server child process under faults. Hundreds of simulated
// workers (threads, each with its own channel and worker id) lease jobs and stream cycle rows,
// checkpoints and summaries through the real gRPC API while the soak kills workers mid-job
// (they come back under a new id; another worker resumes the job from its checkpoint after
// the lease expires), kill -9s the server and restarts it on the same database and port, and
// fills the database's file system (a tmpfs of its own, when root) and frees it again.
//
// Every row's values are a function of (the job's params hash, cycle), so any worker
// computing a row sends the same one and a stored row shows which job it belongs to. Every
// acknowledged row is recorded; at the end the SQLite file is read and the soak prints
// acknowledged, stored, lost (acknowledged, not stored) and wrongly attributed (stored values
// not the job's) rows, duplicate computations (cycles computed again after a kill), the
// faults, refused calls by status code and p50/p99 latency of lease and report. Exits 1 when a
// row is lost or wrongly attributed, a checkpoint of another job is handed out, a report is
// refused as contradicting what is stored, the file fails integrity_check, not every job is
// done by --max-seconds, or fewer server kills than --server-kills happened; 2 on bad flags
// or a setup failure.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <array>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <deque>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <thread>
#include <unordered_map>

#include "bench/service/service_bench.h"
#include "granrheo.grpc.pb.h"
#include "granrheo/contract/job_params.h"
#include "server/sqlite.h"

namespace {

namespace v1 = granrheo::v1;
using granrheo::bench::Clock;
using granrheo::bench::context_with;
using granrheo::bench::Latencies;
using granrheo::bench::own_channel;
constexpr const char* kClientToken = "soak-client-token-0123456789";
constexpr const char* kWorkerToken = "soak-worker-token-9876543210";

struct Settings {
  int workers = 200;
  int mu_values = 8;
  int gamma0_values = 10;
  int samples = 20;
  int cycles = 20;
  int cycle_ms = 400;
  int checkpoint_every = 5;
  int checkpoint_bytes = 2048;
  int lease_seconds = 4;
  int max_attempts = 100;
  double server_kill_every = 10;
  int server_kills = -1;
  double worker_kill_every = 0.5;
  double disk_full_every = 20;
  double disk_full_seconds = 2;
  int tmpfs_mib = 128;
  double max_seconds = 600;
  uint64_t seed = 1;
  std::string server_binary;
  bool keep = false;
};

std::atomic<bool> interrupted{false};

// ---- The rows: a function of (params hash, cycle) ----

uint64_t mix(uint64_t x) {  // splitmix64's finaliser
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

int64_t unix_ms_now() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double unit(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

// The row every worker computes for this cycle of the job with this params hash.
v1::CycleRow row_for(const std::string& params_hash, int cycle) {
  uint64_t h = 1469598103934665603ULL;  // FNV-1a of the hash, then the cycle
  for (unsigned char c : params_hash) h = (h ^ c) * 1099511628211ULL;
  h = mix(h ^ static_cast<uint64_t>(cycle));
  v1::CycleRow row;
  row.set_cycle(cycle);
  row.set_storage_modulus(0.1 + unit(mix(h + 1)));
  row.set_loss_modulus(0.01 + 0.1 * unit(mix(h + 2)));
  row.set_loop_area(1e-3 * unit(mix(h + 3)));
  row.set_dr(1e-6 * (1 + unit(mix(h + 4))));
  row.set_steps(100'000 + static_cast<int64_t>(mix(h + 5) % 50'000));
  return row;
}

// What `row` differs in from the job's own row ("" when it is the job's).
std::string difference(const v1::CycleRow& row, const std::string& params_hash) {
  const v1::CycleRow own = row_for(params_hash, row.cycle());
  if (row.storage_modulus() != own.storage_modulus()) return "storage_modulus";
  if (row.loss_modulus() != own.loss_modulus()) return "loss_modulus";
  if (row.loop_area() != own.loop_area()) return "loop_area";
  if (row.dr() != own.dr()) return "dr";
  if (row.steps() != own.steps()) return "steps";
  return "";
}

// The summary the job's rows give (what the server checks): the last row, the steps' sum.
v1::JobSummary summary_for(const v1::LeaseResponse& lease) {
  const int cycles = lease.params().protocol().cycles();
  int64_t steps = 0;
  for (int cycle = 1; cycle <= cycles; ++cycle)
    steps += row_for(lease.params_hash(), cycle).steps();
  const v1::CycleRow last = row_for(lease.params_hash(), cycles);
  v1::JobSummary summary;
  summary.set_storage_modulus(last.storage_modulus());
  summary.set_loss_modulus(last.loss_modulus());
  summary.set_loop_area(last.loop_area());
  summary.set_dr_over_gamma0(last.dr() / lease.params().gamma0());
  summary.set_reversible(true);
  summary.set_steps(steps);
  return summary;
}

// The engine state a worker checkpoints after `cycles_done` cycles of the job.
std::string engine_state_for(const std::string& params_hash, int cycles_done, int bytes) {
  std::string state = "soak " + params_hash + " after cycle " + std::to_string(cycles_done);
  state.resize(std::max<size_t>(state.size(), static_cast<size_t>(bytes)), '.');
  return state;
}

// ---- What the workers saw ----

// Per call kind and status code: how many calls were refused, and the first message.
class Refusals {
 public:
  void add(const std::string& call, const grpc::Status& status) {
    std::lock_guard lock(mutex_);
    auto& entry = counts_[{call, status.error_code()}];
    if (entry.first++ == 0) entry.second = status.error_message().substr(0, 160);
  }
  int64_t count(grpc::StatusCode code) {
    std::lock_guard lock(mutex_);
    int64_t total = 0;
    for (const auto& [key, entry] : counts_) total += key.second == code ? entry.first : 0;
    return total;
  }
  void print() {
    std::lock_guard lock(mutex_);
    if (counts_.empty()) std::printf("refused calls: none\n");
    for (const auto& [key, entry] : counts_) {
      std::printf("refused %-6s %-19s %7lld  (first: %s)\n", key.first.c_str(),
                  code_name(key.second), static_cast<long long>(entry.first), entry.second.c_str());
    }
  }

 private:
  static const char* code_name(grpc::StatusCode code) {
    static constexpr std::array<const char*, 17> kNames = {"OK",
                                                           "CANCELLED",
                                                           "UNKNOWN",
                                                           "INVALID_ARGUMENT",
                                                           "DEADLINE_EXCEEDED",
                                                           "NOT_FOUND",
                                                           "ALREADY_EXISTS",
                                                           "PERMISSION_DENIED",
                                                           "RESOURCE_EXHAUSTED",
                                                           "FAILED_PRECONDITION",
                                                           "ABORTED",
                                                           "OUT_OF_RANGE",
                                                           "UNIMPLEMENTED",
                                                           "INTERNAL",
                                                           "UNAVAILABLE",
                                                           "DATA_LOSS",
                                                           "UNAUTHENTICATED"};
    const auto index = static_cast<size_t>(code);
    return index < kNames.size() ? kNames[index] : "(unknown code)";
  }
  std::mutex mutex_;
  std::map<std::pair<std::string, grpc::StatusCode>, std::pair<int64_t, std::string>> counts_;
};

// Every acknowledged row and every computed cycle, across all workers.
class Ledger {
 public:
  // A worker computed this cycle; a duplicate when some worker had computed it before.
  void computed(int64_t job, int cycle) {
    std::lock_guard lock(mutex_);
    ++computations_;
    int& furthest = furthest_computed_[job];
    if (cycle <= furthest) {
      ++duplicates_;
    } else {
      furthest = cycle;
    }
  }
  // A row was acknowledged at `unix_ms` (the system clock, as the server's stored_unix_ms).
  void acknowledged(int64_t job, int cycle, const std::string& params_hash, int64_t unix_ms) {
    std::lock_guard lock(mutex_);
    ++acks_;
    auto [entry, inserted] = acked_.emplace(std::make_pair(job, cycle), Ack{params_hash, unix_ms});
    if (!inserted && entry->second.params_hash != params_hash) ++conflicting_;
  }
  // REQUIRES: every worker thread has ended.
  struct Ack {
    std::string params_hash;  // of the lease the row was sent under
    int64_t first_unix_ms;    // the first acknowledgement
  };
  const std::map<std::pair<int64_t, int>, Ack>& acked() const { return acked_; }
  int64_t acks() const { return acks_; }
  int64_t computations() const { return computations_; }
  int64_t duplicates() const { return duplicates_; }
  int64_t conflicting() const { return conflicting_; }

 private:
  std::mutex mutex_;
  std::map<std::pair<int64_t, int>, Ack> acked_;  // by (job, cycle)
  std::unordered_map<int64_t, int> furthest_computed_;
  int64_t acks_ = 0, computations_ = 0, duplicates_ = 0, conflicting_ = 0;
};

struct Shared {
  explicit Shared(const Settings& settings) : settings(settings), kill(settings.workers) {}
  const Settings& settings;
  int port = 0;
  std::atomic<bool> stop{false};
  std::vector<std::atomic<bool>> kill;  // per worker: die at the next cycle boundary
  Ledger ledger;
  Refusals refusals;
  Latencies lease_latency, report_latency;
  std::atomic<int64_t> worker_kills{0}, summaries_acked{0}, foreign_checkpoints{0},
      contradictions{0};
};

// Sleeps `ms` milliseconds in short steps; false when the soak is stopping.
bool nap(const Shared& shared, int ms) {
  const auto until = Clock::now() + std::chrono::milliseconds(ms);
  while (Clock::now() < until) {
    if (shared.stop) return false;
    std::this_thread::sleep_for(
        std::min<Clock::duration>(until - Clock::now(), std::chrono::milliseconds(20)));
  }
  return !shared.stop;
}

// One simulated worker: leases a job, "computes" each cycle (a sleep), streams its row, a
// checkpoint every few cycles and the summary; keeps its lease across broken streams
// (resending what was not acknowledged) and drops the job when the lease is gone.
class SimulatedWorker {
 public:
  SimulatedWorker(Shared& shared, int index)
      : shared_(shared),
        settings_(shared.settings),
        index_(index),
        random_(mix(shared.settings.seed * 1'000'003 + index)) {
    // Reconnects soon after a server restart, with granrheo-worker's backoff.
    grpc::ChannelArguments arguments;
    arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
    stub_ = v1::WorkerService::NewStub(own_channel(shared.port, index, arguments));
  }

  void run() {
    while (!shared_.stop) {
      v1::LeaseRequest request;
      request.set_worker_id("soak-" + std::to_string(index_) + "-" + std::to_string(incarnation_));
      request.set_slots(1);
      request.set_job_params_revision(granrheo::contract::kJobParamsRevision);
      v1::LeaseResponse lease;
      const auto begun = Clock::now();
      const grpc::Status status =
          stub_->Lease(context_with(kWorkerToken, std::chrono::seconds(10)).get(), request, &lease);
      if (!status.ok()) {
        shared_.refusals.add("lease", status);
        nap(shared_, pick(50, 300));
      } else if (!lease.has_job()) {
        shared_.lease_latency.add(Clock::now() - begun);
        nap(shared_, pick(100, 300));
      } else {
        shared_.lease_latency.add(Clock::now() - begun);
        run_job(lease);
      }
    }
  }

 private:
  int pick(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(random_); }

  // The killed worker's process is gone: its stream and its lease with it. It comes back
  // after a while under a new worker id.
  void die(grpc::ClientContext& context,
           grpc::ClientReaderWriter<v1::JobReport, v1::ReportAck>& stream) {
    context.TryCancel();
    stream.Finish();
    ++shared_.worker_kills;
    ++incarnation_;
    nap(shared_, pick(200, 1000));
  }

  // The cycle the job starts from: after the lease's checkpoint, which must be this job's.
  int first_cycle(const v1::LeaseResponse& lease) {
    if (lease.checkpoint().empty()) return 1;
    v1::CheckpointState state;
    const bool own =
        state.ParseFromString(lease.checkpoint()) && state.params_hash() == lease.params_hash() &&
        state.cycles_done() == lease.checkpoint_cycle() &&
        state.engine_state() ==
            engine_state_for(lease.params_hash(), state.cycles_done(), settings_.checkpoint_bytes);
    if (!own) {
      ++shared_.foreign_checkpoints;
      std::fprintf(stderr, "job %s: the lease handed out a checkpoint of another job\n",
                   lease.job_id().c_str());
      return 0;
    }
    return lease.checkpoint_cycle() + 1;
  }

  void run_job(const v1::LeaseResponse& lease) {
    const int64_t job = std::stoll(lease.job_id());
    const int cycles = lease.params().protocol().cycles();
    int next = first_cycle(lease);
    if (next == 0) return;  // a real worker refuses such a checkpoint; its lease expires
    std::deque<v1::JobReport> unacked;  // sent or to send, in order, until acknowledged
    auto add = [&](v1::JobReport report) {
      report.set_job_id(lease.job_id());
      report.set_lease_id(lease.lease_id());
      unacked.push_back(std::move(report));
    };
    while (true) {
      auto context = context_with(kWorkerToken, std::chrono::seconds(300));
      auto stream = stub_->Report(context.get());
      uint64_t sequence = 0;
      while (true) {
        if (unacked.empty()) {
          if (shared_.kill[index_].exchange(false)) return die(*context, *stream);
          if (next > cycles) {
            v1::JobReport finished;
            *finished.mutable_finished() = summary_for(lease);
            add(std::move(finished));
          } else {
            if (!nap(shared_, settings_.cycle_ms)) break;  // the cycle's computation
            shared_.ledger.computed(job, next);
            v1::JobReport row;
            *row.mutable_cycle() = row_for(lease.params_hash(), next);
            add(std::move(row));
            if (next % settings_.checkpoint_every == 0 && next < cycles) {
              v1::CheckpointState state;
              state.set_params_hash(lease.params_hash());
              state.set_cycles_done(next);
              state.set_engine_state(
                  engine_state_for(lease.params_hash(), next, settings_.checkpoint_bytes));
              v1::JobReport checkpoint;
              checkpoint.mutable_checkpoint()->set_cycles_done(next);
              checkpoint.mutable_checkpoint()->set_state(state.SerializeAsString());
              add(std::move(checkpoint));
            }
            ++next;
          }
        }
        v1::JobReport& report = unacked.front();
        report.set_sequence(++sequence);
        v1::ReportAck ack;
        const auto sent = Clock::now();
        if (!stream->Write(report) || !stream->Read(&ack)) break;
        if (ack.sequence() != sequence) {
          ++shared_.contradictions;
          std::fprintf(stderr, "job %s: ack of sequence %llu for report %llu\n",
                       lease.job_id().c_str(), static_cast<unsigned long long>(ack.sequence()),
                       static_cast<unsigned long long>(sequence));
          break;
        }
        shared_.report_latency.add(Clock::now() - sent);
        if (report.has_cycle()) {
          shared_.ledger.acknowledged(job, report.cycle().cycle(), lease.params_hash(),
                                      unix_ms_now());
        }
        if (report.has_finished()) {
          ++shared_.summaries_acked;
          stream->WritesDone();
          stream->Finish();
          return;
        }
        unacked.pop_front();
      }
      if (shared_.stop) {
        context->TryCancel();
        stream->Finish();
        return;
      }
      stream->WritesDone();
      const grpc::Status status = stream->Finish();
      shared_.refusals.add("report", status);
      switch (status.error_code()) {
        case grpc::StatusCode::FAILED_PRECONDITION:  // the lease expired or is held by another
        case grpc::StatusCode::NOT_FOUND:
          return;
        case grpc::StatusCode::INVALID_ARGUMENT:  // the same row refused as different: a defect
          ++shared_.contradictions;
          std::fprintf(stderr, "job %s: %s\n", lease.job_id().c_str(),
                       status.error_message().c_str());
          return;
        default:  // the server is down or failing: the same lease on a new stream, soon
          if (!nap(shared_, pick(100, 400))) return;
          if (shared_.kill[index_].exchange(false)) {
            ++shared_.worker_kills;
            ++incarnation_;
            nap(shared_, pick(200, 1000));
            return;
          }
      }
    }
  }

  Shared& shared_;
  const Settings& settings_;
  const int index_;
  int incarnation_ = 0;
  std::mt19937_64 random_;
  std::unique_ptr<v1::WorkerService::Stub> stub_;
};

// ---- The server process ----

// A granrheo-server child process, started again after each kill on the same file and port.
class ServerProcess {
 public:
  ServerProcess(std::vector<std::string> arguments, std::string log_path)
      : arguments_(std::move(arguments)), log_path_(std::move(log_path)) {}
  ~ServerProcess() { kill_now(); }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts it on 127.0.0.1:`port` (0: a free port, then port() tells which). False, with the
  // child gone, when it exits or says nothing for 20 s.
  bool start(int port) {
    std::vector<std::string> arguments = arguments_;
    arguments.push_back("--listen");
    arguments.push_back("127.0.0.1:" + std::to_string(port));
    std::vector<char*> argv;
    for (std::string& argument : arguments) argv.push_back(argument.data());
    argv.push_back(nullptr);
    int out[2];
    if (pipe2(out, O_CLOEXEC) != 0) return false;
    pid_ = fork();
    if (pid_ == 0) {  // only async-signal-safe calls until exec
      dup2(out[1], STDOUT_FILENO);
      const int log = open(log_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
      if (log >= 0) dup2(log, STDERR_FILENO);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    std::string line;  // "listening on port N" once it serves
    pollfd ready{out[0], POLLIN, 0};
    char c;
    while (line.find('\n') == std::string::npos && poll(&ready, 1, 20'000) == 1 &&
           read(out[0], &c, 1) == 1) {
      line += c;
    }
    close(out[0]);
    int bound = 0;
    if (std::sscanf(line.c_str(), "listening on port %d", &bound) != 1 || bound <= 0) {
      kill_now();
      return false;
    }
    port_ = bound;
    return true;
  }
  bool running() const { return pid_ > 0; }
  // True once when the child has exited on its own since the last check.
  bool exited() {
    if (pid_ <= 0) return false;
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) != pid_) return false;
    pid_ = 0;
    return true;
  }
  void kill_now() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = 0;
  }
  // SIGTERM; true when it exited with status 0.
  bool stop() {
    if (pid_ <= 0) return false;
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = 0;
    return WIFEXITED(status) && WEXITSTATUS(status) == 0;
  }
  int port() const { return port_; }

 private:
  std::vector<std::string> arguments_;
  std::string log_path_;
  pid_t pid_ = 0;
  int port_ = 0;
};

// ---- The disk that fills ----

// A tmpfs of its own at `dir` (root only), filled by a filler file and freed on demand;
// unmounted when destroyed. REQUIRES: nothing holds a file under it by then.
class DiskFault {
 public:
  // Null, with the reason, when the tmpfs cannot be mounted.
  static std::unique_ptr<DiskFault> mount(const std::string& dir, int mib, std::string* reason) {
    if (geteuid() != 0) {
      *reason = "not root (uid " + std::to_string(geteuid()) + "), no tmpfs to fill";
      return nullptr;
    }
    const std::string options = "size=" + std::to_string(mib) + "m,mode=0700";
    if (::mount("tmpfs", dir.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) != 0) {
      *reason = "mount -t tmpfs on " + dir + " failed: " + std::strerror(errno);
      return nullptr;
    }
    return std::unique_ptr<DiskFault>(new DiskFault(dir));
  }
  ~DiskFault() {
    free();
    if (umount2(dir_.c_str(), 0) != 0) {
      std::fprintf(stderr, "umount %s: %s; detaching it\n", dir_.c_str(), std::strerror(errno));
      umount2(dir_.c_str(), MNT_DETACH);
    }
  }
  DiskFault(const DiskFault&) = delete;
  DiskFault& operator=(const DiskFault&) = delete;

  // Writes the filler until the file system is full; returns the bytes written.
  int64_t fill() {
    const int fd = open(filler_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0) return 0;
    full_ = true;
    int64_t written = 0;
    for (size_t block : {size_t{1} << 20, size_t{4096}, size_t{512}}) {
      const std::string bytes(block, 'f');
      ssize_t n;
      while ((n = write(fd, bytes.data(), bytes.size())) > 0) written += n;
    }
    close(fd);
    return written;
  }
  void free() {
    if (!full_) return;
    unlink(filler_.c_str());
    full_ = false;
  }
  bool full() const { return full_; }

 private:
  explicit DiskFault(std::string dir) : dir_(std::move(dir)), filler_(dir_ + "/filler") {}
  std::string dir_;
  std::string filler_;
  bool full_ = false;
};

struct FaultCounts {
  int server_kills = 0;
  int server_exits = 0;  // exits the soak did not cause
  int failed_starts = 0;
  int disk_full_episodes = 0;
  double disk_full_seconds = 0;
  int64_t filler_bytes = 0;
};

// Kills workers and the server and fills the disk at random moments (each kind at its mean
// interval, spread uniformly over [0.5, 1.5] of it) until shared.stop; then frees the disk
// and leaves the server running.
void inject_faults(Shared& shared, ServerProcess& server, DiskFault* disk, FaultCounts& counts,
                   const std::atomic<bool>& stop) {
  const Settings& settings = shared.settings;
  std::mt19937_64 random(mix(settings.seed));
  const auto never = Clock::time_point::max();
  auto after = [&](double mean_seconds) {
    if (mean_seconds <= 0) return never;
    const double seconds = std::uniform_real_distribution<double>(0.5, 1.5)(random) * mean_seconds;
    return Clock::now() +
           std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  };
  auto next_server_kill = after(settings.server_kill_every);
  auto next_worker_kill = after(settings.worker_kill_every);
  auto next_fill = disk ? after(settings.disk_full_every) : never;
  auto full_since = never;
  auto full_until = never;
  auto ensure_server = [&] {
    if (server.exited()) ++counts.server_exits;
    if (server.running()) return true;
    if (server.start(shared.port)) return true;
    ++counts.failed_starts;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    return false;
  };
  while (!stop) {
    const auto now = Clock::now();
    if (disk && disk->full() && now >= full_until) {
      disk->free();
      counts.disk_full_seconds += std::chrono::duration<double>(now - full_since).count();
      next_fill = after(settings.disk_full_every);
    }
    if (!ensure_server()) continue;
    if (now >= next_server_kill &&
        (settings.server_kills < 0 || counts.server_kills < settings.server_kills)) {
      server.kill_now();
      ++counts.server_kills;
      next_server_kill = after(settings.server_kill_every);
      continue;  // restarted at once on the next pass
    }
    if (now >= next_worker_kill) {
      shared.kill[std::uniform_int_distribution<int>(0, settings.workers - 1)(random)] = true;
      next_worker_kill = after(settings.worker_kill_every);
    }
    if (disk && !disk->full() && now >= next_fill) {
      counts.filler_bytes += disk->fill();
      ++counts.disk_full_episodes;
      full_since = Clock::now();
      full_until = full_since + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(settings.disk_full_seconds));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (disk && disk->full()) {
    disk->free();
    counts.disk_full_seconds += std::chrono::duration<double>(Clock::now() - full_since).count();
  }
  for (int tries = 0; tries < 50 && !ensure_server(); ++tries) {
  }
}

// ---- The check of the file against what was acknowledged ----

struct StoreCheck {
  int64_t stored = 0;
  int64_t lost = 0;  // acknowledged, but not stored at the time of the acknowledgement
  int64_t lost_then_recomputed = 0;  // of those: stored later, by another worker's lease
  int64_t wrongly_attributed = 0;    // stored values that are not their job's
  int64_t results = 0;
  int64_t wrong_results = 0;  // summaries that are not their job's rows'
  std::map<std::string, int64_t> jobs_by_state;
  std::string integrity;
};

StoreCheck check_store(const std::string& db_path, const Ledger& ledger) {
  namespace sqlite = granrheo::server::sqlite;
  StoreCheck check;
  sqlite::Database db(db_path);
  std::map<std::pair<int64_t, int>, int64_t> stored_unix_ms;
  sqlite::Statement rows(db,
                         "SELECT c.job_id, c.cycle, j.params_hash, c.storage_modulus, "
                         "c.loss_modulus, c.loop_area, c.dr, c.steps, c.stored_unix_ms "
                         "FROM cycles c LEFT JOIN jobs j ON j.id = c.job_id");
  while (rows.step()) {
    v1::CycleRow row;
    row.set_cycle(rows.column_int(1));
    row.set_storage_modulus(rows.column_double(3));
    row.set_loss_modulus(rows.column_double(4));
    row.set_loop_area(rows.column_double(5));
    row.set_dr(rows.column_double(6));
    row.set_steps(rows.column_int64(7));
    const bool own = !rows.is_null(2) && difference(row, rows.column_text(2)).empty();
    if (!own) {
      if (check.wrongly_attributed++ < 5) {
        std::fprintf(stderr, "job %lld cycle %d: the stored row is not the job's\n",
                     static_cast<long long>(rows.column_int64(0)), row.cycle());
      }
    }
    stored_unix_ms[{rows.column_int64(0), row.cycle()}] = rows.column_int64(8);
    ++check.stored;
  }
  // A row's stored_unix_ms is taken before the commit that precedes its acknowledgement, so
  // an acknowledged row stored later than that was lost and computed again.
  for (const auto& [key, ack] : ledger.acked()) {
    const auto found = stored_unix_ms.find(key);
    const bool missing = found == stored_unix_ms.end();
    if (!missing && found->second <= ack.first_unix_ms) continue;
    if (!missing) ++check.lost_then_recomputed;
    if (check.lost++ < 5) {
      const std::string stored =
          missing ? "not stored" : "stored only at " + std::to_string(found->second);
      std::fprintf(stderr, "job %lld cycle %d: acknowledged at %lld ms, %s\n",
                   static_cast<long long>(key.first), key.second,
                   static_cast<long long>(ack.first_unix_ms), stored.c_str());
    }
  }
  sqlite::Statement results(db,
                            "SELECT j.params_hash, j.cycles_total, r.storage_modulus, "
                            "r.loss_modulus, r.loop_area, r.steps "
                            "FROM results r LEFT JOIN jobs j ON j.id = r.job_id");
  while (results.step()) {
    ++check.results;
    int64_t steps = 0;
    const std::string params_hash = results.is_null(0) ? "" : results.column_text(0);
    const int cycles = results.column_int(1);
    for (int cycle = 1; cycle <= cycles; ++cycle) steps += row_for(params_hash, cycle).steps();
    const v1::CycleRow last = row_for(params_hash, cycles);
    if (results.is_null(0) || results.column_double(2) != last.storage_modulus() ||
        results.column_double(3) != last.loss_modulus() ||
        results.column_double(4) != last.loop_area() || results.column_int64(5) != steps) {
      ++check.wrong_results;
    }
  }
  sqlite::Statement states(db, "SELECT state, count(*) FROM jobs GROUP BY state");
  while (states.step()) check.jobs_by_state[states.column_text(0)] = states.column_int64(1);
  sqlite::Statement integrity(db, "PRAGMA integrity_check");
  check.integrity = integrity.step() ? integrity.column_text(0) : "(no answer)";
  return check;
}

void write_token(const std::string& path, const char* token) {
  const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0 || write(fd, token, std::strlen(token)) < 0 || close(fd) != 0) {
    throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  }
}

// build/server/granrheo-server, seen from build/bench/service/ where this binary lives.
std::string default_server_binary() {
  std::error_code error;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", error);
  if (error) return "granrheo-server";
  return (self.parent_path() / "../../server/granrheo-server").lexically_normal().string();
}

// Removes the scratch folder unless kept; declared before everything that lives in it.
struct ScratchDir {
  std::string path;
  bool keep = false;
  ~ScratchDir() {
    if (path.empty()) return;
    if (keep) {
      std::printf("kept %s\n", path.c_str());
    } else {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  }
};

int run(const Settings& settings) {
  ScratchDir scratch{"", settings.keep};
  {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "granrheo-soak-XXXXXX").string();
    if (!mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
    scratch.path = pattern;
  }
  const std::string db_dir = scratch.path + "/db";
  std::filesystem::create_directory(db_dir);
  const std::string db_path = db_dir + "/granrheo.db";
  write_token(scratch.path + "/client.token", kClientToken);
  write_token(scratch.path + "/worker.token", kWorkerToken);

  std::unique_ptr<DiskFault> disk;  // outlives the server, which holds files under it
  if (settings.disk_full_every > 0) {
    std::string reason;
    disk = DiskFault::mount(db_dir, settings.tmpfs_mib, &reason);
    if (!disk) std::printf("disk-full fault skipped: %s\n", reason.c_str());
  } else {
    std::printf("disk-full fault off (--disk-full-every 0)\n");
  }
  ServerProcess server(
      {settings.server_binary, "--db", db_path, "--client-token-file",
       scratch.path + "/client.token", "--worker-token-file", scratch.path + "/worker.token",
       "--lease-seconds", std::to_string(settings.lease_seconds), "--max-attempts",
       std::to_string(settings.max_attempts)},
      scratch.path + "/server.log");
  if (!server.start(0)) {
    std::fprintf(stderr, "%s did not start; its log: %s/server.log\n",
                 settings.server_binary.c_str(), scratch.path.c_str());
    scratch.keep = true;
    return 2;
  }
  Shared shared(settings);
  shared.port = server.port();

  auto clients = v1::SweepService::NewStub(own_channel(shared.port, -1));
  v1::SubmitRequest submit;
  *submit.mutable_spec() = granrheo::bench::sweep_spec(
      "soak", settings.mu_values, settings.gamma0_values, settings.samples, settings.cycles, 1);
  v1::SubmitResponse sweep;
  if (const auto status = clients->Submit(context_with(kClientToken).get(), submit, &sweep);
      !status.ok()) {
    std::fprintf(stderr, "the sweep was refused: %s\n", status.error_message().c_str());
    return 2;
  }

  const auto started = Clock::now();
  FaultCounts faults;
  std::atomic<bool> stop_faults{false};
  std::vector<std::thread> workers;
  std::thread fault_thread;
  // Joins every thread however this scope is left (a joinable thread would abort the
  // process, leaving the tmpfs mounted).
  struct Joiner {
    Shared& shared;
    std::atomic<bool>& stop_faults;
    std::vector<std::thread>& workers;
    std::thread& fault_thread;
    ~Joiner() {
      stop_faults = true;
      if (fault_thread.joinable()) fault_thread.join();
      shared.stop = true;
      for (auto& worker : workers) {
        if (worker.joinable()) worker.join();
      }
    }
  } joiner{shared, stop_faults, workers, fault_thread};
  for (int i = 0; i < settings.workers; ++i) {
    workers.emplace_back([&shared, i] { SimulatedWorker(shared, i).run(); });
  }
  fault_thread = std::thread(inject_faults, std::ref(shared), std::ref(server), disk.get(),
                             std::ref(faults), std::cref(stop_faults));

  // The server's own count says when every job is done.
  v1::SweepStatus status;
  bool finished = false;
  while (!finished && !interrupted &&
         Clock::now() - started < std::chrono::duration<double>(settings.max_seconds)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    v1::GetSweepRequest request;
    request.set_sweep_id(sweep.sweep_id());
    const auto polled = clients->GetSweep(context_with(kClientToken, std::chrono::seconds(5)).get(),
                                          request, &status);
    if (polled.ok()) {
      finished = status.finished();
    } else {
      shared.refusals.add("status", polled);
    }
  }
  const double wall = std::chrono::duration<double>(Clock::now() - started).count();
  stop_faults = true;
  fault_thread.join();
  shared.stop = true;
  for (auto& worker : workers) worker.join();
  const bool stopped_cleanly = server.stop();
  const auto database_bytes = std::filesystem::file_size(db_path);
  const StoreCheck check = check_store(db_path, shared.ledger);

  const int64_t jobs = int64_t{settings.mu_values} * settings.gamma0_values * settings.samples;
  const auto state_count = [&](const char* state) {
    const auto found = check.jobs_by_state.find(state);
    return found == check.jobs_by_state.end() ? int64_t{0} : found->second;
  };
  std::printf(
      "bench_service_soak: %d workers, %lld jobs x %d cycles (%d ms each), lease %d s, "
      "%.1f s on %u cores\n",
      settings.workers, static_cast<long long>(jobs), settings.cycles, settings.cycle_ms,
      settings.lease_seconds, wall, std::thread::hardware_concurrency());
  std::printf(
      "faults: %d server kill -9 (%d failed restarts, %d exits not caused by the soak), "
      "%lld worker kills, %d disk-full episodes (%.1f s full, %.1f MiB of filler)\n",
      faults.server_kills, faults.failed_starts, faults.server_exits,
      static_cast<long long>(shared.worker_kills.load()), faults.disk_full_episodes,
      faults.disk_full_seconds,
      faults.disk_full_episodes ? faults.filler_bytes / 1048576.0 / faults.disk_full_episodes
                                : 0.0);
  shared.lease_latency.print("lease", wall);
  shared.report_latency.print("report", wall);
  shared.refusals.print();
  std::printf(
      "jobs done %lld of %lld (failed %lld, queued %lld, leased %lld); result rows %lld, "
      "wrong summaries %lld; summaries acknowledged %lld\n",
      static_cast<long long>(state_count("done")), static_cast<long long>(jobs),
      static_cast<long long>(state_count("failed")), static_cast<long long>(state_count("queued")),
      static_cast<long long>(state_count("leased")), static_cast<long long>(check.results),
      static_cast<long long>(check.wrong_results),
      static_cast<long long>(shared.summaries_acked.load()));
  std::printf(
      "computations %lld, duplicate computations %lld; checkpoints of another job handed out "
      "%lld; reports refused as contradicting the store %lld\n",
      static_cast<long long>(shared.ledger.computations()),
      static_cast<long long>(shared.ledger.duplicates()),
      static_cast<long long>(shared.foreign_checkpoints.load()),
      static_cast<long long>(shared.contradictions.load()));
  std::printf(
      "rows: acknowledged %zu (%lld acks), stored %lld, lost %lld (%lld of them stored again by a "
      "recomputation), wrongly attributed %lld; "
      "database %.1f MiB, integrity_check %s; server stopped %s\n",
      shared.ledger.acked().size(), static_cast<long long>(shared.ledger.acks()),
      static_cast<long long>(check.stored), static_cast<long long>(check.lost),
      static_cast<long long>(check.lost_then_recomputed),
      static_cast<long long>(check.wrongly_attributed + shared.ledger.conflicting()),
      database_bytes / 1048576.0, check.integrity.c_str(),
      stopped_cleanly ? "cleanly" : "with an error");

  std::vector<std::string> failures;
  if (check.lost > 0) failures.push_back("acknowledged rows lost");
  if (check.wrongly_attributed + shared.ledger.conflicting() > 0) {
    failures.push_back("rows wrongly attributed");
  }
  if (check.wrong_results > 0) failures.push_back("wrong summaries stored");
  if (shared.foreign_checkpoints > 0) failures.push_back("checkpoints of another job handed out");
  if (shared.contradictions > 0) failures.push_back("reports refused as contradicting the store");
  if (check.integrity != "ok") failures.push_back("integrity_check failed");
  if (state_count("done") != jobs) failures.push_back("not every job done");
  if (settings.server_kills > faults.server_kills) {
    failures.push_back(std::to_string(faults.server_kills) + " of the " +
                       std::to_string(settings.server_kills) +
                       " server kills asked for happened before the sweep was done");
  }
  if (failures.empty()) {
    std::printf("soak passed: 0 lost, 0 wrongly attributed, every job done\n");
    return 0;
  }
  std::string line;
  for (const auto& failure : failures) line += (line.empty() ? "" : ", ") + failure;
  std::printf("FAILED: %s (server log: %s/server.log)\n", line.c_str(), scratch.path.c_str());
  scratch.keep = true;
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  Settings settings;
  settings.server_binary = default_server_binary();
  CLI::App app{
      "bench_service_soak: simulated workers against a granrheo-server process under kills of "
      "workers and server and a disk that fills and frees; checks every acknowledged row"};
  app.add_option("--server", settings.server_binary, "granrheo-server binary")
      ->capture_default_str()
      ->check(CLI::ExistingFile);
  app.add_option("--workers", settings.workers, "simulated worker threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 2000));
  app.add_option("--mu", settings.mu_values, "mu values of the sweep")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--gamma0", settings.gamma0_values, "gamma0 values of the sweep")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--samples", settings.samples,
                 "samples of the sweep (jobs = mu x gamma0 x samples)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--cycles", settings.cycles, "cycles per job")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app.add_option("--cycle-ms", settings.cycle_ms, "simulated computation per cycle, ms")
      ->capture_default_str()
      ->check(CLI::Range(0, 60000));
  app.add_option("--checkpoint-every", settings.checkpoint_every, "cycles between checkpoints")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app.add_option("--checkpoint-bytes", settings.checkpoint_bytes, "size of each checkpoint")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--lease-seconds", settings.lease_seconds, "the server's --lease-seconds")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600));
  app.add_option("--max-attempts", settings.max_attempts, "the server's --max-attempts")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("--server-kill-every", settings.server_kill_every,
                 "mean seconds between kill -9 of the server (0: never)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--server-kills", settings.server_kills,
                 "this many kill -9, then no more; fewer by the end fails (-1: no limit)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 100000));
  app.add_option("--worker-kill-every", settings.worker_kill_every,
                 "mean seconds between kills of a random worker (0: never)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--disk-full-every", settings.disk_full_every,
                 "mean seconds between disk-full episodes (0: never; needs root)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--disk-full-seconds", settings.disk_full_seconds, "how long the disk stays full")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--tmpfs-mib", settings.tmpfs_mib, "size of the database's tmpfs, MiB")
      ->capture_default_str()
      ->check(CLI::Range(8, 65536));
  app.add_option("--max-seconds", settings.max_seconds, "stop (and fail) after this long")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 86400.0));
  app.add_option("--seed", settings.seed, "seed of the fault schedule and of the workers")
      ->capture_default_str();
  app.add_flag("--keep", settings.keep, "keep the scratch folder (database, server log)");
  CLI11_PARSE(app, argc, argv);

  struct sigaction on_signal {};
  on_signal.sa_handler = [](int) { interrupted = true; };
  on_signal.sa_flags = SA_RESTART;
  sigaction(SIGINT, &on_signal, nullptr);
  sigaction(SIGTERM, &on_signal, nullptr);
  try {
    return run(settings);
  } catch (const std::exception& error) {
    std::fprintf(stderr, "bench_service_soak: %s\n", error.what());
    return 2;
  }
}
