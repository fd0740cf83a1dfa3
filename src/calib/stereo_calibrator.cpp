#include "stereodist/calib/stereo_calibrator.h"

#include <fmt/printf.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/calib3d.hpp>

#include "stereodist/base/files.h"
#include "stereodist/calib/chessboard_detector.h"
#include "stereodist/calib/epipolar.h"
#include "stereodist/calib/uncertainty.h"

namespace stereodist {

bool CalibratorOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(outlier_ratio > 1.0)) return fail("outlier_ratio must be > 1");
  if (!(outlier_min_px >= 0.0)) return fail("outlier_min_px must be >= 0");
  if (max_rejection_rounds < 1) return fail("max_rejection_rounds must be >= 1");
  if (min_views < 2) return fail("min_views must be >= 2");
  if (recommended_views < min_views) return fail("recommended_views must be >= min_views");
  if (!(sigma_disparity_px > 0.0)) return fail("sigma_disparity_px must be > 0");
  if (fronto_parallel_rounds < 0) return fail("fronto_parallel_rounds must be >= 0");
  for (double z : uncertainty_depths_m) {
    if (!(z > 0.0)) return fail("uncertainty_depths_m must be positive");
  }
  if (!(rectify_alpha >= -1.0 && rectify_alpha <= 1.0)) {
    return fail("rectify_alpha must be -1 (default) or in [0, 1]");
  }
  return true;
}

namespace {

struct Solved {
  StereoCalibration calib;
  double rms[2] = {0, 0};
  double stereo_rms = 0;
  cv::Mat per_view;  // Nx2, RMS per view and camera
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

Result<Solved> Solve(const std::vector<const CalibrationView*>& views, const BoardSpec& board,
                     cv::Size size, const CalibratorOptions& o) {
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img[2];
  for (const CalibrationView* v : views) {
    obj.push_back(BoardObjectPoints(board, v->ids));
    img[0].push_back(v->left);
    img[1].push_back(v->right);
  }
  int flags = 0;
  if (!o.tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (!o.k3) flags |= cv::CALIB_FIX_K3;
  const cv::TermCriteria crit(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-9);
  Solved s;
  cv::Mat K[2], D[2];
  try {
    for (int c = 0; c < 2; ++c) {
      std::vector<cv::Mat> rvecs, tvecs;
      s.rms[c] = cv::calibrateCamera(obj, img[c], size, K[c], D[c], rvecs, tvecs, flags, crit);
    }
    cv::Mat R, T, E, F;
    // Joint refinement of both cameras' intrinsics with the pair's geometry: one camera's
    // views constrain the other's through the rigid rig.
    s.stereo_rms = cv::stereoCalibrate(obj, img[0], img[1], K[0], D[0], K[1], D[1], size, R, T, E,
                                       F, s.per_view, flags | cv::CALIB_USE_INTRINSIC_GUESS, crit);
    StereoCalibration& c = s.calib;
    c.M1 = K[0];
    c.D1 = D[0].reshape(1, 1);
    c.M2 = K[1];
    c.D2 = D[1].reshape(1, 1);
    R.convertTo(c.R, CV_64F);
    T.reshape(1, 3).convertTo(c.T, CV_64F);
    c.image_size = size;
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string("calibration failed (degenerate views?): ") + e.err);
  }
  for (double v : {s.rms[0], s.rms[1], s.stereo_rms}) {
    if (!std::isfinite(v)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "calibration diverged (non-finite error); the views may be degenerate");
    }
  }
  if (Status st = ComputeRectification(&s.calib, o.rectify_alpha); !st) return st.error();
  return s;
}

void CornerCoverage(const std::vector<const CalibrationView*>& used, int cam, cv::Size size,
                    CameraSummary* out) {
  constexpr int kGx = 8, kGy = 6;
  bool grid[kGy][kGx] = {};
  out->corner_cells_hit = {false, false, false, false};
  for (const CalibrationView* v : used) {
    for (const cv::Point2f& p : cam == 0 ? v->left : v->right) {
      int gx = std::clamp(static_cast<int>(p.x * kGx / size.width), 0, kGx - 1);
      int gy = std::clamp(static_cast<int>(p.y * kGy / size.height), 0, kGy - 1);
      grid[gy][gx] = true;
      // Image corners: the corner cells of a 4x4 grid, where distortion is strongest.
      int cx = std::clamp(static_cast<int>(p.x * 4 / size.width), 0, 3);
      int cy = std::clamp(static_cast<int>(p.y * 4 / size.height), 0, 3);
      if ((cx == 0 || cx == 3) && (cy == 0 || cy == 3)) {
        out->corner_cells_hit[(cy / 3) * 2 + cx / 3] = true;
      }
    }
  }
  int hit = 0;
  for (auto& row : grid) {
    for (bool b : row) hit += b;
  }
  out->grid_coverage = static_cast<double>(hit) / (kGx * kGy);
}

// The calibration's own uncertainty from the views it used; the assumed default (and a
// warning) when it cannot be estimated.
CalibrationUncertainty EstimateCalibrationUncertainty(
    const std::vector<const CalibrationView*>& used, const BoardSpec& board, cv::Size size,
    const CalibratorOptions& o, const StereoCalibration& full, CalibrationReport* rep) {
  CalibrationUncertainty u = CalibrationUncertainty::AssumedDefault();
  if (o.estimate_uncertainty) {
    auto estimated = JackknifeUncertainty(used.size(), full, [&](size_t left_out) {
      std::vector<const CalibrationView*> rest = used;
      rest.erase(rest.begin() + static_cast<std::ptrdiff_t>(left_out));
      auto r = Solve(rest, board, size, o);
      return r ? Result<StereoCalibration>(std::move(r->calib))
               : Result<StereoCalibration>(r.error());
    });
    if (estimated) {
      u = *estimated;
    } else {
      rep->warnings.push_back(estimated.error().message + "; assuming 1 % of the distance and a " +
                              "0.3 px disparity offset");
    }
  }
  rep->calibration_uncertainty = u;
  return u;
}

// What the rig's geometry costs, when it costs something worth saying: precision (a rectified
// focal length 1 % or more below the raw one, to keep the whole shared view in the image) and
// field of view (the right camera sees under 90 % of the left view at 1 m).
std::vector<std::string> RigGeometryWarnings(const RectificationView& v) {
  std::vector<std::string> out;
  const std::string rig = "toe-in " + fmt::sprintf("%.1f", v.toe_in_deg) + " deg, roll " +
                          fmt::sprintf("%.1f", v.roll_deg) + " deg, vertical offset " +
                          fmt::sprintf("%.1f", v.vertical_offset_mm) + " mm";
  if (v.PrecisionCost() >= 0.01) {
    out.push_back("the rig's geometry (" + rig + ") costs depth precision: to keep the whole " +
                  "shared view the rectified focal length is " +
                  fmt::sprintf("%.1f", v.rect_focal_px) + " px against " +
                  fmt::sprintf("%.1f", v.raw_focal_px) + " px raw, so depth sigma is " +
                  fmt::sprintf("%.1f", 100 * v.PrecisionCost()) +
                  " % larger; less toe-in and roll keep " + "more of it");
  }
  if (v.shared_1m_frac < 0.9) {
    out.push_back("the rig's geometry (" + rig + ") costs field of view: at 1 m the right " +
                  "camera sees " + fmt::sprintf("%.0f", 100 * v.shared_1m_frac) +
                  " % of the left camera's view; faces elsewhere are not measured");
  }
  return out;
}

// The options, the board, the image size and every view's corner count; enough views.
Status CheckCalibrationInput(const std::vector<CalibrationView>& views, const BoardSpec& board,
                             cv::Size image_size, const CalibratorOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, "calibrator: " + err);
  if (!board.IsValid(&err, true)) return MakeError(ErrorCode::kInvalidArgument, err);
  if (image_size.width <= 0 || image_size.height <= 0) {
    return MakeError(ErrorCode::kInvalidArgument, "calibrator: no image size");
  }
  for (const auto& v : views) {
    const size_t n = v.ids.empty() ? static_cast<size_t>(board.CornerCount()) : v.ids.size();
    if (v.left.size() != n || v.right.size() != n || n < 4) {
      return MakeError(ErrorCode::kInvalidArgument,
                       v.label + ": corner count does not match board " + board.Name());
    }
  }
  if (static_cast<int>(views.size()) < o.min_views) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "only " + std::to_string(views.size()) +
                         " pair(s) with the whole board in both views; need at least " +
                         std::to_string(o.min_views));
  }
  return OkStatus();
}

// Fronto-parallel corner refinement, when every view has its images: a first calibration gives
// each view's pose, the corners are found again where perspective and distortion no longer bias
// them, o.fronto_parallel_rounds times. *refined gets the views with the corners found again
// (empty when there was no refinement), *camera_views how many camera views moved.
Status RefineFrontoParallel(const std::vector<CalibrationView>& views, const BoardSpec& board,
                            cv::Size image_size, const CalibratorOptions& o,
                            std::vector<CalibrationView>* refined, int* camera_views) {
  bool have_images = o.fronto_parallel_rounds > 0;
  for (const auto& v : views) have_images &= !v.left_image.empty() && !v.right_image.empty();
  if (!have_images) return OkStatus();
  *refined = views;
  DetectorOptions det;
  // In the resampled view all squares are equal and square, so a larger window is safe; on
  // rendered boards 0.4 gives lower corner noise than the 0.3 needed in perspective views.
  det.refine_window_fraction = 0.4;
  for (int round = 0; round < o.fronto_parallel_rounds; ++round) {
    std::vector<const CalibrationView*> all;
    for (const auto& v : *refined) all.push_back(&v);
    auto first = Solve(all, board, image_size, o);
    if (!first) return first.error();
    int n = 0;
    for (auto& v : *refined) {
      n += RefineCornersFrontoParallel(v.left_image, board, first->calib.M1, first->calib.D1, det,
                                       &v.left, v.ids);
      n += RefineCornersFrontoParallel(v.right_image, board, first->calib.M2, first->calib.D2, det,
                                       &v.right, v.ids);
    }
    *camera_views = n;
  }
  return OkStatus();
}

// Solves with the views `used`, drops the views whose error is far above the median view's and
// solves again, until none is (or o.max_rejection_rounds, or too few views would be left).
// *used keeps the views of the last solve; rep gets every view's error (the dropped ones
// marked, in pair order), the dropped views' descriptions and a warning when outliers were kept.
Result<Solved> SolveRejectingOutliers(std::vector<const CalibrationView*>* used,
                                      const BoardSpec& board, cv::Size image_size,
                                      const CalibratorOptions& o, CalibrationReport* rep) {
  std::vector<ViewError> dropped_views;
  Solved s;
  for (int round = 0;; ++round) {
    auto solved = Solve(*used, board, image_size, o);
    if (!solved) return solved.error();
    s = std::move(*solved);
    std::vector<double> rms;
    for (int i = 0; i < s.per_view.rows; ++i) {
      double l = s.per_view.at<double>(i, 0), r = s.per_view.at<double>(i, 1);
      rms.push_back(std::sqrt(0.5 * (l * l + r * r)));
    }
    const double limit = std::max(o.outlier_ratio * Median(rms), o.outlier_min_px);
    rep->views.clear();
    std::vector<const CalibrationView*> keep;
    for (size_t i = 0; i < used->size(); ++i) {
      ViewError e;
      e.pair_id = (*used)[i]->pair_id;
      e.label = (*used)[i]->label;
      e.left_px = s.per_view.at<double>(static_cast<int>(i), 0);
      e.right_px = s.per_view.at<double>(static_cast<int>(i), 1);
      e.rms_px = rms[i];
      e.outlier = rms[i] > limit;
      rep->views.push_back(e);
      if (!e.outlier) keep.push_back((*used)[i]);
    }
    const bool any = keep.size() < used->size();
    if (!o.reject_outliers || !any || round + 1 >= o.max_rejection_rounds ||
        static_cast<int>(keep.size()) < std::max(o.min_views, 3)) {
      if (o.reject_outliers && any && static_cast<int>(keep.size()) < o.min_views) {
        rep->warnings.push_back("outliers kept: dropping them would leave fewer than " +
                                std::to_string(o.min_views) + " views");
      }
      break;
    }
    for (const ViewError& e : rep->views) {
      if (e.outlier) {
        ViewError d = e;
        d.dropped = true;
        dropped_views.push_back(d);
        rep->dropped.push_back(
            e.label + " (" + fmt::sprintf("%.2f", e.rms_px) + " px RMS, above the " +
            fmt::sprintf("%.2f", limit) + " px limit: " + fmt::sprintf("%.3g", o.outlier_ratio) +
            " x the median view's, at least " + fmt::sprintf("%.2g", o.outlier_min_px) + " px)");
      }
    }
    *used = keep;
  }
  for (const ViewError& d : dropped_views) rep->views.push_back(d);
  std::sort(rep->views.begin(), rep->views.end(),
            [](const ViewError& a, const ViewError& b) { return a.pair_id < b.pair_id; });
  return s;
}

// The solution's cameras (errors, intrinsics, distortion, corner coverage of the views `used`),
// rectified focal length and baseline.
void SummariseCameras(const Solved& s, const std::vector<const CalibrationView*>& used,
                      cv::Size image_size, CalibrationReport* rep) {
  rep->views_used = static_cast<int>(used.size());
  rep->stereo_rms_px = s.stereo_rms;
  const cv::Mat* K[2] = {&s.calib.M1, &s.calib.M2};
  const cv::Mat* D[2] = {&s.calib.D1, &s.calib.D2};
  for (int c = 0; c < 2; ++c) {
    CameraSummary& cs = rep->cameras[c];
    cs.rms_px = s.rms[c];
    cs.fx_px = K[c]->at<double>(0, 0);
    cs.fy_px = K[c]->at<double>(1, 1);
    cs.cx_px = K[c]->at<double>(0, 2);
    cs.cy_px = K[c]->at<double>(1, 2);
    cs.distortion.assign(D[c]->begin<double>(), D[c]->end<double>());
    CornerCoverage(used, c, image_size, &cs);
  }
  rep->rect_focal_px = s.calib.FocalPx();
  rep->baseline_mm = s.calib.BaselineM() * 1e3;
}

// How far apart the rectified rows of the corners of the views `used` are.
void MeasureEpipolarError(const StereoCalibration& calib,
                          const std::vector<const CalibrationView*>& used, CalibrationReport* rep) {
  std::vector<double> dy;
  for (const CalibrationView* v : used) {
    std::vector<double> d = RectifiedDy(calib, v->left, v->right);
    dy.insert(dy.end(), d.begin(), d.end());
  }
  EpipolarStats es = ComputeEpipolarStats(dy);
  rep->epipolar_mean_px = es.mean_px;
  rep->epipolar_p95_px = es.p95_px;
  rep->epipolar_max_px = es.max_px;
}

// The depth sigma at each of o.uncertainty_depths_m, from the disparity noise and from the
// calibration's own uncertainty (rep's rectified focal length set).
void DepthUncertaintyTable(const StereoCalibration& calib, const CalibratorOptions& o,
                           CalibrationReport* rep) {
  const double fb = rep->rect_focal_px * std::abs(calib.BaselineM());
  for (double z : o.uncertainty_depths_m) {
    DepthUncertainty u;
    u.depth_m = z;
    u.sigma_mm = fb > 0 ? z * z * o.sigma_disparity_px / fb * 1e3 : 0.0;
    u.percent = u.sigma_mm / (z * 1e3) * 100.0;
    u.calib_sigma_mm = calib.uncertainty.DepthSigmaM(z, fb) * 1e3;
    rep->uncertainty.push_back(u);
  }
}

// Warnings a person can act on: too few views, image corners no board corner reached, views
// with large errors kept, a high stereo error, rectified rows that disagree.
void AddActionableWarnings(const CalibratorOptions& o, CalibrationReport* rep) {
  if (rep->views_used < o.recommended_views) {
    rep->warnings.push_back("only " + std::to_string(rep->views_used) + " views used; " +
                            std::to_string(o.recommended_views) +
                            " or more (board at several distances and tilts) give a stabler "
                            "calibration");
  }
  static const char* kCornerNames[4] = {"top-left", "top-right", "bottom-left", "bottom-right"};
  for (int c = 0; c < 2; ++c) {
    std::string missing;
    for (int k = 0; k < 4; ++k) {
      if (!rep->cameras[c].corner_cells_hit[k]) {
        missing += (missing.empty() ? "" : ", ") + std::string(kCornerNames[k]);
      }
    }
    if (!missing.empty()) {
      rep->warnings.push_back(std::string(c == 0 ? "left" : "right") +
                              " camera: poor coverage of the image corners (no board corner in "
                              "the " +
                              missing +
                              " sixteenth of the image); lens distortion there is "
                              "extrapolated");
    }
  }
  int outliers = 0;
  for (const ViewError& e : rep->views) outliers += e.outlier && !e.dropped;
  if (outliers > 0) {
    std::string list;
    for (const ViewError& e : rep->views) {
      if (e.outlier && !e.dropped) {
        list += (list.empty() ? "" : ", ") + e.label + " " + fmt::sprintf("%.2f", e.rms_px) + " px";
      }
    }
    rep->warnings.push_back(
        std::to_string(outliers) + " view(s) with large errors (" + list + ")" +
        (o.reject_outliers ? "" : "; without --keep-outliers they are dropped"));
  }
  if (rep->stereo_rms_px > 1.0) {
    rep->warnings.push_back("stereo RMS " + fmt::sprintf("%.2f", rep->stereo_rms_px) +
                            " px is high (good calibrations are below 0.5 px): check the board "
                            "size, its flatness and that the cameras were synchronised");
  }
  if (rep->epipolar_mean_px > 0.5) {
    rep->warnings.push_back("rectified rows disagree by " +
                            fmt::sprintf("%.2f", rep->epipolar_mean_px) +
                            " px on average (should be below 0.2 px)");
  }
}

}  // namespace

Result<CalibrationOutput> CalibrateStereo(const std::vector<CalibrationView>& views,
                                          const BoardSpec& board, cv::Size image_size,
                                          const CalibratorOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = CheckCalibrationInput(views, board, image_size, o); !s) return s.error();
  CalibrationOutput out;
  CalibrationReport& rep = out.report;
  std::vector<CalibrationView> refined_views;
  if (Status s = RefineFrontoParallel(views, board, image_size, o, &refined_views,
                                      &rep.fronto_parallel_views);
      !s) {
    return s.error();
  }
  const std::vector<CalibrationView>* work = refined_views.empty() ? &views : &refined_views;
  std::vector<const CalibrationView*> used;
  for (const auto& v : *work) used.push_back(&v);
  rep.board = board;
  rep.image_size = image_size;
  rep.views_given = static_cast<int>(views.size());
  auto solved = SolveRejectingOutliers(&used, board, image_size, o, &rep);
  if (!solved) return solved.error();
  Solved& s = *solved;
  SummariseCameras(s, used, image_size, &rep);
  MeasureEpipolarError(s.calib, used, &rep);
  s.calib.uncertainty = EstimateCalibrationUncertainty(used, board, image_size, o, s.calib, &rep);
  DepthUncertaintyTable(s.calib, o, &rep);
  rep.rectification = MeasureRectificationView(s.calib);
  for (std::string& w : RigGeometryWarnings(rep.rectification)) rep.warnings.push_back(w);
  AddActionableWarnings(o, &rep);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.calibration = std::move(s.calib);
  return out;
}

void FillCalibrationMetadata(const CalibrationReport& r, StereoCalibration* c) {
  auto& m = c->metadata;
  m["calibrated_utc"] = UtcNowIso8601();
  m["board"] = r.board.Name();
  if (r.board.IsCharuco()) {
    m["marker_mm"] = fmt::sprintf("%.6g", r.board.marker_mm);
    m["aruco_dictionary"] = r.board.dictionary;
  }
  m["square_mm"] = fmt::sprintf("%.6g", r.board.square_mm);
  m["views_used"] = std::to_string(r.views_used);
  m["rms_left_px"] = fmt::sprintf("%.4f", r.cameras[0].rms_px);
  m["rms_right_px"] = fmt::sprintf("%.4f", r.cameras[1].rms_px);
  m["rms_stereo_px"] = fmt::sprintf("%.4f", r.stereo_rms_px);
  m["epipolar_mean_px"] = fmt::sprintf("%.4f", r.epipolar_mean_px);
  m["epipolar_p95_px"] = fmt::sprintf("%.4f", r.epipolar_p95_px);
  m["baseline_mm"] = fmt::sprintf("%.4f", r.baseline_mm);
  m["calibrated_by"] = "stereodist calibrate";
}

}  // namespace stereodist
