// WriteStdout: a closed pipe or a full device is an error with a message, not a silent loss.
#include "stereodist/base/output.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>

#include "test_process.h"

namespace stereodist {
namespace {

// Runs in the death-test child: points fd 1 at `fd`, writes, reports the message on stderr and
// exits 3 on failure (0 on success), so the parent sees what a user would see.
[[noreturn]] void WriteToFdAndExit(int fd) {
  ::dup2(fd, STDOUT_FILENO);
  Status s = WriteStdoutLine("a result line");
  if (s) s = WriteStdoutLine("another");
  std::fprintf(stderr, "%s\n", s ? "ok" : s.error().message.c_str());
  std::_Exit(s ? 0 : 3);
}

TEST(WriteStdout, ClosedPipeIsBrokenPipeErrorNotSignal) {
  GTEST_FLAG_SET(death_test_style, testing::ThreadsafeDeathTestStyle());
  EXPECT_EXIT(
      {
        // Default SIGPIPE disposition, as a fresh process has: WriteStdout must ignore it.
        std::signal(SIGPIPE, SIG_DFL);
        int p[2];
        if (::pipe(p) != 0) std::_Exit(5);
        ::close(p[0]);
        WriteToFdAndExit(p[1]);
      },
      ::testing::ExitedWithCode(3), "stdout: Broken pipe");
}

TEST(WriteStdout, FullDeviceIsNoSpaceError) {
  GTEST_FLAG_SET(death_test_style, testing::ThreadsafeDeathTestStyle());
  EXPECT_EXIT(
      {
        int fd = ::open("/dev/full", O_WRONLY);
        if (fd < 0) std::_Exit(5);
        WriteToFdAndExit(fd);
      },
      ::testing::ExitedWithCode(3), "stdout: No space left on device");
}

TEST(WriteStdout, LaterWritesFailWithTheFirstError) {
  GTEST_FLAG_SET(death_test_style, testing::ThreadsafeDeathTestStyle());
  EXPECT_EXIT(
      {
        int fd = ::open("/dev/full", O_WRONLY);
        if (fd < 0) std::_Exit(5);
        ::dup2(fd, STDOUT_FILENO);
        (void)WriteStdout("first");
        Status s = WriteStdout("second");
        std::fprintf(stderr, "%s\n", s ? "ok" : s.error().message.c_str());
        std::_Exit(s ? 0 : 3);
      },
      ::testing::ExitedWithCode(3), "stdout: No space left on device");
}

TEST(WriteStdout, WritesToAPipe) {
  int p[2];
  ASSERT_EQ(::pipe(p), 0);
  std::fflush(stdout);
  const int saved = ::dup(STDOUT_FILENO);
  ::dup2(p[1], STDOUT_FILENO);
  Status s = WriteStdoutLine("hello");
  std::fflush(stdout);
  ::dup2(saved, STDOUT_FILENO);
  ::close(saved);
  ::close(p[1]);
  ASSERT_TRUE(s) << s.error().message;
  char buf[16] = {};
  ASSERT_EQ(::read(p[0], buf, sizeof(buf)), 6);
  ::close(p[0]);
  EXPECT_STREQ(buf, "hello\n");
}

}  // namespace
}  // namespace stereodist
