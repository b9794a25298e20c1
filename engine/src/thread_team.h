// A fixed team of threads for one job's step (Dynamics::set_threads): run(task) calls
// task(0) on the calling thread and task(1) .. task(K-1) on K-1 helper threads, and returns
// once every call has returned (a fork and a join); run_parts(parts, task) does the same with
// parts, each thread taking its own block first. The helpers live as long as the team and wait
// between runs: spinning briefly, then yielding, then (after 2 ms) sleeping on a futex
// (std::atomic::wait), so that an idle team gives its cores back (thread_team.cc).
//
// Which thread runs which index is fixed, and the tasks' results must not depend on the
// thread count: that is the caller's part (Dynamics' fixed-order reductions).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

namespace granrheo::engine::detail {

// The k-th boundary of `count` items split into `parts` even blocks: block k is
// [even_boundary(count, parts, k), even_boundary(count, parts, k + 1)).
inline int even_boundary(int64_t count, int parts, int k) {
  return static_cast<int>(count * k / parts);
}

class ThreadTeam {
 public:
  // REQUIRES: threads >= 1 (1 runs every task on the caller, with no helper thread).
  explicit ThreadTeam(int threads);
  ~ThreadTeam();
  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;

  int size() const { return size_; }

  // Runs task(t) for t = 0 .. size() - 1 and returns when all have returned. Not reentrant:
  // one run at a time, from one thread. An exception thrown by a task ends the program (the
  // engine's tasks only compute).
  void run(const std::function<void(int thread)>& task);

  // Runs task(part, thread) for part = 0 .. parts - 1 and returns when all have returned.
  // Thread t owns the t-th of size() even blocks of the parts and runs them in order, so that
  // a run after another finds its data in the same core's cache; a thread out of parts takes
  // the last ones left in the next thread's block, then the next's, so that a thread the host
  // slows runs fewer. `thread` is the index of the thread running a part, for per-thread
  // scratch. The same rules as run().
  void run_parts(int parts, const std::function<void(int part, int thread)>& task);

 private:
  void helper(int index);

  int size_ = 1;
  std::vector<std::thread> helpers_;
  const std::function<void(int)>* task_ = nullptr;
  std::atomic<uint64_t> generation_{0};  // one more per run; helpers start on a change
  std::atomic<int> pending_{0};          // helpers not yet done with this run
  std::atomic<bool> stopping_{false};
  // run_parts: per thread, the parts of its block not yet claimed, as first << 32 | end
  // (claimed from the front by the thread, from the back by the others).
  std::unique_ptr<std::atomic<uint64_t>[]> blocks_;
};

}  // namespace granrheo::engine::detail
