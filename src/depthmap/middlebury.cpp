#include "stereodist/depthmap/middlebury.h"

#include <cmath>
#include <map>
#include <sstream>
#include <vector>

#include "stereodist/base/files.h"

namespace stereodist {

namespace {

Error Corrupt(const std::string& where, const std::string& what) {
  return MakeError(ErrorCode::kCorrupt, where + ": " + what);
}

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

// "[ f 0 cx ; 0 f cy ; 0 0 1 ]" as a 3x3 CV_64F matrix.
Result<cv::Mat> ParseMatrix(const std::string& value, const std::string& where,
                            const std::string& key) {
  std::string v = Trim(value);
  if (v.size() < 2 || v.front() != '[' || v.back() != ']') {
    return Corrupt(where, "key '" + key + "' must be a [ a b c ; d e f ; g h i ] matrix");
  }
  v = v.substr(1, v.size() - 2);
  for (char& c : v) {
    if (c == ';') c = ' ';
  }
  std::istringstream in(v);
  std::vector<double> n;
  std::string tok;
  while (in >> tok) {
    try {
      size_t used = 0;
      n.push_back(std::stod(tok, &used));
      if (used != tok.size()) throw std::invalid_argument(tok);
    } catch (const std::exception&) {
      return Corrupt(where, "key '" + key + "' has a non-number '" + tok + "'");
    }
  }
  if (n.size() != 9) {
    return Corrupt(where,
                   "key '" + key + "' must have 9 numbers, found " + std::to_string(n.size()));
  }
  cv::Mat m(3, 3, CV_64F);
  for (int i = 0; i < 9; ++i) m.at<double>(i / 3, i % 3) = n[i];
  const double f = m.at<double>(0, 0), fy = m.at<double>(1, 1);
  if (!(f > 0 && fy > 0 && std::isfinite(f) && std::isfinite(fy)) || m.at<double>(2, 2) != 1 ||
      m.at<double>(2, 0) != 0 || m.at<double>(2, 1) != 0 || m.at<double>(1, 0) != 0) {
    return Corrupt(where, "key '" + key + "' is not a camera matrix [f 0 cx; 0 f cy; 0 0 1]");
  }
  return m;
}

}  // namespace

Result<MiddleburyCalib> ParseMiddleburyCalib(const std::string& text, const std::string& where) {
  std::map<std::string, std::string> kv;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    line = Trim(line);
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    if (eq == std::string::npos) {
      return Corrupt(where, "line " + std::to_string(line_no) + " is not key=value");
    }
    kv[Trim(line.substr(0, eq))] = Trim(line.substr(eq + 1));
  }
  auto number = [&](const char* key, bool required, double* out) -> Status {
    auto it = kv.find(key);
    if (it == kv.end()) {
      return required ? Status(Corrupt(where, std::string("key '") + key + "' is missing"))
                      : OkStatus();
    }
    try {
      size_t used = 0;
      *out = std::stod(it->second, &used);
      if (used != it->second.size() || !std::isfinite(*out)) throw std::invalid_argument("");
    } catch (const std::exception&) {
      return Corrupt(where,
                     std::string("key '") + key + "' must be a number, not '" + it->second + "'");
    }
    return OkStatus();
  };
  MiddleburyCalib mc;
  for (const char* key : {"cam0", "cam1"}) {
    if (kv.find(key) == kv.end())
      return Corrupt(where, std::string("key '") + key + "' is missing");
  }
  Result<cv::Mat> m0 = ParseMatrix(kv["cam0"], where, "cam0");
  if (!m0) return m0.error();
  Result<cv::Mat> m1 = ParseMatrix(kv["cam1"], where, "cam1");
  if (!m1) return m1.error();
  double baseline_mm = 0, width = 0, height = 0, ndisp = 0, doffs = 0;
  if (Status s = number("baseline", true, &baseline_mm); !s) return s.error();
  if (Status s = number("width", true, &width); !s) return s.error();
  if (Status s = number("height", true, &height); !s) return s.error();
  if (Status s = number("ndisp", true, &ndisp); !s) return s.error();
  if (Status s = number("doffs", false, &doffs); !s) return s.error();
  if (Status s = number("vmin", false, &mc.vmin_px); !s) return s.error();
  if (Status s = number("vmax", false, &mc.vmax_px); !s) return s.error();
  if (!(baseline_mm > 0 && baseline_mm < 1e5)) {
    return Corrupt(where, "key 'baseline' must be a positive length in mm");
  }
  auto whole = [](double v) { return v == std::floor(v) && v >= 1 && v <= 100000; };
  if (!whole(width) || !whole(height)) {
    return Corrupt(where, "keys 'width'/'height' must be positive whole numbers (at most 100000)");
  }
  if (!whole(ndisp)) return Corrupt(where, "key 'ndisp' must be a positive whole number");
  const double cx0 = m0->at<double>(0, 2), cx1 = m1->at<double>(0, 2);
  // doffs is by definition cx1 - cx0; a file whose doffs disagrees is inconsistent.
  if (kv.count("doffs") && std::abs(doffs - (cx1 - cx0)) > 0.01) {
    return Corrupt(where, "key 'doffs' (" + kv["doffs"] + ") is not cam1 cx - cam0 cx (" +
                              std::to_string(cx1 - cx0) + ")");
  }
  if (std::abs(m0->at<double>(1, 2) - m1->at<double>(1, 2)) > 0.5 ||
      std::abs(m0->at<double>(0, 0) - m1->at<double>(0, 0)) > 1e-6 * m0->at<double>(0, 0)) {
    return Corrupt(where, "keys 'cam0'/'cam1' differ in focal length or cy: not a rectified pair");
  }
  mc.doffs_px = cx1 - cx0;
  mc.ndisp = static_cast<int>(ndisp);
  StereoCalibration& c = mc.calib;
  c.M1 = *m0;
  c.M2 = *m1;
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -baseline_mm / 1000.0, 0, 0);
  c.image_size = cv::Size(static_cast<int>(width), static_cast<int>(height));
  c.metadata["source"] = "middlebury calib.txt";
  if (Status s = ComputeRectification(&c); !s) return Corrupt(where, s.error().message);
  return mc;
}

Result<MiddleburyCalib> LoadMiddleburyCalib(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return MakeError(ErrorCode::kNotFound, path.string() + ": no such Middlebury calib.txt");
  }
  Result<std::string> text = ReadFile(path);
  if (!text) return text.error();
  if (text->size() > (1 << 20)) return Corrupt(path.string(), "too large for a calib.txt");
  return ParseMiddleburyCalib(*text, path.string());
}

DepthMapOptions MiddleburyDepthMapOptions(const MiddleburyCalib& mc) {
  DepthMapOptions o;
  o.view = RectifiedView::kFullLeft;
  o.subpixel = SubpixelMethod::kOff;
  o.min_disparity_px = 0;
  o.num_disparities = (mc.ndisp + 15) / 16 * 16;
  return o;
}

}  // namespace stereodist
