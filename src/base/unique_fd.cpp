#include "stereodist/base/unique_fd.h"

#include <unistd.h>

namespace stereodist {

void UniqueFd::Reset(int fd) {
  if (fd_ >= 0 && fd_ != fd) {
    // close(2) releases the descriptor even when it reports an error (EINTR, EIO on Linux), so
    // there is nothing to retry; the error of a write is for the writer to have checked.
    if (closer_ != nullptr) {
      closer_(fd_);
    } else {
      ::close(fd_);
    }
  }
  fd_ = fd;
  closer_ = nullptr;
}

}  // namespace stereodist
