#include "test_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <regex>
#include <thread>

#include "test_util.h"

namespace stereodist::testing {

namespace fs = std::filesystem;

namespace {

std::atomic<int> g_files{0};

int StatusCode(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace

Process::Process(const std::vector<std::string>& argv, const fs::path& dir,
                 const ProcessOptions& options) {
  const int n = ++g_files;
  out_ = dir / ("out_" + std::to_string(n));
  err_ = dir / ("err_" + std::to_string(n));
  Start(argv, options);
}

Process::Process(const std::vector<std::string>& argv, const fs::path& out, const fs::path& err,
                 const ProcessOptions& options)
    : out_(out), err_(err) {
  Start(argv, options);
}

void Process::Start(const std::vector<std::string>& argv, const ProcessOptions& options) {
  // Everything the child needs is built before the fork.
  std::vector<std::string> args = argv;
  std::vector<char*> args_p;
  for (std::string& a : args) args_p.push_back(a.data());
  args_p.push_back(nullptr);
  pid_ = ::fork();
  if (pid_ == 0) {
    ::setpgid(0, 0);
    const int in = ::open("/dev/null", O_RDONLY);
    const int o = options.stdout_fd >= 0 ? options.stdout_fd
                                         : ::open(out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int e = ::open(err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(in, 0);
    ::dup2(o, 1);
    ::dup2(e, 2);
    ::signal(SIGPIPE, SIG_DFL);
    for (const auto& [k, v] : options.env) {
      if (v == "@stderr") {
        struct stat st {};
        ::fstat(2, &st);
        const std::string id = std::to_string(static_cast<unsigned long long>(st.st_dev)) + ":" +
                               std::to_string(static_cast<unsigned long long>(st.st_ino));
        ::setenv(k.c_str(), id.c_str(), 1);
      } else {
        ::setenv(k.c_str(), v.c_str(), 1);
      }
    }
    ::execv(args_p[0], args_p.data());
    ::_exit(127);
  }
  if (options.stdout_fd >= 0) ::close(options.stdout_fd);
  if (pid_ < 0) exited_ = true;
}

Process::~Process() {
  if (pid_ > 0 && !exited_) {
    ::kill(pid_, SIGKILL);
    Wait();
  }
}

void Process::Signal(int sig) {
  if (pid_ > 0 && !exited_) ::kill(pid_, sig);
}

int Process::Wait(std::chrono::milliseconds timeout) {
  if (exited_) return status_;
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      exited_ = true;
      status_ = StatusCode(st);
      return status_;
    }
    if (std::chrono::steady_clock::now() >= end) return kTimedOut;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

int Process::Wait() {
  if (exited_) return status_;
  int st = 0;
  if (::waitpid(pid_, &st, 0) == pid_) status_ = StatusCode(st);
  exited_ = true;
  return status_;
}

std::string Process::out() const { return ReadText(out_); }
std::string Process::err() const { return ReadText(err_); }

std::optional<std::string> Process::WaitForStderr(const std::string& pattern, int timeout_ms) {
  const std::regex re(pattern);
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < end) {
    std::smatch m;
    const std::string text = err();
    if (std::regex_search(text, m, re)) return m.size() > 1 ? m[1].str() : m[0].str();
    if (Exited(0)) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return std::nullopt;
}

std::vector<std::string> ShellArgv(const std::string& command) {
  return {"/bin/sh", "-c", "exec " + command};
}

CommandResult Run(const std::vector<std::string>& argv) {
  const std::string name =
      "stereodist_cmd_" + std::to_string(::getpid()) + "_" + std::to_string(++g_files);
  const fs::path out = fs::temp_directory_path() / (name + ".out");
  const fs::path err = fs::temp_directory_path() / (name + ".err");
  CommandResult r;
  {
    Process p(argv, out, err);
    r.exit_code = p.Wait();
    r.out = p.out();
    r.err = p.err();
  }
  fs::remove(out);
  fs::remove(err);
  return r;
}

CommandResult RunCommand(const std::string& command) { return Run({"/bin/sh", "-c", command}); }

CommandResult RunStereodist(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {StereodistBinary()};
  argv.insert(argv.end(), args.begin(), args.end());
  return Run(argv);
}

bool WaitUntil(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

std::string ProgramCommand(const std::string& program) {
  const std::string emulator = STEREODIST_TEST_EMULATOR;
  return emulator.empty() ? program : emulator + " " + program;
}

const char* ThreadsafeDeathTestStyle() {
  return std::string(STEREODIST_TEST_EMULATOR).empty() ? "threadsafe" : "fast";
}

int TimeFactor() { return STEREODIST_TEST_TIMEOUT_FACTOR; }

}  // namespace stereodist::testing
