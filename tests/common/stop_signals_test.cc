// common/stop_signals.h: SIGINT and SIGTERM reach the program's stop on a normal thread, with
// their number, once; a watcher that ends without a signal never calls it, and a signal that
// comes after stays blocked instead of ending the process.
#include "common/stop_signals.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <thread>

namespace granrheo::common {
namespace {

// Takes a pending SIGINT or SIGTERM, if any, so that one test's signal never reaches the next.
bool take_pending(const sigset_t& signals) {
  const timespec now{0, 0};
  return sigtimedwait(&signals, nullptr, &now) > 0;
}

TEST(StopSignals, WaitReturnsTheSignalThatCame) {
  const sigset_t signals = block_stop_signals();
  kill(getpid(), SIGINT);
  EXPECT_EQ(wait_for_stop_signal(signals), SIGINT);
  kill(getpid(), SIGTERM);
  EXPECT_EQ(wait_for_stop_signal(signals), SIGTERM);
}

TEST(StopSignals, TheWatcherCallsTheStopOnceWithTheSignal) {
  const sigset_t signals = block_stop_signals();
  std::atomic<int> calls{0}, received{0};
  {
    StopWatcher watcher(signals, [&](int signal_number) {
      received = signal_number;
      ++calls;
    });
    EXPECT_FALSE(watcher.stopped());
    kill(getpid(), SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (calls == 0 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    EXPECT_TRUE(watcher.stopped());
    kill(getpid(), SIGINT);  // the watcher has ended: this one stays pending
  }
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(received, SIGTERM);
  EXPECT_TRUE(take_pending(signals));
}

TEST(StopSignals, AWatcherEndedWithoutASignalNeverCallsTheStop) {
  const sigset_t signals = block_stop_signals();
  std::atomic<int> calls{0};
  for (int round = 0; round < 20; ++round) {
    StopWatcher watcher(signals, [&](int) { ++calls; });
    if (round % 2 == 1) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(calls, 0);
  // A signal after the last watcher ended stays blocked: the process goes on.
  kill(getpid(), SIGINT);
  EXPECT_TRUE(take_pending(signals));
  EXPECT_FALSE(take_pending(signals));
}

}  // namespace
}  // namespace granrheo::common
