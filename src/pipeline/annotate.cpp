#include "stereodist/pipeline/annotate.h"

#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <string_view>
#include <vector>

#include "stereodist/base/files.h"
#include "stereodist/io/image_codec.h"

namespace stereodist {

cv::Mat DrawAnnotation(const FrameResult& r) {
  cv::Mat img;
  if (r.rectified_left.empty()) return img;
  if (r.rectified_left.channels() == 1) {
    cv::cvtColor(r.rectified_left, img, cv::COLOR_GRAY2BGR);
  } else {
    img = r.rectified_left.clone();
  }
  char buf[128];
  std::snprintf(buf, sizeof(buf), "frame %llu  t=%.3f s", static_cast<unsigned long long>(r.frame),
                r.t_ns * 1e-9);
  cv::putText(img, buf, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 3,
              cv::LINE_AA);
  cv::putText(img, buf, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255),
              1, cv::LINE_AA);
  if (r.faces.empty()) {
    cv::putText(img, "no face", cv::Point(8, 44), cv::FONT_HERSHEY_SIMPLEX, 0.55,
                cv::Scalar(0, 0, 255), 2, cv::LINE_AA);
  }
  for (const FaceMeasurement& f : r.faces) {
    const cv::Scalar colour = f.detected ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 200, 255);
    const cv::Rect box(cvRound(f.box.x), cvRound(f.box.y), cvRound(f.box.width),
                       cvRound(f.box.height));
    cv::rectangle(img, box, colour, 2, cv::LINE_AA);
    cv::drawMarker(img, cv::Point(cvRound(f.detail.center_px.x), cvRound(f.detail.center_px.y)),
                   colour, cv::MARKER_CROSS, 10, 1);
    std::snprintf(buf, sizeof(buf), "#%d %.3f m +- %.1f mm", f.id, f.depth_m, 1e3 * f.sigma_m);
    const cv::Point org(box.x, std::max(14, box.y - 6));
    cv::putText(img, buf, org, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(img, buf, org, cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
  }
  return img;
}

std::string AnnotationFileName(uint64_t frame) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "frame_%06llu.png", static_cast<unsigned long long>(frame));
  return buf;
}

Status WriteAnnotation(const std::filesystem::path& dir, const FrameResult& result,
                       bool overwrite) {
  const cv::Mat img = DrawAnnotation(result);
  if (img.empty()) {
    return MakeError(ErrorCode::kInternal, "frame " + std::to_string(result.frame) +
                                               ": no rectified frame kept for annotation");
  }
  std::vector<uint8_t> png;
  if (!EncodePng(img, &png)) {
    return MakeError(ErrorCode::kInternal, "cannot encode the annotation as PNG");
  }
  return WriteFileAtomic(dir / AnnotationFileName(result.frame),
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()),
                         overwrite);
}

}  // namespace stereodist
