#include "stereodist/depthmap/outputs.h"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "stereodist/base/files.h"
#include "stereodist/io/image_codec.h"
#include "stereodist/io/pfm.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

static_assert(std::endian::native == std::endian::little,
              "the PLY writer assumes a little-endian host");

Result<std::string> PngBytes(const cv::Mat& img, const char* what) {
  std::vector<uint8_t> bytes;
  if (Status s = EncodePng(img, &bytes, 3); !s) {
    return MakeError(ErrorCode::kInternal,
                     std::string("PNG encoding failed: ") + what + ": " + s.error().message);
  }
  return std::string(bytes.begin(), bytes.end());
}

// 1, 2, 2.5 or 5 times a power of ten, about range/target.
double NiceStep(double range, int target) {
  double raw = range / target;
  double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 2.5, 5.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10.0 * p;
}

}  // namespace

Result<std::string> EncodeDepthPng16(const cv::Mat& depth_m) {
  if (depth_m.type() != CV_32FC1) {
    return MakeError(ErrorCode::kInvalidArgument, "depth PNG needs a CV_32FC1 depth image");
  }
  cv::Mat mm(depth_m.size(), CV_16UC1);
  for (int y = 0; y < depth_m.rows; ++y) {
    const float* z = depth_m.ptr<float>(y);
    uint16_t* o = mm.ptr<uint16_t>(y);
    for (int x = 0; x < depth_m.cols; ++x) {
      const double v = std::round(static_cast<double>(z[x]) * 1000.0);
      o[x] = std::isfinite(z[x]) && z[x] > 0 && v >= 1 && v <= 65535 ? static_cast<uint16_t>(v) : 0;
    }
  }
  return PngBytes(mm, "depth");
}

cv::Mat ColorizeDepth(const cv::Mat& depth_m, double near_m, double far_m) {
  CV_Assert(depth_m.type() == CV_32FC1);
  if (!(near_m > 0 && far_m > near_m)) {
    std::vector<float> valid;
    valid.reserve(depth_m.total());
    for (int y = 0; y < depth_m.rows; ++y) {
      const float* z = depth_m.ptr<float>(y);
      for (int x = 0; x < depth_m.cols; ++x) {
        if (std::isfinite(z[x]) && z[x] > 0) valid.push_back(z[x]);
      }
    }
    if (valid.empty()) {
      near_m = 0.5;
      far_m = 5.0;
    } else {
      auto at = [&valid](double q) {
        size_t k = static_cast<size_t>(q * (valid.size() - 1));
        std::nth_element(valid.begin(), valid.begin() + k, valid.end());
        return static_cast<double>(valid[k]);
      };
      near_m = at(0.02);
      far_m = at(0.98);
      if (!(far_m > near_m * 1.01)) {
        near_m *= 0.9;
        far_m = near_m / 0.9 * 1.1;
      }
    }
  }

  // Near is 255 (red in turbo), far is 0 (blue).
  cv::Mat index(depth_m.size(), CV_8UC1), invalid(depth_m.size(), CV_8UC1);
  for (int y = 0; y < depth_m.rows; ++y) {
    const float* z = depth_m.ptr<float>(y);
    uint8_t* o = index.ptr<uint8_t>(y);
    uint8_t* m = invalid.ptr<uint8_t>(y);
    for (int x = 0; x < depth_m.cols; ++x) {
      const bool ok = std::isfinite(z[x]) && z[x] > 0;
      m[x] = ok ? 0 : 255;
      double t = ok ? (far_m - z[x]) / (far_m - near_m) : 0.0;
      o[x] = static_cast<uint8_t>(std::lround(255.0 * std::clamp(t, 0.0, 1.0)));
    }
  }
  cv::Mat colored;
  cv::applyColorMap(index, colored, cv::COLORMAP_TURBO);
  colored.setTo(cv::Scalar(0, 0, 0), invalid);

  // Scale bar on a white strip to the right: the colour ramp with ticks in metres.
  const int h = depth_m.rows;
  const double font = std::clamp(h / 900.0, 0.35, 1.2);
  const int thick = font > 0.8 ? 2 : 1;
  const int bar_w = std::max(14, h / 40);
  int baseline = 0;
  const int title_w =
      cv::getTextSize("depth (m)", cv::FONT_HERSHEY_SIMPLEX, font, thick, &baseline).width;
  const int label_w =
      cv::getTextSize("000.00", cv::FONT_HERSHEY_SIMPLEX, font, thick, &baseline).width;
  const int strip = std::max(title_w + 16, 10 + bar_w + 9 + label_w + 8);
  cv::Mat out(h, depth_m.cols + strip, CV_8UC3, cv::Scalar(255, 255, 255));
  colored.copyTo(out(cv::Rect(0, 0, depth_m.cols, h)));
  const int top = std::max(30, static_cast<int>(h * 0.08)), bottom = h - std::max(12, h / 30);
  const int bar_x = depth_m.cols + 10;
  if (bottom - top > 20) {
    cv::Mat ramp(bottom - top, 1, CV_8UC1);
    for (int i = 0; i < ramp.rows; ++i) {
      // Top of the bar is near: the same direction as the labels (increasing downwards).
      ramp.at<uint8_t>(i) =
          static_cast<uint8_t>(std::lround(255.0 * (1.0 - i / (ramp.rows - 1.0))));
    }
    cv::Mat ramp_color;
    cv::applyColorMap(ramp, ramp_color, cv::COLORMAP_TURBO);
    cv::resize(ramp_color, ramp_color, cv::Size(bar_w, ramp.rows), 0, 0, cv::INTER_NEAREST);
    ramp_color.copyTo(out(cv::Rect(bar_x, top, bar_w, ramp.rows)));
    cv::rectangle(out, cv::Rect(bar_x - 1, top - 1, bar_w + 2, ramp.rows + 2), cv::Scalar(0, 0, 0));
    cv::putText(out, "depth (m)", cv::Point(depth_m.cols + 6, top - std::max(8, top / 4)),
                cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), thick, cv::LINE_AA);
    const double step = NiceStep(far_m - near_m, 6);
    for (double v = std::ceil(near_m / step) * step; v <= far_m + 1e-9; v += step) {
      int y =
          top + static_cast<int>(std::lround((v - near_m) / (far_m - near_m) * (ramp.rows - 1)));
      cv::line(out, cv::Point(bar_x + bar_w, y), cv::Point(bar_x + bar_w + 6, y),
               cv::Scalar(0, 0, 0), 1);
      char label[32];
      int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
      if (std::abs(step * std::pow(10.0, decimals) - std::round(step * std::pow(10.0, decimals))) >
          1e-6) {
        ++decimals;
      }
      std::snprintf(label, sizeof label, "%.*f", decimals, v);
      cv::putText(out, label, cv::Point(bar_x + bar_w + 9, y + static_cast<int>(5 * font / 0.45)),
                  cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), thick, cv::LINE_AA);
    }
  }
  return out;
}

namespace {

// "name a b c ..." with the matrix's values row by row, full double precision.
std::string MatrixComment(const char* name, const cv::Mat& m) {
  std::string out = name;
  if (m.empty()) return out + " (none)";
  cv::Mat d;
  m.convertTo(d, CV_64F);
  char v[32];
  for (int r = 0; r < d.rows; ++r) {
    for (int col = 0; col < d.cols; ++col) {
      std::snprintf(v, sizeof v, " %.17g", d.at<double>(r, col));
      out += v;
    }
  }
  return out;
}

}  // namespace

PointCloud DepthMapToPointCloud(const DepthMap& map) {
  PointCloud c;
  char line[320];
  std::snprintf(line, sizeof line,
                "stereodist geometry: rectified left image %dx%d, focal_px %.17g, cx_px %.17g, "
                "cy_px %.17g, baseline_m %.17g, doffs_px %.17g",
                map.depth_m.cols, map.depth_m.rows, map.focal_px, map.cx_px, map.cy_px,
                map.baseline_m, map.doffs_px);
  c.comments.push_back(line);
  c.comments.push_back(
      "stereodist geometry: pixel (u, v) with depth Z is X = (u - cx_px) Z / focal_px, "
      "Y = (v - cy_px) Z / focal_px; Z = focal_px baseline_m / (disparity - doffs_px)");
  c.comments.push_back(
      "stereodist geometry: " +
      MatrixComment("R1 (left camera to rectified, row-major; camera = R1^T rectified)",
                    map.rectification.R1));
  c.comments.push_back(
      "stereodist geometry: " +
      MatrixComment("P1 (rectified projection, 3x4 row-major)", map.rectification.P1));
  for (int y = 0; y < map.depth_m.rows; ++y) {
    const float* z = map.depth_m.ptr<float>(y);
    for (int x = 0; x < map.depth_m.cols; ++x) {
      if (!std::isfinite(z[x])) continue;
      c.xyz_m.push_back(map.PointAt(x, y));
      cv::Vec3b bgr = map.left_rect.at<cv::Vec3b>(y, x);
      c.rgb.emplace_back(bgr[2], bgr[1], bgr[0]);
    }
  }
  return c;
}

std::string EncodePly(const PointCloud& cloud) {
  std::string out =
      "ply\n"
      "format binary_little_endian 1.0\n"
      "comment stereodist depthmap: metres, rectified left camera frame "
      "(X right, Y down, Z forward)\n";
  for (const std::string& comment : cloud.comments) {
    // One header line each: a newline inside would end the comment and corrupt the header.
    std::string one = comment;
    std::replace(one.begin(), one.end(), '\n', ' ');
    std::replace(one.begin(), one.end(), '\r', ' ');
    out += "comment " + one + "\n";
  }
  out += "element vertex " + std::to_string(cloud.xyz_m.size()) +
         "\n"
         "property float x\n"
         "property float y\n"
         "property float z\n"
         "property uchar red\n"
         "property uchar green\n"
         "property uchar blue\n"
         "end_header\n";
  const size_t header = out.size();
  constexpr size_t kVertexBytes = 3 * sizeof(float) + 3;
  out.resize(header + kVertexBytes * cloud.xyz_m.size());
  char* p = out.data() + header;
  for (size_t i = 0; i < cloud.xyz_m.size(); ++i) {
    const float xyz[3] = {cloud.xyz_m[i].x, cloud.xyz_m[i].y, cloud.xyz_m[i].z};
    std::memcpy(p, xyz, sizeof xyz);
    const cv::Vec3b rgb = i < cloud.rgb.size() ? cloud.rgb[i] : cv::Vec3b(255, 255, 255);
    p[12] = static_cast<char>(rgb[0]);
    p[13] = static_cast<char>(rgb[1]);
    p[14] = static_cast<char>(rgb[2]);
    p += kVertexBytes;
  }
  return out;
}

namespace {

// What a PLY header says about its vertices.
struct PlyHeader {
  struct Property {
    std::string name, type;
    int size = 0;
  };
  std::string format;
  long long count = -1;
  std::vector<Property> properties;
  std::vector<std::string> comments;
  size_t data = 0;  // offset of the first vertex
};

int PlyTypeSize(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" ||
      t == "float32") {
    return 4;
  }
  if (t == "double" || t == "float64") return 8;
  return 0;
}

Result<PlyHeader> ParsePlyHeader(const std::string& bytes, const std::string& where) {
  auto corrupt = [&where](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, where + ": " + what);
  };
  const size_t end = bytes.find("end_header\n");
  if (bytes.rfind("ply\n", 0) != 0 || end == std::string::npos) {
    return corrupt("not a PLY file (no 'ply' ... 'end_header')");
  }
  PlyHeader h;
  h.data = end + std::strlen("end_header\n");
  std::istringstream header(bytes.substr(0, end));
  std::string line;
  bool in_vertex = false;
  while (std::getline(header, line)) {
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "comment") {
      if (line.size() > 8 && line.rfind("comment stereodist depthmap:", 0) != 0) {
        h.comments.push_back(line.substr(8));
      }
    } else if (kw == "format") {
      ls >> h.format;
    } else if (kw == "element") {
      std::string name;
      long long n = 0;
      ls >> name >> n;
      if (name != "vertex")
        return corrupt("only vertex elements are supported, found '" + name + "'");
      in_vertex = true;
      h.count = n;
    } else if (kw == "property") {
      std::string type, name;
      ls >> type >> name;
      if (!in_vertex) return corrupt("property before 'element vertex'");
      if (type == "list") return corrupt("list properties are not supported");
      const int size = PlyTypeSize(type);
      if (size == 0) return corrupt("unknown property type '" + type + "'");
      h.properties.push_back({name, type, size});
    }
  }
  if (h.count < 0) return corrupt("no 'element vertex' line");
  if (h.format != "binary_little_endian" && h.format != "ascii") {
    return corrupt("format '" + h.format + "' is not supported (ascii or binary_little_endian)");
  }
  // The count is untrusted: it must fit the bytes that follow (an ascii vertex takes at least
  // two bytes per property, a binary one its stride) before anything is reserved for it, so
  // no stride * count can wrap and no huge count allocates.
  const size_t body_bytes = bytes.size() - h.data;
  size_t stride = 0;
  for (const PlyHeader::Property& p : h.properties) stride += p.size;
  const bool ascii = h.format == "ascii";
  const size_t min_vertex_bytes = std::max<size_t>(1, ascii ? 2 * h.properties.size() : stride);
  const size_t room = ascii ? body_bytes + 1 : body_bytes;  // last '\n' optional
  if (static_cast<unsigned long long>(h.count) > room / min_vertex_bytes) {
    return corrupt("'element vertex " + std::to_string(h.count) + "' needs more data than the " +
                   std::to_string(body_bytes) + " bytes after the header");
  }
  return h;
}

// One binary little-endian value of a PLY type, as a double.
double ReadPlyValue(const std::string& t, const char* p) {
  auto read = [p]<typename T>(T) {
    T value;
    std::memcpy(&value, p, sizeof value);
    return static_cast<double>(value);
  };
  if (t == "float" || t == "float32") return read(float{});
  if (t == "double" || t == "float64") return read(double{});
  if (t == "uchar" || t == "uint8") return read(uint8_t{});
  if (t == "char" || t == "int8") return read(int8_t{});
  if (t == "short" || t == "int16") return read(int16_t{});
  if (t == "ushort" || t == "uint16") return read(uint16_t{});
  if (t == "int" || t == "int32") return read(int32_t{});
  return read(uint32_t{});
}

}  // namespace

Result<PointCloud> DecodePly(const std::string& bytes, const std::string& where) {
  Result<PlyHeader> header = ParsePlyHeader(bytes, where);
  if (!header) return header.error();
  const PlyHeader& h = *header;
  auto corrupt = [&where](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, where + ": " + what);
  };
  int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1;
  for (int i = 0; i < static_cast<int>(h.properties.size()); ++i) {
    const std::string& n = h.properties[i].name;
    if (n == "x") ix = i;
    if (n == "y") iy = i;
    if (n == "z") iz = i;
    if (n == "red") ir = i;
    if (n == "green") ig = i;
    if (n == "blue") ib = i;
  }
  if (ix < 0 || iy < 0 || iz < 0) return corrupt("vertex has no x, y, z properties");
  const bool has_color = ir >= 0 && ig >= 0 && ib >= 0;

  PointCloud c;
  c.comments = h.comments;
  c.xyz_m.reserve(static_cast<size_t>(h.count));
  std::vector<double> v(h.properties.size());
  std::istringstream ascii(h.format == "ascii" ? bytes.substr(h.data) : std::string());
  const char* p = bytes.data() + h.data;
  for (long long k = 0; k < h.count; ++k) {
    for (size_t i = 0; i < v.size(); ++i) {
      if (h.format == "ascii") {
        if (!(ascii >> v[i])) return corrupt("vertex " + std::to_string(k) + " is cut short");
      } else {
        v[i] = ReadPlyValue(h.properties[i].type, p);
        p += h.properties[i].size;
      }
    }
    c.xyz_m.emplace_back(v[ix], v[iy], v[iz]);
    if (!has_color) continue;
    for (int channel : {ir, ig, ib}) {
      // Converting a value outside 0..255 to a byte is undefined: such a colour is corrupt.
      if (!(v[channel] >= 0 && v[channel] <= 255)) {
        return corrupt("vertex " + std::to_string(k) + ": " + h.properties[channel].name + " " +
                       fmt::format("{:g}", v[channel]) + " is outside 0..255");
      }
    }
    c.rgb.emplace_back(static_cast<uint8_t>(v[ir]), static_cast<uint8_t>(v[ig]),
                       static_cast<uint8_t>(v[ib]));
  }
  return c;
}

Result<PointCloud> ReadPly(const fs::path& path) {
  Result<std::string> bytes = ReadFile(path);
  if (!bytes) return bytes.error();
  return DecodePly(*bytes, path.string());
}

DepthMapOutputPaths OutputPathsFor(const std::string& prefix) {
  DepthMapOutputPaths p;
  p.disparity_pfm = prefix + "_disparity.pfm";
  p.depth_png = prefix + "_depth.png";
  p.color_png = prefix + "_color.png";
  p.ply = prefix + ".ply";
  return p;
}

Status CheckOutputsWritable(const DepthMapOutputPaths& paths, bool write_ply, bool force) {
  std::vector<fs::path> all = {paths.disparity_pfm, paths.depth_png, paths.color_png};
  if (write_ply) all.push_back(paths.ply);
  for (const fs::path& p : all) {
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      return MakeError(ErrorCode::kInvalidArgument, p.string() + ": is a directory");
    }
    if (!force && fs::exists(p, ec)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       p.string() + ": exists; pass --force to overwrite it");
    }
  }
  return OkStatus();
}

Status WriteDepthMapOutputs(const DepthMap& map, const DepthMapOutputPaths& paths, bool write_ply,
                            bool force) {
  if (Status s = CheckOutputsWritable(paths, write_ply, force); !s) return s;
  std::error_code ec;
  fs::path dir = paths.disparity_pfm.parent_path();
  if (!dir.empty() && !fs::exists(dir, ec)) {
    fs::create_directories(dir, ec);
    if (ec) return MakeError(ErrorCode::kIo, dir.string() + ": cannot create: " + ec.message());
  }
  Result<std::string> pfm = EncodePfm(map.disparity_px);
  if (!pfm) return pfm.error();
  if (Status s = WriteFileAtomic(paths.disparity_pfm, *pfm, force); !s) return s;
  Result<std::string> depth = EncodeDepthPng16(map.depth_m);
  if (!depth) return depth.error();
  if (Status s = WriteFileAtomic(paths.depth_png, *depth, force); !s) return s;
  Result<std::string> color = PngBytes(ColorizeDepth(map.depth_m), "colour depth");
  if (!color) return color.error();
  if (Status s = WriteFileAtomic(paths.color_png, *color, force); !s) return s;
  if (write_ply) {
    if (Status s = WriteFileAtomic(paths.ply, EncodePly(DepthMapToPointCloud(map)), force); !s) {
      return s;
    }
  }
  return OkStatus();
}

}  // namespace stereodist
