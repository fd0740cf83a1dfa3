// Test helpers for the service tests: the daemon's command line, free loopback ports, a real
// notify socket and a real mosquitto broker.
#pragma once

#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "test_process.h"
#include "test_util.h"

namespace stereodist::testing {

// A free TCP port on 127.0.0.1 (bound and released: a small race a caller retries).
inline int FreeLoopbackPort() {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const int port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

// The daemon on the demo sequence: `stereodist run --replay config/demo --format jsonl extra...`.
inline std::vector<std::string> RunArgs(const std::vector<std::string>& extra) {
  std::vector<std::string> a = {
      StereodistBinary(), "run",  "--replay", std::string(STEREODIST_SOURCE_DIR) + "/config/demo",
      "--format",         "jsonl"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// A real AF_UNIX datagram socket, as systemd's NOTIFY_SOCKET, recording what arrives.
class NotifySocket {
 public:
  struct Message {
    std::chrono::steady_clock::time_point at;
    std::string text;
  };
  explicit NotifySocket(const std::filesystem::path& path) : path_(path) {
    std::filesystem::remove(path_);
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof(a.sun_path), "%s", path_.c_str());
    ok_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
    timeval tv{0, 50000};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    // The kernel stamps each datagram as it is queued: on a loaded machine this reader may
    // run late and take two messages at once, which must not look like two sent at once.
    const int on = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on));
    reader_ = std::thread([this] {
      char buf[4096];
      alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timespec))];
      while (!quit_) {
        iovec iov{buf, sizeof(buf)};
        msghdr msg{};
        msg.msg_iov = &iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control;
        msg.msg_controllen = sizeof(control);
        const ssize_t n = ::recvmsg(fd_, &msg, 0);
        if (n <= 0) continue;
        auto at = std::chrono::steady_clock::now();
        for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c)) {
          if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
            timespec queued{};
            std::memcpy(&queued, CMSG_DATA(c), sizeof(queued));
            // CLOCK_REALTIME: moved onto the steady clock by how long ago it was.
            const auto ago = std::chrono::system_clock::now() -
                             std::chrono::system_clock::time_point(
                                 std::chrono::duration_cast<std::chrono::system_clock::duration>(
                                     std::chrono::seconds(queued.tv_sec) +
                                     std::chrono::nanoseconds(queued.tv_nsec)));
            if (ago > std::chrono::system_clock::duration::zero()) {
              at -= std::chrono::duration_cast<std::chrono::steady_clock::duration>(ago);
            }
          }
        }
        std::lock_guard lock(mutex_);
        messages_.push_back({at, std::string(buf, static_cast<size_t>(n))});
      }
    });
  }
  ~NotifySocket() {
    quit_ = true;
    reader_.join();
    ::close(fd_);
    std::filesystem::remove(path_);
  }
  bool ok() const { return ok_; }
  std::string path() const { return path_.string(); }
  std::vector<Message> messages() const {
    std::lock_guard lock(mutex_);
    return messages_;
  }
  // Messages containing `needle` (a line such as "WATCHDOG=1" or a prefix "STATUS=").
  std::vector<Message> With(const std::string& needle) const {
    std::vector<Message> out;
    for (const Message& m : messages()) {
      if (m.text.find(needle) != std::string::npos) out.push_back(m);
    }
    return out;
  }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  bool ok_ = false;
  std::atomic<bool> quit_{false};
  std::thread reader_;
  mutable std::mutex mutex_;
  std::vector<Message> messages_;
};

// Debian's mosquitto broker on a free loopback port, configured by the test.
class Broker {
 public:
  explicit Broker(const std::filesystem::path& dir, int port = 0) : dir_(dir) {
    port_ = port ? port : FreeLoopbackPort();
    conf_ = dir_ / "mosquitto.conf";
    std::ofstream(conf_) << "listener " << port_ << " 127.0.0.1\nallow_anonymous true\n"
                         << "persistence false\n";
  }
  static bool Available() { return ::access("/usr/sbin/mosquitto", X_OK) == 0; }
  // Starts it and waits until it accepts connections.
  bool Start() {
    child_ = std::make_unique<Process>(
        std::vector<std::string>{"/usr/sbin/mosquitto", "-c", conf_.string()}, dir_);
    return WaitUntil(
        [&] {
          int fd = ::socket(AF_INET, SOCK_STREAM, 0);
          sockaddr_in a{};
          a.sin_family = AF_INET;
          a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
          a.sin_port = htons(port_);
          const bool up = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
          ::close(fd);
          return up;
        },
        std::chrono::seconds(5));
  }
  void Kill() {
    if (child_) {
      child_->Signal(SIGKILL);
      child_->Wait(std::chrono::seconds(5));
      child_.reset();
    }
  }
  int port() const { return port_; }
  std::string url() const { return "mqtt://127.0.0.1:" + std::to_string(port_); }
  ~Broker() { Kill(); }

 private:
  std::filesystem::path dir_, conf_;
  int port_ = 0;
  std::unique_ptr<Process> child_;
};

}  // namespace stereodist::testing
