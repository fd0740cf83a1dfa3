#include "stereodist/base/event.h"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdint>

namespace stereodist {

StopEvent::StopEvent() : fd_(::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)) {}

void StopEvent::Signal() {
  const uint64_t one = 1;
  // write(2) is async-signal-safe; a full counter (EAGAIN) already means signalled.
  [[maybe_unused]] ssize_t n = ::write(fd_.get(), &one, sizeof(one));
}

bool StopEvent::IsSignalled() const { return WaitFor(0); }

bool StopEvent::WaitFor(int timeout_ms) const {
  pollfd p{fd_.get(), POLLIN, 0};
  for (;;) {
    int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    return r > 0 && (p.revents & POLLIN);
  }
}

namespace {
std::atomic<StopEvent*> g_stop_event{nullptr};
void HandleSignal(int) {
  if (StopEvent* e = g_stop_event.load()) e->Signal();
}
}  // namespace

void StopOnSignals(StopEvent* event) {
  g_stop_event.store(event);
  struct sigaction sa {};
  sa.sa_handler = HandleSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  // A consumer that closed our stdout (| head) must end the run, not kill it mid-write.
  signal(SIGPIPE, SIG_IGN);
}

}  // namespace stereodist
