#include "session_builder.h"

#include "stereodist/base/files.h"

namespace stereodist::testing {

Manifest TwoCameraManifest(const std::string& pixel_format, int width, int height,
                           const std::string& name) {
  Manifest m;
  for (CameraInfo& c : m.cameras) {
    if (!name.empty()) c.name = name;
    c.pixel_format = pixel_format;
    c.width = width;
    c.height = height;
  }
  return m;
}

std::vector<uint8_t> OpenCvSample(const std::string& side, const std::string& id) {
  auto bytes = ReadFileBytes(std::filesystem::path(STEREODIST_TEST_DATA_DIR) /
                             "opencv-stereo-calib" / (side + id + ".jpg"));
  return bytes ? *bytes : std::vector<uint8_t>{};
}

SessionBuilder::SessionBuilder(const std::filesystem::path& dir, const Manifest& manifest,
                               int64_t interval_ns, int64_t right_offset_ns, bool overwrite)
    : interval_ns_(interval_ns), right_offset_ns_(right_offset_ns) {
  auto w = SessionWriter::Create(dir, manifest, overwrite);
  if (w) {
    writer_ = std::move(*w);
  } else {
    error_ = w.error().message;
  }
}

bool SessionBuilder::Add(const std::vector<uint8_t>& left, const std::vector<uint8_t>& right,
                         const std::string& ext) {
  if (!writer_) return false;
  const uint64_t id = next_++;
  const int64_t t = static_cast<int64_t>(id) * interval_ns_;
  const IndexCamera l{id, t, ""}, r{id, t + right_offset_ns_, ""};
  auto s = writer_->Append(id, l, left, ext, r, right, ext);
  if (!s) error_ = s.error().message;
  return static_cast<bool>(s);
}

}  // namespace stereodist::testing
