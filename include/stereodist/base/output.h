// Results on stdout, with every write checked: a closed pipe (`| head`) or a full disk
// (`> /dev/full`) is an error the command reports and exits on, never a silent loss or a hang.
#pragma once

#include <string_view>

#include "stereodist/base/result.h"

namespace stereodist {

// Writes `text` to stdout and flushes it. On any failure (EPIPE, ENOSPC, EIO) returns kIo with
// "stdout: <strerror>", e.g. "stdout: Broken pipe"; every later call fails the same way.
// Ignores SIGPIPE on first use (see IgnoreSigpipe). Safe from any thread (stdio locks).
Status WriteStdout(std::string_view text);

// WriteStdout(text) followed by a newline, in one flush.
Status WriteStdoutLine(std::string_view text);

// Sets SIGPIPE to ignored for the process, so a write to a closed pipe fails with EPIPE
// instead of killing the process without a message. Idempotent; main() calls it at start-up.
void IgnoreSigpipe();

}  // namespace stereodist
