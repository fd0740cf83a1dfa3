#include "stereodist/capture/v4l2_format.h"

#include <cmath>
#include <numeric>
#include <sstream>

namespace stereodist {

V4l2PixelFormat V4l2PixelFormat::FromString(const std::string& s) {
  char c[4] = {' ', ' ', ' ', ' '};
  for (size_t i = 0; i < s.size() && i < 4; ++i) c[i] = s[i];
  return V4l2PixelFormat{v4l2_fourcc(c[0], c[1], c[2], c[3])};
}

std::string V4l2PixelFormat::ToString() const {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    char c = static_cast<char>((fourcc >> (8 * i)) & 0x7f);
    s += (c >= 32 && c < 127) ? c : '.';
  }
  // Formats with fewer than four characters are padded with spaces ("Y16 ", "Y10 ").
  while (!s.empty() && s.back() == ' ') s.pop_back();
  if (fourcc & (1u << 31)) s += "-BE";
  return s;
}

bool V4l2PixelFormat::IsJpeg() const {
  return fourcc == V4L2_PIX_FMT_MJPEG || fourcc == V4L2_PIX_FMT_JPEG;
}

std::ostream& operator<<(std::ostream& os, const V4l2PixelFormat& f) { return os << f.ToString(); }

double FpsFromInterval(const v4l2_fract& interval) {
  if (interval.numerator == 0) return 0.0;
  return static_cast<double>(interval.denominator) / interval.numerator;
}

v4l2_fract IntervalFromFps(double fps) {
  v4l2_fract f{};
  if (fps <= 0) return f;
  // Whole rates as 1/N; others (29.97) with three decimals.
  if (std::abs(fps - std::round(fps)) < 1e-6) {
    f.numerator = 1;
    f.denominator = static_cast<uint32_t>(std::lround(fps));
  } else {
    uint32_t num = 1000;
    uint32_t den = static_cast<uint32_t>(std::lround(fps * 1000));
    uint32_t g = std::gcd(num, den);
    f.numerator = num / g;
    f.denominator = den / g;
  }
  return f;
}

V4l2DeviceFormat V4l2DeviceFormat::FromV4l2(const v4l2_pix_format& pix) {
  V4l2DeviceFormat f;
  f.pixel_format.fourcc = pix.pixelformat;
  f.width = pix.width;
  f.height = pix.height;
  f.bytes_per_line = pix.bytesperline;
  f.size_image = pix.sizeimage;
  return f;
}

std::ostream& operator<<(std::ostream& os, const V4l2DeviceFormat& f) {
  os << f.pixel_format << ' ' << f.width << 'x' << f.height;
  if (f.bytes_per_line)
    os << " (stride " << f.bytes_per_line << ", " << f.size_image << " bytes)";
  else
    os << " (up to " << f.size_image << " bytes)";
  return os;
}

std::string ToString(const V4l2DeviceFormat& f) {
  std::ostringstream os;
  os << f;
  return os.str();
}

}  // namespace stereodist
