// Running the built `stereodist` binary from a test: a thin layer over tests/test_util.h.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "test_util.h"

namespace stereodist::design_test {

using CliResult = testing::CommandResult;
using testing::StereodistBinary;

// Single-quotes `s` for /bin/sh.
inline std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Runs `stereodist args...` with stdin from /dev/null.
inline CliResult RunStereodist(const std::vector<std::string>& args) {
  std::string cmd = ShellQuote(StereodistBinary());
  for (const auto& a : args) cmd += " " + ShellQuote(a);
  return testing::RunCommand(cmd);
}

// Number of '\n'-terminated lines in `s` (a last line without '\n' counts too).
inline int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  if (!s.empty() && s.back() != '\n') ++n;
  return n;
}

// A fresh, empty folder under the temp folder, unique to this process and `name`.
inline std::filesystem::path ScratchDir(const std::string& name) { return testing::TempDir(name); }

}  // namespace stereodist::design_test
