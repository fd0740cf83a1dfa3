// Value-or-error result type, shaped like std::expected so it can be swapped later.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace stereodist {

// What kind of failure happened. kEndOfStream and kTimeout are ordinary outcomes of a
// frame source, not faults.
enum class ErrorCode {
  kInvalidArgument,  // bad user input: a flag, a key, a value
  kNotFound,         // a file or device that does not exist
  kIo,               // a read or write failed
  kCorrupt,          // a file that exists but cannot be parsed
  kUnsupported,      // a format or operation the device or file cannot do
  kBusy,             // a device held by another process
  kNoDevice,         // a device that went away (ENODEV, EIO)
  kBandwidth,        // USB bandwidth exhausted (ENOSPC at STREAMON)
  kTimeout,          // nothing arrived in time
  kEndOfStream,      // a finite source has no more frames
  kCancelled,        // Stop() was called
  kInternal,         // a programmer error or an unexpected library failure
};

const char* ErrorCodeName(ErrorCode code);

// One failure: a code a program can act on and a one-line message a person can read.
struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;
};

// The process exit code for a failure: 2 for bad input (an argument, a file, a device that is
// not what was asked for: invalid, missing, corrupt, unsupported, busy), 1 for the rest.
int ExitCodeFor(const Error& error);

// Text taken from an input (a key, a value, a parser's message) made fit for a one-line error
// message: control characters escaped (\n, \t, \r, other bytes below 0x20 and 0x7f as \xHH),
// cut after `max_chars` characters with "...".
std::string MessageText(std::string_view text, size_t max_chars = 80);

inline Error MakeError(ErrorCode code, std::string message) {
  return Error{code, std::move(message)};
}

// Result<T>: either a T or an Error. Result<void> carries only success or an Error.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : data_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : data_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool has_value() const { return data_.index() == 0; }
  explicit operator bool() const { return has_value(); }

  T& value() & { return std::get<0>(data_); }
  const T& value() const& { return std::get<0>(data_); }
  T&& value() && { return std::get<0>(std::move(data_)); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

  const Error& error() const { return std::get<1>(data_); }

 private:
  std::variant<T, Error> data_;
};

template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : error_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool has_value() const { return !error_.has_value(); }
  explicit operator bool() const { return has_value(); }
  const Error& error() const { return *error_; }

 private:
  std::optional<Error> error_;
};

using Status = Result<void>;

inline Status OkStatus() { return Status(); }

}  // namespace stereodist
