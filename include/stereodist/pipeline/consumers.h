// The consumers of `run`'s results that belong to the pipeline: the output lines on stdout, the
// time offset events, the no-disparity warning and the annotated frames. Each is called on the
// pipeline thread only (thread-bound).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/pipeline/health.h"
#include "stereodist/pipeline/output.h"
#include "stereodist/pipeline/result_consumer.h"

namespace stereodist {

// One line per pair on stdout, text or JSONL. A closed or full stdout (| head, > /dev/full)
// ends the run with "stdout: ..." (exit 1).
class OutputLines : public ResultConsumer {
 public:
  explicit OutputLines(OutputFormat format) : format_(format) {}
  Status OnResult(const FrameResult& result) override;

 private:
  OutputFormat format_;
};

// JSONL with sync on: a time offset event line on stdout after the pair's line, at once when
// the offset is put to use (or fixed), when its state changes, and every 2 s while it changes.
// Pairs measured with sync off print none.
class TimeOffsetEvents : public ResultConsumer {
 public:
  Status OnResult(const FrameResult& result) override;

 private:
  std::string printed_;  // "offset sigma state" of the last event; empty before the first
  std::string state_;
  int64_t printed_t_ns_ = 0;
};

// Logs NoDisparityWarning once when faces are found but not measured (DisparityHealthWatch).
class HealthWarning : public ResultConsumer {
 public:
  // The ranges the warning names: the pipeline's depth range and its disparity bounds.
  HealthWarning(double min_depth_m, double max_depth_m, double min_disparity_px,
                double max_disparity_px)
      : min_depth_m_(min_depth_m),
        max_depth_m_(max_depth_m),
        min_disparity_px_(min_disparity_px),
        max_disparity_px_(max_disparity_px) {}
  Status OnResult(const FrameResult& result) override;

 private:
  DisparityHealthWatch watch_;
  double min_depth_m_, max_depth_m_, min_disparity_px_, max_disparity_px_;
};

// Writes every pair's rectified left frame with its faces drawn (WriteAnnotation) into a
// folder. A failed write is logged once and ends the annotation, not the run. Needs the
// pipeline's rectified frames (FacePipeline::set_keep_rectified).
class Annotator : public ResultConsumer {
 public:
  // The folder must be new or empty unless `force` (then files in it are replaced); it is
  // created. One-line errors naming the folder (kInvalidArgument, kIo).
  static Result<std::unique_ptr<Annotator>> Create(const std::filesystem::path& dir, bool force);
  Status OnResult(const FrameResult& result) override;

 private:
  Annotator(std::filesystem::path dir, bool force) : dir_(std::move(dir)), force_(force) {}
  std::filesystem::path dir_;
  bool force_;
  bool failed_ = false;
};

}  // namespace stereodist
