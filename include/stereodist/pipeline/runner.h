// The pipeline thread: a reader thread pulls pairs from the frame source into a bounded
// queue, the pipeline thread takes them out, processes them and hands each result to a sink.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "stereodist/base/event.h"
#include "stereodist/base/result.h"
#include "stereodist/capture/frame_source.h"
#include "stereodist/pipeline/face_pipeline.h"

namespace stereodist {

struct RunOptions {
  // true: the queue keeps only the newest pair (live cameras, realtime replay: a slow frame
  // never delays the next); false: every pair is processed in order (replay at --pace fast).
  bool newest_only = true;
  int64_t max_frames = 0;    // stop after this many processed pairs; 0 = no limit
  int poll_timeout_ms = 50;  // ms; every wait in the run has this bound, so a stop is prompt

  bool IsValid(std::string* error) const;
};

// Mean time of one stage over the run.
struct StageMeans {
  double rectify_ms = 0.0;
  double detect_ms = 0.0;
  double disparity_ms = 0.0;
  double other_ms = 0.0;
};

struct RunSummary {
  uint64_t frames = 0;  // pairs processed
  uint64_t frames_with_face = 0;
  uint64_t faces = 0;            // faces reported in all
  uint64_t dropped = 0;          // pairs dropped by the queue or the source
  uint64_t decode_failures = 0;  // frames the source could not decode (skipped)
  uint64_t skipped = 0;          // pairs without an image (skipped)
  double mean_ms = 0.0;          // processing time per pair
  double median_ms = 0.0;
  double p95_ms = 0.0;
  double mean_cpu_ms = 0.0;  // the pipeline thread's CPU time per pair
  StageMeans stages;
  // Live sources only: capture timestamp (kernel, CLOCK_MONOTONIC) to the printed line, ms.
  std::optional<double> latency_median_ms;
  std::optional<double> latency_p95_ms;
  bool interrupted = false;    // ended by the stop event (SIGINT/SIGTERM)
  std::optional<Error> error;  // the fatal error that ended the run, if any
};

// Called on the pipeline thread for every processed pair, in order.
using ResultSink = std::function<void(const FrameResult&)>;

// Starts `source`, runs until it ends, `stop` is signalled, max_frames is reached or a fatal
// error happens; joins both threads before returning. Returns an error only if the source
// cannot start; a fatal error later is in RunSummary::error (the summary is still valid).
Result<RunSummary> RunPipeline(FrameSource* source, FacePipeline* pipeline,
                               const RunOptions& options, const ResultSink& sink,
                               const StopEvent* stop);

// The closing summary for stderr (one line).
std::string FormatSummary(const RunSummary& summary);

}  // namespace stereodist
