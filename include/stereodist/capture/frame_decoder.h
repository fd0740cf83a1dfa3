// Turns a driver buffer into an owned Frame: grayscale always, colour and the bytes to store
// when asked.
#pragma once

#include <cstddef>
#include <cstdint>
#include <opencv2/core.hpp>
#include <span>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/capture/frame_pool.h"
#include "stereodist/capture/v4l2_format.h"

namespace stereodist {

struct DecodeOptions {
  bool want_color = false;   // also fill Frame::color (BGR)
  bool keep_stored = false;  // fill Frame::stored: MJPEG bytes unchanged, else PNG of gray
  // px; a frame of another size fails with kUnsupported ("frame of WxH in a WxH stream"),
  // checked from the JPEG header before any pixel is decoded. 0 = any size. DecodeFrame sets
  // them from the format.
  int expected_width = 0;
  int expected_height = 0;
  // Where the frame-sized images (grey, a deferred YUYV frame's rows) get their memory: a
  // capture thread passes FramePool::Shared() so that frames reuse blocks instead of
  // allocating (frame_pool.h); null: OpenCV's allocator.
  FramePool* pool = nullptr;
};

// True if `error` (from DecodeFrame, DecodeJpegInPlace or DecodeStoredInPlace) is a frame of
// another size than expected (kUnsupported), rather than undecodable data (kCorrupt): the two
// are counted apart.
bool IsWrongSize(const Error& error);

// Copies what is needed out of `data` (which may be an mmap'd driver buffer: nothing keeps a
// pointer into it). YUYV and GREY give the Y plane; MJPEG is decoded with libjpeg-turbo
// (JpegDecoder, one per thread): any libjpeg warning (a truncated or corrupt frame) fails it.
// Fails with kCorrupt for a frame that cannot be decoded (a truncated JPEG, too few bytes) or
// has another size than the format, and kUnsupported for other formats. Sequence and
// timestamp are left for the caller. Thread-safe.
Result<Frame> DecodeFrame(const V4l2DeviceFormat& format, const uint8_t* data, size_t bytes_used,
                          const DecodeOptions& options);

// The MJPEG path in two steps, so a capture thread can copy the bytes, re-queue the buffer and
// decode afterwards: `frame.stored` holds the JPEG bytes; fills gray (and colour) with the
// calling thread's JpegDecoder. Checks expected_width/height from the header first.
Status DecodeJpegInPlace(Frame* frame, const DecodeOptions& options);

// A stored image file's bytes in `frame.stored` (replay): JPEG (by its SOI marker) as
// DecodeJpegInPlace, anything else (PNG) with DecodeImage; then the same size check.
Status DecodeStoredInPlace(Frame* frame, const DecodeOptions& options);

// --- Deferred decoding: the source keeps the bytes (Frame::deferred), the consumer decodes
// what it reads.

// As DecodeFrame, but the grey image is left undecoded in Frame::deferred: MJPEG bytes copied
// and their header checked (kCorrupt without a valid header, kUnsupported for another size
// than the format); YUYV bytes copied (kCorrupt for a short frame); GREY is copied into gray
// (nothing to defer). Colour (want_color) and stored bytes (keep_stored) as DecodeFrame.
Result<Frame> DeferFrame(const V4l2DeviceFormat& format, const uint8_t* data, size_t bytes_used,
                         const DecodeOptions& options);

// The MJPEG bytes in `frame.stored` become `frame.deferred` (moved, or copied when
// keep_stored), after the header's check (expected_width/height); colour is decoded if asked.
// A stored PNG (not a JPEG) is decoded as DecodeStoredInPlace does.
Status DeferStoredInPlace(Frame* frame, const DecodeOptions& options);

// Rows of a deferred grey image into their place in *full, made full-size CV_8UC1 if it is not
// (allocated once when reused; rows outside `rows` keep what they held). `rows`: sorted,
// disjoint, inside the image. JPEG: the calling thread's JpegDecoder, bit-identical to a full
// decode in those rows; kCorrupt for data libjpeg rejects or warns about up to the last row
// decoded (a decode failure, as a source counts it). YUYV: the Y of those rows.
Status DecodeDeferredRows(const EncodedImage& image, std::span<const cv::Range> rows,
                          cv::Mat* full);

// Decodes a deferred grey image in full into frame->gray and clears frame->deferred; nothing
// to do (OK) when the frame is not deferred. kCorrupt as DecodeDeferredRows.
Status DecodeDeferredInPlace(Frame* frame);

// Fills `frame.stored` with a PNG of `frame.gray` (fast compression), stored_ext "png".
Status EncodeStoredPng(Frame* frame);

}  // namespace stereodist
