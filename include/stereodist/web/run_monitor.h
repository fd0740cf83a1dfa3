// What `run --http` shows: the pipeline's results as events, its annotated frames as the live
// view, a status document, and a live rectification check, fed from the pipeline thread at
// the cost of a mutex and a copy of the face list per pair while nobody watches.
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "stereodist/capture/frame_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/result_consumer.h"
#include "stereodist/stereo/rectifier.h"
#include "stereodist/web/web_server.h"

namespace stereodist::web {

// A FrameSource that passes every pair through unchanged and, while `wanted` says so,
// remembers the last few raw pairs (sharing their pixels, no copy) so the server can show
// the frame a result belongs to. Next() is the consumer thread's; Find() is safe from any.
class FrameTap : public FrameSource {
 public:
  FrameTap(FrameSource* inner, std::function<bool()> wanted)
      : inner_(inner), wanted_(std::move(wanted)) {}

  Status Start() override { return inner_->Start(); }
  Result<StereoFrame> Next(int timeout_ms) override;
  void Stop() override { inner_->Stop(); }
  std::array<CameraInfo, 2> Cameras() const override { return inner_->Cameras(); }
  std::string TimestampSource() const override { return inner_->TimestampSource(); }
  SourceStats Stats() const override { return inner_->Stats(); }
  std::string Describe() const override { return inner_->Describe(); }
  bool IsLive() const override { return inner_->IsLive(); }
  std::optional<LiveStats> LiveDetails() const override { return inner_->LiveDetails(); }
  const Session* ReplayedSession() const override { return inner_->ReplayedSession(); }
  // The byte buffers are not remembered (only the grey images, shared): passed on.
  void Recycle(StereoFrame pair) override { inner_->Recycle(std::move(pair)); }

  // The raw gray images of pair `pair_id` if still remembered.
  bool Find(uint64_t pair_id, cv::Mat* left, cv::Mat* right) const;
  // The newest remembered pair; false if none.
  bool Latest(cv::Mat* left, cv::Mat* right) const;

 private:
  FrameSource* inner_;
  std::function<bool()> wanted_;
  mutable std::mutex mutex_;
  struct Raw {
    uint64_t id;
    cv::Mat left, right;
  };
  std::deque<Raw> recent_;
};

// A processed pair for the live view: rectifies and draws on the server thread.
class RunFrame : public WebFrame {
 public:
  RunFrame(FrameResult result, cv::Mat raw_left, cv::Mat raw_right,
           std::shared_ptr<const Rectifier> rectifier);
  uint64_t id() const override { return result_.frame; }
  cv::Mat Render(ViewSide side) const override;

 private:
  FrameResult result_;
  cv::Mat raw_[2];
  std::shared_ptr<const Rectifier> rectifier_;
};

// The live rectification check (what check-calib measures without a target): matched
// features between the rectified views of recent pairs, their consistent |dy|, a verdict.
struct RectificationCheck {
  int pairs = 0;   // pairs whose matches are pooled
  int points = 0;  // consistent matches
  double mean_px = 0.0, median_px = 0.0, p95_px = 0.0;
  std::string verdict;  // "OK" (<= 0.5 px), "DEGRADED" (<= 1.2 px), "RECALIBRATE", or "" (none)
};

// Thread use: OnResult() from the pipeline thread; StatusJson() from any; Stop() from the
// controlling thread (also run by the destructor). Owns a checker thread that measures the
// rectification every 2 s while a client is connected.
class RunMonitor {
 public:
  RunMonitor(WebServer* web, const FrameSource* source, FrameTap* tap,
             const StereoCalibration& calib, const Rectifier& rectifier);
  ~RunMonitor();

  // Publishes the result: its JSONL object (formatted only if someone listens) to event
  // clients, the frame to live-view clients.
  void OnResult(const FrameResult& result);

  nlohmann::json StatusJson() const;
  void Stop();

 private:
  void CheckLoop();

  WebServer* web_;
  const FrameSource* source_;
  FrameTap* tap_;
  StereoCalibration calib_;
  std::shared_ptr<const Rectifier> rectifier_;
  int64_t start_ns_ = 0;

  mutable std::mutex mutex_;
  FrameResult last_;
  bool have_last_ = false;
  uint64_t processed_ = 0;
  std::deque<double> ms_, cpu_ms_;  // last 100 pairs
  double skew_abs_sum_ms_ = 0.0;
  double latency_ms_ = -1.0;
  std::deque<std::pair<int64_t, uint64_t>> rate_;  // (now ns, pairs processed) samples
  mutable std::array<std::deque<std::pair<int64_t, uint64_t>>, 2> camera_rate_;  // StatusJson()
  RectificationCheck check_;

  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  bool stopping_ = false;
  std::thread checker_;
};

// The page of `stereodist run --http`, wired in two steps so that the address is bound (and a
// bad one refused, exit 2) before any camera is opened. Controlled from the main thread.
class RunPage : public ResultConsumer {
 public:
  // Checks the options and the token file, binds; serves nothing until Attach().
  // `metrics`: the Prometheus text for /metrics (empty: no /metrics route).
  static Result<std::unique_ptr<RunPage>> Create(const WebOptions& options,
                                                 std::function<std::string()> metrics);
  ~RunPage();

  // Starts serving the run of `source` (it must outlive the page). Returns the source the
  // pipeline must read: a FrameTap over `source`.
  FrameSource* Attach(FrameSource* source, const StereoCalibration& calib,
                      const Rectifier& rectifier);
  // Pipeline thread, per result (see RunMonitor::OnResult).
  Status OnResult(const FrameResult& result) override;
  void Stop();
  WebServer& server() { return *server_; }

 private:
  RunPage() = default;
  std::unique_ptr<WebServer> server_;
  std::unique_ptr<FrameTap> tap_;
  std::unique_ptr<RunMonitor> monitor_;
  mutable std::mutex mutex_;  // guards monitor_ against the status handler during Attach()
};

// Matches features between rectified views (calib/epipolar) for the check; separate so the
// two Rectifier types (stereo's and calib's) never meet in one file.
struct DyMatchLite {
  float x = 0, y = 0;
  double dy = 0;
};
std::vector<DyMatchLite> MatchForCheck(const StereoCalibration& calib, const cv::Mat& left,
                                       const cv::Mat& right);
RectificationCheck EvaluateCheck(const std::vector<DyMatchLite>& matches, int pairs);

}  // namespace stereodist::web
