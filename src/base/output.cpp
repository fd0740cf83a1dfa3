#include "stereodist/base/output.h"

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <string>

namespace stereodist {

namespace {

Status StdoutError(int err) {
  // A short fwrite without errno (the stream already in error) still names the stream.
  return MakeError(ErrorCode::kIo,
                   std::string("stdout: ") + (err != 0 ? std::strerror(err) : "write failed"));
}

// The errno of stdout's first failed write, reported again while the stream stays in error.
// Guarded by stdout's stdio lock.
int g_stdout_errno = 0;

Status Write(std::string_view text, bool newline) {
  IgnoreSigpipe();
  flockfile(stdout);
  if (std::ferror(stdout)) {
    const int err = g_stdout_errno;
    funlockfile(stdout);
    return StdoutError(err);
  }
  errno = 0;
  bool ok = true;
  if (!text.empty()) ok = std::fwrite(text.data(), 1, text.size(), stdout) == text.size();
  if (ok && newline) ok = std::fputc('\n', stdout) != EOF;
  if (ok) ok = std::fflush(stdout) == 0;
  const int err = errno;
  if (!ok) g_stdout_errno = err;
  funlockfile(stdout);
  if (!ok) return StdoutError(err);
  return OkStatus();
}

}  // namespace

void IgnoreSigpipe() {
  static std::once_flag once;
  std::call_once(once, [] {
    struct sigaction sa {};
    sa.sa_handler = SIG_IGN;
    sigemptyset(&sa.sa_mask);
    // Cannot fail for SIGPIPE with SIG_IGN (only EINVAL for bad signals).
    ::sigaction(SIGPIPE, &sa, nullptr);
  });
}

Status WriteStdout(std::string_view text) { return Write(text, false); }

Status WriteStdoutLine(std::string_view text) { return Write(text, true); }

}  // namespace stereodist
