#include "client/interrupts.h"

#include <pthread.h>

#include <utility>

namespace granrheo::client {

sigset_t block_interrupt_signals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);  // sent by ~InterruptWatcher to end its thread
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

InterruptWatcher::InterruptWatcher(sigset_t signals, std::function<void()> on_interrupt)
    : signals_(signals) {
  thread_ = std::thread([this, on_interrupt = std::move(on_interrupt)] {
    int signal_number = 0;
    sigwait(&signals_, &signal_number);
    if (signal_number == SIGUSR1) return;
    interrupted_ = true;
    on_interrupt();
  });
}

InterruptWatcher::~InterruptWatcher() {
  pthread_kill(thread_.native_handle(), SIGUSR1);
  thread_.join();
}

}  // namespace granrheo::client
