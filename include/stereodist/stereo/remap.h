// Bilinear remapping of 8-bit grey images through fixed-point maps, bit for bit the same as
// cv::remap(INTER_LINEAR) with CV_16SC2 + CV_16UC1 maps, at about a third of its cost on the
// small regions the pipeline rectifies (cv::remap splits every call into blocks, copies the
// maps into buffers and runs a parallel loop; here each pixel reads its map entries once).
#pragma once

#include <opencv2/core.hpp>

namespace stereodist {

// dst(y, x) = src sampled at the map's point (map1: integer x y, CV_16SC2; map2: the 1/32 pixel
// fractions, y * 32 + x, CV_16UC1), as cv::remap(src, dst, map1, map2, cv::INTER_LINEAR,
// border_mode) computes it: the same weights (OpenCV's 15-bit bilinear table), the same
// rounding, and for points whose 2x2 neighbourhood leaves the image the same border rule
// (cv::BORDER_REPLICATE, or cv::BORDER_CONSTANT with 0). `dst` gets map1's size and src's type;
// a `dst` of that size and type (a region of a larger image, say) is written in place. Any
// other input (colour images, other map types or border modes) is passed to cv::remap.
void RemapBilinear(const cv::Mat& src, const cv::Mat& map1, const cv::Mat& map2, int border_mode,
                   cv::Mat* dst);

}  // namespace stereodist
