#include "stereodist/calib/report.h"

#include <fmt/printf.h>

#include <algorithm>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "stereodist/calib/epipolar.h"
#include "stereodist/stereo/rectifier.h"

namespace stereodist {

namespace {

double Round(double v, double q) { return std::round(v / q) * q; }

}  // namespace

std::string CalibrationVerdict(const CalibrationReport& r, std::string* why) {
  std::string v, reason;
  if (r.stereo_rms_px < 0.5 && r.epipolar_mean_px < 0.2) {
    v = "good";
    reason = "stereo RMS below 0.5 px and rectified rows agree within 0.2 px";
  } else if (r.stereo_rms_px < 1.0 && r.epipolar_mean_px < 0.5) {
    v = "acceptable";
    reason = "stereo RMS below 1 px and rows within 0.5 px; more, sharper views would help";
  } else {
    v = "poor";
    reason = r.stereo_rms_px >= 1.0 ? "stereo RMS of 1 px or more"
                                    : "rectified rows disagree by 0.5 px or more";
    reason += "; recalibrate (sharp, still views; check --board and --square-mm)";
  }
  if (why) *why = reason;
  return v;
}

std::string FormatCalibrationReport(const CalibrationReport& r) {
  std::string s;
  auto add = [&](const char* format, auto... args) { s += fmt::sprintf(format, args...); };
  add("calibration: %d of %d pairs used, board %s, %.4g mm squares, %dx%d images\n", r.views_used,
      r.views_given, r.board.Name().c_str(), r.board.square_mm, r.image_size.width,
      r.image_size.height);
  s += "                        left           right\n";
  add("  RMS, camera alone     %8.3f px    %8.3f px\n", r.cameras[0].rms_px, r.cameras[1].rms_px);
  add("  focal fx              %8.2f px    %8.2f px\n", r.cameras[0].fx_px, r.cameras[1].fx_px);
  add("  focal fy              %8.2f px    %8.2f px\n", r.cameras[0].fy_px, r.cameras[1].fy_px);
  add("  principal point     (%6.1f, %5.1f)  (%6.1f, %5.1f) px\n", r.cameras[0].cx_px,
      r.cameras[0].cy_px, r.cameras[1].cx_px, r.cameras[1].cy_px);
  for (int c = 0; c < 2; ++c) {
    std::string d;
    for (double k : r.cameras[c].distortion) d += fmt::sprintf(" %.4f", k);
    add("  distortion %-5s     k1 k2 p1 p2 k3 =%s\n", c == 0 ? "left" : "right", d.c_str());
  }
  add("  image area covered    %8.0f %%     %8.0f %%   (cells of an 8x6 grid)\n",
      r.cameras[0].grid_coverage * 100, r.cameras[1].grid_coverage * 100);
  if (r.fronto_parallel_views > 0) {
    add("  corners re-located     in %d of %d camera views, fronto-parallel\n",
        r.fronto_parallel_views, 2 * r.views_given);
  }
  add("stereo RMS              %.3f px   (good: below 0.5 px)\n", r.stereo_rms_px);
  add("rectified focal length  %.2f px   (raw %.2f px)\n", r.rect_focal_px,
      r.rectification.raw_focal_px);
  add("baseline                %.2f mm\n", r.baseline_mm);
  const RectificationView& g = r.rectification;
  add("rig geometry            toe-in %.1f deg, roll %.1f deg, pitch %.1f deg, vertical offset "
      "%.1f mm\n",
      g.toe_in_deg, g.roll_deg, g.pitch_deg, g.vertical_offset_mm);
  add("view                    right camera sees %.0f %% of the left view (%.0f %% at 1 m); "
      "%.0f %% of that rectified, depth precision -%.1f %%\n",
      100 * g.shared_frac, 100 * g.shared_1m_frac, 100 * g.kept_frac, 100 * g.PrecisionCost());
  add("rectified |dy|          mean %.3f px, 95%% %.3f px, max %.3f px   (good: mean below 0.2 "
      "px)\n",
      r.epipolar_mean_px, r.epipolar_p95_px, r.epipolar_max_px);
  s += "depth uncertainty       ";
  for (size_t i = 0; i < r.uncertainty.size(); ++i) {
    const auto& u = r.uncertainty[i];
    add("%s%.2g m: +-%.1f mm (%.2f%%)", i ? ",  " : "", u.depth_m, u.sigma_mm, u.percent);
  }
  s += "   (1 sigma for 0.25 px disparity noise)\n";
  s += "from the calibration    ";
  for (size_t i = 0; i < r.uncertainty.size(); ++i) {
    const auto& u = r.uncertainty[i];
    add("%s%.2g m: +-%.1f mm", i ? ",  " : "", u.depth_m, u.calib_sigma_mm);
  }
  const CalibrationUncertainty& cu = r.calibration_uncertainty;
  add("   (1 sigma, the same for every pair; %s)\n", cu.method.c_str());
  add("  calibration sigma     focal %.2f px, baseline %.3f mm, principal points %.2f/%.2f px "
      "(left x/y), %.2f/%.2f px (right), disparity offset %.3f px, rows %.3f px\n",
      cu.focal_px, cu.baseline_m * 1e3, cu.cx_left_px, cu.cy_left_px, cu.cx_right_px,
      cu.cy_right_px, cu.disparity_offset_px, cu.rect_dy_px);
  size_t label_w = 20;
  for (const ViewError& v : r.views) label_w = std::max(label_w, v.label.size());
  add("per-view RMS (px)%*s  left   right    both\n", static_cast<int>(label_w - 13), "");
  for (const ViewError& v : r.views) {
    add("  %-*s %6.3f  %6.3f  %6.3f%s\n", static_cast<int>(label_w), v.label.c_str(), v.left_px,
        v.right_px, v.rms_px, v.dropped ? "   OUTLIER, dropped" : (v.outlier ? "   OUTLIER" : ""));
  }
  if (!r.dropped.empty()) {
    std::string list;
    for (const auto& d : r.dropped) list += (list.empty() ? "" : ", ") + d;
    add("dropped as outliers     %s\n", list.c_str());
  }
  for (const auto& w : r.warnings) add("warning: %s\n", w.c_str());
  std::string why;
  std::string verdict = CalibrationVerdict(r, &why);
  add("verdict: %s (%s)\n", verdict.c_str(), why.c_str());
  add("calibration took %.1f s\n", r.seconds);
  return s;
}

nlohmann::json CalibrationReportToJson(const CalibrationReport& r) {
  using nlohmann::json;
  json cams = json::array();
  for (int c = 0; c < 2; ++c) {
    const CameraSummary& cs = r.cameras[c];
    cams.push_back({{"camera", c == 0 ? "left" : "right"},
                    {"rms_px", cs.rms_px},
                    {"fx_px", cs.fx_px},
                    {"fy_px", cs.fy_px},
                    {"cx_px", cs.cx_px},
                    {"cy_px", cs.cy_px},
                    {"distortion", cs.distortion},
                    {"image_corners_covered",
                     {{"top_left", cs.corner_cells_hit[0]},
                      {"top_right", cs.corner_cells_hit[1]},
                      {"bottom_left", cs.corner_cells_hit[2]},
                      {"bottom_right", cs.corner_cells_hit[3]}}},
                    {"grid_coverage", cs.grid_coverage}});
  }
  json views = json::array();
  for (const ViewError& v : r.views) {
    views.push_back({{"pair_id", v.pair_id},
                     {"label", v.label},
                     {"left_px", v.left_px},
                     {"right_px", v.right_px},
                     {"rms_px", v.rms_px},
                     {"outlier", v.outlier},
                     {"dropped", v.dropped}});
  }
  json unc = json::array();
  for (const auto& u : r.uncertainty) {
    unc.push_back({{"depth_m", u.depth_m},
                   {"sigma_mm", u.sigma_mm},
                   {"percent", u.percent},
                   {"calib_sigma_mm", u.calib_sigma_mm}});
  }
  const CalibrationUncertainty& cu = r.calibration_uncertainty;
  const json calib_sigma = {{"source", cu.SourceName()},
                            {"method", cu.method},
                            {"focal_px", cu.focal_px},
                            {"baseline_mm", cu.baseline_m * 1e3},
                            {"cx_left_px", cu.cx_left_px},
                            {"cy_left_px", cu.cy_left_px},
                            {"cx_right_px", cu.cx_right_px},
                            {"cy_right_px", cu.cy_right_px},
                            {"depth_scale", cu.depth_scale},
                            {"disparity_offset_px", cu.disparity_offset_px},
                            {"scale_offset_corr", cu.scale_offset_corr},
                            {"rect_dy_px", cu.rect_dy_px}};
  std::string why;
  std::string verdict = CalibrationVerdict(r, &why);
  return {{"board", r.board.Name()},
          {"square_mm", r.board.square_mm},
          {"image_width", r.image_size.width},
          {"image_height", r.image_size.height},
          {"views_given", r.views_given},
          {"views_used", r.views_used},
          {"cameras", cams},
          {"stereo_rms_px", r.stereo_rms_px},
          {"rect_focal_px", r.rect_focal_px},
          {"baseline_mm", r.baseline_mm},
          {"epipolar_dy_px",
           {{"mean", r.epipolar_mean_px}, {"p95", r.epipolar_p95_px}, {"max", r.epipolar_max_px}}},
          {"depth_uncertainty", unc},
          {"sigma_disparity_px", 0.25},
          {"calibration_sigma", calib_sigma},
          {"views", views},
          {"dropped", r.dropped},
          {"warnings", r.warnings},
          {"verdict", verdict},
          {"verdict_reason", why},
          {"fronto_parallel_views", r.fronto_parallel_views},
          {"seconds", Round(r.seconds, 0.001)},
          {"rig_geometry",
           {{"toe_in_deg", Round(r.rectification.toe_in_deg, 0.01)},
            {"roll_deg", Round(r.rectification.roll_deg, 0.01)},
            {"pitch_deg", Round(r.rectification.pitch_deg, 0.01)},
            {"vertical_offset_mm", Round(r.rectification.vertical_offset_mm, 0.01)},
            {"raw_focal_px", Round(r.rectification.raw_focal_px, 0.01)},
            {"shared_view_frac", Round(r.rectification.shared_frac, 0.001)},
            {"shared_view_1m_frac", Round(r.rectification.shared_1m_frac, 0.001)},
            {"kept_view_frac", Round(r.rectification.kept_frac, 0.001)},
            {"precision_cost_frac", Round(r.rectification.PrecisionCost(), 0.0001)}}}};
}

cv::Mat RenderCalibrationPicture(const StereoCalibration& calib,
                                 const std::vector<CalibrationView>& views, const BoardSpec& board,
                                 const cv::Mat& left, const cv::Mat& right) {
  const cv::Size sz = calib.image_size;
  cv::Mat canvas(sz.height * 2, sz.width * 2, CV_8UC3, cv::Scalar(32, 32, 32));
  const cv::Mat* raw[2] = {&left, &right};
  // Top: where each camera has corners. The image is dimmed behind, the views drawn in
  // changing colours.
  for (int c = 0; c < 2; ++c) {
    cv::Mat area = canvas(cv::Rect(c * sz.width, 0, sz.width, sz.height));
    if (!raw[c]->empty() && raw[c]->size() == sz) {
      cv::Mat bgr;
      cv::cvtColor(*raw[c], bgr, cv::COLOR_GRAY2BGR);
      bgr.convertTo(area, -1, 0.35, 0);
    }
    for (size_t i = 0; i < views.size(); ++i) {
      const auto& pts = c == 0 ? views[i].left : views[i].right;
      cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(static_cast<int>(i * 37 % 180), 200, 255)), bgr;
      cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
      cv::Vec3b col = bgr.at<cv::Vec3b>(0, 0);
      cv::Scalar color(col[0], col[1], col[2]);
      std::vector<cv::Point> outline;
      if (views[i].ids.empty()) {
        for (int idx :
             {0, board.cols - 1, board.CornerCount() - 1, board.CornerCount() - board.cols}) {
          outline.emplace_back(cvRound(pts[idx].x), cvRound(pts[idx].y));
        }
      } else {
        // Part of a board: the hull of the corners both cameras saw.
        std::vector<cv::Point> all;
        for (const auto& p : pts) all.emplace_back(cvRound(p.x), cvRound(p.y));
        cv::convexHull(all, outline);
      }
      cv::polylines(area, outline, true, color, 1, cv::LINE_AA);
      for (const auto& p : pts) cv::circle(area, p, 2, color, -1, cv::LINE_AA);
    }
    cv::putText(area,
                std::string(c == 0 ? "left" : "right") + ": corners of " +
                    std::to_string(views.size()) + " views",
                {10, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  // Bottom: the first pair rectified, rows that must line up.
  if (!left.empty() && !right.empty() && left.size() == sz && right.size() == sz) {
    RectifierOptions ro;
    ro.check_geometry = false;  // the report shows whatever the calibration does
    ro.border_mode = cv::BORDER_CONSTANT;
    Result<Rectifier> rect = Rectifier::Create(calib, ro);
    cv::Mat lr = cv::Mat::zeros(sz, left.type()), rr = cv::Mat::zeros(sz, right.type());
    if (rect) rect->RectifyPair(left, right, &lr, &rr);
    cv::Mat both;
    cv::hconcat(lr, rr, both);
    cv::Mat area = canvas(cv::Rect(0, sz.height, sz.width * 2, sz.height));
    cv::cvtColor(both, area, cv::COLOR_GRAY2BGR);
    for (int y = 12; y < sz.height; y += 24) {
      cv::line(area, {0, y}, {sz.width * 2 - 1, y}, cv::Scalar(0, 220, 0), 1);
    }
    cv::line(area, {sz.width, 0}, {sz.width, sz.height - 1}, cv::Scalar(0, 0, 255), 1);
    cv::putText(area, "first pair, rectified: features must sit on the same rows", {10, 24},
                cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 255, 255), 1, cv::LINE_AA);
  }
  return canvas;
}

}  // namespace stereodist
