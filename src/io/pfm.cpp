#include "stereodist/io/pfm.h"

#include <bit>
#include <cctype>
#include <cmath>
#include <cstring>
#include <utility>

#include "stereodist/base/files.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

static_assert(std::endian::native == std::endian::little,
              "the PFM writer assumes a little-endian host");

uint32_t ByteSwap32(uint32_t v) {
  return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
}

// Reads one whitespace-delimited token starting at *pos; a PFM header is three tokens and
// exactly one whitespace byte before the data.
bool NextToken(const std::string& s, size_t* pos, std::string* tok) {
  while (*pos < s.size() && std::isspace(static_cast<unsigned char>(s[*pos]))) ++*pos;
  size_t start = *pos;
  while (*pos < s.size() && !std::isspace(static_cast<unsigned char>(s[*pos]))) ++*pos;
  *tok = s.substr(start, *pos - start);
  return !tok->empty();
}

}  // namespace

Result<std::string> EncodePfm(const cv::Mat& image) {
  if (image.empty() || (image.type() != CV_32FC1 && image.type() != CV_32FC3)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "PFM needs a non-empty CV_32FC1 or CV_32FC3 image");
  }
  const int cn = image.channels();
  std::string out = (cn == 1 ? "Pf\n" : "PF\n") + std::to_string(image.cols) + " " +
                    std::to_string(image.rows) + "\n-1.0\n";
  const size_t row_bytes = static_cast<size_t>(image.cols) * cn * sizeof(float);
  const size_t header = out.size();
  out.resize(header + row_bytes * image.rows);
  for (int y = 0; y < image.rows; ++y) {
    // PFM stores the bottom row first. OpenCV's colour order is BGR, PFM's is RGB.
    const float* src = image.ptr<float>(image.rows - 1 - y);
    char* dst = out.data() + header + row_bytes * y;
    if (cn == 1) {
      std::memcpy(dst, src, row_bytes);
    } else {
      for (int x = 0; x < image.cols; ++x) {
        const float rgb[3] = {src[3 * x + 2], src[3 * x + 1], src[3 * x]};
        std::memcpy(dst + x * 3 * sizeof(float), rgb, sizeof rgb);
      }
    }
  }
  return out;
}

Result<cv::Mat> DecodePfm(const std::string& bytes, const std::string& where) {
  size_t pos = 0;
  std::string magic, ws, hs, ss;
  if (!NextToken(bytes, &pos, &magic) || (magic != "Pf" && magic != "PF")) {
    return MakeError(ErrorCode::kCorrupt, where + ": not a PFM file (no Pf/PF header)");
  }
  if (!NextToken(bytes, &pos, &ws) || !NextToken(bytes, &pos, &hs) ||
      !NextToken(bytes, &pos, &ss)) {
    return MakeError(ErrorCode::kCorrupt, where + ": PFM header is cut short");
  }
  int w = 0, h = 0;
  double scale = 0;
  try {
    w = std::stoi(ws);
    h = std::stoi(hs);
    scale = std::stod(ss);
  } catch (const std::exception&) {
    return MakeError(ErrorCode::kCorrupt, where + ": PFM header has a bad size or scale");
  }
  if (w <= 0 || h <= 0 || w > 65536 || h > 65536 || scale == 0 || !std::isfinite(scale)) {
    return MakeError(ErrorCode::kCorrupt, where + ": PFM header has a bad size or scale");
  }
  ++pos;  // the single whitespace byte after the scale
  const int cn = magic == "Pf" ? 1 : 3;
  const size_t row_bytes = static_cast<size_t>(w) * cn * sizeof(float);
  if (bytes.size() < pos + row_bytes * h) {
    return MakeError(ErrorCode::kCorrupt, where + ": PFM data is shorter than " +
                                              std::to_string(w) + "x" + std::to_string(h));
  }
  const bool swap = scale > 0;  // positive scale: big-endian data
  cv::Mat img(h, w, cn == 1 ? CV_32FC1 : CV_32FC3);
  for (int y = 0; y < h; ++y) {
    const char* src = bytes.data() + pos + row_bytes * (h - 1 - y);
    float* dst = img.ptr<float>(y);
    for (int i = 0; i < w * cn; ++i) {
      uint32_t u;
      std::memcpy(&u, src + 4 * i, 4);
      if (swap) u = ByteSwap32(u);
      std::memcpy(&dst[i], &u, 4);
    }
    if (cn == 3) {
      for (int x = 0; x < w; ++x) std::swap(dst[3 * x], dst[3 * x + 2]);
    }
  }
  return img;
}

Result<cv::Mat> ReadPfm(const fs::path& path) {
  Result<std::string> bytes = ReadFile(path);
  if (!bytes) return bytes.error();
  return DecodePfm(*bytes, path.string());
}

Status WritePfm(const fs::path& path, const cv::Mat& image, bool overwrite) {
  Result<std::string> bytes = EncodePfm(image);
  if (!bytes) return bytes.error();
  return WriteFileAtomic(path, *bytes, overwrite);
}

}  // namespace stereodist
