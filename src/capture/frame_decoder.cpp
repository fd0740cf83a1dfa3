#include "stereodist/capture/frame_decoder.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "stereodist/capture/jpeg_decoder.h"

namespace stereodist {

namespace {

// One decoder per thread (capture threads, the replay reader, tests): its decompress struct
// and buffers are reused frame after frame.
JpegDecoder& ThreadDecoder() {
  thread_local JpegDecoder decoder;
  return decoder;
}

std::string SizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

Status CheckSize(int w, int h, const DecodeOptions& o) {
  if (o.expected_width <= 0 || o.expected_height <= 0) return OkStatus();
  if (w == o.expected_width && h == o.expected_height) return OkStatus();
  return MakeError(ErrorCode::kUnsupported, "frame of " + SizeText(w, h) + " in a " +
                                                SizeText(o.expected_width, o.expected_height) +
                                                " stream");
}

void DropStored(Frame* frame, const DecodeOptions& options) {
  if (!options.keep_stored) {
    frame->stored.clear();
    frame->stored.shrink_to_fit();
    frame->stored_ext.clear();
  }
}

bool LooksLikeJpeg(const std::vector<uint8_t>& b) {
  return b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8;
}

}  // namespace

bool IsWrongSize(const Error& error) { return error.code == ErrorCode::kUnsupported; }

Status EncodeStoredPng(Frame* frame) {
  // Fast compression: recording must keep up with two cameras on one core each.
  std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, 1};
  std::vector<uint8_t> png;
  try {
    if (!cv::imencode(".png", frame->gray, png, params)) {
      return MakeError(ErrorCode::kInternal, "PNG encoding failed");
    }
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kInternal, std::string("PNG encoding failed: ") + e.what());
  }
  frame->stored = std::move(png);
  frame->stored_ext = "png";
  return OkStatus();
}

Status DecodeJpegInPlace(Frame* frame, const DecodeOptions& options) {
  JpegDecoder& dec = ThreadDecoder();
  const std::span<const uint8_t> bytes(frame->stored);
  if (options.expected_width > 0 && options.expected_height > 0) {
    auto header = dec.ReadHeader(bytes);
    if (!header) return MakeError(ErrorCode::kCorrupt, "MJPEG frame: " + header.error().message);
    if (Status s = CheckSize(header->width, header->height, options); !s) return s;
  }
  // Gray is the Y plane (JCS_GRAYSCALE) with or without colour, so what is measured does not
  // depend on whether colour was asked for (cv::imdecode(IMREAD_GRAYSCALE) gave the same).
  if (Status s = dec.DecodeGray(bytes, &frame->gray); !s) {
    return MakeError(ErrorCode::kCorrupt, "MJPEG frame: " + s.error().message);
  }
  if (options.want_color) {
    if (Status s = dec.DecodeColor(bytes, &frame->color); !s) {
      return MakeError(ErrorCode::kCorrupt, "MJPEG frame: " + s.error().message);
    }
  }
  DropStored(frame, options);
  return OkStatus();
}

Status DecodeStoredInPlace(Frame* frame, const DecodeOptions& options) {
  if (LooksLikeJpeg(frame->stored)) return DecodeJpegInPlace(frame, options);
  try {
    frame->gray = cv::imdecode(frame->stored, cv::IMREAD_GRAYSCALE);
    if (!frame->gray.empty() && options.want_color) {
      frame->color = cv::imdecode(frame->stored, cv::IMREAD_COLOR);
    }
  } catch (const cv::Exception& e) {
    frame->gray.release();
  }
  if (frame->gray.empty() || (options.want_color && frame->color.empty())) {
    return MakeError(ErrorCode::kCorrupt, "cannot be decoded as an image");
  }
  if (Status s = CheckSize(frame->gray.cols, frame->gray.rows, options); !s) return s;
  DropStored(frame, options);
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
    DecodeOptions o = options;
    o.expected_width = w;
    o.expected_height = h;
    if (Status s = DecodeJpegInPlace(&frame, o); !s) return s.error();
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
