// `stereodist run` with a stdout that goes away (| head) or cannot be written (> /dev/full):
// the run must end with a message and a non-zero exit code, not hang or die silently.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>

#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kBinary = testing::StereodistBinary();
const fs::path kDemo = fs::path(STEREODIST_SOURCE_DIR) / "config" / "demo";

struct Ended {
  bool exited = false;  // false: still running after the deadline (killed)
  int exit_code = -1;   // -1: ended by a signal
  int signal = 0;
  std::string err;
};

// Starts `run --replay config/demo --loop --pace fast` with stdout on `out_fd` (closed here
// after the start), lets `reader` consume, and waits up to 30 s for the process to end.
template <typename Reader>
Ended RunLoop(int out_fd, Reader reader) {
  testing::ProcessOptions options;
  options.stdout_fd = out_fd;
  testing::Process p(
      {kBinary.string(), "run", "--replay", kDemo.string(), "--loop", "--pace", "fast"},
      testing::TempDir("run_stdout"), options);
  reader();
  Ended r;
  const int code = p.Wait(std::chrono::seconds(30));
  if (code == testing::Process::kTimedOut) return r;
  r.exited = true;
  if (code < 128) r.exit_code = code;
  if (code >= 128) r.signal = code - 128;
  r.err = p.err();
  return r;
}

// `run --loop ... | head -3` never exited.
TEST(RunStdout, ClosedPipeEndsTheRunWithAMessage) {
  if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " not built";
  int p[2];
  // CLOEXEC: the child must not hold the read end, or the pipe never closes for it.
  ASSERT_EQ(pipe2(p, O_CLOEXEC), 0);
  int lines = 0;
  Ended r = RunLoop(p[1], [&] {
    // What `head -3` does: read three lines, then close the pipe.
    char c;
    while (lines < 3 && read(p[0], &c, 1) == 1) lines += c == '\n';
    close(p[0]);
  });
  EXPECT_EQ(lines, 3);
  ASSERT_TRUE(r.exited) << "still running 30 s after its stdout was closed";
  EXPECT_EQ(r.signal, 0) << "killed by signal " << r.signal << " without a message";
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("stereodist run: error: stdout: Broken pipe"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("summary: "), std::string::npos) << r.err;
}

TEST(RunStdout, FullDeviceEndsTheRunWithAMessage) {
  if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " not built";
  const int full = open("/dev/full", O_WRONLY);
  if (full < 0) GTEST_SKIP() << "no /dev/full here";
  Ended r = RunLoop(full, [] {});
  ASSERT_TRUE(r.exited) << "still running 30 s with a full stdout";
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("stereodist run: error: stdout: No space left on device"), std::string::npos)
      << r.err;
}

}  // namespace
}  // namespace stereodist
