// Helpers shared by the tests: scratch folders, files, the built programs.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace stereodist::testing {

// A fresh, empty scratch folder under the system temp folder, unique to this process.
std::filesystem::path TempDir(const std::string& name);

// Removes a directory tree without throwing, retrying for a second while something (a browser
// helper that is ending) still writes into it. True if it is gone.
bool RemoveTree(const std::filesystem::path& dir);

// The file's bytes; "" when it cannot be read.
std::string ReadText(const std::filesystem::path& path);

// Number of lines `s` ends with '\n' (a last line without one is not counted: a one-line
// message is a line that ends).
int CountLines(const std::string& s);

// The pairs' lines of a run's JSONL output: sync's status lines (`{"event": ...}`) are not pairs.
std::vector<std::string> PairLines(const std::string& jsonl);

// Single-quotes `s` for /bin/sh.
std::string ShellQuote(const std::string& s);

// The stereodist and stereodist-synth programs of this build.
std::string StereodistBinary();
std::string SynthBinary();

}  // namespace stereodist::testing
