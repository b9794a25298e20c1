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

ThreadTeam::ThreadTeam(int threads)
    : size_(threads < 1 ? 1 : threads), blocks_(new std::atomic<uint64_t>[size_]) {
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

namespace {

uint64_t pack(uint32_t first, uint32_t end) { return static_cast<uint64_t>(first) << 32 | end; }

// Claims the first (front) or the last part left in `block`; -1 when none is left.
int claim(std::atomic<uint64_t>& block, bool front) {
  uint64_t range = block.load(std::memory_order_relaxed);
  for (;;) {
    const uint32_t first = static_cast<uint32_t>(range >> 32);
    const uint32_t end = static_cast<uint32_t>(range);
    if (first >= end) return -1;
    const uint64_t rest = front ? pack(first + 1, end) : pack(first, end - 1);
    if (block.compare_exchange_weak(range, rest, std::memory_order_relaxed)) {
      return static_cast<int>(front ? first : end - 1);
    }
  }
}

}  // namespace

void ThreadTeam::run_parts(int parts, const std::function<void(int part, int thread)>& task) {
  for (int t = 0; t < size_; ++t) {  // published by run()'s start
    blocks_[t].store(pack(even_boundary(parts, size_, t), even_boundary(parts, size_, t + 1)),
                     std::memory_order_relaxed);
  }
  run([&](int thread) {
    for (int part = claim(blocks_[thread], true); part >= 0; part = claim(blocks_[thread], true)) {
      task(part, thread);
    }
    for (int k = 1; k < size_; ++k) {
      std::atomic<uint64_t>& other = blocks_[(thread + k) % size_];
      for (int part = claim(other, false); part >= 0; part = claim(other, false)) {
        task(part, thread);
      }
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
