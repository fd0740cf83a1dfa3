// Helpers shared by the tests: scratch folders and running the built binaries.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

namespace stereodist::testing {

// A fresh, empty scratch folder under the system temp folder, unique to this process.
inline std::filesystem::path TempDir(const std::string& name) {
  namespace fs = std::filesystem;
  fs::path d =
      fs::temp_directory_path() / ("stereodist_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// What a command printed and how it ended.
struct CommandResult {
  int exit_code = -1;  // -1 if it did not exit normally
  std::string out;     // stdout
  std::string err;     // stderr
};

// Runs `command` through /bin/sh with stdin from /dev/null, capturing stdout and stderr.
inline CommandResult RunCommand(const std::string& command) {
  namespace fs = std::filesystem;
  static int counter = 0;
  fs::path err_file = fs::temp_directory_path() / ("stereodist_cmd_" + std::to_string(::getpid()) +
                                                   "_" + std::to_string(++counter));
  CommandResult r;
  std::string full = "(" + command + ") </dev/null 2>" + err_file.string();
  FILE* p = ::popen(full.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (FILE* e = std::fopen(err_file.c_str(), "r")) {
    while ((n = std::fread(buf.data(), 1, buf.size(), e)) > 0) r.err.append(buf.data(), n);
    std::fclose(e);
  }
  fs::remove(err_file);
  return r;
}

// The stereodist binary of this build.
inline std::string StereodistBinary() {
  return std::string(STEREODIST_BINARY_DIR) + "/src/app/stereodist";
}

}  // namespace stereodist::testing
