#include "stereodist/capture/v4l2_ioctl.h"

#include <libv4l2.h>

#include <cerrno>
#include <cstring>

namespace stereodist {

int V4l2Ioctl(int fd, unsigned long request, void* arg) {
  for (;;) {
    if (v4l2_ioctl(fd, request, arg) == 0) return 0;
    if (errno != EINTR) return -errno;
  }
}

std::string ErrnoString(int err) {
  const char* name = strerrorname_np(err);
  std::string s = name ? name : ("errno " + std::to_string(err));
  s += " (";
  s += std::strerror(err);
  s += ")";
  return s;
}

}  // namespace stereodist
