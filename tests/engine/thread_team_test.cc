// ThreadTeam::run_parts (engine/src/thread_team.h): every part runs once, each thread's own
// block first and in order, and a thread that is held up has its block's remaining parts run
// by the others.
#include "engine/src/thread_team.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

namespace granrheo::engine::detail {
namespace {

TEST(ThreadTeam, EveryPartRunsOnceAndEachThreadsOwnBlockFirstInOrder) {
  for (int threads : {1, 2, 3, 5}) {
    ThreadTeam team(threads);
    for (int parts : {0, 1, 2, 3, 7, 16, 16}) {  // 16 twice: a run after a run
      SCOPED_TRACE(testing::Message() << threads << " threads, " << parts << " parts");
      std::mutex mutex;
      std::vector<int> runs(parts, 0);
      std::vector<std::vector<int>> order(threads);
      team.run_parts(parts, [&](int part, int thread) {
        std::lock_guard<std::mutex> lock(mutex);
        runs[part] += 1;
        order[thread].push_back(part);
      });
      for (int part = 0; part < parts; ++part) EXPECT_EQ(runs[part], 1) << "part " << part;
      for (int t = 0; t < threads; ++t) {
        // The parts of its own block that a thread ran come first and in increasing order.
        const int first = even_boundary(parts, threads, t);  // thread t's block
        const int end = even_boundary(parts, threads, t + 1);
        int expected = first;
        for (size_t k = 0; k < order[t].size() && order[t][k] >= first && order[t][k] < end; ++k) {
          EXPECT_EQ(order[t][k], expected++) << "thread " << t;
        }
        for (size_t k = expected - first; k < order[t].size(); ++k) {
          EXPECT_TRUE(order[t][k] < first || order[t][k] >= end)
              << "thread " << t << " ran its own part " << order[t][k] << " after another's";
        }
      }
    }
  }
}

// Thread 1 is held up in the first part it takes (the calling thread waits for it to start):
// the calling thread runs its own block, then the parts left in thread 1's.
TEST(ThreadTeam, PartsOfAHeldUpThreadAreRunByTheOthers) {
  ThreadTeam team(2);
  std::mutex mutex;
  std::vector<int> by_thread(2, 0);
  std::atomic<bool> started{false};
  team.run_parts(8, [&](int, int thread) {
    int run = 0;
    {
      std::lock_guard<std::mutex> lock(mutex);
      run = ++by_thread[thread];
    }
    if (thread == 1 && run == 1) {
      started = true;
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
    if (thread == 0 && run == 1) {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (!started && std::chrono::steady_clock::now() < deadline) std::this_thread::yield();
    }
  });
  ASSERT_TRUE(started);
  EXPECT_EQ(by_thread[0] + by_thread[1], 8);
  EXPECT_GE(by_thread[0], 5) << "none of thread 1's parts was taken; it ran " << by_thread[1];
}

}  // namespace
}  // namespace granrheo::engine::detail
