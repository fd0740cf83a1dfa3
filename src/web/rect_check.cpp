// The live rectification check, on calib/epipolar's feature matching (kept apart from
// stereo/rectifier.h: both modules name a type Rectifier).
#include <opencv2/core.hpp>

#include "stereodist/calib/epipolar.h"
#include "stereodist/web/run_monitor.h"

namespace stereodist::web {

std::vector<DyMatchLite> MatchForCheck(const StereoCalibration& calib, const cv::Mat& left,
                                       const cv::Mat& right) {
  std::vector<DyMatchLite> out;
  try {
    for (const DyMatch& m : MatchRectifiedFeatures(calib, left, right)) {
      out.push_back({m.x, m.y, m.dy});
    }
  } catch (const cv::Exception&) {
    out.clear();
  }
  return out;
}

RectificationCheck EvaluateCheck(const std::vector<DyMatchLite>& matches, int pairs) {
  RectificationCheck c;
  c.pairs = pairs;
  std::vector<DyMatch> m;
  m.reserve(matches.size());
  for (const DyMatchLite& d : matches) m.push_back({d.x, d.y, d.dy});
  const std::vector<double> dy = ConsistentDy(m);
  if (dy.empty()) return c;
  const EpipolarStats st = ComputeEpipolarStats(dy);
  c.points = st.points;
  c.mean_px = st.mean_px;
  c.median_px = st.median_px;
  c.p95_px = st.p95_px;
  // check-calib's thresholds for matched features (mean |dy|).
  c.verdict = st.mean_px <= 0.5 ? "OK" : st.mean_px <= 1.2 ? "DEGRADED" : "RECALIBRATE";
  return c;
}

}  // namespace stereodist::web
