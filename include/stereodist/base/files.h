// File helpers: atomic writes, whole-file reads, natural sort, globbing.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "stereodist/base/result.h"

namespace stereodist {

// Writes `data` to `path` through a temporary file in the same folder and rename(2), so a
// reader never sees a half-written file. Fails with kInvalidArgument if `path` exists and
// !overwrite.
Status WriteFileAtomic(const std::filesystem::path& path, std::string_view data, bool overwrite);

// Refuses (kInvalidArgument) to write `output` when it is `input`, lies inside it, or holds it
// (replacing the output would then delete the input). Both are compared as real paths
// (std::filesystem::weakly_canonical: symlinks and ".." resolved, the output need not exist).
// `output_flag` and `input_flag` name them in the message, e.g. "--out", "--replay".
Status CheckOutputApartFromInput(const std::filesystem::path& output, std::string_view output_flag,
                                 const std::filesystem::path& input, std::string_view input_flag);

// Whether `path` is `dir` or lies inside it, both taken as given (make them canonical first).
bool IsSameOrInside(const std::filesystem::path& path, const std::filesystem::path& dir);

// Reads a whole file.
Result<std::string> ReadFile(const std::filesystem::path& path);
Result<std::vector<uint8_t>> ReadFileBytes(const std::filesystem::path& path);

// Reads the whole of the file `path` into *out (resized to the file's length), reusing its
// memory: a file that fits in out's capacity (64 kB at least, which it is grown to first)
// costs openat(2), one read(2) and close(2), and no allocation. A relative `path` is opened in
// the folder `dir_fd` (AT_FDCWD: the working directory). For files on a disk (a recording's
// frames): a read(2) of one that returns less than it was asked for has reached its end, and
// is taken as it (no fstat(2) for the size, no read(2) to see EOF). Not for pipes, devices or
// procfs, whose reads may return less at any time (ReadFileBytes reads those).
Status ReadFileInto(int dir_fd, const char* path, std::vector<uint8_t>* out);

// "frame2" < "frame10": digit runs compare by value.
bool NaturalLess(std::string_view a, std::string_view b);

// Expands a shell glob ('dir/left*.png'); the matches naturally sorted. An empty match is an
// error naming the pattern.
Result<std::vector<std::string>> ExpandGlob(const std::string& pattern);

// Monotonic clock (CLOCK_MONOTONIC) in nanoseconds, the clock V4L2 timestamps use.
int64_t MonotonicNowNs();

// CPU time of the calling thread (CLOCK_THREAD_CPUTIME_ID) in nanoseconds: what a stage costs,
// not counting the time it waited for a core.
int64_t ThreadCpuNs();

// ThreadCpuNs() while the calling thread has stage timing on (SetStageCpuTiming), else 0
// without a system call. For breakdowns by stage: CLOCK_THREAD_CPUTIME_ID is a real system
// call (about 2 us on a VM, no vDSO), and a pair's breakdown takes about 30.
int64_t StageCpuNs();
// Turns the calling thread's StageCpuNs() on or off (off at start); returns the old setting.
bool SetStageCpuTiming(bool on);

// Current UTC time as ISO 8601, e.g. "2026-12-12T10:48:44Z".
std::string UtcNowIso8601();

}  // namespace stereodist
