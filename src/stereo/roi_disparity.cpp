#include "stereodist/stereo/roi_disparity.h"

#include <memory>
#include <string>
#include <vector>

#include "roi_disparity_stages.h"

namespace stereodist {

RoiDisparityWorkspace::RoiDisparityWorkspace() : buffers_(std::make_unique<Buffers>()) {}
RoiDisparityWorkspace::~RoiDisparityWorkspace() = default;
RoiDisparityWorkspace::RoiDisparityWorkspace(RoiDisparityWorkspace&&) noexcept = default;
RoiDisparityWorkspace& RoiDisparityWorkspace::operator=(RoiDisparityWorkspace&&) noexcept = default;

const char* DisparityStatusName(DisparityStatus status) {
  switch (status) {
    case DisparityStatus::kOk:
      return "ok";
    case DisparityStatus::kOutsideImage:
      return "outside image";
    case DisparityStatus::kOutOfRange:
      return "out of depth range";
    case DisparityStatus::kNoMatch:
      return "no match";
    case DisparityStatus::kNoTexture:
      return "not enough texture";
  }
  return "?";
}

bool RoiDisparityOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!InnerPatchOptions::IsValid(0, error)) return false;
  if (!(center_y_frac >= 0 && center_y_frac <= 1)) return fail("center_y_frac must be in [0, 1]");
  if (window_radius_px < 1 || window_radius_px > 10)
    return fail("window_radius_px must be in [1, 10]");
  if (!(min_coarse_zncc >= -1 && min_coarse_zncc < 1))
    return fail("min_coarse_zncc must be in [-1, 1)");
  if (!(min_zncc >= -1 && min_zncc < 1)) return fail("min_zncc must be in [-1, 1)");
  if (!(min_texture_grey >= 0)) return fail("min_texture_grey must be >= 0");
  if (!(lr_tolerance_px >= 0)) return fail("lr_tolerance_px must be >= 0");
  if (!(relief_frac >= 0 && relief_frac < 1)) return fail("relief_frac must be in [0, 1)");
  if (min_relief_px < 1) return fail("min_relief_px must be >= 1");
  if (!(presmooth_sigma_px >= 0 && presmooth_sigma_px <= 5))
    return fail("presmooth_sigma_px must be in [0, 5]");
  if (refine_iterations < 0 || refine_iterations > 100)
    return fail("refine_iterations must be in [0, 100]");
  if (!(min_valid_fraction >= 0 && min_valid_fraction <= 1))
    return fail("min_valid_fraction must be in [0, 1]");
  if (!(sigma_floor_px >= 0)) return fail("sigma_floor_px must be >= 0");
  if (!(center_sigma_frac >= 0)) return fail("center_sigma_frac must be >= 0");
  return true;
}

FaceDisparity MeasureFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box,
                                   double min_disparity_px, double max_disparity_px,
                                   const RoiDisparityOptions& o, RoiDisparityWorkspace* workspace) {
  FaceDisparity out;
  FaceRegionPlan plan;
  if (!PlanFaceRegion(pair.size(), box, min_disparity_px, max_disparity_px, o, &plan, &out)) {
    return out;
  }
  std::unique_ptr<RoiDisparityWorkspace> temporary;
  if (workspace == nullptr)
    workspace = (temporary = std::make_unique<RoiDisparityWorkspace>()).get();
  RoiDisparityWorkspace::Buffers& ws = workspace->buffers();
  const LevelImage lim = roi::FetchLevelInto(pair, Side::kLeft, plan.level, plan.left_roi,
                                             o.presmooth_sigma_px, &ws.fetch[0]);
  const LevelImage rim = roi::FetchLevelInto(pair, Side::kRight, plan.level, plan.right_roi,
                                             o.presmooth_sigma_px, &ws.fetch[1]);
  double dc = 0.0;
  if (!CoarseFaceMatch(plan, lim, rim, o, &dc, &out, workspace)) return out;
  std::vector<DenseSample>& samples = ws.samples;
  int rel = 0;
  if (!DenseFaceDisparities(plan, lim, rim, dc, o, &samples, &rel, &out, workspace)) return out;
  const int nb = samples.size() >= 80 && plan.hw >= 6 ? 6 : 3;
  double dense_scale = 0.0;
  const roi::SurfaceVec c = roi::RobustSurfaceFitEigen(samples, nb, &dense_scale, &ws.inlier, ws);
  ws.coef.assign(c.data(), c.data() + c.size());
  out.spread_px = dense_scale * plan.scale;
  roi::Refine(pair, box, plan, lim, rim, samples, ws.inlier, ws.coef, nb, rel, dc, dense_scale, o,
              &out, workspace, true);
  return out;
}

}  // namespace stereodist
