#include "stereodist/base/files.h"

#include <fcntl.h>
#include <glob.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <iterator>
#include <random>

#include "stereodist/base/unique_fd.h"

namespace stereodist {

namespace fs = std::filesystem;

Status WriteFileAtomic(const fs::path& path, std::string_view data, bool overwrite) {
  std::error_code ec;
  if (!overwrite && fs::exists(path, ec)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     path.string() + ": exists; pass --force to overwrite it");
  }
  fs::path dir = path.parent_path();
  if (dir.empty()) dir = ".";
  std::string tmpl = (dir / ("." + path.filename().string() + ".tmpXXXXXX")).string();
  std::vector<char> name(tmpl.begin(), tmpl.end());
  name.push_back('\0');
  UniqueFd fd(::mkstemp(name.data()));
  if (!fd.valid()) {
    return MakeError(ErrorCode::kIo,
                     path.string() + ": cannot create a temporary file: " + std::strerror(errno));
  }
  const char* p = data.data();
  size_t left = data.size();
  while (left > 0) {
    ssize_t n = ::write(fd.get(), p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      int err = errno;
      fd.Reset();
      ::unlink(name.data());
      return MakeError(ErrorCode::kIo, path.string() + ": write failed: " + std::strerror(err));
    }
    p += n;
    left -= static_cast<size_t>(n);
  }
  ::fchmod(fd.get(), 0644);
  // close(2) is checked too (NFS reports write errors there); the descriptor is released to it.
  if (::fsync(fd.get()) != 0 || ::close(fd.Release()) != 0) {
    const int err = errno;
    fd.Reset();  // still open if fsync failed
    ::unlink(name.data());
    return MakeError(ErrorCode::kIo, path.string() + ": cannot flush: " + std::strerror(err));
  }
  if (!overwrite) {
    // link(2) fails if the target appeared meanwhile, so a concurrent writer is never clobbered.
    if (::link(name.data(), path.c_str()) != 0) {
      int err = errno;
      ::unlink(name.data());
      return MakeError(err == EEXIST ? ErrorCode::kInvalidArgument : ErrorCode::kIo,
                       path.string() + (err == EEXIST ? ": exists; pass --force to overwrite it"
                                                      : std::string(": ") + std::strerror(err)));
    }
    ::unlink(name.data());
  } else if (::rename(name.data(), path.c_str()) != 0) {
    int err = errno;
    ::unlink(name.data());
    return MakeError(ErrorCode::kIo, path.string() + ": rename failed: " + std::strerror(err));
  }
  return OkStatus();
}

bool IsSameOrInside(const fs::path& path, const fs::path& dir) {
  auto p = path.begin();
  for (auto d = dir.begin(); d != dir.end(); ++d, ++p) {
    if (d->empty() && std::next(d) == dir.end()) break;  // "a/b/" ends in an empty element
    if (p == path.end() || *p != *d) return false;
  }
  return true;
}

Status CheckOutputApartFromInput(const fs::path& output, std::string_view output_flag,
                                 const fs::path& input, std::string_view input_flag) {
  // The real path without a trailing separator; empty if it cannot be resolved (the write
  // itself will then report the problem).
  auto real = [](const fs::path& p) {
    std::error_code ec;
    fs::path r = fs::weakly_canonical(fs::absolute(p, ec), ec);
    if (ec) return fs::path();
    r = r.lexically_normal();
    if (!r.has_filename() && r.has_parent_path() && r != r.root_path()) r = r.parent_path();
    return r;
  };
  const fs::path out = real(output), in = real(input);
  if (out.empty() || in.empty()) return OkStatus();
  const std::string names = std::string(output_flag) + " " + output.string() + " and " +
                            std::string(input_flag) + " " + input.string();
  if (out == in) {
    return MakeError(ErrorCode::kInvalidArgument,
                     names + " are the same (" + out.string() +
                         "): writing would destroy what is being read; choose another output");
  }
  if (IsSameOrInside(out, in)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string(output_flag) + " " + output.string() + " lies inside " +
                         std::string(input_flag) + " " + input.string() +
                         ": writing would change what is being read; choose an output outside it");
  }
  if (IsSameOrInside(in, out)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string(input_flag) + " " + input.string() + " lies inside " +
                         std::string(output_flag) + " " + output.string() +
                         ": replacing the output would destroy the input; choose another output");
  }
  return OkStatus();
}

namespace {

// Reads the whole file into `out` (a std::string or std::vector<uint8_t>): sized once from
// fstat and filled by read(2), so a frame file costs one allocation and no copy (a stream into
// a std::ostringstream, then into a string, then into a vector, cost three of each). Files
// whose size fstat does not know (procfs, pipes) are read until EOF.
template <typename Bytes>
Status ReadWhole(const fs::path& path, Bytes* out) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) {
    if (errno == ENOENT || errno == ENOTDIR) {
      return MakeError(ErrorCode::kNotFound, path.string() + ": no such file");
    }
    return MakeError(ErrorCode::kIo, path.string() + ": cannot open for reading");
  }
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) {
    return MakeError(ErrorCode::kIo, path.string() + ": read failed");
  }
  if (S_ISDIR(st.st_mode)) {
    return MakeError(ErrorCode::kInvalidArgument, path.string() + ": is a directory, not a file");
  }
  out->resize(S_ISREG(st.st_mode) && st.st_size > 0 ? static_cast<size_t>(st.st_size) : 0);
  size_t done = 0;
  char more[4096];
  for (;;) {
    // Into the buffer while it has room; then a small read that finds EOF (or what the file
    // grew by, or all of a file of unknown size) without growing the buffer first.
    const bool room = done < out->size();
    const ssize_t n = room ? ::read(fd.get(), out->data() + done, out->size() - done)
                           : ::read(fd.get(), more, sizeof(more));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return MakeError(ErrorCode::kIo, path.string() + ": read failed");
    if (n == 0) break;
    if (!room) out->insert(out->end(), more, more + n);
    done += static_cast<size_t>(n);
  }
  out->resize(done);
  return OkStatus();
}

}  // namespace

Result<std::string> ReadFile(const fs::path& path) {
  std::string out;
  if (Status s = ReadWhole(path, &out); !s) return s.error();
  return out;
}

Result<std::vector<uint8_t>> ReadFileBytes(const fs::path& path) {
  std::vector<uint8_t> out;
  if (Status s = ReadWhole(path, &out); !s) return s.error();
  return out;
}

Status ReadFileInto(int dir_fd, const char* path, std::vector<uint8_t>* out) {
  UniqueFd fd(::openat(dir_fd, path, O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) {
    if (errno == ENOENT || errno == ENOTDIR) {
      return MakeError(ErrorCode::kNotFound, std::string(path) + ": no such file");
    }
    return MakeError(ErrorCode::kIo, std::string(path) + ": cannot open for reading");
  }
  // Grown to the capacity it has (no allocation); the zero-fill that comes with growing a
  // vector covers only the bytes past its last file's length.
  constexpr size_t kMinBytes = 64 * 1024;
  out->resize(std::max({out->size(), out->capacity(), kMinBytes}));
  size_t done = 0;
  for (;;) {
    const ssize_t n = ::read(fd.get(), out->data() + done, out->size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno == EISDIR) {
      return MakeError(ErrorCode::kInvalidArgument,
                       std::string(path) + ": is a directory, not a file");
    }
    if (n < 0) return MakeError(ErrorCode::kIo, std::string(path) + ": read failed");
    done += static_cast<size_t>(n);
    if (done < out->size()) break;  // a short read (or 0): the end of the file
    out->resize(out->size() * 2);
  }
  out->resize(done);
  return OkStatus();
}

bool NaturalLess(std::string_view a, std::string_view b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      size_t i0 = i, j0 = j;
      while (i0 < a.size() && a[i0] == '0') ++i0;
      while (j0 < b.size() && b[j0] == '0') ++j0;
      size_t i1 = i0, j1 = j0;
      while (i1 < a.size() && std::isdigit(static_cast<unsigned char>(a[i1]))) ++i1;
      while (j1 < b.size() && std::isdigit(static_cast<unsigned char>(b[j1]))) ++j1;
      if (i1 - i0 != j1 - j0) return i1 - i0 < j1 - j0;
      int c = a.substr(i0, i1 - i0).compare(b.substr(j0, j1 - j0));
      if (c != 0) return c < 0;
      // Equal values: fewer leading zeros first, for a total order.
      if (i1 - i != j1 - j) return i1 - i < j1 - j;
      i = i1;
      j = j1;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

Result<std::vector<std::string>> ExpandGlob(const std::string& pattern) {
  glob_t g{};
  int r = ::glob(pattern.c_str(), GLOB_NOSORT, nullptr, &g);
  std::vector<std::string> out;
  if (r == 0) {
    for (size_t i = 0; i < g.gl_pathc; ++i) {
      std::error_code ec;
      if (fs::is_regular_file(g.gl_pathv[i], ec)) out.emplace_back(g.gl_pathv[i]);
    }
  }
  globfree(&g);
  if (r != 0 && r != GLOB_NOMATCH) {
    return MakeError(ErrorCode::kIo, "'" + pattern + "': cannot read the folder");
  }
  if (out.empty()) return MakeError(ErrorCode::kNotFound, "'" + pattern + "': matches no file");
  std::sort(out.begin(), out.end(),
            [](const std::string& a, const std::string& b) { return NaturalLess(a, b); });
  return out;
}

int64_t MonotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

int64_t ThreadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

namespace {
thread_local bool stage_cpu_timing = false;
}  // namespace

int64_t StageCpuNs() { return stage_cpu_timing ? ThreadCpuNs() : 0; }

bool SetStageCpuTiming(bool on) {
  const bool old = stage_cpu_timing;
  stage_cpu_timing = on;
  return old;
}

std::string UtcNowIso8601() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace stereodist
