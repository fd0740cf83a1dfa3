// systemd's service notification protocol (sd_notify) for a Type=notify unit.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

namespace stereodist::service {

// Sends READY=1, STATUS=, WATCHDOG=1, RELOADING=1 and STOPPING=1 to $NOTIFY_SOCKET through
// libsystemd's sd_notify. Without NOTIFY_SOCKET (not run by systemd) every call does nothing.
// Safe to call from any thread (sd_notify opens its own socket per message).
class SystemdNotifier {
 public:
  // Reads NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID once.
  SystemdNotifier();

  bool enabled() const { return enabled_; }
  // systemd's WatchdogSec in microseconds; 0 when the watchdog is off.
  uint64_t watchdog_usec() const { return watchdog_usec_; }

  void Ready();                            // READY=1 (+ STATUS=)
  void Status(const std::string& status);  // STATUS=<one line>
  void Reloading();                        // RELOADING=1 + MONOTONIC_USEC=
  void Stopping();                         // STOPPING=1

  // WATCHDOG=1, at most once per half watchdog interval (systemd's advice); no-op when the
  // watchdog is off. Call it from the thread whose liveness it vouches for: the pipeline thread.
  void Watchdog();
  uint64_t watchdog_pings() const { return watchdog_pings_.load(); }

 private:
  void Send(const std::string& message);

  bool enabled_ = false;
  uint64_t watchdog_usec_ = 0;
  std::atomic<int64_t> last_ping_ns_{0};
  std::atomic<uint64_t> watchdog_pings_{0};
};

}  // namespace stereodist::service
