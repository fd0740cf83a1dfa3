#include "stereodist/pipeline/runner.h"

#include <poll.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <new>
#include <opencv2/core.hpp>
#include <thread>
#include <vector>

#include "stereodist/base/bounded_queue.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/quantiles.h"
#include "stereodist/base/thread_name.h"

namespace stereodist {

bool RunOptions::IsValid(std::string* error) const {
  if (max_frames < 0) {
    if (error) *error = "max_frames must be >= 0";
    return false;
  }
  if (poll_timeout_ms < 1 || poll_timeout_ms > 1000) {
    if (error) *error = "poll_timeout_ms must be in [1, 1000]";
    return false;
  }
  return true;
}

namespace {

// The error for an exception that reached the top of a run thread: one line naming where.
Error ThreadException(const std::string& where) {
  try {
    throw;
  } catch (const cv::Exception& e) {
    // e.what() is multi-line ("OpenCV(4.6.0) file:line: error: (-215:...) ... in function");
    // the short form names the failed check and the function.
    return MakeError(ErrorCode::kInternal, where + ": OpenCV error: " + e.err + " in " + e.func);
  } catch (const std::bad_alloc&) {
    return MakeError(ErrorCode::kInternal, where + ": out of memory");
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInternal, where + ": " + e.what());
  } catch (...) {
    return MakeError(ErrorCode::kInternal, where + ": unknown exception");
  }
}

// One run: the reader thread, the pipeline thread and what they share. RunPipeline builds it,
// starts both threads, waits, joins them and asks for the summary.
class PipelineRun {
 public:
  PipelineRun(FrameSource* source, FacePipeline* pipeline, const RunOptions& options,
              const std::vector<ResultConsumer*>& consumers)
      : source_(source),
        pipeline_(pipeline),
        options_(options),
        consumers_(consumers),
        queue_(options.newest_only ? 1 : 4,
               options.newest_only ? QueueFullPolicy::kDropOldest : QueueFullPolicy::kBlock) {}

  // The reader thread: pairs from the source into the queue until the source ends, fails or
  // the run quits. No exception leaves it (it would call std::terminate): it becomes the run's
  // error, and the pipeline thread ends with the pairs already queued.
  void ReadPairs();

  // The pipeline thread: pairs from the queue through the pipeline to the consumers. As the
  // reader, an exception here (OpenCV, bad_alloc, a consumer) is the run's error, named with
  // the pair it happened on; the summary is still made.
  void ProcessPairs();

  // Waits for the pipeline thread to finish or for `stop`, whichever comes first, then ends
  // both threads' loops (they still have to be joined).
  void WaitAndQuit(const StopEvent* stop);

  // After both threads are joined.
  RunSummary Summary();

 private:
  // One pair through the pipeline to the consumers; false ends the run.
  bool ProcessOne(StereoFrame pair);
  // Counts results and hands them to the consumers; false when a consumer failed.
  bool Account(const std::vector<FrameResult>& results);
  // A deferred frame that failed where the pipeline decoded it: skipped and counted by the
  // source like its own decode failures (here if it keeps no count).
  void CountDecodeFailure(const Error& error);
  bool MaxFramesReached() const {
    return options_.max_frames > 0 && static_cast<int64_t>(summary_.frames) >= options_.max_frames;
  }

  FrameSource* source_;
  FacePipeline* pipeline_;
  const RunOptions& options_;
  const std::vector<ResultConsumer*>& consumers_;
  BoundedQueue<StereoFrame> queue_;
  std::atomic<bool> quit_{false};
  StopEvent finished_;
  std::optional<Error> reader_error_, pipeline_error_;
  RunSummary summary_;
  // Bounded memory whatever the run's length (a daemon's runs last weeks).
  StreamQuantiles total_ms_;
  StreamQuantiles latency_ms_;
  uint64_t pipeline_decode_failures_ = 0;  // of deferred frames, not counted by the source
  uint64_t decode_failures_logged_ = 0;
  double cpu_ms_sum_ = 0.0;
  StageTimes sums_;
};

void PipelineRun::ReadPairs() {
  SetThreadName("sd-reader");
  uint64_t last_pair = 0;
  bool any_pair = false;
  try {
    while (!quit_.load()) {
      Result<StereoFrame> pair = source_->Next(options_.poll_timeout_ms);
      if (pair) {
        last_pair = pair->pair_id;
        any_pair = true;
        if (!queue_.Push(std::move(*pair))) break;
        continue;
      }
      const ErrorCode code = pair.error().code;
      if (code == ErrorCode::kTimeout) continue;
      if (code != ErrorCode::kEndOfStream && code != ErrorCode::kCancelled) {
        reader_error_ = pair.error();
      }
      break;
    }
  } catch (...) {
    reader_error_ =
        ThreadException(any_pair ? "reading the pair after pair " + std::to_string(last_pair)
                                 : std::string("reading the first pair"));
  }
  queue_.Stop();
}

bool PipelineRun::Account(const std::vector<FrameResult>& results) {
  for (const FrameResult& res : results) {
    ++summary_.frames;
    summary_.faces += res.faces.size();
    summary_.frames_with_face += !res.faces.empty();
    total_ms_.Add(res.times.total_ns * 1e-6);
    cpu_ms_sum_ += res.times.total_cpu_ns * 1e-6;
    sums_.rectify_ns += res.times.rectify_ns;
    sums_.detect_ns += res.times.detect_ns;
    sums_.disparity_ns += res.times.disparity_ns;
    sums_.other_ns += res.times.other_ns;
    for (ResultConsumer* consumer : consumers_) {
      if (Status s = consumer->OnResult(res); !s) {
        pipeline_error_ = s.error();
        return false;
      }
    }
  }
  return true;
}

void PipelineRun::CountDecodeFailure(const Error& error) {
  // The side does not matter to the sources' counters (the message names it).
  if (!source_->AddDecodeFailure(1)) ++pipeline_decode_failures_;
  if (decode_failures_logged_++ == 0) {
    spdlog::warn("{}; skipped (further ones are counted, not logged)", error.message);
  } else {
    spdlog::debug("{}; skipped", error.message);
  }
}

bool PipelineRun::ProcessOne(StereoFrame pair) {
  if (!pair.left.has_image() || !pair.right.has_image()) {
    ++summary_.skipped;
    spdlog::warn("pair {}: no image, skipped", pair.pair_id);
    return true;
  }
  // In sync mode interpolate a pair may wait for the next one: zero, one or two results.
  Result<std::vector<FrameResult>> done = pipeline_->Push(pair);
  if (!done && done.error().code == ErrorCode::kCorrupt) {
    CountDecodeFailure(done.error());
    return true;
  }
  if (!done) {
    pipeline_error_ = done.error();
    return false;
  }
  if (!Account(*done)) return false;
  if (pair.captured_ns > 0) {
    // Capture (the later of the two frames; for a replay paced in real time, its release as
    // if captured now) to the line handed to the consumers.
    latency_ms_.Add(static_cast<double>(MonotonicNowNs() - pair.captured_ns) * 1e-6);
  }
  // Nothing of the pair is held past Push(): its byte buffers can serve the next pairs.
  source_->Recycle(std::move(pair));
  return !MaxFramesReached();
}

void PipelineRun::ProcessPairs() {
  SetThreadName("sd-pipeline");
  const auto timeout = std::chrono::milliseconds(options_.poll_timeout_ms);
  uint64_t current_pair = 0;
  try {
    while (!quit_.load()) {
      std::optional<StereoFrame> pair = queue_.Pop(timeout);
      if (options_.queue_depth) options_.queue_depth->store(queue_.size());
      if (options_.queue_dropped) options_.queue_dropped->store(queue_.dropped());
      if (!pair) {
        if (queue_.stopped() && queue_.size() == 0) break;
        if (options_.on_idle) options_.on_idle();
        continue;
      }
      if (quit_.load()) break;
      current_pair = pair->pair_id;
      if (!ProcessOne(std::move(*pair))) break;
    }
    // A pair still waiting for a right frame that will not come (end of the stream).
    if (!pipeline_error_ && !quit_.load() && !MaxFramesReached()) Account(pipeline_->Flush());
  } catch (...) {
    pipeline_error_ = ThreadException("pair " + std::to_string(current_pair));
  }
  finished_.Signal();
}

void PipelineRun::WaitAndQuit(const StopEvent* stop) {
  // Both wake the poll (eventfds): its timeout is only a bound, short only where an eventfd
  // could not be made (then the flags are looked at every poll_timeout_ms).
  const bool fds_wake = finished_.has_fd() && (!stop || stop->has_fd());
  const int wait_ms =
      fds_wake ? std::max(options_.poll_timeout_ms, 1000) : options_.poll_timeout_ms;
  while (!finished_.IsSignalled()) {
    pollfd fds[2] = {{finished_.fd(), POLLIN, 0}, {stop ? stop->fd() : -1, POLLIN, 0}};
    poll(fds, stop ? 2 : 1, wait_ms);
    if (stop && stop->IsSignalled()) {
      summary_.interrupted = true;
      break;
    }
  }
  quit_.store(true);
  source_->Stop();
  queue_.Stop();
}

RunSummary PipelineRun::Summary() {
  RunSummary summary = summary_;
  if (pipeline_error_) {
    summary.error = pipeline_error_;
  } else if (reader_error_) {
    summary.error = reader_error_;
  }
  const SourceStats st = source_->Stats();
  summary.drops.superseded = queue_.dropped() + st.pairs_skipped;
  summary.drops.camera = st.frames_dropped;
  summary.drops.decode = st.decode_failures + pipeline_decode_failures_;
  summary.drops.wrong_size = st.wrong_size;
  summary.drops.no_image = summary.skipped;
  summary.dropped = summary.drops.Total();
  summary.decode_failures = st.decode_failures + pipeline_decode_failures_;
  if (total_ms_.count() > 0) {
    const double n = static_cast<double>(total_ms_.count());
    summary.mean_ms = total_ms_.sum() / n;
    summary.mean_cpu_ms = cpu_ms_sum_ / n;
    summary.median_ms = total_ms_.Quantile(0.5);
    summary.p95_ms = total_ms_.Quantile(0.95);
    summary.stages.rectify_ms = sums_.rectify_ns * 1e-6 / n;
    summary.stages.detect_ms = sums_.detect_ns * 1e-6 / n;
    summary.stages.disparity_ms = sums_.disparity_ns * 1e-6 / n;
    summary.stages.other_ms = sums_.other_ns * 1e-6 / n;
  }
  if (latency_ms_.count() > 0) {
    summary.latency_median_ms = latency_ms_.Quantile(0.5);
    summary.latency_p95_ms = latency_ms_.Quantile(0.95);
  }
  return summary;
}

}  // namespace

Result<RunSummary> RunPipeline(FrameSource* source, FacePipeline* pipeline,
                               const RunOptions& options,
                               const std::vector<ResultConsumer*>& consumers,
                               const StopEvent* stop) {
  std::string err;
  if (!options.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, err);
  try {
    if (Status s = source->Start(); !s) return s.error();
  } catch (...) {
    return ThreadException("starting " + source->Describe());
  }
  PipelineRun run(source, pipeline, options, consumers);
  std::thread reader([&run] { run.ReadPairs(); });
  std::thread worker([&run] { run.ProcessPairs(); });
  run.WaitAndQuit(stop);
  worker.join();
  reader.join();
  return run.Summary();
}

Result<RunSummary> RunPipeline(FrameSource* source, FacePipeline* pipeline,
                               const RunOptions& options, const ResultSink& sink,
                               const StopEvent* stop) {
  ResultSink consumer = sink;
  return RunPipeline(source, pipeline, options, {&consumer}, stop);
}

std::string FormatSummary(const RunSummary& s) {
  char buf[768];
  const double pct = s.frames ? 100.0 * s.frames_with_face / s.frames : 0.0;
  const DropCounts& d = s.drops;
  std::snprintf(
      buf, sizeof(buf),
      "summary: %llu frames, %llu with a face (%.1f%%), %llu dropped (superseded %llu, camera "
      "%llu, decode %llu, size %llu, no image %llu), %llu decode "
      "failures, %llu skipped; processing %.2f ms per pair (median %.2f, p95 %.2f, CPU %.2f); "
      "stages: rectify %.2f, detect %.2f, disparity %.2f, other %.2f ms%s",
      static_cast<unsigned long long>(s.frames),
      static_cast<unsigned long long>(s.frames_with_face), pct,
      static_cast<unsigned long long>(s.dropped), static_cast<unsigned long long>(d.superseded),
      static_cast<unsigned long long>(d.camera), static_cast<unsigned long long>(d.decode),
      static_cast<unsigned long long>(d.wrong_size), static_cast<unsigned long long>(d.no_image),
      static_cast<unsigned long long>(s.decode_failures),
      static_cast<unsigned long long>(s.skipped), s.mean_ms, s.median_ms, s.p95_ms, s.mean_cpu_ms,
      s.stages.rectify_ms, s.stages.detect_ms, s.stages.disparity_ms, s.stages.other_ms,
      s.interrupted ? " (interrupted)" : "");
  std::string out = buf;
  if (s.latency_median_ms) {
    out += cv::format("; latency capture to output median %.1f ms, p95 %.1f ms",
                      *s.latency_median_ms, *s.latency_p95_ms);
  }
  return out;
}

}  // namespace stereodist
