// Helpers for the libFuzzer targets in tests/fuzz: a scratch folder for the readers that take
// a path, and a check that ends the process (a finding) when a property of a parse fails.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace stereodist::fuzz {

// Ends the process with `what` when `cond` is false: libFuzzer and the replay driver both
// report an abort as a failing input.
#define STEREODIST_FUZZ_CHECK(cond, what)                                                      \
  do {                                                                                         \
    if (!(cond)) {                                                                             \
      std::fprintf(stderr, "fuzz check failed at %s:%d: %s (%s)\n", __FILE__, __LINE__, #cond, \
                   what);                                                                      \
      std::abort();                                                                            \
    }                                                                                          \
  } while (0)

// A folder unique to this process, in /dev/shm when it exists (the readers are given a real
// file per execution; tmpfs keeps that cheap), else in the system temp folder. Removed at exit.
inline const std::filesystem::path& ScratchDir() {
  namespace fs = std::filesystem;
  static fs::path dir;  // constructed before the atexit handler is registered: outlives it
  if (dir.empty()) {
    std::error_code ec;
    fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    dir = base / ("stereodist_fuzz_" + std::to_string(::getpid()));
    fs::remove_all(dir, ec);
    fs::create_directories(dir);
    std::atexit([] {
      std::error_code ignored;
      fs::remove_all(dir, ignored);
    });
  }
  return dir;
}

// Writes `bytes` to `path` (replacing it).
inline void WriteBytes(const std::filesystem::path& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  STEREODIST_FUZZ_CHECK(out.good(), path.c_str());
}
inline void WriteBytes(const std::filesystem::path& path, const std::string& s) {
  WriteBytes(path, reinterpret_cast<const uint8_t*>(s.data()), s.size());
}

}  // namespace stereodist::fuzz
