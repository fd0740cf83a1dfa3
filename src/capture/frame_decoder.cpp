#include "stereodist/capture/frame_decoder.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace stereodist {

Status EncodeStoredPng(Frame* frame) {
  // Fast compression: recording must keep up with two cameras on one core each.
  std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, 1};
  std::vector<uint8_t> png;
  if (!cv::imencode(".png", frame->gray, png, params)) {
    return MakeError(ErrorCode::kInternal, "PNG encoding failed");
  }
  frame->stored = std::move(png);
  frame->stored_ext = "png";
  return OkStatus();
}

Status DecodeJpegInPlace(Frame* frame, const DecodeOptions& options) {
  try {
    cv::Mat bytes(1, static_cast<int>(frame->stored.size()), CV_8UC1, frame->stored.data());
    if (options.want_color) {
      frame->color = cv::imdecode(bytes, cv::IMREAD_COLOR);
      if (frame->color.empty()) return MakeError(ErrorCode::kCorrupt, "undecodable MJPEG frame");
      cv::cvtColor(frame->color, frame->gray, cv::COLOR_BGR2GRAY);
    } else {
      frame->gray = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
      if (frame->gray.empty()) return MakeError(ErrorCode::kCorrupt, "undecodable MJPEG frame");
    }
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kCorrupt, std::string("undecodable MJPEG frame: ") + e.what());
  }
  if (!options.keep_stored) {
    frame->stored.clear();
    frame->stored.shrink_to_fit();
    frame->stored_ext.clear();
  }
  return OkStatus();
}

Result<Frame> DecodeFrame(const V4l2DeviceFormat& format, const uint8_t* data, size_t bytes_used,
                          const DecodeOptions& options) {
  Frame frame;
  frame.pixel_format = format.pixel_format.ToString();
  const int w = static_cast<int>(format.width);
  const int h = static_cast<int>(format.height);
  if (format.pixel_format.IsJpeg()) {
    if (bytes_used < 4 || data[0] != 0xFF || data[1] != 0xD8) {
      return MakeError(ErrorCode::kCorrupt, "MJPEG frame without a JPEG start marker");
    }
    frame.stored.assign(data, data + bytes_used);
    frame.stored_ext = "jpg";
    if (Status s = DecodeJpegInPlace(&frame, options); !s) return s.error();
    if (frame.gray.cols != w || frame.gray.rows != h) {
      return MakeError(ErrorCode::kCorrupt, "MJPEG frame of " + std::to_string(frame.gray.cols) +
                                                "x" + std::to_string(frame.gray.rows) + " in a " +
                                                std::to_string(w) + "x" + std::to_string(h) +
                                                " stream");
    }
    return frame;
  }
  const uint32_t fourcc = format.pixel_format.fourcc;
  size_t min_stride = 0;
  if (fourcc == V4L2_PIX_FMT_YUYV) {
    min_stride = static_cast<size_t>(w) * 2;
  } else if (fourcc == V4L2_PIX_FMT_GREY) {
    min_stride = static_cast<size_t>(w);
  } else {
    return MakeError(ErrorCode::kUnsupported,
                     "pixel format " + format.pixel_format.ToString() + " is not supported");
  }
  const size_t stride = std::max<size_t>(format.bytes_per_line, min_stride);
  if (w <= 0 || h <= 0 || bytes_used < stride * (h - 1) + min_stride) {
    return MakeError(ErrorCode::kCorrupt, "short frame: " + std::to_string(bytes_used) +
                                              " bytes for " + ToString(format));
  }
  try {
    uint8_t* p = const_cast<uint8_t*>(data);  // cv::Mat wants non-const; only read here
    if (fourcc == V4L2_PIX_FMT_YUYV) {
      cv::Mat yuyv(h, w, CV_8UC2, p, stride);
      cv::extractChannel(yuyv, frame.gray, 0);
      if (options.want_color) cv::cvtColor(yuyv, frame.color, cv::COLOR_YUV2BGR_YUYV);
    } else {
      cv::Mat(h, w, CV_8UC1, p, stride).copyTo(frame.gray);
      if (options.want_color) cv::cvtColor(frame.gray, frame.color, cv::COLOR_GRAY2BGR);
    }
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kInternal, std::string("frame conversion failed: ") + e.what());
  }
  if (options.keep_stored) {
    if (Status s = EncodeStoredPng(&frame); !s) return s.error();
  }
  return frame;
}

}  // namespace stereodist
