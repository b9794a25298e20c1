#include "thread_team.h"

#include <chrono>
#include <cstdlib>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace granrheo::engine::detail {
namespace {

// How a thread waits for the next phase: a short spin, then yielding for up to kYieldFor,
// then sleeping on the futex. A step's phases follow each other within microseconds, and
// waking a sleeping thread costs tens of microseconds or more on a virtual machine (the idle
// vCPU has halted), so a waiter should usually still be awake when its work comes. Yielding
// rather than spinning gives the core to any other runnable thread, so threads that
// outnumber the cores (a worker's jobs times their threads, or a test) still progress.
constexpr int kSpins = 1000;
constexpr auto kYieldFor = std::chrono::milliseconds(2);

inline void relax() {
#if defined(__x86_64__)
  _mm_pause();
#else
  std::this_thread::yield();
#endif
}

// Waits until `value` differs from `old`, and returns the new value.
template <class T>
T wait_for_change(const std::atomic<T>& value, T old) {
  for (int spin = 0; spin < kSpins; ++spin) {
    const T now = value.load(std::memory_order_acquire);
    if (now != old) return now;
    relax();
  }
  const auto deadline = std::chrono::steady_clock::now() + kYieldFor;
  while (std::chrono::steady_clock::now() < deadline) {
    const T now = value.load(std::memory_order_acquire);
    if (now != old) return now;
    std::this_thread::yield();
  }
  for (;;) {
    value.wait(old, std::memory_order_acquire);
    const T now = value.load(std::memory_order_acquire);
    if (now != old) return now;
  }
}

}  // namespace

ThreadTeam::ThreadTeam(int threads) : size_(threads < 1 ? 1 : threads) {
  helpers_.reserve(size_ - 1);
  for (int index = 1; index < size_; ++index)
    helpers_.emplace_back([this, index] { helper(index); });
}

ThreadTeam::~ThreadTeam() {
  stopping_.store(true, std::memory_order_release);
  generation_.fetch_add(1, std::memory_order_acq_rel);
  generation_.notify_all();
  for (std::thread& thread : helpers_) thread.join();
}

void ThreadTeam::run(const std::function<void(int thread)>& task) {
  if (size_ == 1) {
    task(0);
    return;
  }
  task_ = &task;
  pending_.store(size_ - 1, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_acq_rel);  // publishes task_ and pending_
  generation_.notify_all();
  task(0);
  for (int left = pending_.load(std::memory_order_acquire); left != 0;
       left = pending_.load(std::memory_order_acquire)) {
    wait_for_change(pending_, left);
  }
}

void ThreadTeam::run_parts(int parts, const std::function<void(int part, int thread)>& task) {
  next_part_.store(0, std::memory_order_relaxed);  // published by run()'s start
  run([&](int thread) {
    for (int part = next_part_.fetch_add(1, std::memory_order_relaxed); part < parts;
         part = next_part_.fetch_add(1, std::memory_order_relaxed)) {
      task(part, thread);
    }
  });
}

void ThreadTeam::helper(int index) {
  uint64_t seen = 0;
  for (;;) {
    seen = wait_for_change(generation_, seen);
    if (stopping_.load(std::memory_order_acquire)) return;
    (*task_)(index);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace granrheo::engine::detail
