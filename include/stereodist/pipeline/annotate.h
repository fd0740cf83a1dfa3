// Pictures for a person to look at: the rectified left frame with each face's box, id and
// distance drawn on it.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/pipeline/face_pipeline.h"

namespace stereodist {

// Draws `result`'s faces on its rectified left frame (FacePipeline::set_keep_rectified).
cv::Mat DrawAnnotation(const FrameResult& result);

// The file name used for a frame: frame_000012.png.
std::string AnnotationFileName(uint64_t frame);

// Writes DrawAnnotation() as DIR/frame_NNNNNN.png atomically; replaces a file only if
// `overwrite`.
Status WriteAnnotation(const std::filesystem::path& dir, const FrameResult& result, bool overwrite);

}  // namespace stereodist
