#include "stereodist/web/run_monitor.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/pipeline/annotate.h"
#include "stereodist/pipeline/output.h"

namespace stereodist::web {

namespace {

constexpr size_t kRemembered = 8;  // raw pairs the tap keeps (the run's queue holds <= 4)
constexpr size_t kTimingWindow = 100;
constexpr int64_t kRateWindowNs = 3'000'000'000;

// Per-second rate from (time, count) samples over the last few seconds.
double Rate(const std::deque<std::pair<int64_t, uint64_t>>& s) {
  if (s.size() < 2) return 0.0;
  const double dt = (s.back().first - s.front().first) * 1e-9;
  return dt > 0 ? (s.back().second - s.front().second) / dt : 0.0;
}

void Sample(std::deque<std::pair<int64_t, uint64_t>>* s, int64_t now, uint64_t count) {
  s->emplace_back(now, count);
  while (s->size() > 2 && now - s->front().first > kRateWindowNs) s->pop_front();
}

double Mean(const std::deque<double>& v) {
  if (v.empty()) return 0.0;
  double sum = 0;
  for (double x : v) sum += x;
  return sum / static_cast<double>(v.size());
}

cv::Mat ToBgr(const cv::Mat& m) {
  cv::Mat out;
  if (m.channels() == 1) {
    cv::cvtColor(m, out, cv::COLOR_GRAY2BGR);
  } else {
    out = m.clone();
  }
  return out;
}

void Label(cv::Mat& img, const std::string& text, cv::Point org, const cv::Scalar& colour) {
  cv::putText(img, text, org, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(img, text, org, cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
}

}  // namespace

Result<StereoFrame> FrameTap::Next(int timeout_ms) {
  Result<StereoFrame> r = inner_->Next(timeout_ms);
  if (r && wanted_()) {
    std::lock_guard lock(mutex_);
    recent_.push_back({r->pair_id, r->left.gray, r->right.gray});
    while (recent_.size() > kRemembered) recent_.pop_front();
  }
  return r;
}

bool FrameTap::Find(uint64_t pair_id, cv::Mat* left, cv::Mat* right) const {
  std::lock_guard lock(mutex_);
  for (auto it = recent_.rbegin(); it != recent_.rend(); ++it) {
    if (it->id == pair_id) {
      *left = it->left;
      *right = it->right;
      return true;
    }
  }
  return false;
}

bool FrameTap::Latest(cv::Mat* left, cv::Mat* right) const {
  std::lock_guard lock(mutex_);
  if (recent_.empty()) return false;
  *left = recent_.back().left;
  *right = recent_.back().right;
  return true;
}

RunFrame::RunFrame(FrameResult result, cv::Mat raw_left, cv::Mat raw_right,
                   std::shared_ptr<const Rectifier> rectifier)
    : result_(std::move(result)), rectifier_(std::move(rectifier)) {
  raw_[0] = std::move(raw_left);
  raw_[1] = std::move(raw_right);
}

cv::Mat RunFrame::Render(ViewSide side) const {
  auto left = [&] {
    FrameResult r = result_;
    rectifier_->Rectify(Side::kLeft, raw_[0], &r.rectified_left);
    return DrawAnnotation(r);
  };
  auto right = [&] {
    cv::Mat rect;
    rectifier_->Rectify(Side::kRight, raw_[1], &rect);
    cv::Mat img = ToBgr(rect);
    Label(img, "right  frame " + std::to_string(result_.frame), cv::Point(8, 20),
          cv::Scalar(255, 255, 255));
    // Each face where the right camera sees it: the left box shifted by its disparity.
    for (const FaceMeasurement& f : result_.faces) {
      const cv::Scalar colour = f.detected ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 200, 255);
      const cv::Rect box(cvRound(f.box.x - f.disparity_px), cvRound(f.box.y), cvRound(f.box.width),
                         cvRound(f.box.height));
      cv::rectangle(img, box, colour, 2, cv::LINE_AA);
      char buf[64];
      std::snprintf(buf, sizeof(buf), "#%d d=%.1f px", f.id, f.disparity_px);
      Label(img, buf, cv::Point(box.x, std::max(14, box.y - 6)), colour);
    }
    return img;
  };
  if (raw_[0].empty() || raw_[1].empty()) return {};
  if (side == ViewSide::kLeft) return left();
  if (side == ViewSide::kRight) return right();
  cv::Mat both;
  cv::hconcat(left(), right(), both);
  // Rows of a well rectified pair line up: the same feature sits on the same line.
  for (int y = 24; y < both.rows; y += 24) {
    cv::line(both, cv::Point(0, y), cv::Point(both.cols - 1, y), cv::Scalar(255, 200, 0), 1);
  }
  return both;
}

RunMonitor::RunMonitor(WebServer* web, const FrameSource* source, FrameTap* tap,
                       const StereoCalibration& calib, const Rectifier& rectifier)
    : web_(web),
      source_(source),
      tap_(tap),
      calib_(calib),
      rectifier_(std::make_shared<Rectifier>(rectifier)),
      start_ns_(MonotonicNowNs()) {
  checker_ = std::thread([this] { CheckLoop(); });
}

RunMonitor::~RunMonitor() { Stop(); }

void RunMonitor::Stop() {
  {
    std::lock_guard lock(stop_mutex_);
    stopping_ = true;
  }
  stop_cv_.notify_all();
  if (checker_.joinable()) checker_.join();
}

void RunMonitor::OnResult(const FrameResult& r) {
  const int64_t now = MonotonicNowNs();
  {
    std::lock_guard lock(mutex_);
    last_.frame = r.frame;
    last_.t_ns = r.t_ns;
    last_.timestamp_ns = r.timestamp_ns;
    last_.skew_ms = r.skew_ms;
    last_.faces = r.faces;
    last_.times = r.times;
    have_last_ = true;
    ++processed_;
    ms_.push_back(r.times.total_ns * 1e-6);
    cpu_ms_.push_back(r.times.total_cpu_ns * 1e-6);
    if (ms_.size() > kTimingWindow) ms_.pop_front();
    if (cpu_ms_.size() > kTimingWindow) cpu_ms_.pop_front();
    skew_abs_sum_ms_ += std::abs(r.skew_ms);
    if (source_->IsLive()) latency_ms_ = (now - r.timestamp_ns) * 1e-6;
    Sample(&rate_, now, processed_);
  }
  if (web_->events().has_subscribers()) {
    web_->events().Publish(FormatJsonl(r));
  }
  if (web_->frames().watched()) {
    cv::Mat l, rr;
    if (tap_->Find(r.frame, &l, &rr)) {
      FrameResult copy;
      copy.frame = r.frame;
      copy.t_ns = r.t_ns;
      copy.timestamp_ns = r.timestamp_ns;
      copy.skew_ms = r.skew_ms;
      copy.faces = r.faces;
      web_->frames().Put(std::make_shared<RunFrame>(std::move(copy), l, rr, rectifier_));
    }
  }
}

nlohmann::json RunMonitor::StatusJson() const {
  const SourceStats st = source_->Stats();
  const std::optional<LiveStats> live = source_->LiveDetails();
  std::lock_guard lock(mutex_);
  nlohmann::json j;
  j["mode"] = "run";
  j["source"] = source_->Describe();
  j["live"] = source_->IsLive();
  j["uptime_s"] = (MonotonicNowNs() - start_ns_) * 1e-9;
  j["pairs_processed"] = processed_;
  j["pairs_per_s"] = Rate(rate_);
  j["source_stats"] = {{"pairs_delivered", st.pairs_delivered},
                       {"frames_dropped", st.frames_dropped},
                       {"decode_failures", st.decode_failures},
                       {"device_errors", st.device_errors},
                       {"pairs_skipped", st.pairs_skipped}};
  nlohmann::json cams = nlohmann::json::array();
  const std::array<CameraInfo, 2> info = source_->Cameras();
  for (int i = 0; i < 2; ++i) {
    nlohmann::json c = {{"side", i == 0 ? "left" : "right"}, {"name", info[i].name}};
    if (live) {
      const LiveCameraStats& lc = live->cameras[i];
      Sample(&camera_rate_[i], MonotonicNowNs(), lc.frames);
      c["fps"] = Rate(camera_rate_[i]);
      c["drops"] = lc.sequence_gaps + lc.unpartnered + lc.discarded;
      c["decode_failures"] = lc.decode_failures;
      c["streaming"] = lc.streaming;
      c["reopens"] = lc.reopens;
    } else {
      // A replay delivers pairs: each camera runs at the pair rate.
      c["fps"] = Rate(rate_);
      c["drops"] = st.frames_dropped;
      c["decode_failures"] = st.decode_failures;
    }
    cams.push_back(c);
  }
  j["cameras"] = cams;
  j["skew_ms"] = have_last_ ? last_.skew_ms : 0.0;
  j["skew_ms_mean_abs"] = processed_ ? skew_abs_sum_ms_ / static_cast<double>(processed_) : 0.0;
  j["pipeline"] = {{"ms_per_pair", Mean(ms_)},
                   {"cpu_ms_per_pair", Mean(cpu_ms_)},
                   {"last_ms", ms_.empty() ? 0.0 : ms_.back()}};
  if (latency_ms_ >= 0) {
    j["latency_ms"] = latency_ms_;
  } else {
    j["latency_ms"] = nullptr;
  }
  if (have_last_) {
    j["last"] = nlohmann::json::parse(FormatJsonl(last_));
  } else {
    j["last"] = nullptr;
  }
  j["rectification"] = {{"pairs", check_.pairs},       {"points", check_.points},
                        {"mean_px", check_.mean_px},   {"median_px", check_.median_px},
                        {"p95_px", check_.p95_px},     {"verdict", check_.verdict},
                        {"method", "matched features"}};
  return j;
}

void RunMonitor::CheckLoop() {
  std::deque<std::vector<DyMatchLite>> pooled;  // matches of the last few checked pairs
  uint64_t last_id = UINT64_MAX;
  for (;;) {
    {
      std::unique_lock lock(stop_mutex_);
      if (stop_cv_.wait_for(lock, std::chrono::seconds(2), [&] { return stopping_; })) return;
    }
    // Only while someone looks: the check costs tens of ms of CPU (on this thread).
    if (!web_->events().has_subscribers() && !web_->frames().watched()) continue;
    cv::Mat l, r;
    if (!tap_->Latest(&l, &r)) continue;
    const uint64_t id = reinterpret_cast<uintptr_t>(l.data);
    if (id == last_id) continue;
    last_id = id;
    pooled.push_back(MatchForCheck(calib_, l, r));
    while (pooled.size() > 8) pooled.pop_front();
    std::vector<DyMatchLite> all;
    for (const auto& p : pooled) all.insert(all.end(), p.begin(), p.end());
    RectificationCheck c = EvaluateCheck(all, static_cast<int>(pooled.size()));
    std::lock_guard lock(mutex_);
    check_ = c;
  }
}

Result<std::unique_ptr<RunPage>> RunPage::Create(const WebOptions& options,
                                                 std::function<std::string()> metrics) {
  std::unique_ptr<RunPage> page(new RunPage());
  RunPage* p = page.get();
  WebHandlers h;
  h.mode = "run";
  h.status = [p]() -> nlohmann::json {
    std::lock_guard lock(p->mutex_);
    if (!p->monitor_) return {{"mode", "run"}, {"starting", true}};
    return p->monitor_->StatusJson();
  };
  h.metrics = std::move(metrics);
  auto server = WebServer::Create(options, std::move(h));
  if (!server) return server.error();
  page->server_ = std::move(*server);
  return page;
}

RunPage::~RunPage() { Stop(); }

FrameSource* RunPage::Attach(FrameSource* source, const StereoCalibration& calib,
                             const Rectifier& rectifier) {
  WebServer* w = server_.get();
  tap_ = std::make_unique<FrameTap>(
      source, [w] { return w->frames().watched() || w->events().has_subscribers(); });
  {
    std::lock_guard lock(mutex_);
    monitor_ = std::make_unique<RunMonitor>(w, source, tap_.get(), calib, rectifier);
  }
  server_->Start();
  spdlog::info("web page at {}/{}", server_->BaseUrl(),
               server_->HasToken() ? "?token=... (the token file's)" : "");
  return tap_.get();
}

Status RunPage::OnResult(const FrameResult& result) {
  if (monitor_) monitor_->OnResult(result);
  return OkStatus();
}

void RunPage::Stop() {
  if (server_) server_->Stop();
  std::lock_guard lock(mutex_);
  if (monitor_) monitor_->Stop();
}

}  // namespace stereodist::web
