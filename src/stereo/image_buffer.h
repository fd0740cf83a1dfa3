// Private to module stereo: memory for one scratch image that keeps its capacity, so that the
// per-face stages reuse it from face to face and pair to pair instead of allocating.
#pragma once

#include <opencv2/core.hpp>

namespace stereodist {

class ImageBuffer {
 public:
  // A continuous rows x cols image of `type` over the buffer's memory, grown (the only
  // allocation) when it asks for more than ever before. The header owns nothing: it is valid
  // until the next Take. OpenCV sees it as a whole image (filters apply their border, never
  // the memory around it), with the alignment cv::Mat gives its own data.
  cv::Mat Take(int rows, int cols, int type) {
    const size_t bytes = static_cast<size_t>(rows) * static_cast<size_t>(cols) * CV_ELEM_SIZE(type);
    if (bytes == 0) return cv::Mat(rows, cols, type);
    if (mem_.total() < bytes) mem_.create(1, static_cast<int>(bytes), CV_8U);
    return cv::Mat(rows, cols, type, mem_.data);
  }
  cv::Mat Take(cv::Size size, int type) { return Take(size.height, size.width, type); }

 private:
  cv::Mat mem_;
};

}  // namespace stereodist
