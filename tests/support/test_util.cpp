#include "test_util.h"

#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <thread>

namespace stereodist::testing {

namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  fs::path d =
      fs::temp_directory_path() / ("stereodist_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

bool RemoveTree(const fs::path& dir) {
  for (int i = 0; i < 50; ++i) {
    std::error_code ec;
    fs::remove_all(dir, ec);
    if (!ec && !fs::exists(dir, ec)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

std::vector<std::string> PairLines(const std::string& jsonl) {
  std::vector<std::string> out;
  std::istringstream s(jsonl);
  for (std::string line; std::getline(s, line);) {
    if (!line.empty() && line.rfind("{\"event\": ", 0) != 0) out.push_back(line);
  }
  return out;
}

std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string StereodistBinary() {
  return std::string(STEREODIST_BINARY_DIR) + "/src/app/stereodist";
}

std::string SynthBinary() {
  return std::string(STEREODIST_BINARY_DIR) + "/tools/synth/stereodist-synth";
}

}  // namespace stereodist::testing
