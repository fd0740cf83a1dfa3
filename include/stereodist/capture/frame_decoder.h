// Turns a driver buffer into an owned Frame: grayscale always, colour and the bytes to store
// when asked.
#pragma once

#include <cstddef>
#include <cstdint>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/capture/v4l2_format.h"

namespace stereodist {

struct DecodeOptions {
  bool want_color = false;   // also fill Frame::color (BGR)
  bool keep_stored = false;  // fill Frame::stored: MJPEG bytes unchanged, else PNG of gray
};

// Copies what is needed out of `data` (which may be an mmap'd driver buffer: nothing keeps a
// pointer into it). YUYV and GREY give the Y plane; MJPEG is decoded with
// cv::imdecode(IMREAD_GRAYSCALE). Fails with kCorrupt for a frame that cannot be decoded (a
// truncated JPEG, too few bytes) and kUnsupported for other formats. Sequence and timestamp
// are left for the caller. Thread-safe.
Result<Frame> DecodeFrame(const V4l2DeviceFormat& format, const uint8_t* data, size_t bytes_used,
                          const DecodeOptions& options);

// The MJPEG path in two steps, so a capture thread can copy the bytes, re-queue the buffer and
// decode afterwards: `frame.stored` holds the JPEG bytes; fills gray (and colour).
Status DecodeJpegInPlace(Frame* frame, const DecodeOptions& options);

// Fills `frame.stored` with a PNG of `frame.gray` (fast compression), stored_ext "png".
Status EncodeStoredPng(Frame* frame);

}  // namespace stereodist
