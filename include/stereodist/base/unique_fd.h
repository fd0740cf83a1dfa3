// Move-only owner of a file descriptor.
#pragma once

#include <utility>

namespace stereodist {

// Owns one file descriptor and closes it on destruction, with close(2) or with the closer it
// was given (v4l2_close for a descriptor libv4l2 has taken over). Thread-bound like any value.
class UniqueFd {
 public:
  // How a descriptor is closed; returns 0 or -1 like close(2).
  using Closer = int (*)(int fd);

  UniqueFd() = default;
  explicit UniqueFd(int fd) : fd_(fd) {}
  UniqueFd(int fd, Closer closer) : fd_(fd), closer_(closer) {}
  ~UniqueFd() { Reset(); }
  UniqueFd(UniqueFd&& other) noexcept
      : fd_(std::exchange(other.fd_, -1)), closer_(std::exchange(other.closer_, nullptr)) {}
  UniqueFd& operator=(UniqueFd&& other) noexcept {
    if (this != &other) {
      Reset();
      fd_ = std::exchange(other.fd_, -1);
      closer_ = std::exchange(other.closer_, nullptr);
    }
    return *this;
  }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;

  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  // Gives up ownership without closing.
  int Release() {
    closer_ = nullptr;
    return std::exchange(fd_, -1);
  }
  // Closes the current descriptor (if any) and takes `fd`, to be closed with close(2).
  void Reset(int fd = -1);

 private:
  int fd_ = -1;
  Closer closer_ = nullptr;  // nullptr: close(2)
};

}  // namespace stereodist
