#include "stereodist/io/jpeg_decoder.h"

// jpeglib.h needs size_t and FILE declared first.
#include <jerror.h>
#include <jpeglib.h>

#include <algorithm>
#include <csetjmp>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace stereodist {

const char* JpegColorSpaceName(JpegColorSpace space) {
  switch (space) {
    case JpegColorSpace::kGray:
      return "gray";
    case JpegColorSpace::kYCbCr:
      return "YCbCr";
    case JpegColorSpace::kRgb:
      return "RGB";
    case JpegColorSpace::kCmyk:
      return "CMYK";
    case JpegColorSpace::kYcck:
      return "YCCK";
    case JpegColorSpace::kUnknown:
      break;
  }
  return "unknown";
}

namespace {

// libjpeg's error manager, extended: error_exit longjmps back into the decoder (libjpeg's
// default calls exit()); emit_message counts warnings (libjpeg's default only prints the first
// one and decodes on, which is how a truncated frame became a silently wrong depth).
struct ErrorManager {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  int warnings = 0;
  int error_code = 0;               // libjpeg's msg_code of the fatal error
  char message[JMSG_LENGTH_MAX]{};  // the fatal error, or the first warning
};

void ErrorExit(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<ErrorManager*>(cinfo->err);
  err->error_code = err->pub.msg_code;
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

void EmitMessage(j_common_ptr cinfo, int msg_level) {
  if (msg_level >= 0) return;  // trace messages
  auto* err = reinterpret_cast<ErrorManager*>(cinfo->err);
  if (err->warnings == 0) (*cinfo->err->format_message)(cinfo, err->message);
  ++err->warnings;
  ++err->pub.num_warnings;
}

void OutputMessage(j_common_ptr) {}  // nothing goes to stderr behind the caller's back

JpegColorSpace ToColorSpace(J_COLOR_SPACE c) {
  switch (c) {
    case JCS_GRAYSCALE:
      return JpegColorSpace::kGray;
    case JCS_YCbCr:
      return JpegColorSpace::kYCbCr;
    case JCS_RGB:
      return JpegColorSpace::kRgb;
    case JCS_CMYK:
      return JpegColorSpace::kCmyk;
    case JCS_YCCK:
      return JpegColorSpace::kYcck;
    default:
      return JpegColorSpace::kUnknown;
  }
}

// What one decode asks of libjpeg.
struct Request {
  J_COLOR_SPACE out_space = JCS_GRAYSCALE;
  int channels = 1;
  int scale_denom = 1;
  int first_row = 0;  // in output rows
  int last_row = -1;  // exclusive; -1 = all
  int first_col = 0;
  int last_col = -1;  // exclusive; -1 = all
};

}  // namespace

struct JpegDecoder::Impl {
  jpeg_decompress_struct cinfo{};
  ErrorManager err;
  JpegDecoderOptions options;
  bool created = false;
  std::vector<uint8_t> row_buffer;  // one cropped scanline, reused
  uint64_t decodes = 0;
  uint64_t failures = 0;

  explicit Impl(const JpegDecoderOptions& o) : options(o) {
    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = ErrorExit;
    err.pub.emit_message = EmitMessage;
    err.pub.output_message = OutputMessage;
    if (setjmp(err.jump)) return;  // out of memory in jpeg_create_decompress
    jpeg_create_decompress(&cinfo);
    created = true;
  }

  ~Impl() {
    if (created) jpeg_destroy_decompress(&cinfo);
  }

  Error Failure(ErrorCode code, const std::string& message) {
    ++failures;
    return MakeError(code, message);
  }

  // The error for a longjmp out of libjpeg; resets the struct for the next frame.
  Error LibjpegFailure() {
    jpeg_abort_decompress(&cinfo);
    const ErrorCode code =
        err.error_code == JERR_CONVERSION_NOTIMPL ? ErrorCode::kUnsupported : ErrorCode::kCorrupt;
    return Failure(code, std::string("JPEG: ") + err.message);
  }

  Error WarningFailure() {
    return Failure(
        ErrorCode::kCorrupt,
        std::string("JPEG: ") + err.message +
            (err.warnings > 1 ? " (and " + std::to_string(err.warnings - 1) + " more warnings)"
                              : ""));
  }

  // Reads the header into cinfo. False after a libjpeg error (struct reset, err filled).
  bool ReadHeaderRaw(std::span<const uint8_t> jpeg) {
    err.warnings = 0;
    err.error_code = 0;
    err.message[0] = '\0';
    if (setjmp(err.jump)) {
      jpeg_abort_decompress(&cinfo);
      return false;
    }
    jpeg_mem_src(&cinfo, jpeg.data(), static_cast<unsigned long>(jpeg.size()));
    jpeg_read_header(&cinfo, TRUE);
    return true;
  }

  // Sets the output parameters and computes the output size. False after a libjpeg error.
  bool Configure(const Request& req) {
    if (setjmp(err.jump)) {
      jpeg_abort_decompress(&cinfo);
      return false;
    }
    cinfo.out_color_space = req.out_space;
    cinfo.scale_num = 1;
    cinfo.scale_denom = static_cast<unsigned int>(req.scale_denom);
    cinfo.dct_method = JDCT_ISLOW;  // what cv::imdecode uses: identical pixels to before
    cinfo.do_fancy_upsampling = TRUE;
    cinfo.buffered_image = FALSE;
    jpeg_calc_output_dimensions(&cinfo);
    return true;
  }

  // Decodes rows [req.first_row, last_row) x columns [first_col, last_col) into *out, which
  // has that size already. No object with a destructor lives between the setjmp and the
  // libjpeg calls that may longjmp. False after a libjpeg error.
  bool ReadPixels(const Request& req, int last_row, int last_col, cv::Mat* out) {
    if (setjmp(err.jump)) {
      jpeg_abort_decompress(&cinfo);
      return false;
    }
    jpeg_start_decompress(&cinfo);
    JDIMENSION xoffset = static_cast<JDIMENSION>(req.first_col);
    JDIMENSION width = static_cast<JDIMENSION>(last_col - req.first_col);
    if (width != cinfo.output_width) {
      // Rounds xoffset down and width up to iMCU columns; output_width becomes `width`.
      jpeg_crop_scanline(&cinfo, &xoffset, &width);
    }
    const size_t skip_bytes = static_cast<size_t>(req.first_col - static_cast<int>(xoffset)) *
                              static_cast<size_t>(req.channels);
    const size_t out_bytes =
        static_cast<size_t>(last_col - req.first_col) * static_cast<size_t>(req.channels);
    const bool direct =
        skip_bytes == 0 && static_cast<size_t>(cinfo.output_width) * req.channels == out_bytes;
    if (req.first_row > 0) {
      jpeg_skip_scanlines(&cinfo, static_cast<JDIMENSION>(req.first_row));
    }
    int row = 0;
    const int rows = last_row - req.first_row;
    while (row < rows) {
      JSAMPROW ptrs[16];
      int want = std::min({rows - row, 16, std::max(1, cinfo.rec_outbuf_height)});
      if (!direct) want = 1;
      for (int k = 0; k < want; ++k) {
        ptrs[k] = direct ? out->ptr<JSAMPLE>(row + k) : row_buffer.data();
      }
      const int got =
          static_cast<int>(jpeg_read_scanlines(&cinfo, ptrs, static_cast<JDIMENSION>(want)));
      if (got <= 0) {
        // Suspension cannot happen with a memory source; treat as corrupt.
        std::snprintf(err.message, sizeof(err.message), "decoder returned no rows at row %d",
                      req.first_row + row);
        err.error_code = 0;
        jpeg_abort_decompress(&cinfo);
        return false;
      }
      if (!direct) std::memcpy(out->ptr<uint8_t>(row), row_buffer.data() + skip_bytes, out_bytes);
      row += got;
    }
    if (cinfo.output_scanline < cinfo.output_height) {
      jpeg_abort_decompress(&cinfo);  // the rows below were not asked for
    } else {
      jpeg_finish_decompress(&cinfo);
    }
    return true;
  }

  // Decodes the rows of `ranges` (sorted, disjoint, checked by the caller) into the full-size
  // *out in one pass: the gaps are skipped with jpeg_skip_scanlines, rows below the last range
  // are never read. False after a libjpeg error.
  bool ReadRanges(std::span<const cv::Range> ranges, cv::Mat* out) {
    if (setjmp(err.jump)) {
      jpeg_abort_decompress(&cinfo);
      return false;
    }
    jpeg_start_decompress(&cinfo);
    for (const cv::Range& r : ranges) {
      const int at = static_cast<int>(cinfo.output_scanline);
      if (r.start > at) jpeg_skip_scanlines(&cinfo, static_cast<JDIMENSION>(r.start - at));
      while (static_cast<int>(cinfo.output_scanline) < r.end) {
        const int row = static_cast<int>(cinfo.output_scanline);
        JSAMPROW ptrs[16];
        const int want = std::min({r.end - row, 16, std::max(1, cinfo.rec_outbuf_height)});
        for (int k = 0; k < want; ++k) ptrs[k] = out->ptr<JSAMPLE>(row + k);
        const int got =
            static_cast<int>(jpeg_read_scanlines(&cinfo, ptrs, static_cast<JDIMENSION>(want)));
        if (got <= 0) {
          std::snprintf(err.message, sizeof(err.message), "decoder returned no rows at row %d",
                        row);
          err.error_code = 0;
          jpeg_abort_decompress(&cinfo);
          return false;
        }
      }
    }
    if (cinfo.output_scanline < cinfo.output_height) {
      jpeg_abort_decompress(&cinfo);
    } else {
      jpeg_finish_decompress(&cinfo);
    }
    return true;
  }

  // Reads and checks the header (size limit) and sets the output parameters. An error (the
  // struct reset) when it fails.
  Status Begin(std::span<const uint8_t> jpeg, const Request& req) {
    if (!created) return Failure(ErrorCode::kInternal, "JPEG: decoder could not be created");
    if (jpeg.empty()) return Failure(ErrorCode::kCorrupt, "JPEG: empty frame");
    if (!ReadHeaderRaw(jpeg)) return LibjpegFailure();
    if (int64_t{cinfo.image_width} * cinfo.image_height > options.max_pixels) {
      const std::string size =
          std::to_string(cinfo.image_width) + "x" + std::to_string(cinfo.image_height);
      jpeg_abort_decompress(&cinfo);
      return Failure(ErrorCode::kCorrupt, "JPEG: header says " + size + " px, more than " +
                                              std::to_string(options.max_pixels) + " pixels");
    }
    if (!Configure(req)) return LibjpegFailure();
    return OkStatus();
  }

  Status DecodeRanges(std::span<const uint8_t> jpeg, std::span<const cv::Range> ranges,
                      cv::Mat* full) {
    ++decodes;
    if (Status s = Begin(jpeg, Request{}); !s) return s;
    const int w = static_cast<int>(cinfo.output_width);
    const int h = static_cast<int>(cinfo.output_height);
    int prev_end = 0;
    for (const cv::Range& r : ranges) {
      if (r.start < prev_end || r.start >= r.end || r.end > h) {
        jpeg_abort_decompress(&cinfo);
        return Failure(ErrorCode::kInvalidArgument,
                       "JPEG: row ranges must be sorted, disjoint and inside the " +
                           std::to_string(w) + "x" + std::to_string(h) + " image (got [" +
                           std::to_string(r.start) + ", " + std::to_string(r.end) + "))");
      }
      prev_end = r.end;
    }
    try {
      full->create(h, w, CV_8UC1);
    } catch (const std::exception& e) {
      jpeg_abort_decompress(&cinfo);
      return Failure(ErrorCode::kInternal,
                     std::string("JPEG: output allocation failed: ") + e.what());
    }
    if (ranges.empty()) {
      jpeg_abort_decompress(&cinfo);
      return OkStatus();
    }
    if (!ReadRanges(ranges, full)) return LibjpegFailure();
    if (err.warnings > 0) return WarningFailure();
    return OkStatus();
  }

  Status Decode(std::span<const uint8_t> jpeg, const Request& req, cv::Mat* out) {
    ++decodes;
    if (Status s = Begin(jpeg, req); !s) return s;
    const int w = static_cast<int>(cinfo.output_width);
    const int h = static_cast<int>(cinfo.output_height);
    const int last_row = req.last_row < 0 ? h : req.last_row;
    const int last_col = req.last_col < 0 ? w : req.last_col;
    if (req.first_row < 0 || req.first_row >= last_row || last_row > h || req.first_col < 0 ||
        req.first_col >= last_col || last_col > w) {
      jpeg_abort_decompress(&cinfo);
      return Failure(
          ErrorCode::kInvalidArgument,
          "JPEG: rows [" + std::to_string(req.first_row) + ", " + std::to_string(last_row) +
              ") x columns [" + std::to_string(req.first_col) + ", " + std::to_string(last_col) +
              ") is not inside the " + std::to_string(w) + "x" + std::to_string(h) + " image");
    }
    try {
      out->create(last_row - req.first_row, last_col - req.first_col, CV_8UC(req.channels));
      const size_t row_bytes = static_cast<size_t>(w) * static_cast<size_t>(req.channels);
      if (row_buffer.size() < row_bytes) row_buffer.resize(row_bytes);
    } catch (const std::exception& e) {
      jpeg_abort_decompress(&cinfo);
      return Failure(ErrorCode::kInternal,
                     std::string("JPEG: output allocation failed: ") + e.what());
    }
    if (!ReadPixels(req, last_row, last_col, out)) return LibjpegFailure();
    if (err.warnings > 0) return WarningFailure();
    return OkStatus();
  }
};

JpegDecoder::JpegDecoder(const JpegDecoderOptions& options)
    : impl_(std::make_unique<Impl>(options)) {}
JpegDecoder::~JpegDecoder() = default;
JpegDecoder::JpegDecoder(JpegDecoder&&) noexcept = default;
JpegDecoder& JpegDecoder::operator=(JpegDecoder&&) noexcept = default;

Result<JpegHeader> JpegDecoder::ReadHeader(std::span<const uint8_t> jpeg) {
  Impl& d = *impl_;
  if (!d.created) return MakeError(ErrorCode::kInternal, "JPEG: decoder could not be created");
  if (jpeg.empty()) return MakeError(ErrorCode::kCorrupt, "JPEG: empty frame");
  if (!d.ReadHeaderRaw(jpeg)) {
    const std::string message = std::string("JPEG: ") + d.err.message;
    return MakeError(ErrorCode::kCorrupt, message);
  }
  JpegHeader h;
  h.width = static_cast<int>(d.cinfo.image_width);
  h.height = static_cast<int>(d.cinfo.image_height);
  h.components = d.cinfo.num_components;
  h.color_space = ToColorSpace(d.cinfo.jpeg_color_space);
  h.imcu_width = d.cinfo.max_h_samp_factor * DCTSIZE;
  h.imcu_height = d.cinfo.max_v_samp_factor * DCTSIZE;
  h.progressive = d.cinfo.progressive_mode != 0;
  jpeg_abort_decompress(&d.cinfo);
  return h;
}

Status JpegDecoder::DecodeGray(std::span<const uint8_t> jpeg, cv::Mat* gray) {
  return impl_->Decode(jpeg, Request{}, gray);
}

Status JpegDecoder::DecodeGrayScaled(std::span<const uint8_t> jpeg, int scale_denom,
                                     cv::Mat* gray) {
  if (scale_denom != 1 && scale_denom != 2 && scale_denom != 4 && scale_denom != 8) {
    ++impl_->decodes;
    return impl_->Failure(
        ErrorCode::kInvalidArgument,
        "JPEG: scale_denom " + std::to_string(scale_denom) + " is not 1, 2, 4 or 8");
  }
  Request r;
  r.scale_denom = scale_denom;
  return impl_->Decode(jpeg, r, gray);
}

Status JpegDecoder::DecodeGrayRows(std::span<const uint8_t> jpeg, int first_row, int last_row,
                                   cv::Mat* out, int first_col, int last_col) {
  Request r;
  r.first_row = first_row;
  r.last_row = last_row;
  r.first_col = first_col;
  r.last_col = last_col;
  if (last_row < 0) r.last_row = 0;  // an explicit range is required; 0 makes it empty
  return impl_->Decode(jpeg, r, out);
}

Status JpegDecoder::DecodeGrayRowRanges(std::span<const uint8_t> jpeg,
                                        std::span<const cv::Range> rows, cv::Mat* full) {
  return impl_->DecodeRanges(jpeg, rows, full);
}

Status JpegDecoder::DecodeColor(std::span<const uint8_t> jpeg, cv::Mat* bgr) {
  Request r;
  r.out_space = JCS_EXT_BGR;
  r.channels = 3;
  return impl_->Decode(jpeg, r, bgr);
}

int JpegDecoder::last_warnings() const { return impl_->err.warnings; }
uint64_t JpegDecoder::decodes() const { return impl_->decodes; }
uint64_t JpegDecoder::failures() const { return impl_->failures; }

}  // namespace stereodist
