#include "stereodist/io/image_codec.h"

#include <png.h>

#include <csetjmp>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

// jpeglib.h needs size_t and FILE declared first.
#include <jpeglib.h>

#include "stereodist/base/files.h"
#include "stereodist/io/jpeg_decoder.h"

namespace stereodist {

namespace {

constexpr uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};

bool IsPng(std::span<const uint8_t> b) {
  return b.size() >= 8 && std::memcmp(b.data(), kPngSignature, 8) == 0;
}

// libpng reports through these: an error longjmps back to the setjmp in the caller, with the
// message kept; warnings (an ancillary chunk it did not like) are not failures, as in OpenCV.
struct PngErrors {
  std::string message;
};

void PngError(png_structp png, png_const_charp message) {
  auto* e = static_cast<PngErrors*>(png_get_error_ptr(png));
  if (e != nullptr) e->message = message;
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}

struct PngSource {
  std::span<const uint8_t> bytes;
  size_t offset = 0;
};

void PngRead(png_structp png, png_bytep out, png_size_t n) {
  auto* s = static_cast<PngSource*>(png_get_io_ptr(png));
  if (n > s->bytes.size() - s->offset) png_error(png, "premature end of PNG data");
  std::memcpy(out, s->bytes.data() + s->offset, n);
  s->offset += n;
}

void PngWrite(png_structp png, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::vector<uint8_t>*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + n);
}

void PngFlush(png_structp) {}

// OpenCV 4.6's PngDecoder (grfmt_png.cpp), step for step, so that the pixels are imread's.
Result<cv::Mat> DecodePng(std::span<const uint8_t> bytes, ImageRead mode) {
  PngErrors errors;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &errors, PngError, PngWarning);
  if (png == nullptr) return MakeError(ErrorCode::kInternal, "PNG: out of memory");
  png_infop info = png_create_info_struct(png);
  PngSource source{bytes, 0};
  cv::Mat image;
  std::vector<png_bytep> rows;
  // Everything setjmp must not lose is declared above it; the longjmp target frees libpng's.
  if (info == nullptr || setjmp(png_jmpbuf(png)) != 0) {
    png_destroy_read_struct(&png, info != nullptr ? &info : nullptr, nullptr);
    return MakeError(ErrorCode::kCorrupt,
                     "PNG: " + (errors.message.empty() ? std::string("corrupt") : errors.message));
  }
  png_set_read_fn(png, &source, PngRead);
  png_read_info(png, info);
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
  png_get_IHDR(png, info, &width, &height, &bit_depth, &color_type, nullptr, nullptr, nullptr);
  if (width == 0 || height == 0 || uint64_t{width} * height > uint64_t{1} << 28) {
    png_error(png, "image size out of range");
  }
  // The type as stored (OpenCV's readHeader), then what was asked for.
  int channels = 1;
  if (color_type == PNG_COLOR_TYPE_RGB || color_type == PNG_COLOR_TYPE_PALETTE) {
    int num_trans = 0;
    png_bytep trans = nullptr;
    png_color_16p trans_values = nullptr;
    png_get_tRNS(png, info, &trans, &num_trans, &trans_values);
    channels = num_trans > 0 ? 4 : 3;
  } else if (color_type == PNG_COLOR_TYPE_GRAY_ALPHA || color_type == PNG_COLOR_TYPE_RGB_ALPHA) {
    channels = 4;
  }
  int depth = bit_depth == 16 ? CV_16U : CV_8U;
  if (mode == ImageRead::kGray) {
    channels = 1;
    depth = CV_8U;
  } else if (mode == ImageRead::kColor) {
    channels = 3;
    depth = CV_8U;
  }
  if (depth == CV_8U && bit_depth == 16) {
    png_set_strip_16(png);
  } else if (bit_depth == 16) {
    png_set_swap(png);  // PNG is big-endian; this machine is not
  }
  if (channels < 4) {
    png_set_strip_alpha(png);
  } else {
    png_set_tRNS_to_alpha(png);
  }
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((color_type & PNG_COLOR_MASK_COLOR) == 0 && bit_depth < 8) {
    png_set_expand_gray_1_2_4_to_8(png);
  }
  if ((color_type & PNG_COLOR_MASK_COLOR) != 0 && channels > 1) {
    png_set_bgr(png);
  } else if (channels > 1) {
    png_set_gray_to_rgb(png);
  } else {
    png_set_rgb_to_gray(png, 1, 0.299, 0.587);
  }
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != width * channels * (depth == CV_16U ? 2 : 1)) {
    png_error(png, "unexpected row layout");
  }
  image.create(static_cast<int>(height), static_cast<int>(width), CV_MAKETYPE(depth, channels));
  rows.resize(height);
  for (png_uint_32 y = 0; y < height; ++y) rows[y] = image.ptr<png_byte>(static_cast<int>(y));
  png_read_image(png, rows.data());
  png_read_end(png, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return image;
}

Result<cv::Mat> DecodeJpeg(std::span<const uint8_t> bytes, ImageRead mode) {
  JpegDecoder decoder;
  cv::Mat image;
  bool gray = mode == ImageRead::kGray;
  if (mode == ImageRead::kUnchanged) {
    auto header = decoder.ReadHeader(bytes);
    if (!header) return header.error();
    gray = header->components == 1;
  }
  Status s = gray ? decoder.DecodeGray(bytes, &image) : decoder.DecodeColor(bytes, &image);
  if (!s) return s.error();
  return image;
}

// libjpeg's compressor reports errors through this: longjmp back, message kept.
struct JpegErrors {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX]{};
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegErrors*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

}  // namespace

bool LooksLikeJpeg(std::span<const uint8_t> b) {
  return b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8;
}

Result<cv::Mat> DecodeImage(std::span<const uint8_t> bytes, ImageRead mode) {
  if (IsPng(bytes)) return DecodePng(bytes, mode);
  if (LooksLikeJpeg(bytes)) return DecodeJpeg(bytes, mode);
  return MakeError(ErrorCode::kCorrupt, "neither PNG nor JPEG (the image formats read)");
}

Result<cv::Mat> ReadImage(const std::filesystem::path& path, ImageRead mode) {
  auto bytes = ReadFileBytes(path);
  if (!bytes) return bytes.error();
  auto image = DecodeImage(*bytes, mode);
  if (!image) {
    return MakeError(image.error().code,
                     path.string() + ": cannot be read as an image: " + image.error().message);
  }
  return image;
}

Status EncodePng(const cv::Mat& image, std::vector<uint8_t>* out, int compression) {
  const int channels = image.channels();
  if (image.empty() || (image.depth() != CV_8U && image.depth() != CV_16U) ||
      (channels != 1 && channels != 3 && channels != 4)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "PNG: only 8- or 16-bit images with 1, 3 or 4 channels are written");
  }
  if (compression < 0 || compression > 9) {
    return MakeError(ErrorCode::kInvalidArgument, "PNG: compression must be in [0, 9]");
  }
  PngErrors errors;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &errors, PngError, PngWarning);
  if (png == nullptr) return MakeError(ErrorCode::kInternal, "PNG: out of memory");
  png_infop info = png_create_info_struct(png);
  std::vector<png_bytep> rows(static_cast<size_t>(image.rows));
  out->clear();
  if (info == nullptr || setjmp(png_jmpbuf(png)) != 0) {
    png_destroy_write_struct(&png, info != nullptr ? &info : nullptr);
    return MakeError(ErrorCode::kInternal, "PNG: " + errors.message);
  }
  png_set_write_fn(png, out, PngWrite, PngFlush);
  // As OpenCV's PngEncoder: the Sub filter at the fast level, run-length zlib strategy.
  if (compression <= 1) png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_set_compression_level(png, compression);
  png_set_compression_strategy(png, 3 /* Z_RLE */);
  const int color_type = channels == 1   ? PNG_COLOR_TYPE_GRAY
                         : channels == 3 ? PNG_COLOR_TYPE_RGB
                                         : PNG_COLOR_TYPE_RGBA;
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.cols),
               static_cast<png_uint_32>(image.rows), image.depth() == CV_8U ? 8 : 16, color_type,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_bgr(png);
  if (image.depth() == CV_16U) png_set_swap(png);
  for (int y = 0; y < image.rows; ++y) {
    rows[static_cast<size_t>(y)] = const_cast<png_bytep>(image.ptr<png_byte>(y));
  }
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return OkStatus();
}

Status EncodeJpeg(const cv::Mat& image, int quality, std::vector<uint8_t>* out) {
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "JPEG: only 8-bit gray or BGR images are written");
  }
  if (quality < 1 || quality > 100) {
    return MakeError(ErrorCode::kInvalidArgument, "JPEG: quality must be in [1, 100]");
  }
  jpeg_compress_struct cinfo{};
  JpegErrors errors;
  cinfo.err = jpeg_std_error(&errors.pub);
  errors.pub.error_exit = JpegErrorExit;
  unsigned char* buffer = nullptr;
  unsigned long size = 0;  // NOLINT(runtime/int): libjpeg's type
  if (setjmp(errors.jump) != 0) {
    jpeg_destroy_compress(&cinfo);
    std::free(buffer);
    return MakeError(ErrorCode::kInternal, std::string("JPEG: ") + errors.message);
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, &buffer, &size);
  cinfo.image_width = static_cast<JDIMENSION>(image.cols);
  cinfo.image_height = static_cast<JDIMENSION>(image.rows);
  cinfo.input_components = image.channels();
  cinfo.in_color_space = image.channels() == 1 ? JCS_GRAYSCALE : JCS_EXT_BGR;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, quality, TRUE);
  jpeg_start_compress(&cinfo, TRUE);
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(image.ptr<uint8_t>(static_cast<int>(cinfo.next_scanline)));
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  out->assign(buffer, buffer + size);
  jpeg_destroy_compress(&cinfo);
  std::free(buffer);
  return OkStatus();
}

}  // namespace stereodist
