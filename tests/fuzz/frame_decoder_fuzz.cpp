// Fuzzes DecodeFrame (MJPEG, YUYV, GREY), the one decoder live capture and replay share, and
// the deferred path (DeferFrame, then DecodeDeferredInPlace) against it.
// Input: byte 0 the format (0 MJPG, 1 YUYV, 2 GREY, others: an unsupported fourcc), bytes 1-2
// and 3-4 width and height (little-endian, 1..4096), bytes 5-6 extra bytes per line, byte 7
// option bits (1 colour, 2 keep the stored bytes, 4 images from the capture's frame pool,
// 8 also decode deferred), then the frame.
#include <linux/videodev2.h>

#include <cstdint>

#include "fuzz_util.h"
#include "stereodist/capture/frame_decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  constexpr size_t kHeader = 8;
  if (size < kHeader) return 0;
  stereodist::V4l2DeviceFormat format;
  switch (data[0]) {
    case 0:
      format.pixel_format.fourcc = V4L2_PIX_FMT_MJPEG;
      break;
    case 1:
      format.pixel_format.fourcc = V4L2_PIX_FMT_YUYV;
      break;
    case 2:
      format.pixel_format.fourcc = V4L2_PIX_FMT_GREY;
      break;
    default:
      format.pixel_format.fourcc = V4L2_PIX_FMT_NV12;
      break;
  }
  format.width = 1 + (data[1] | data[2] << 8) % 4096;
  format.height = 1 + (data[3] | data[4] << 8) % 4096;
  const uint32_t bpp = data[0] == 1 ? 2 : 1;
  format.bytes_per_line = data[0] == 0 ? 0 : format.width * bpp + (data[5] | data[6] << 8);
  format.size_image = format.bytes_per_line * format.height;
  stereodist::DecodeOptions options;
  options.want_color = data[7] & 1;
  options.keep_stored = data[7] & 2;
  if (data[7] & 4) options.pool = &stereodist::FramePool::Shared();

  auto frame = stereodist::DecodeFrame(format, data + kHeader, size - kHeader, options);
  if (!frame) {
    STEREODIST_FUZZ_CHECK(!frame.error().message.empty(), "an error has a message");
    return 0;
  }
  // A decoded frame has the negotiated size, whatever the bytes said.
  const cv::Size expected(static_cast<int>(format.width), static_cast<int>(format.height));
  STEREODIST_FUZZ_CHECK(frame->gray.type() == CV_8UC1 && frame->gray.size() == expected,
                        "gray frame of the negotiated size");
  if (options.want_color) {
    STEREODIST_FUZZ_CHECK(frame->color.type() == CV_8UC3 && frame->color.size() == expected,
                          "colour frame of the negotiated size");
  }
  if (options.keep_stored) {
    STEREODIST_FUZZ_CHECK(!frame->stored.empty() && !frame->stored_ext.empty(),
                          "stored bytes kept");
  }
  if (data[7] & 8) {
    // What decodes in full decodes deferred, to the same pixels.
    auto deferred = stereodist::DeferFrame(format, data + kHeader, size - kHeader, options);
    STEREODIST_FUZZ_CHECK(deferred.has_value(), "a frame that decodes can be deferred");
    const stereodist::Status s = stereodist::DecodeDeferredInPlace(&*deferred);
    STEREODIST_FUZZ_CHECK(s.has_value(), "a deferred frame decodes as the full decode did");
    STEREODIST_FUZZ_CHECK(deferred->gray.size() == expected &&
                              cv::norm(deferred->gray, frame->gray, cv::NORM_INF) == 0,
                          "deferred decode gives the full decode's pixels");
  }
  return 0;
}
