// The calibration assistant behind `record --calibration --http`: both views with the
// detected corners, the coverage of board poses, the kept views and why the last pair was
// refused; Calibrate runs the same calibration as `stereodist calibrate` on the kept views,
// Save writes it to a fixed file (never a path from the client) and never replaces an
// existing file unless the request confirms it.
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/calib/board.h"
#include "stereodist/calib/stereo_calibrator.h"
#include "stereodist/calib/view_selector.h"
#include "stereodist/capture/frame.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/web/web_server.h"

namespace stereodist::web {

// A pair as the assistant shows it: both raw views with the corners found.
class CalibFrame : public WebFrame {
 public:
  CalibFrame(uint64_t id, cv::Mat left, cv::Mat right, ViewVerdict verdict, BoardSpec board);
  uint64_t id() const override { return id_; }
  cv::Mat Render(ViewSide side) const override;

 private:
  uint64_t id_;
  cv::Mat raw_[2];
  ViewVerdict verdict_;
  BoardSpec board_;
};

// The words for a refusal: "blurred (edge blur 2.6 px > 2.0)".
std::string RefusalReason(const ViewVerdict& v, const ViewSelectorOptions& options);

// Thread use: OnPair() and Finished() from the recording thread; StatusJson(), Calibrate() and
// Save() from server threads (one calibration at a time; a second request gets 409).
class CalibrationAssistant {
 public:
  // `save_path`: where Save writes (the session's calibration.yaml). `board` needs a square
  // size for Calibrate. `cameras` and `source` go into the file's metadata as `calibrate` does.
  CalibrationAssistant(WebServer* web, const BoardSpec& board, const ViewSelectorOptions& options,
                       std::filesystem::path save_path, std::array<CameraInfo, 2> cameras,
                       std::string source);

  // After ViewSelector::Feed() on `pair`: counts, coverage, and a kept pair's images.
  void OnPair(const StereoFrame& pair, const ViewVerdict& verdict, const ViewSelector& selector);
  // Recording ended (coverage sufficient, end of input ...): the page says so.
  void Finished(const std::string& reason);

  nlohmann::json StatusJson() const;
  ActionReply Calibrate(const nlohmann::json& body);
  ActionReply Save(const nlohmann::json& body);

  // The handlers for WebServer::Create (the assistant must outlive the server).
  WebHandlers Handlers();

 private:
  nlohmann::json StatusLocked() const;

  WebServer* web_;
  BoardSpec board_;
  ViewSelectorOptions options_;
  std::filesystem::path save_path_;
  std::array<CameraInfo, 2> cameras_;
  std::string source_;

  mutable std::mutex mutex_;
  struct Kept {
    uint64_t pair_id;
    cv::Mat left, right;
  };
  std::vector<Kept> kept_;
  std::array<std::vector<std::array<cv::Point2f, 4>>, 2> outlines_;  // kept boards' corners
  cv::Size image_size_;
  uint64_t pairs_ = 0;
  std::array<uint64_t, kViewDecisionCount> counts_{};
  std::array<std::array<double, 4>, 2> progress_{};
  std::array<double, 4> min_progress_{};
  bool sufficient_ = false;
  std::string last_decision_, last_reason_;
  uint64_t last_pair_ = 0;
  std::string finished_;
  int64_t last_event_ns_ = 0;

  std::mutex calib_mutex_;  // held while calibrating
  std::optional<StereoCalibration> result_;
  int result_views_ = 0;
};

// The page of `record --calibration --http`, bound (bad address: exit 2) before any camera
// is opened, serving once Attach()ed. Controlled from the recording thread.
class CalibrationPage {
 public:
  static Result<std::unique_ptr<CalibrationPage>> Create(const WebOptions& options);
  ~CalibrationPage();

  // Starts serving an assistant with these settings (see CalibrationAssistant).
  void Attach(const BoardSpec& board, const ViewSelectorOptions& options,
              std::filesystem::path save_path, std::array<CameraInfo, 2> cameras,
              std::string source);
  void OnPair(const StereoFrame& pair, const ViewVerdict& verdict, const ViewSelector& selector);
  void Finished(const std::string& reason);
  void Stop();
  std::string BaseUrl() const;

 private:
  CalibrationPage() = default;
  std::unique_ptr<WebServer> server_;
  mutable std::mutex mutex_;  // guards assistant_ against handlers during Attach()
  std::unique_ptr<CalibrationAssistant> assistant_;
};

}  // namespace stereodist::web
