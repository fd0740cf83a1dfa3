#include "stereodist/pipeline/health.h"

#include <spdlog/fmt/fmt.h>

namespace stereodist {

bool DisparityHealthWatch::Observe(const FrameResult& r) {
  if (r.faces_detected == 0 && r.faces.empty()) return false;
  const char ok = r.faces.empty() ? 0 : 1;
  recent_.push_back(ok);
  measured_ += ok;
  if (static_cast<int>(recent_.size()) > window_) {
    measured_ -= recent_.front();
    recent_.pop_front();
  }
  if (warned_ || static_cast<int>(recent_.size()) < window_) return false;
  if (measured_ >= min_share_ * window_) return false;
  warned_ = true;
  return true;
}

std::string NoDisparityWarning(int pairs, int measured, double min_depth_m, double max_depth_m,
                               double min_disparity_px, double max_disparity_px) {
  return fmt::format(
      "a face was detected in {} pairs but only {} gave a valid disparity in {:.2f}..{:.2f} m "
      "({:.1f}..{:.1f} px): are the cameras swapped (left and right devices or files), is the "
      "calibration for another rig or in other units, or is everyone outside the depth range? "
      "`stereodist check-calib` tells",
      pairs, measured, min_depth_m, max_depth_m, min_disparity_px, max_disparity_px);
}

}  // namespace stereodist
