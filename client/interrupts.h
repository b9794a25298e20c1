// Ctrl-C (SIGINT) and SIGTERM as a request to stop cleanly, for the subcommands whose finished
// work is worth keeping (`granrheo local` checkpoints its jobs, `granrheo run` prints the cycles
// it finished): the signals are blocked in every thread and one watching thread turns the first
// of them into a call of the command's own stop function.
#pragma once

#include <signal.h>

#include <atomic>
#include <functional>
#include <thread>

namespace granrheo::client {

// Blocks SIGINT, SIGTERM and SIGUSR1 in this thread and in every thread started after it, so
// that only InterruptWatcher's sigwait sees them. REQUIRES: called before any other thread of
// the command starts (a thread that has them unblocked would die of them).
sigset_t block_interrupt_signals();

class InterruptWatcher {
 public:
  // Calls `on_interrupt` once, on the watcher's own thread, at the first SIGINT or SIGTERM.
  // `on_interrupt` must be safe to call while the command's own threads run (e.g. set a stop
  // flag, cancel a gRPC context). REQUIRES: `signals` from block_interrupt_signals().
  InterruptWatcher(sigset_t signals, std::function<void()> on_interrupt);
  // Ends the watching thread (with SIGUSR1) if no signal came.
  ~InterruptWatcher();
  InterruptWatcher(const InterruptWatcher&) = delete;
  InterruptWatcher& operator=(const InterruptWatcher&) = delete;

  bool interrupted() const { return interrupted_; }

 private:
  sigset_t signals_;
  std::atomic<bool> interrupted_{false};
  std::thread thread_;
};

}  // namespace granrheo::client
