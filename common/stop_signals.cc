#include "common/stop_signals.h"

#include <pthread.h>

#include <utility>

namespace granrheo::common {

sigset_t block_stop_signals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

int wait_for_stop_signal(const sigset_t& signals) {
  int signal_number = 0;
  sigwait(&signals, &signal_number);
  return signal_number;
}

StopWatcher::StopWatcher(sigset_t signals, std::function<void(int signal)> on_stop)
    : signals_(signals) {
  thread_ = std::thread([this, on_stop = std::move(on_stop)] {
    const int signal_number = wait_for_stop_signal(signals_);
    if (closing_) return;
    stopped_ = true;
    on_stop(signal_number);
  });
}

StopWatcher::~StopWatcher() {
  // A SIGTERM sent to the watching thread alone (the signals are blocked, so it waits for that
  // thread's sigwait) wakes it; closing_ tells it that this one is not a request to stop.
  closing_ = true;
  pthread_kill(thread_.native_handle(), SIGTERM);
  thread_.join();
}

}  // namespace granrheo::common
