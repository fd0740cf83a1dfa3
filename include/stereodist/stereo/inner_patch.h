// The inner face region that the disparity measures and the motion match follows: the middle
// of a face box, without the hair, ears and background at its corners, worked at the pyramid
// level where it is a bounded number of pixels wide (so the cost per face is about constant).
#pragma once

#include <string>

namespace stereodist {

// Each stage that works on the inner face derives its options from this and sets the defaults.
struct InnerPatchOptions {
  double inner_width_frac = 0.0;     // width of the inner face, fraction of box width
  double inner_height_frac = 0.0;    // its height, fraction of box height
  double inner_center_y_frac = 0.0;  // its vertical centre (0 box top, 1 bottom)
  int max_inner_width_px = 0;        // px at the working scale; larger faces are downscaled

  // The level (the image downscaled by 2^level, at most `max_level`) at which the inner face
  // of a box `box_width_px` wide is at most max_inner_width_px wide.
  int Level(double box_width_px, int max_level) const;
  // The fractions in range and max_inner_width_px at least 16 (and at most `max_width_px`
  // unless that is 0); false with the field and its constraint in *error.
  bool IsValid(int max_width_px, std::string* error) const;
};

}  // namespace stereodist
