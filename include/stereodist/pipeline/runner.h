// The pipeline thread: a reader thread pulls pairs from the frame source into a bounded
// queue, the pipeline thread takes them out, processes them and hands each result to the run's
// consumers.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/event.h"
#include "stereodist/base/result.h"
#include "stereodist/capture/frame_source.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/result_consumer.h"

namespace stereodist {

struct RunOptions {
  // true: the queue keeps only the newest pair (live cameras, realtime replay: a slow frame
  // never delays the next); false: every pair is processed in order (replay at --pace fast).
  bool newest_only = true;
  int64_t max_frames = 0;    // stop after this many processed pairs; 0 = no limit
  int poll_timeout_ms = 50;  // ms; every wait in the run has this bound, so a stop is prompt
  // Optional. Called on the pipeline thread whenever a wait for the next pair times out (about
  // every poll_timeout_ms while no pair comes): the thread is alive but idle (systemd watchdog).
  std::function<void()> on_idle;
  // Optional. Updated live on the pipeline thread: pairs waiting and pairs the queue dropped.
  std::atomic<uint64_t>* queue_depth = nullptr;
  std::atomic<uint64_t>* queue_dropped = nullptr;

  bool IsValid(std::string* error) const;
};

// Mean time of one stage over the run.
struct StageMeans {
  double rectify_ms = 0.0;
  double detect_ms = 0.0;
  double disparity_ms = 0.0;
  double other_ms = 0.0;
};

// Pairs that were not processed, by reason. The camera reasons count frames (a frame lost on
// one side is a pair not made); the others count pairs.
struct DropCounts {
  uint64_t superseded = 0;  // replaced by a newer pair before processing (newest-only: the run's
                            // queue, and a live source's own hand-over)
  uint64_t camera = 0;      // frames the cameras lost: driver sequence gaps, no partner within the
                            // pair tolerance, discarded at an unplug or restart
  uint64_t decode = 0;      // frames that could not be decoded (truncated, corrupt)
  uint64_t wrong_size = 0;  // frames of another size than the stream's
  uint64_t no_image = 0;    // pairs that reached the pipeline without an image
  uint64_t Total() const { return superseded + camera + decode + wrong_size + no_image; }
};

struct RunSummary {
  uint64_t frames = 0;  // pairs processed
  uint64_t frames_with_face = 0;
  uint64_t faces = 0;            // faces reported in all
  uint64_t dropped = 0;          // everything not processed: drops.Total()
  DropCounts drops;              // dropped, by reason
  uint64_t decode_failures = 0;  // frames the source could not decode (skipped)
  uint64_t skipped = 0;          // pairs without an image (skipped)
  double mean_ms = 0.0;          // processing time per pair
  double median_ms = 0.0;
  double p95_ms = 0.0;
  double mean_cpu_ms = 0.0;  // the pipeline thread's CPU time per pair
  StageMeans stages;
  // Capture (StereoFrame::captured_ns: live cameras, replays paced in real time) to the line
  // handed to the sink, ms; unset when no pair had a capture instant (a replay at fast pace).
  std::optional<double> latency_median_ms;
  std::optional<double> latency_p95_ms;
  bool interrupted = false;    // ended by the stop event (SIGINT/SIGTERM)
  std::optional<Error> error;  // the fatal error that ended the run, if any
};

// Starts `source`, runs until it ends, `stop` is signalled, max_frames is reached or a fatal
// error happens; joins both threads before returning. Every processed pair goes to each of
// `consumers` in turn (none may be null; they must outlive the call). Returns an error only if
// the source cannot start; a fatal error later is in RunSummary::error (the summary is still
// valid): the source's, the pipeline's, a consumer's, or an exception caught at the top of the
// reader or the pipeline thread (cv::Exception, std::bad_alloc, ...: kInternal, naming the pair).
Result<RunSummary> RunPipeline(FrameSource* source, FacePipeline* pipeline,
                               const RunOptions& options,
                               const std::vector<ResultConsumer*>& consumers,
                               const StopEvent* stop);

// The same with one consumer made of a function.
Result<RunSummary> RunPipeline(FrameSource* source, FacePipeline* pipeline,
                               const RunOptions& options, const ResultSink& sink,
                               const StopEvent* stop);

// The closing summary for stderr (one line).
std::string FormatSummary(const RunSummary& summary);

}  // namespace stereodist
