// MJPEG decoding with libjpeg-turbo's libjpeg API: every libjpeg warning (premature end of data,
// corrupt entropy data, extraneous bytes) is a decode failure, never a silently wrong image; and
// full, DCT-scaled, row-range and column-cropped grayscale decodes on one reusable decoder.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <string>

#include "stereodist/base/result.h"

namespace stereodist {

// The colour space libjpeg reads from the file's markers (JFIF/Adobe), before any conversion.
enum class JpegColorSpace { kUnknown, kGray, kYCbCr, kRgb, kCmyk, kYcck };

const char* JpegColorSpaceName(JpegColorSpace space);

// What the header says, read without decoding any pixel.
struct JpegHeader {
  int width = 0;       // px, full-size image
  int height = 0;      // px
  int components = 0;  // 1 (gray) or 3 (colour); 4 for CMYK/YCCK
  JpegColorSpace color_space = JpegColorSpace::kUnknown;
  int imcu_width = 0;   // px: the column granularity of a crop (8 for gray/4:4:4, 16 for 4:2:x)
  int imcu_height = 0;  // px: the row granularity of the decoder (8, or 16 for 4:2:0)
  bool progressive = false;
};

struct JpegDecoderOptions {
  // A header announcing more pixels than this is refused (kCorrupt) before any allocation, so
  // a corrupt or hostile frame cannot ask for gigabytes. 8192 x 8192 is LiveOptions' maximum.
  int64_t max_pixels = int64_t{8192} * 8192;
};

// A reusable libjpeg decompressor with its own error manager (error_exit longjmps back, so a
// broken frame is an Error, never an abort or a message on stderr). One decompress struct and
// the row buffers live as long as the decoder: in steady state a decode allocates nothing of
// its own when the output Mat already has the right size and type (libjpeg's per-image pool
// is the only allocation). Thread-bound: use one decoder per thread.
//
// Every Decode* call:
// - fails with kCorrupt for data libjpeg rejects (no SOI, bad markers, a header of 0 or more
//   than max_pixels pixels) and for any libjpeg warning it gave while decoding the requested
//   pixels (a truncated frame gives "Premature end of JPEG file", a flipped byte "Corrupt JPEG
//   data: ..."); the message is libjpeg's text, prefixed "JPEG: ";
// - fails with kUnsupported for a colour conversion libjpeg cannot do (CMYK to gray);
// - writes CV_8UC1 (gray) or CV_8UC3 (BGR) into *out via out->create(): if *out already has
//   the output's size and type its memory is reused and written in place (so a ROI view of a
//   larger image, `cv::Mat roi = full(rect)`, receives the pixels where they belong);
// - on failure leaves *out's contents unspecified.
class JpegDecoder {
 public:
  explicit JpegDecoder(const JpegDecoderOptions& options = {});
  ~JpegDecoder();
  JpegDecoder(JpegDecoder&&) noexcept;
  JpegDecoder& operator=(JpegDecoder&&) noexcept;
  JpegDecoder(const JpegDecoder&) = delete;
  JpegDecoder& operator=(const JpegDecoder&) = delete;

  // Reads the markers up to the first scan: size, colour space, iMCU size. kCorrupt if there is
  // no valid header.
  Result<JpegHeader> ReadHeader(std::span<const uint8_t> jpeg);

  // The whole image as 8-bit gray (JCS_GRAYSCALE: the Y plane; chroma is not decoded).
  Status DecodeGray(std::span<const uint8_t> jpeg, cv::Mat* gray);

  // The image scaled by 1/scale_denom in the DCT (libjpeg's scale_num = 1, scale_denom = 1, 2,
  // 4 or 8; kInvalidArgument otherwise): ceil(width / scale_denom) x ceil(height / scale_denom)
  // gray pixels, at a fraction of a full decode's cost. Chroma is not decoded.
  Status DecodeGrayScaled(std::span<const uint8_t> jpeg, int scale_denom, cv::Mat* gray);

  // Rows [first_row, last_row) and columns [first_col, last_col) of the full-size gray image
  // (last_col < 0 means the width), bit-identical to the same pixels of DecodeGray: rows above
  // first_row are skipped with jpeg_skip_scanlines (no IDCT), rows below last_row are never
  // read, columns outside the iMCU-aligned crop (jpeg_crop_scanline) are not decoded. *out is
  // (last_row - first_row) x (last_col - first_col). kInvalidArgument for an empty range or
  // one outside the image. Warnings count only while decoding the requested rows (damage below
  // last_row does not fail it).
  Status DecodeGrayRows(std::span<const uint8_t> jpeg, int first_row, int last_row, cv::Mat* out,
                        int first_col = 0, int last_col = -1);

  // Only the rows of `rows` (sorted, disjoint, each [start, end) inside the image) of the
  // full-size gray image, written into their place in *full (made full-size CV_8UC1 if it is
  // not; rows outside the ranges keep what they held), in one pass: bit-identical to the same
  // rows of DecodeGray; the gaps are skipped with jpeg_skip_scanlines (entropy-decoded, no
  // IDCT), rows below the last range never read. No range: nothing decoded (the header is
  // still read). kInvalidArgument for unsorted, overlapping or outside ranges. Warnings count
  // only up to the last requested row.
  Status DecodeGrayRowRanges(std::span<const uint8_t> jpeg, std::span<const cv::Range> rows,
                             cv::Mat* full);

  // The whole image as 8-bit BGR (JCS_EXT_BGR; a gray JPEG is replicated into three channels).
  Status DecodeColor(std::span<const uint8_t> jpeg, cv::Mat* bgr);

  // libjpeg warnings during the last Decode* or ReadHeader call (any > 0 made it fail).
  int last_warnings() const;
  // Decodes this decoder has done and of them the ones that failed, over its lifetime.
  uint64_t decodes() const;
  uint64_t failures() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace stereodist
