// The files `stereodist depthmap` writes, and readers for the tests: 16-bit depth PNG,
// colourised depth with a scale bar, PLY point cloud (the PFM disparity: io/pfm.h).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/depthmap/depthmap.h"

namespace stereodist {

// Depth in millimetres as 16-bit PNG: round(Z * 1000); 0 where invalid or beyond 65.535 m.
Result<std::string> EncodeDepthPng16(const cv::Mat& depth_m);

// A colourised depth image (turbo colour map, near red, far blue, invalid black) with a scale
// bar in metres on the right. The colour range is the 2nd..98th percentile of the valid
// depths unless near_m < far_m are given.
cv::Mat ColorizeDepth(const cv::Mat& depth_m, double near_m = 0.0, double far_m = 0.0);

// A point cloud: X Y Z metres in the rectified left camera frame and 8-bit colour.
struct PointCloud {
  std::vector<cv::Point3f> xyz_m;
  std::vector<cv::Vec3b> rgb;         // red, green, blue
  std::vector<std::string> comments;  // PLY header comments, one line each (no newline)
};

// Valid pixels of `map` as points, coloured from the rectified left image. The comments say
// the rectified geometry the points are in (image size, focal_px, cx_px, cy_px, baseline_m,
// doffs_px, R1 and P1), so a user can map points back to pixels and to the left camera.
PointCloud DepthMapToPointCloud(const DepthMap& map);

// Binary little-endian PLY 1.0: vertex x y z (float) red green blue (uchar), the cloud's
// comments in the header. MeshLab and CloudCompare read it.
std::string EncodePly(const PointCloud& cloud);
// Reads a vertex-only PLY (ascii or binary_little_endian) with float or double x y z and
// optional uchar red green blue; header comments are kept. Errors name `where`.
Result<PointCloud> DecodePly(const std::string& bytes, const std::string& where);
Result<PointCloud> ReadPly(const std::filesystem::path& path);

// The output file names for PREFIX.
struct DepthMapOutputPaths {
  std::filesystem::path disparity_pfm;  // PREFIX_disparity.pfm
  std::filesystem::path depth_png;      // PREFIX_depth.png
  std::filesystem::path color_png;      // PREFIX_color.png
  std::filesystem::path ply;            // PREFIX.ply
};
DepthMapOutputPaths OutputPathsFor(const std::string& prefix);

// Checks that none of the files to be written exists (unless `force`): kInvalidArgument
// naming the first one found.
Status CheckOutputsWritable(const DepthMapOutputPaths& paths, bool write_ply, bool force);

// Writes every output atomically (creating the folder if needed).
Status WriteDepthMapOutputs(const DepthMap& map, const DepthMapOutputPaths& paths, bool write_ply,
                            bool force);

}  // namespace stereodist
