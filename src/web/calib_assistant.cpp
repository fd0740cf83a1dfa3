#include "stereodist/web/calib_assistant.h"

#include <fmt/format.h>

#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/report.h"
#include "stereodist/io/image_codec.h"

namespace stereodist::web {

namespace {

namespace fs = std::filesystem;

// The kept pairs as a finite frame source, so the calibration collects its views exactly as
// `stereodist calibrate` does from the recorded session (CollectViews, offline detector).
class KeptSource : public FrameSource {
 public:
  KeptSource(std::vector<StereoFrame> pairs) : pairs_(std::move(pairs)) {}
  Status Start() override { return OkStatus(); }
  Result<StereoFrame> Next(int) override {
    if (next_ >= pairs_.size()) return MakeError(ErrorCode::kEndOfStream, "end");
    return pairs_[next_++];
  }
  void Stop() override {}
  std::array<CameraInfo, 2> Cameras() const override { return {}; }
  SourceStats Stats() const override { return {}; }
  std::string Describe() const override { return "kept views"; }

 private:
  std::vector<StereoFrame> pairs_;
  size_t next_ = 0;
};

std::string Base64(const std::vector<uchar>& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = (in[i] << 16) | (in[i + 1] << 8) | in[i + 2];
    out += k[v >> 18];
    out += k[(v >> 12) & 63];
    out += k[(v >> 6) & 63];
    out += k[v & 63];
  }
  if (i < in.size()) {
    const uint32_t v = (in[i] << 16) | (i + 1 < in.size() ? in[i + 1] << 8 : 0);
    out += k[v >> 18];
    out += k[(v >> 12) & 63];
    out += i + 1 < in.size() ? k[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

nlohmann::json Progress(const std::array<double, 4>& p) {
  return {{"x", p[0]}, {"y", p[1]}, {"size", p[2]}, {"skew", p[3]}};
}

}  // namespace

CalibFrame::CalibFrame(uint64_t id, cv::Mat left, cv::Mat right, ViewVerdict verdict,
                       BoardSpec board)
    : id_(id), verdict_(std::move(verdict)), board_(board) {
  raw_[0] = std::move(left);
  raw_[1] = std::move(right);
}

cv::Mat CalibFrame::Render(ViewSide side) const {
  auto draw = [&](int i) {
    cv::Mat img;
    if (raw_[i].empty()) return img;
    if (raw_[i].channels() == 1) {
      cv::cvtColor(raw_[i], img, cv::COLOR_GRAY2BGR);
    } else {
      img = raw_[i].clone();
    }
    const ChessboardDetection& d = i == 0 ? verdict_.left : verdict_.right;
    if (d.found && d.ids.empty()) {
      cv::drawChessboardCorners(img, board_.PatternSize(), d.corners, true);
    } else if (d.found) {
      // Part of a ChArUco board: its corners, no grid to connect.
      for (const cv::Point2f& p : d.corners) {
        cv::circle(img, p, 4, cv::Scalar(0, 220, 0), 1, cv::LINE_AA);
      }
    }
    const std::string text = fmt::format("{} pair {}: {}", i == 0 ? "left" : "right", id_,
                                         ViewDecisionName(verdict_.decision));
    const cv::Scalar colour =
        verdict_.decision == ViewDecision::kKept ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 200, 255);
    cv::putText(img, text, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 3,
                cv::LINE_AA);
    cv::putText(img, text, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, colour, 1,
                cv::LINE_AA);
    return img;
  };
  if (side == ViewSide::kLeft) return draw(0);
  if (side == ViewSide::kRight) return draw(1);
  cv::Mat l = draw(0), r = draw(1), both;
  if (l.empty() || r.empty() || l.rows != r.rows) return l;
  cv::hconcat(l, r, both);
  return both;
}

std::string RefusalReason(const ViewVerdict& v, const ViewSelectorOptions& o) {
  auto failure = [](const ChessboardDetection& d) {
    return d.failure.empty() ? std::string("no board") : d.failure;
  };
  switch (v.decision) {
    case ViewDecision::kKept:
      return "kept";
    case ViewDecision::kNoBoard:
      return "no whole board in either view (left: " + failure(v.left) +
             ", right: " + failure(v.right) + ")";
    case ViewDecision::kLeftOnly:
      return "only the left camera sees the whole board (right: " + failure(v.right) + ")";
    case ViewDecision::kRightOnly:
      return "only the right camera sees the whole board (left: " + failure(v.left) + ")";
    case ViewDecision::kSkewed:
      return "the two frames were taken too far apart in time";
    case ViewDecision::kMoving:
      return v.motion_px >= 0 ? fmt::format(
                                    "moving: corners moved {:.1f} px (at most {:.1f}); "
                                    "hold the board still",
                                    v.motion_px, o.max_motion_px)
                              : std::string("moving: hold the board still for a moment");
    case ViewDecision::kBlurred:
      return fmt::format("blurred: edge blur {:.1f} px (at most {:.1f})",
                         std::max(v.left.blur_px, v.right.blur_px), o.max_blur_px);
    case ViewDecision::kSimilar:
      return "too similar to a view already kept: move it to a new place, size or tilt";
  }
  return ViewDecisionName(v.decision);
}

CalibrationAssistant::CalibrationAssistant(WebServer* web, const BoardSpec& board,
                                           const ViewSelectorOptions& options, fs::path save_path,
                                           std::array<CameraInfo, 2> cameras, std::string source)
    : web_(web),
      board_(board),
      options_(options),
      save_path_(std::move(save_path)),
      cameras_(std::move(cameras)),
      source_(std::move(source)) {}

void CalibrationAssistant::OnPair(const StereoFrame& pair, const ViewVerdict& v,
                                  const ViewSelector& selector) {
  const int64_t now = MonotonicNowNs();
  bool publish = false;
  {
    std::lock_guard lock(mutex_);
    ++pairs_;
    if (image_size_.empty()) image_size_ = pair.left.gray.size();
    counts_ = selector.counts();
    progress_ = {selector.coverage().Progress(0), selector.coverage().Progress(1)};
    min_progress_ = selector.coverage().MinProgress();
    sufficient_ = selector.coverage().Sufficient();
    last_decision_ = ViewDecisionName(v.decision);
    last_pair_ = pair.pair_id;
    if (v.decision == ViewDecision::kKept) {
      kept_.push_back({pair.pair_id, pair.left.gray, pair.right.gray});
      const ChessboardDetection* d[2] = {&v.left, &v.right};
      for (int i = 0; i < 2; ++i) {
        const auto& c = d[i]->corners;
        const int cols = board_.cols, n = static_cast<int>(c.size());
        if (n == board_.CornerCount() && d[i]->ids.empty()) {
          outlines_[i].push_back({c[0], c[cols - 1], c[n - 1], c[n - cols]});
        }
      }
    } else {
      last_reason_ = RefusalReason(v, options_);
    }
    // Events at most 10 per second, and always for a kept view.
    publish = v.decision == ViewDecision::kKept || now - last_event_ns_ > 100'000'000;
    if (publish) last_event_ns_ = now;
  }
  if (publish && web_->events().has_subscribers()) {
    std::lock_guard lock(mutex_);
    web_->events().Publish(StatusLocked().dump());
  }
  // Always handed over (drawing happens only when a client asks), so a page opened after
  // the recording ended still shows the last pair.
  web_->frames().Put(
      std::make_shared<CalibFrame>(pair.pair_id, pair.left.gray, pair.right.gray, v, board_));
}

void CalibrationAssistant::Finished(const std::string& reason) {
  std::lock_guard lock(mutex_);
  finished_ = reason;
  if (web_->events().has_subscribers()) web_->events().Publish(StatusLocked().dump());
}

nlohmann::json CalibrationAssistant::StatusJson() const {
  std::lock_guard lock(mutex_);
  return StatusLocked();
}

nlohmann::json CalibrationAssistant::StatusLocked() const {
  nlohmann::json j;
  j["event"] = "calibration";
  j["mode"] = "calibration";
  j["board"] = {{"cols", board_.cols}, {"rows", board_.rows}, {"square_mm", board_.square_mm}};
  if (board_.IsCharuco()) {
    j["board"]["name"] = board_.Name();
    j["board"]["marker_mm"] = board_.marker_mm;
    j["board"]["aruco_dictionary"] = board_.dictionary;
  }
  j["image"] = {{"width", image_size_.width}, {"height", image_size_.height}};
  j["pairs"] = pairs_;
  j["views"] = kept_.size();
  j["min_views"] = options_.coverage.min_views;
  nlohmann::json rejected = nlohmann::json::object();
  for (int k = 1; k < kViewDecisionCount; ++k) {
    rejected[ViewDecisionName(static_cast<ViewDecision>(k))] = counts_[k];
  }
  j["rejected"] = rejected;
  j["coverage"] = Progress(min_progress_);
  j["progress"] = {{"left", Progress(progress_[0])}, {"right", Progress(progress_[1])}};
  j["sufficient"] = sufficient_;
  j["last"] = {{"pair_id", last_pair_}, {"decision", last_decision_}};
  j["last_refusal"] = last_reason_;
  nlohmann::json outlines = nlohmann::json::array();
  for (int i = 0; i < 2; ++i) {
    nlohmann::json side = nlohmann::json::array();
    for (const auto& q : outlines_[i]) {
      side.push_back({q[0].x, q[0].y, q[1].x, q[1].y, q[2].x, q[2].y, q[3].x, q[3].y});
    }
    outlines.push_back(side);
  }
  j["outlines"] = outlines;
  j["recording"] = finished_.empty() ? "recording" : "finished: " + finished_;
  j["save_path"] = save_path_.string();
  return j;
}

ActionReply CalibrationAssistant::Calibrate(const nlohmann::json&) {
  std::unique_lock busy(calib_mutex_, std::try_to_lock);
  if (!busy.owns_lock()) return {409, {{"error", "a calibration is already running"}}};
  if (!(board_.square_mm > 0)) {
    return {400,
            {{"error",
              "the square size is unknown: start `record --calibration` with "
              "--square-mm MM to calibrate here"}}};
  }
  std::vector<StereoFrame> pairs;
  cv::Size size;
  {
    std::lock_guard lock(mutex_);
    for (const Kept& k : kept_) {
      StereoFrame f;
      f.pair_id = k.pair_id;
      f.left.gray = k.left;
      f.right.gray = k.right;
      pairs.push_back(std::move(f));
    }
    size = image_size_;
  }
  CalibratorOptions copt;
  if (static_cast<int>(pairs.size()) < copt.min_views) {
    return {409,
            {{"error",
              fmt::format("{} views kept; at least {} are needed", pairs.size(), copt.min_views)}}};
  }
  KeptSource src(std::move(pairs));
  auto collected = CollectViews(&src, board_, OfflineDetectorOptions(), {}, nullptr, true);
  if (!collected) return {400, {{"error", collected.error().message}}};
  auto out = CalibrateStereo(collected->views, board_, collected->image_size, copt);
  if (!out) return {400, {{"error", out.error().message}}};
  StereoCalibration& calib = out->calibration;
  FillCalibrationMetadata(out->report, &calib);
  calib.metadata["source"] = source_;
  for (int i = 0; i < 2; ++i) {
    const std::string side = i == 0 ? "left" : "right";
    calib.metadata["camera_" + side + "_name"] = cameras_[i].name;
    calib.metadata["camera_" + side + "_device"] = cameras_[i].device;
    if (!cameras_[i].bus.empty()) calib.metadata["camera_" + side + "_bus"] = cameras_[i].bus;
  }
  nlohmann::json j = CalibrationReportToJson(out->report);
  j["text"] = FormatCalibrationReport(out->report);
  cv::Mat pic = RenderCalibrationPicture(calib, collected->views, board_, collected->first_left,
                                         collected->first_right);
  std::vector<uint8_t> jpeg;
  if (!pic.empty() && EncodeJpeg(pic, 85, &jpeg)) {
    j["picture"] = "data:image/jpeg;base64," + Base64(jpeg);
  }
  j["save_path"] = save_path_.string();
  std::error_code ec;
  j["save_exists"] = fs::exists(save_path_, ec);
  result_ = calib;
  result_views_ = static_cast<int>(collected->views.size());
  spdlog::info("web: calibrated from {} views, stereo RMS {:.3f} px", result_views_,
               out->report.stereo_rms_px);
  return {200, j};
}

ActionReply CalibrationAssistant::Save(const nlohmann::json& body) {
  std::unique_lock busy(calib_mutex_, std::try_to_lock);
  if (!busy.owns_lock()) return {409, {{"error", "a calibration is running"}}};
  if (!result_) return {409, {{"error", "nothing to save: press Calibrate first"}}};
  const bool overwrite =
      body.contains("overwrite") && body["overwrite"].is_boolean() && body["overwrite"].get<bool>();
  std::error_code ec;
  const bool exists = fs::exists(save_path_, ec);
  if (exists && !overwrite) {
    return {409,
            {{"error", save_path_.string() + " exists; confirm to replace it"},
             {"exists", true},
             {"path", save_path_.string()}}};
  }
  if (Status s = SaveCalibration(save_path_, *result_, overwrite); !s) {
    return {500, {{"error", s.error().message}}};
  }
  spdlog::info("web: wrote {}{}", save_path_.string(), exists ? " (replaced)" : "");
  return {200, {{"saved", save_path_.string()}, {"replaced", exists}, {"views", result_views_}}};
}

WebHandlers CalibrationAssistant::Handlers() {
  WebHandlers h;
  h.mode = "calibration";
  h.status = [this] { return StatusJson(); };
  h.calibrate = [this](const nlohmann::json& b) { return Calibrate(b); };
  h.save = [this](const nlohmann::json& b) { return Save(b); };
  return h;
}

Result<std::unique_ptr<CalibrationPage>> CalibrationPage::Create(const WebOptions& options) {
  std::unique_ptr<CalibrationPage> page(new CalibrationPage());
  CalibrationPage* p = page.get();
  auto not_yet = ActionReply{503, {{"error", "the recording is starting"}}};
  WebHandlers h;
  h.mode = "calibration";
  h.status = [p]() -> nlohmann::json {
    std::lock_guard lock(p->mutex_);
    if (!p->assistant_) return {{"mode", "calibration"}, {"starting", true}};
    return p->assistant_->StatusJson();
  };
  h.calibrate = [p, not_yet](const nlohmann::json& b) {
    CalibrationAssistant* a;
    {
      std::lock_guard lock(p->mutex_);
      a = p->assistant_.get();
    }
    return a ? a->Calibrate(b) : not_yet;
  };
  h.save = [p, not_yet](const nlohmann::json& b) {
    CalibrationAssistant* a;
    {
      std::lock_guard lock(p->mutex_);
      a = p->assistant_.get();
    }
    return a ? a->Save(b) : not_yet;
  };
  auto server = WebServer::Create(options, std::move(h));
  if (!server) return server.error();
  page->server_ = std::move(*server);
  return page;
}

CalibrationPage::~CalibrationPage() { Stop(); }

void CalibrationPage::Attach(const BoardSpec& board, const ViewSelectorOptions& options,
                             fs::path save_path, std::array<CameraInfo, 2> cameras,
                             std::string source) {
  {
    std::lock_guard lock(mutex_);
    assistant_ = std::make_unique<CalibrationAssistant>(
        server_.get(), board, options, std::move(save_path), std::move(cameras), std::move(source));
  }
  server_->Start();
  spdlog::info("calibration assistant at {}/{}", server_->BaseUrl(),
               server_->HasToken() ? "?token=... (the token file's)" : "");
}

void CalibrationPage::OnPair(const StereoFrame& pair, const ViewVerdict& verdict,
                             const ViewSelector& selector) {
  if (assistant_) assistant_->OnPair(pair, verdict, selector);
}

void CalibrationPage::Finished(const std::string& reason) {
  if (assistant_) assistant_->Finished(reason);
}

void CalibrationPage::Stop() {
  if (server_) server_->Stop();
}

std::string CalibrationPage::BaseUrl() const { return server_->BaseUrl(); }

}  // namespace stereodist::web
