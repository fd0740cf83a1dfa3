#include "stereodist/base/event.h"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstring>
#include <thread>

#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"

namespace stereodist {

static_assert(std::atomic<bool>::is_always_lock_free, "Signal() must be async-signal-safe");

StopEvent::StopEvent() : fd_(::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)) {
  if (!fd_.valid()) {
    // Without it every stop used to become a timeout (poll ignores fd -1 and nothing else
    // looked): the flag below keeps stops working, only less promptly.
    spdlog::error("eventfd: {}; stop requests are noticed at the next poll timeout instead",
                  std::strerror(errno));
  }
}

void StopEvent::Signal() {
  signalled_.store(true);
  if (!fd_.valid()) return;
  const uint64_t one = 1;
  // write(2) is async-signal-safe; a full counter (EAGAIN) already means signalled.
  [[maybe_unused]] ssize_t n = ::write(fd_.get(), &one, sizeof(one));
}

bool StopEvent::IsSignalled() const { return signalled_.load(); }

bool StopEvent::WaitFor(int timeout_ms) const {
  if (signalled_.load()) return true;
  if (!fd_.valid()) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (!signalled_.load()) {
      const auto now = std::chrono::steady_clock::now();
      if (now >= end) return false;
      std::this_thread::sleep_for(
          std::min<std::chrono::steady_clock::duration>(end - now, std::chrono::milliseconds(10)));
    }
    return true;
  }
  pollfd p{fd_.get(), POLLIN, 0};
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) {
      // Retry with what is left of the timeout, not the whole of it again.
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now());
      timeout_ms = static_cast<int>(std::max<int64_t>(0, left.count()));
      continue;
    }
    return (r > 0 && (p.revents & POLLIN)) || signalled_.load();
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
  for (int sig : {SIGINT, SIGTERM}) {
    if (::sigaction(sig, &sa, nullptr) != 0) {
      spdlog::error("sigaction({}): {}; that signal ends the program without a summary",
                    strsignal(sig), std::strerror(errno));
    }
  }
  // A consumer that closed our stdout (| head) must end the run, not kill it mid-write.
  IgnoreSigpipe();
}

}  // namespace stereodist
