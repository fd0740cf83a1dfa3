#include "stereodist/capture/frame_decoder.h"

#include <cstring>
#include <opencv2/imgproc.hpp>

#include "stereodist/io/image_codec.h"
#include "stereodist/io/jpeg_decoder.h"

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

}  // namespace

bool IsWrongSize(const Error& error) { return error.code == ErrorCode::kUnsupported; }

Status EncodeStoredPng(Frame* frame) {
  // Fast compression: recording must keep up with two cameras on one core each.
  std::vector<uint8_t> png;
  if (Status s = EncodePng(frame->gray, &png, 1); !s) {
    return MakeError(ErrorCode::kInternal, "PNG encoding failed: " + s.error().message);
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
  if (options.pool && frame->gray.empty()) frame->gray.allocator = options.pool;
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
  auto gray = DecodeImage(frame->stored, ImageRead::kGray);
  if (!gray) return MakeError(ErrorCode::kCorrupt, "cannot be decoded as an image");
  frame->gray = std::move(*gray);
  if (options.want_color) {
    auto color = DecodeImage(frame->stored, ImageRead::kColor);
    if (!color) return MakeError(ErrorCode::kCorrupt, "cannot be decoded as an image");
    frame->color = std::move(*color);
  }
  if (Status s = CheckSize(frame->gray.cols, frame->gray.rows, options); !s) return s;
  DropStored(frame, options);
  return OkStatus();
}

Status DeferStoredInPlace(Frame* frame, const DecodeOptions& options) {
  if (!LooksLikeJpeg(frame->stored)) return DecodeStoredInPlace(frame, options);
  JpegDecoder& dec = ThreadDecoder();
  auto header = dec.ReadHeader(frame->stored);
  if (!header) return MakeError(ErrorCode::kCorrupt, "MJPEG frame: " + header.error().message);
  if (Status s = CheckSize(header->width, header->height, options); !s) return s;
  if (options.want_color) {
    if (Status s = dec.DecodeColor(frame->stored, &frame->color); !s) {
      return MakeError(ErrorCode::kCorrupt, "MJPEG frame: " + s.error().message);
    }
  }
  EncodedImage& e = frame->deferred;
  e.kind = EncodedImage::Kind::kJpeg;
  e.width = header->width;
  e.height = header->height;
  e.stride = 0;
  if (options.keep_stored) {
    e.bytes = frame->stored;
  } else {
    e.bytes = std::move(frame->stored);
    DropStored(frame, options);
  }
  frame->gray.release();
  return OkStatus();
}

Status DecodeDeferredRows(const EncodedImage& image, std::span<const cv::Range> rows,
                          cv::Mat* full) {
  switch (image.kind) {
    case EncodedImage::Kind::kJpeg: {
      if (Status s = ThreadDecoder().DecodeGrayRowRanges(image.bytes, rows, full); !s) {
        const ErrorCode code = s.error().code == ErrorCode::kInvalidArgument
                                   ? ErrorCode::kInvalidArgument
                                   : ErrorCode::kCorrupt;
        return MakeError(code, "MJPEG frame: " + s.error().message);
      }
      return OkStatus();
    }
    case EncodedImage::Kind::kYuyv: {
      const int w = image.width, h = image.height;
      if (w <= 0 || h <= 0 || image.stride < static_cast<size_t>(w) * 2 ||
          image.packed.type() != CV_8UC1 || image.packed.rows != h ||
          static_cast<size_t>(image.packed.cols) != image.stride || !image.packed.isContinuous()) {
        return MakeError(ErrorCode::kCorrupt, "short YUYV frame");
      }
      int prev_end = 0;
      for (const cv::Range& r : rows) {
        if (r.start < prev_end || r.start >= r.end || r.end > h) {
          return MakeError(ErrorCode::kInvalidArgument,
                           "YUYV: row ranges must be sorted, disjoint and inside the image");
        }
        prev_end = r.end;
      }
      full->create(h, w, CV_8UC1);
      for (const cv::Range& r : rows) {
        for (int y = r.start; y < r.end; ++y) {
          const uint8_t* src = image.packed.ptr<uint8_t>(y);
          uint8_t* dst = full->ptr<uint8_t>(y);
          for (int x = 0; x < w; ++x) dst[x] = src[2 * x];  // Y0 U Y1 V: every other byte
        }
      }
      return OkStatus();
    }
    case EncodedImage::Kind::kNone:
      break;
  }
  return MakeError(ErrorCode::kInvalidArgument, "frame has no deferred image");
}

Status DecodeDeferredInPlace(Frame* frame) {
  if (frame->deferred.empty()) return OkStatus();
  const cv::Range all(0, frame->deferred.height);
  if (Status s = DecodeDeferredRows(frame->deferred, std::span(&all, 1), &frame->gray); !s) {
    return s;
  }
  frame->deferred = EncodedImage{};
  return OkStatus();
}

Result<Frame> DeferFrame(const V4l2DeviceFormat& format, const uint8_t* data, size_t bytes_used,
                         const DecodeOptions& options) {
  const uint32_t fourcc = format.pixel_format.fourcc;
  if (format.pixel_format.IsJpeg()) {
    if (bytes_used < 4 || data[0] != 0xFF || data[1] != 0xD8) {
      return MakeError(ErrorCode::kCorrupt, "MJPEG frame without a JPEG start marker");
    }
    Frame frame;
    frame.pixel_format = format.pixel_format.ToString();
    frame.stored.assign(data, data + bytes_used);
    frame.stored_ext = "jpg";
    DecodeOptions o = options;
    o.expected_width = static_cast<int>(format.width);
    o.expected_height = static_cast<int>(format.height);
    if (Status s = DeferStoredInPlace(&frame, o); !s) return s.error();
    return frame;
  }
  if (fourcc != V4L2_PIX_FMT_YUYV || options.want_color || options.keep_stored) {
    return DecodeFrame(format, data, bytes_used, options);  // nothing to gain by deferring
  }
  const int w = static_cast<int>(format.width);
  const int h = static_cast<int>(format.height);
  const size_t min_stride = static_cast<size_t>(w) * 2;
  const size_t stride = std::max<size_t>(format.bytes_per_line, min_stride);
  if (w <= 0 || h <= 0 || bytes_used < stride * (h - 1) + min_stride) {
    return MakeError(ErrorCode::kCorrupt, "short frame: " + std::to_string(bytes_used) +
                                              " bytes for " + ToString(format));
  }
  Frame frame;
  frame.pixel_format = format.pixel_format.ToString();
  EncodedImage& e = frame.deferred;
  e.kind = EncodedImage::Kind::kYuyv;
  if (options.pool) {
    CreateFromPool(options.pool, h, static_cast<int>(stride), CV_8UC1, &e.packed);
  } else {
    e.packed.create(h, static_cast<int>(stride), CV_8UC1);
  }
  // The last row's padding need not be in the buffer.
  std::memcpy(e.packed.data, data, stride * (h - 1) + min_stride);
  e.width = w;
  e.height = h;
  e.stride = stride;
  return frame;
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
    if (options.pool) CreateFromPool(options.pool, h, w, CV_8UC1, &frame.gray);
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
