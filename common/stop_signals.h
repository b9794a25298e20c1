// SIGINT (Ctrl-C) and SIGTERM as a request to stop cleanly, the same way in all three
// programs: the signals are blocked in every thread, and one thread takes them with sigwait
// and runs the program's own stop on a normal thread, where anything may be called (a signal
// handler could call almost nothing). The server shuts down; the worker checkpoints its
// running jobs and hands their leases back; the CLI's `local` does the same for its workers,
// `run` prints the cycles it finished and `dashboard` stops serving.
#pragma once

#include <signal.h>

#include <atomic>
#include <functional>
#include <thread>

namespace granrheo::common {

// Blocks SIGINT and SIGTERM in this thread and in every thread started after it, so that only
// wait_for_stop_signal() or a StopWatcher sees them; returns the two as a set. REQUIRES:
// called before the program starts any other thread (a thread that has them unblocked would
// die of them).
sigset_t block_stop_signals();

// Waits on this thread for the first SIGINT or SIGTERM and returns its number. REQUIRES:
// `signals` from block_stop_signals().
int wait_for_stop_signal(const sigset_t& signals);

// A thread that waits for the first SIGINT or SIGTERM and calls `on_stop` with its number.
class StopWatcher {
 public:
  // Calls `on_stop` once, on the watcher's own thread, at the first SIGINT or SIGTERM.
  // `on_stop` must be safe to call while the program's other threads run (set a stop flag,
  // cancel a gRPC context, stop a server). REQUIRES: `signals` from block_stop_signals().
  StopWatcher(sigset_t signals, std::function<void(int signal)> on_stop);
  // Ends the watching thread if no signal came; from then on the signals stay blocked, and
  // one that comes is ignored.
  ~StopWatcher();
  StopWatcher(const StopWatcher&) = delete;
  StopWatcher& operator=(const StopWatcher&) = delete;

  // Whether a signal came and `on_stop` was called (or is running).
  bool stopped() const { return stopped_; }

 private:
  sigset_t signals_;
  std::atomic<bool> closing_{false};
  std::atomic<bool> stopped_{false};
  std::thread thread_;
};

}  // namespace granrheo::common
