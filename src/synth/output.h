// Internal: where generated frames go (a v1 session, or plain image sequences).
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/synth/generate.h"

namespace stereodist::synth::internal {

// Thread-bound.
class FrameOutput {
 public:
  // Creates the output directory (never replacing anything without options.force), writes
  // the manifest (session) or synth.json (images) and calibration.yaml.
  static Result<std::unique_ptr<FrameOutput>> Open(const CommonOptions& options,
                                                   const Manifest& manifest,
                                                   const StereoCalibration& calib);
  // Encodes (JPEG as MJPEG, or PNG) and stores one pair captured at `capture`: timestamps
  // are the capture instants, the right one misstated by timestamp_offset_ms, plus jitter.
  Status Write(uint64_t pair_id, const cv::Mat& left_bgr8, const cv::Mat& right_bgr8,
               const PairCapture& capture);
  // A still scene: pair `pair_id` at nominal frame times with the configured skew.
  Status Write(uint64_t pair_id, const cv::Mat& left_bgr8, const cv::Mat& right_bgr8);
  Status WriteGroundTruth(const GroundTruthFace& gt);
  // Flushes what images mode keeps until the end (ground_truth.csv).
  Status Finish();

  const std::filesystem::path& dir() const { return options_.out_dir; }
  double encode_ms() const { return encode_ms_; }

 private:
  CommonOptions options_;
  std::unique_ptr<SessionWriter> writer_;
  std::string gt_text_;
  cv::RNG clock_rng_;
  double encode_ms_ = 0.0;
};

// Fails early (before any rendering) if the output exists and may not be replaced.
Status CheckOutputFree(const CommonOptions& options);

// The manifest every mode starts from (cameras, fixed creation time for determinism).
Manifest BaseManifest(const CommonOptions& options, const std::string& kind);
// JSON of the rig and sensors for manifest.extra.
nlohmann::json RigJson(const CommonOptions& options, const StereoRig& rig);

}  // namespace stereodist::synth::internal
