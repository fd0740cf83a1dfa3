// Recorded sessions written by tests: two cameras' manifest, OpenCV's sample photos, and a
// writer that numbers and stamps the pairs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "stereodist/io/session.h"

namespace stereodist::testing {

// A manifest of two cameras storing `pixel_format` frames of `width` x `height`, each named
// `name` (the manifest's defaults otherwise).
Manifest TwoCameraManifest(const std::string& pixel_format, int width, int height,
                           const std::string& name = "");

// One of OpenCV's stereo calibration photos (tests/data/opencv-stereo-calib/<side><id>.jpg,
// side "left" or "right", id "01".."14"): its JPEG bytes, empty when it cannot be read.
std::vector<uint8_t> OpenCvSample(const std::string& side, const std::string& id);

// Writes a new session pair by pair: pair ids and sequence numbers 0, 1, ...; the left frame
// of pair i stamped i * `interval_ns`, the right one `right_offset_ns` later. Closed on
// destruction. Thread-bound.
class SessionBuilder {
 public:
  SessionBuilder(const std::filesystem::path& dir, const Manifest& manifest, int64_t interval_ns,
                 int64_t right_offset_ns = 0, bool overwrite = false);
  // False (with the reason in error()) when the session could not be created.
  bool ok() const { return writer_ != nullptr; }
  const std::string& error() const { return error_; }
  // Appends the next pair, both frames stored with the file ending `ext`; false (with the
  // reason in error()) when it could not.
  bool Add(const std::vector<uint8_t>& left, const std::vector<uint8_t>& right,
           const std::string& ext = "jpg");
  // Closes the session (also done on destruction).
  void Close() { writer_.reset(); }

 private:
  std::unique_ptr<SessionWriter> writer_;
  std::string error_;
  int64_t interval_ns_, right_offset_ns_;
  uint64_t next_ = 0;
};

}  // namespace stereodist::testing
