#include "stereodist/service/notify.h"

#include <systemd/sd-daemon.h>
#include <time.h>

#include <cstdlib>

#include "stereodist/base/logging.h"

namespace stereodist::service {
namespace {

int64_t MonotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace

SystemdNotifier::SystemdNotifier() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  enabled_ = socket != nullptr && socket[0] != '\0';
  uint64_t usec = 0;
  // > 0 only if WATCHDOG_USEC is set and WATCHDOG_PID is unset or ours.
  if (enabled_ && sd_watchdog_enabled(0, &usec) > 0) watchdog_usec_ = usec;
}

void SystemdNotifier::Send(const std::string& message) {
  if (!enabled_) return;
  const int r = sd_notify(0, message.c_str());
  if (r < 0) spdlog::debug("sd_notify: {}", r);
}

void SystemdNotifier::Ready() { Send("READY=1"); }

void SystemdNotifier::Status(const std::string& status) { Send("STATUS=" + status); }

void SystemdNotifier::Reloading() {
  Send("RELOADING=1\nMONOTONIC_USEC=" + std::to_string(MonotonicNs() / 1000));
}

void SystemdNotifier::Stopping() { Send("STOPPING=1"); }

void SystemdNotifier::Watchdog() {
  if (!enabled_ || watchdog_usec_ == 0) return;
  const int64_t now = MonotonicNs();
  const int64_t half_ns = static_cast<int64_t>(watchdog_usec_) * 1000 / 2;
  int64_t last = last_ping_ns_.load();
  if (last != 0 && now - last < half_ns) return;
  if (!last_ping_ns_.compare_exchange_strong(last, now)) return;  // another thread just pinged
  Send("WATCHDOG=1");
  ++watchdog_pings_;
}

}  // namespace stereodist::service
