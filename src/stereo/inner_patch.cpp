#include "stereodist/stereo/inner_patch.h"

namespace stereodist {

int InnerPatchOptions::Level(double box_width_px, int max_level) const {
  const double iw = box_width_px * inner_width_frac;
  int level = 0;
  while (iw / (1 << level) > max_inner_width_px && level < max_level) ++level;
  return level;
}

bool InnerPatchOptions::IsValid(int max_width_px, std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(inner_width_frac > 0 && inner_width_frac <= 1))
    return fail("inner_width_frac must be in (0, 1]");
  if (!(inner_height_frac > 0 && inner_height_frac <= 1))
    return fail("inner_height_frac must be in (0, 1]");
  if (!(inner_center_y_frac >= 0 && inner_center_y_frac <= 1))
    return fail("inner_center_y_frac must be in [0, 1]");
  if (max_width_px > 0) {
    if (max_inner_width_px < 16 || max_inner_width_px > max_width_px) {
      return fail(
          ("max_inner_width_px must be in [16, " + std::to_string(max_width_px) + "]").c_str());
    }
  } else if (max_inner_width_px < 16) {
    return fail("max_inner_width_px must be >= 16");
  }
  return true;
}

}  // namespace stereodist
