// Running programs from a test: one child process type, and the short forms that run a
// command to its end.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace stereodist::testing {

// How a child process is started.
struct ProcessOptions {
  // Set in the child's environment. The value "@stderr" stands for systemd's JOURNAL_STREAM
  // form of the child's stderr (DEV:INODE).
  std::map<std::string, std::string> env;
  // The child's stdout instead of a file (the caller's descriptor, closed here after the fork).
  int stdout_fd = -1;
};

// A child process (argv[0] is a path) in a process group of its own, with stdin from
// /dev/null, stdout and stderr into files and SIGPIPE at its default (as a shell leaves it).
// Killed on destruction. Thread-bound.
class Process {
 public:
  static constexpr int kTimedOut = -1;

  // Output files `dir`/out_N and `dir`/err_N.
  Process(const std::vector<std::string>& argv, const std::filesystem::path& dir,
          const ProcessOptions& options = {});
  // Output into the files named.
  Process(const std::vector<std::string>& argv, const std::filesystem::path& out,
          const std::filesystem::path& err, const ProcessOptions& options = {});
  ~Process();
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  pid_t pid() const { return pid_; }
  // Sends `sig` unless the process has been reaped.
  void Signal(int sig);
  // Waits up to `timeout` for the end: the exit code, 128 + the signal that ended it, or
  // kTimedOut. Without a timeout it waits for as long as it takes.
  int Wait(std::chrono::milliseconds timeout);
  int Wait();
  // True once the process ended (waiting up to `timeout_ms`); exit_code() then holds its code.
  bool Exited(int timeout_ms) { return Wait(std::chrono::milliseconds(timeout_ms)) != kTimedOut; }
  bool running() { return Wait(std::chrono::milliseconds(0)) == kTimedOut; }
  // What Wait() returned once the process ended; kTimedOut before.
  int exit_code() const { return status_; }
  std::string out() const;
  std::string err() const;
  const std::filesystem::path& out_path() const { return out_; }
  const std::filesystem::path& err_path() const { return err_; }
  // Waits until stderr matches `pattern` (its first group returned, else the whole match), the
  // process ends or the timeout passes.
  std::optional<std::string> WaitForStderr(const std::string& pattern, int timeout_ms);

 private:
  void Start(const std::vector<std::string>& argv, const ProcessOptions& options);

  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = kTimedOut;
  std::filesystem::path out_, err_;
};

// argv running `command` through /bin/sh (the shell replaced by the command's last program).
std::vector<std::string> ShellArgv(const std::string& command);

// What a finished command printed and how it ended (Process::Wait's code).
struct CommandResult {
  int exit_code = Process::kTimedOut;
  std::string out;  // stdout
  std::string err;  // stderr
};

// Runs `argv` to its end (stdin /dev/null).
CommandResult Run(const std::vector<std::string>& argv);
// Runs `command` through /bin/sh to its end (stdin /dev/null).
CommandResult RunCommand(const std::string& command);
// Runs this build's `stereodist args...` to its end.
CommandResult RunStereodist(const std::vector<std::string>& args);

// Polls `done` every 20 ms for up to `timeout`; true once it held.
bool WaitUntil(const std::function<bool()>& done, std::chrono::milliseconds timeout);

// A cross build's tests run under its emulator (qemu-user with the target's libraries, no
// binfmt_misc handler assumed); natively the first two change nothing.
//
// A program of this build as the start of a shell command line: behind the emulator, since
// neither the shell nor the kernel can start a foreign binary.
std::string ProgramCommand(const std::string& program);
// gtest's death test style for a test that wants "threadsafe" (the child re-executes the test
// program). The kernel cannot re-execute it under the emulator, so there the child is only
// forked ("fast").
const char* ThreadsafeDeathTestStyle();
// How many times slower than natively the code may run here: the build's
// STEREODIST_TEST_TIMEOUT_FACTOR (1; 10 in the arm64 cross build, under qemu-user). A bound on how
// promptly something happens (a stop, a watchdog ping) is a multiple of the time the code itself
// takes, so it is scaled by this; what the code computes is not.
int TimeFactor();

}  // namespace stereodist::testing
