// An eventfd that every poll() in the program watches, so that shutdown never waits.
#pragma once

#include <atomic>

#include "stereodist/base/unique_fd.h"

namespace stereodist {

// A level-triggered stop event. Signal() is safe from any thread and from a signal
// handler; fd() becomes readable (POLLIN) once signalled and stays so.
// If no eventfd can be created (EMFILE, ENFILE, ENOMEM) the failure is logged once and fd()
// is -1: poll() ignores it, so every poll loop must also check IsSignalled() after its
// timeout (they all do); WaitFor() then sleeps in 10 ms steps checking the flag. A stop is
// then late by at most one poll timeout, never lost.
class StopEvent {
 public:
  StopEvent();
  void Signal();
  bool IsSignalled() const;
  int fd() const { return fd_.get(); }
  // False if the eventfd could not be created (see above).
  bool has_fd() const { return fd_.valid(); }
  // Waits up to timeout_ms for the event; true if signalled.
  bool WaitFor(int timeout_ms) const;

 private:
  UniqueFd fd_;
  std::atomic<bool> signalled_{false};  // lock-free, so Signal() stays async-signal-safe
};

// Turns SIGINT and SIGTERM into `event` (installs handlers; call once from main) and ignores
// SIGPIPE. A sigaction that fails is logged (the signal then keeps its default action).
void StopOnSignals(StopEvent* event);

}  // namespace stereodist
