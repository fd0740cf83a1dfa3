// An eventfd that every poll() in the program watches, so that shutdown never waits.
#pragma once

#include "stereodist/base/unique_fd.h"

namespace stereodist {

// A level-triggered stop event. Signal() is safe from any thread and from a signal
// handler; fd() becomes readable (POLLIN) once signalled and stays so.
class StopEvent {
 public:
  StopEvent();
  void Signal();
  bool IsSignalled() const;
  int fd() const { return fd_.get(); }
  // Waits up to timeout_ms for the event; true if signalled.
  bool WaitFor(int timeout_ms) const;

 private:
  UniqueFd fd_;
};

// Turns SIGINT and SIGTERM into `event` (installs handlers; call once from main).
void StopOnSignals(StopEvent* event);

}  // namespace stereodist
