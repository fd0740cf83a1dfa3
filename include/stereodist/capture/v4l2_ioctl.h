// The one place that calls into libv4l2's ioctl: EINTR retried, errors returned as -errno.
#pragma once

#include <string>

namespace stereodist {

// v4l2_ioctl(fd, request, arg), retried on EINTR. Returns 0 on success or -errno. Does not
// log: the caller knows the device node and says which request failed. Safe from any thread
// (on distinct fds).
int V4l2Ioctl(int fd, unsigned long request, void* arg);

// "EBUSY (Device or resource busy)" for a positive errno value.
std::string ErrnoString(int err);

}  // namespace stereodist
