// Fuzzes the calibration loader (LoadCalibration; it takes a path: the input is written to a
// scratch file per execution). What loads has the documented shapes and saves to a file that
// loads again.
#include <cctype>
#include <cmath>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "stereodist/io/calibration.h"

namespace {

void CheckShape(const cv::Mat& m, int rows, int cols, const char* what) {
  STEREODIST_FUZZ_CHECK(m.rows == rows && m.cols == cols && m.type() == CV_64F, what);
}

// cv::FileStorage's rule for a key it writes: a letter or '_', then letters, digits, '-', '_'.
bool AllKeysWritable(const stereodist::StereoCalibration& c) {
  for (const auto& [key, value] : c.metadata) {
    if (key.empty() || !(std::isalpha(static_cast<unsigned char>(key[0])) || key[0] == '_')) {
      return false;
    }
    for (char ch : key) {
      if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '-' && ch != '_') return false;
    }
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  const fs::path path = stereodist::fuzz::ScratchDir() / "calibration.yaml";
  stereodist::fuzz::WriteBytes(path, data, size);
  auto calib = stereodist::LoadCalibration(path);
  if (!calib) {
    STEREODIST_FUZZ_CHECK(!calib.error().message.empty(), "an error has a message");
    return 0;
  }
  const stereodist::StereoCalibration& c = *calib;
  CheckShape(c.M1, 3, 3, "M1");
  CheckShape(c.M2, 3, 3, "M2");
  CheckShape(c.R, 3, 3, "R");
  CheckShape(c.T, 3, 1, "T");
  CheckShape(c.R1, 3, 3, "R1");
  CheckShape(c.R2, 3, 3, "R2");
  CheckShape(c.P1, 3, 4, "P1");
  CheckShape(c.P2, 3, 4, "P2");
  CheckShape(c.Q, 4, 4, "Q");
  STEREODIST_FUZZ_CHECK(c.image_size.width > 0 && c.image_size.height > 0, "image size");
  STEREODIST_FUZZ_CHECK(std::isfinite(c.FocalPx()) && std::isfinite(c.BaselineM()),
                        "focal length and baseline are finite");

  const fs::path saved = stereodist::fuzz::ScratchDir() / "saved.yaml";
  auto s = stereodist::SaveCalibration(saved, c, /*force=*/true);
  // The loader keeps only extra keys that cv::FileStorage can write back (it kept
  // "\x9bnits: m" and "P2iu s: m" before), so whatever loads saves and loads again.
  STEREODIST_FUZZ_CHECK(AllKeysWritable(c), "every kept key can be written");
  STEREODIST_FUZZ_CHECK(s.has_value(), s ? "" : s.error().message.c_str());
  auto again = stereodist::LoadCalibration(saved);
  STEREODIST_FUZZ_CHECK(again.has_value(),
                        again ? "" : ("saved calibration loads: " + again.error().message).c_str());
  STEREODIST_FUZZ_CHECK(again->image_size == c.image_size, "image size survives a save");
  STEREODIST_FUZZ_CHECK(again->metadata == c.metadata, "the extra keys survive a save");
  return 0;
}
