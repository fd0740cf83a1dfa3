#include "stereodist/io/calibration.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>
#include <opencv2/calib3d.hpp>

#include "stereodist/base/files.h"
#include "stereodist/io/rectification.h"

namespace stereodist {

namespace fs = std::filesystem;

double StereoCalibration::FocalPx() const { return P1.empty() ? 0.0 : P1.at<double>(0, 0); }

double StereoCalibration::BaselineM() const {
  if (P2.empty() || P2.at<double>(0, 0) == 0.0) return 0.0;
  return -P2.at<double>(0, 3) / P2.at<double>(0, 0);
}

CalibrationUncertainty CalibrationUncertainty::AssumedDefault() {
  CalibrationUncertainty u;
  u.source = Source::kAssumed;
  u.method = "assumed (the calibration file states none)";
  u.depth_scale = 0.01;
  u.disparity_offset_px = 0.3;
  u.rect_dy_px = 0.1;
  return u;
}

double CalibrationUncertainty::DepthSigmaM(double depth_m, double fb_px_m) const {
  if (!(fb_px_m > 0.0)) return 0.0;
  // dZ/Z = scale - offset * Z / (f B): the variance of a sum of two correlated terms.
  const double k = depth_m / fb_px_m;
  const double var = depth_scale * depth_scale + k * k * disparity_offset_px * disparity_offset_px -
                     2.0 * k * scale_offset_corr * depth_scale * disparity_offset_px;
  return depth_m * std::sqrt(std::max(var, 0.0));
}

const char* CalibrationUncertainty::SourceName() const {
  switch (source) {
    case Source::kExact:
      return "exact";
    case Source::kEstimated:
      return "estimated";
    case Source::kAssumed:
      return "assumed";
  }
  return "assumed";
}

std::pair<double, double> ReferenceFrame::Distance(const std::array<double, 3>& xyz_m,
                                                   double depth_sigma_m) const {
  const cv::Vec3d p(xyz_m[0], xyz_m[1], xyz_m[2]);
  const cv::Vec3d rel = p - cv::Vec3d(origin_m[0], origin_m[1], origin_m[2]);
  cv::Vec3d grad;  // the distance's gradient at p
  double dist = 0.0;
  if (kind == Kind::kPlane) {
    cv::Matx33d r;
    cv::Rodrigues(cv::Vec3d(rotation_deg[0], rotation_deg[1], rotation_deg[2]) * (CV_PI / 180.0),
                  r);
    grad = r * cv::Vec3d(0, 0, 1);
    dist = std::abs(grad.dot(rel));
    if (grad.dot(rel) < 0) grad = -grad;
  } else {
    dist = cv::norm(rel);
    grad = dist > 0 ? rel / dist : cv::Vec3d(0, 0, 1);
  }
  // A depth error moves the point along its viewing ray: dp/dZ = p / Z.
  const double along = xyz_m[2] > 0 ? std::abs(grad.dot(p / xyz_m[2])) : 1.0;
  return {dist, along * depth_sigma_m};
}

namespace {

const char* kMatrixKeys[] = {"M1", "D1", "M2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"};
const char* kMetaSkip[] = {"image_width", "image_height", "units", "time_offset_ms"};

// The calibration's uncertainty: the keys and the fields they fill.
const char* const kUncertaintyKey = "uncertainty";
const char* const kUncertaintyMethodKey = "uncertainty_method";
struct SigmaKey {
  const char* name;
  double CalibrationUncertainty::*field;
  double max;  // plausible values are below (a larger one is a wrong unit or a broken file)
};
const SigmaKey kSigmaKeys[] = {
    {"sigma_rect_focal_px", &CalibrationUncertainty::focal_px, 1e4},
    {"sigma_baseline_m", &CalibrationUncertainty::baseline_m, 1.0},
    {"sigma_cx_left_px", &CalibrationUncertainty::cx_left_px, 1e4},
    {"sigma_cy_left_px", &CalibrationUncertainty::cy_left_px, 1e4},
    {"sigma_cx_right_px", &CalibrationUncertainty::cx_right_px, 1e4},
    {"sigma_cy_right_px", &CalibrationUncertainty::cy_right_px, 1e4},
    {"sigma_depth_scale", &CalibrationUncertainty::depth_scale, 1.0},
    {"sigma_disparity_offset_px", &CalibrationUncertainty::disparity_offset_px, 1e3},
    {"sigma_rect_dy_px", &CalibrationUncertainty::rect_dy_px, 1e3},
};
const char* const kCorrKey = "depth_scale_offset_corr";
const char* const kReferenceKeys[] = {"reference", "reference_origin_m", "reference_rotation_deg"};

bool IsOwnKey(const std::string& name) {
  if (name == kUncertaintyKey || name == kUncertaintyMethodKey || name == kCorrKey) return true;
  for (const SigmaKey& k : kSigmaKeys) {
    if (name == k.name) return true;
  }
  for (const char* k : kReferenceKeys) {
    if (name == k) return true;
  }
  return false;
}

bool IsWritableKey(const std::string& name) {
  if (name.empty() || !(std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_')) {
    return false;
  }
  return std::all_of(name.begin(), name.end(), [](char ch) {
    return std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_';
  });
}

std::string Shape(const cv::Mat& m) {
  return std::to_string(m.rows) + "x" + std::to_string(m.cols);
}

// Reads one matrix; `required` says whether absence is an error.
Status ReadMatrix(const cv::FileStorage& fs, const std::string& file, const char* key,
                  bool required, cv::Mat* out) {
  cv::FileNode n = fs[key];
  if (n.empty() || n.isNone()) {
    if (required) return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' is missing");
    return OkStatus();
  }
  if (!n.isMap()) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' is not an opencv-matrix");
  }
  // OpenCV reads rows/cols without checking them: a non-numeric or huge value becomes a
  // multi-gigabyte allocation (found by the calibration fuzzer). Check the header and that
  // `data` holds exactly rows*cols numbers before letting it read.
  const auto bad = [&](const std::string& why) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' " + why);
  };
  const cv::FileNode rows = n["rows"], cols = n["cols"], dt = n["dt"], data = n["data"];
  if (!rows.isInt() || !cols.isInt()) return bad("needs integer 'rows' and 'cols'");
  const int r = static_cast<int>(rows), c = static_cast<int>(cols);
  if (r < 1 || c < 1 || r > 16 || c > 16) return bad("has rows/cols outside 1..16");
  if (!dt.isString() ||
      (static_cast<std::string>(dt) != "d" && static_cast<std::string>(dt) != "f")) {
    return bad("must be a single-channel float or double matrix (dt 'd' or 'f')");
  }
  if (!data.isSeq() || data.size() != static_cast<size_t>(r) * static_cast<size_t>(c)) {
    return bad("must hold rows*cols = " + std::to_string(r * c) + " values in 'data'");
  }
  for (const cv::FileNode& v : data) {
    if (!v.isReal() && !v.isInt()) return bad("holds a value in 'data' that is not a number");
  }
  cv::Mat m;
  try {
    n >> m;
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' cannot be read as a matrix");
  }
  if (m.empty()) return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' is empty");
  if (m.channels() != 1 || (m.depth() != CV_64F && m.depth() != CV_32F)) {
    return MakeError(ErrorCode::kCorrupt,
                     file + ": key '" + key + "' must be a single-channel float or double matrix");
  }
  m.convertTo(*out, CV_64F);
  for (auto it = out->begin<double>(); it != out->end<double>(); ++it) {
    if (!std::isfinite(*it)) {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' holds a non-finite value");
    }
  }
  return OkStatus();
}

Status ExpectShape(const std::string& file, const char* key, const cv::Mat& m, int rows, int cols) {
  if (m.rows != rows || m.cols != cols) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' must be " +
                                              std::to_string(rows) + "x" + std::to_string(cols) +
                                              ", found " + Shape(m));
  }
  return OkStatus();
}

Status CheckIntrinsics(const std::string& file, const char* key, const cv::Mat& m) {
  if (Status s = ExpectShape(file, key, m, 3, 3); !s) return s;
  if (m.at<double>(0, 0) <= 0 || m.at<double>(1, 1) <= 0 || m.at<double>(2, 2) != 1.0 ||
      m.at<double>(1, 0) != 0 || m.at<double>(2, 0) != 0 || m.at<double>(2, 1) != 0) {
    return MakeError(
        ErrorCode::kCorrupt,
        file + ": key '" + key + "' is not a camera matrix (fx, fy > 0, last row 0 0 1)");
  }
  return OkStatus();
}

Status CheckDistortion(const std::string& file, const char* key, cv::Mat* m) {
  if (m->rows != 1 && m->cols != 1) {
    return MakeError(ErrorCode::kCorrupt,
                     file + ": key '" + key + "' must be a vector, found " + Shape(*m));
  }
  *m = m->reshape(1, 1);
  int n = m->cols;
  if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key +
                                              "' must have 4, 5, 8, 12 or 14 coefficients, found " +
                                              std::to_string(n));
  }
  return OkStatus();
}

Status CheckRotation(const std::string& file, const char* key, const cv::Mat& m) {
  if (Status s = ExpectShape(file, key, m, 3, 3); !s) return s;
  cv::Mat should_be_identity = m * m.t();
  double err = cv::norm(should_be_identity, cv::Mat::eye(3, 3, CV_64F), cv::NORM_INF);
  if (err > 1e-3 || cv::determinant(m) < 0) {
    return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' is not a rotation matrix");
  }
  return OkStatus();
}

// Reads and validates every key of an opened calibration file.
Result<StereoCalibration> LoadCalibrationKeys(const cv::FileStorage& fs, const std::string& file);

// OpenCV 4.6's YAML parser does not return on some damaged files (found by the calibration
// fuzzer: brackets nested 40 deep, a broken document header, a damaged second document;
// minutes, or for ever, on a 75-byte file). So a calibration is first checked to be one
// well-formed YAML document by yaml-cpp (YAML 1.2, which has a nesting guard; OpenCV's
// "%YAML:1.0" header is its own spelling, read as a comment), nested at most kMaxNesting deep
// (a calibration nests 1 deep) and of a plausible size; only then is it read with
// cv::FileStorage. An XML file (first character '<') is checked for size and nesting only.
constexpr int kMaxNesting = 16;
constexpr size_t kMaxCalibrationBytes = 16u << 20;

Status CheckParsable(const std::string& file, const std::string& text) {
  if (text.size() > kMaxCalibrationBytes) {
    return MakeError(ErrorCode::kCorrupt, file + ": " + std::to_string(text.size() >> 20) +
                                              " MB is too large for a calibration file");
  }
  int depth = 0;
  for (const char c : text) {
    if (c == '[' || c == '{') {
      if (++depth > kMaxNesting) {
        return MakeError(ErrorCode::kCorrupt, file + ": brackets nested more than " +
                                                  std::to_string(kMaxNesting) +
                                                  " deep: not a calibration file");
      }
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  // A calibration is text: no control characters (OpenCV's parser hung on a header line with
  // one in it), and OpenCV's own header line holds nothing else.
  int line = 1;
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '\n') ++line;
    if ((c < 0x20 && c != '\n' && c != '\r' && c != '\t') || c == 0x7f) {
      return MakeError(ErrorCode::kCorrupt,
                       file + ": line " + std::to_string(line) + ": control character " +
                           MessageText(std::string(1, ch)) + ": not a text file");
    }
  }
  if (text.rfind("%YAML", 0) == 0) {
    const std::string header = text.substr(0, text.find('\n'));
    if (header.find_first_not_of(" \t\r", 9) != std::string::npos ||
        !(header.rfind("%YAML:1.", 0) == 0 || header.rfind("%YAML 1.", 0) == 0) ||
        header.size() < 9 || !std::isdigit(static_cast<unsigned char>(header[8]))) {
      return MakeError(ErrorCode::kCorrupt,
                       file + ": line 1: the header must be %YAML:1.0 and nothing else");
    }
  }
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '<') return OkStatus();  // XML
  std::string yaml = text;
  if (yaml.rfind("%YAML:", 0) == 0) yaml[0] = '#';
  // One document: OpenCV reads past the first (and hung on a damaged second one), and
  // yaml-cpp's loader of every document does not return on some inputs either (the fuzzer's
  // fourth run), so document markers are counted in the text and yaml-cpp reads the first.
  int documents = 0;
  for (size_t at = 0; at != std::string::npos && at < yaml.size();) {
    if (yaml.compare(at, 3, "---") == 0 || yaml.compare(at, 3, "...") == 0) {
      ++documents;
      // OpenCV writes the marker alone on its line and hung on "---@image: 640".
      const size_t end = std::min(yaml.find('\n', at), yaml.size());
      const size_t rest = yaml.find_first_not_of(" \t\r", at + 3);
      if (rest < end) {
        const int marker_line =
            1 + static_cast<int>(std::count(yaml.begin(), yaml.begin() + at, '\n'));
        return MakeError(ErrorCode::kCorrupt,
                         file + ": line " + std::to_string(marker_line) +
                             ": a document marker must stand alone on its line");
      }
    }
    at = yaml.find('\n', at);
    if (at != std::string::npos) ++at;
  }
  if (documents > 1) {
    return MakeError(ErrorCode::kCorrupt, file + ": holds " + std::to_string(documents) +
                                              " YAML document markers ('---', '...'); a "
                                              "calibration file is one document");
  }
  try {
    (void)YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    return MakeError(ErrorCode::kCorrupt, file + ": line " + std::to_string(e.mark.line + 1) +
                                              ": not well-formed YAML: " + MessageText(e.msg, 120));
  }
  return OkStatus();
}

}  // namespace

Status ComputeRectification(StereoCalibration* c, double alpha) {
  try {
    cv::stereoRectify(c->M1, c->D1, c->M2, c->D2, c->image_size, c->R, c->T, c->R1, c->R2, c->P1,
                      c->P2, c->Q, cv::CALIB_ZERO_DISPARITY, alpha, c->image_size);
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kInvalidArgument, std::string("stereoRectify failed: ") + e.what());
  }
  // stereoRectify's focal length can come out negative or not finite for a strongly rotated
  // pair: then only the view-keeping projections are usable.
  const bool usable = cv::checkRange(c->P1) && cv::checkRange(c->P2) &&
                      c->P1.at<double>(0, 0) > 0 && c->P2.at<double>(0, 0) > 0;
  if (usable && RectificationKeepsView(MeasureRectificationView(*c))) return OkStatus();
  return KeepViewProjections(c);
}

Result<StereoCalibration> LoadCalibration(const fs::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!fs::exists(path, ec))
    return MakeError(ErrorCode::kNotFound, file + ": no such calibration file");
  if (fs::is_directory(path, ec)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     file + ": is a directory, not a calibration file");
  }
  auto text = ReadFile(path);
  if (!text) return text.error();
  if (Status s = CheckParsable(file, *text); !s) return s.error();
  cv::FileStorage fs;
  try {
    if (!fs.open(*text, cv::FileStorage::READ | cv::FileStorage::MEMORY)) {
      return MakeError(ErrorCode::kCorrupt, file + ": cannot be parsed as OpenCV YAML/XML");
    }
  } catch (const std::exception& e) {
    // cv::Exception, and std::length_error from the YAML parser on some inputs (fuzzer).
    return MakeError(ErrorCode::kCorrupt, file + ": cannot be parsed as OpenCV YAML/XML");
  }
  // cv::FileStorage asserts (an exception with library text) when asked for a key of a
  // top-level sequence or scalar: say what the file is instead.
  if (!fs.root().isMap()) {
    return MakeError(ErrorCode::kCorrupt,
                     file +
                         ": top level must be a mapping of keys (M1, D1, ..., image_width), "
                         "found " +
                         (fs.root().isSeq() ? "a sequence" : "no keys"));
  }
  try {
    return LoadCalibrationKeys(fs, file);
  } catch (const std::exception&) {
    return MakeError(ErrorCode::kCorrupt,
                     file +
                         ": cannot be read as a stereo calibration (OpenCV YAML/XML with keys "
                         "M1 D1 M2 D2 R T image_width image_height)");
  }
}

Status CheckRigGeometry(const StereoCalibration& c, const std::string& what,
                        const std::string& baseline_hint) {
  const double baseline_m = c.T.total() == 3 ? cv::norm(c.T) : 0.0;
  if (!(baseline_m >= kMinBaselineM && baseline_m <= kMaxBaselineM)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     what + ": key 'T' gives a baseline of " + cv::format("%.6g", baseline_m) +
                         " m, outside the plausible 0.005..2 m" + baseline_hint);
  }
  if (c.T.at<double>(0) > 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     what + ": key 'T' has a positive x (" +
                         cv::format("%+.4f", c.T.at<double>(0)) +
                         " m): the right camera is left of the left one, so the cameras are "
                         "swapped; swap the two devices (or images) and calibrate again");
  }
  return OkStatus();
}

namespace {

// Reads the optional uncertainty keys; without them, the assumed default.
Status ReadUncertainty(const cv::FileStorage& fs, const std::string& file,
                       CalibrationUncertainty* out) {
  const cv::FileNode src = fs[kUncertaintyKey];
  if (src.empty() || src.isNone()) {
    for (const SigmaKey& k : kSigmaKeys) {
      if (!fs[k.name].empty()) {
        return MakeError(ErrorCode::kCorrupt, file + ": key '" + k.name +
                                                  "' needs the key 'uncertainty' (estimated "
                                                  "or exact)");
      }
    }
    *out = CalibrationUncertainty::AssumedDefault();
    return OkStatus();
  }
  const std::string name = src.isString() ? static_cast<std::string>(src) : "";
  CalibrationUncertainty u;
  if (name == "estimated") {
    u.source = CalibrationUncertainty::Source::kEstimated;
  } else if (name != "exact") {
    return MakeError(ErrorCode::kCorrupt,
                     file + ": key 'uncertainty' must be 'estimated' or 'exact'");
  }
  if (const cv::FileNode m = fs[kUncertaintyMethodKey]; m.isString()) u.method = std::string(m);
  auto read = [&](const char* key, double lo, double hi, bool required, double* v) -> Status {
    const cv::FileNode n = fs[key];
    if (n.empty() || n.isNone()) {
      if (!required) return OkStatus();
      return MakeError(ErrorCode::kCorrupt,
                       file + ": key '" + key + "' is missing (uncertainty: estimated)");
    }
    const double x = n.isReal() || n.isInt() ? static_cast<double>(n) : NAN;
    if (!(x >= lo && x <= hi)) {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' must be a number in " +
                                                cv::format("%g..%g", lo, hi));
    }
    *v = x;
    return OkStatus();
  };
  const bool estimated = u.source == CalibrationUncertainty::Source::kEstimated;
  for (const SigmaKey& k : kSigmaKeys) {
    const bool required = estimated && (std::string(k.name) == "sigma_depth_scale" ||
                                        std::string(k.name) == "sigma_disparity_offset_px");
    if (Status s = read(k.name, 0.0, k.max, required, &(u.*k.field)); !s) return s;
  }
  if (Status s = read(kCorrKey, -1.0, 1.0, false, &u.scale_offset_corr); !s) return s;
  *out = u;
  return OkStatus();
}

// Reads the optional reference frame.
Status ReadReference(const cv::FileStorage& fs, const std::string& file,
                     std::optional<ReferenceFrame>* out) {
  const cv::FileNode kind = fs["reference"];
  if (kind.empty() || kind.isNone()) {
    for (const char* k : {"reference_origin_m", "reference_rotation_deg"}) {
      if (!fs[k].empty()) {
        return MakeError(ErrorCode::kCorrupt,
                         file + ": key '" + k + "' needs the key 'reference' (plane or point)");
      }
    }
    return OkStatus();
  }
  ReferenceFrame r;
  const std::string name = kind.isString() ? static_cast<std::string>(kind) : "";
  if (name == "point") {
    r.kind = ReferenceFrame::Kind::kPoint;
  } else if (name != "plane") {
    return MakeError(ErrorCode::kCorrupt, file + ": key 'reference' must be 'plane' or 'point'");
  }
  auto read3 = [&](const char* key, double max_abs, const char* unit,
                   std::array<double, 3>* v) -> Status {
    const cv::FileNode n = fs[key];
    if (n.empty() || n.isNone()) return OkStatus();
    const auto bad = [&] {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' must be [x, y, z] (" +
                                                unit + ", each within +-" +
                                                cv::format("%g", max_abs) + ")");
    };
    if (!n.isSeq() || n.size() != 3) return bad();
    for (int i = 0; i < 3; ++i) {
      const cv::FileNode e = n[i];
      const double x = e.isReal() || e.isInt() ? static_cast<double>(e) : NAN;
      if (!(std::abs(x) <= max_abs)) return bad();
      (*v)[i] = x;
    }
    return OkStatus();
  };
  if (Status s = read3("reference_origin_m", 100.0, "m", &r.origin_m); !s) return s;
  if (Status s = read3("reference_rotation_deg", 180.0, "degrees", &r.rotation_deg); !s) return s;
  *out = r;
  return OkStatus();
}

// The matrices of the keys M1..Q (M1..T required, the rectification's optional), and the
// checks of the camera and rig matrices.
Status ReadMatrices(const cv::FileStorage& fs, const std::string& file, StereoCalibration* c) {
  cv::Mat* mats[] = {&c->M1, &c->D1, &c->M2, &c->D2, &c->R, &c->T,
                     &c->R1, &c->R2, &c->P1, &c->P2, &c->Q};
  for (int i = 0; i < 11; ++i) {
    if (Status s = ReadMatrix(fs, file, kMatrixKeys[i], i < 6, mats[i]); !s) return s;
  }
  if (Status s = CheckIntrinsics(file, "M1", c->M1); !s) return s;
  if (Status s = CheckIntrinsics(file, "M2", c->M2); !s) return s;
  if (Status s = CheckDistortion(file, "D1", &c->D1); !s) return s;
  if (Status s = CheckDistortion(file, "D2", &c->D2); !s) return s;
  if (Status s = CheckRotation(file, "R", c->R); !s) return s;
  if (c->T.total() != 3) {
    return MakeError(ErrorCode::kCorrupt, file + ": key 'T' must be 3x1, found " + Shape(c->T));
  }
  c->T = c->T.reshape(1, 3);
  if (cv::norm(c->T) <= 0)
    return MakeError(ErrorCode::kCorrupt, file + ": key 'T' is zero (no baseline)");
  return OkStatus();
}

// The keys image_width and image_height.
Status ReadImageSize(const cv::FileStorage& fs, const std::string& file, cv::Size* size) {
  auto read_int = [&](const char* key, int* out) -> Status {
    cv::FileNode n = fs[key];
    if (n.empty() || n.isNone()) {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' is missing");
    }
    if (!n.isInt() || static_cast<int>(n) <= 0 ||
        static_cast<int>(n) > kMaxCalibrationImageSidePx) {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' must be an integer in 1.." +
                                                std::to_string(kMaxCalibrationImageSidePx) +
                                                " (pixels)");
    }
    *out = static_cast<int>(n);
    return OkStatus();
  };
  if (Status s = read_int("image_width", &size->width); !s) return s;
  return read_int("image_height", &size->height);
}

// The optional key units (m or mm) as the factor from the file's lengths to metres.
Status ReadUnits(const cv::FileStorage& fs, const std::string& file, double* to_m) {
  *to_m = 1.0;
  cv::FileNode units = fs["units"];
  if (!units.empty() && !units.isNone()) {
    std::string u = units.isString() ? static_cast<std::string>(units) : "";
    if (u == "mm") {
      *to_m = 1e-3;
    } else if (u != "m") {
      return MakeError(ErrorCode::kCorrupt, file + ": key 'units' must be 'm' or 'mm'");
    }
  }
  return OkStatus();
}

// Whether the file gives a rectification (any of R1 R2 P1 P2 Q).
bool HasRectification(const StereoCalibration& c) {
  return !c.R1.empty() || !c.R2.empty() || !c.P1.empty() || !c.P2.empty() || !c.Q.empty();
}

// A given rectification: all five keys, of their shapes.
Status CheckGivenRectification(const std::string& file, const StereoCalibration& c) {
  const cv::Mat* rect[] = {&c.R1, &c.R2, &c.P1, &c.P2, &c.Q};
  for (int i = 6; i < 11; ++i) {
    if (rect[i - 6]->empty()) {
      return MakeError(ErrorCode::kCorrupt, file + ": key '" + kMatrixKeys[i] +
                                                "' is missing (give all of R1 R2 P1 P2 Q or none)");
    }
  }
  if (Status s = CheckRotation(file, "R1", c.R1); !s) return s;
  if (Status s = CheckRotation(file, "R2", c.R2); !s) return s;
  if (Status s = ExpectShape(file, "P1", c.P1, 3, 4); !s) return s;
  if (Status s = ExpectShape(file, "P2", c.P2, 3, 4); !s) return s;
  return ExpectShape(file, "Q", c.Q, 4, 4);
}

// A focal length no lens has (the fuzzer's 6e42 px) is refused as it is, before any
// rectification is computed from it.
Status CheckRawFocalLengths(const std::string& file, const StereoCalibration& c) {
  const double max_raw_focal_px =
      kMaxFocalImageWidths * std::max(c.image_size.width, c.image_size.height);
  for (const char* key : {"M1", "M2"}) {
    const cv::Mat& m = key[1] == '1' ? c.M1 : c.M2;
    const double f = std::max(m.at<double>(0, 0), m.at<double>(1, 1));
    if (!(f <= max_raw_focal_px)) {
      return MakeError(ErrorCode::kCorrupt,
                       file + ": key '" + key + "': a focal length of " + cv::format("%.4g", f) +
                           " px is not plausible (at most " + std::to_string(kMaxFocalImageWidths) +
                           " times the image width)");
    }
  }
  return OkStatus();
}

// The given rectification's lengths scaled to metres (`to_m`), or one computed from M1..T.
Status RectificationInMetres(const std::string& file, bool has_rect, double to_m,
                             StereoCalibration* c) {
  if (has_rect) {
    c->P1.at<double>(0, 3) *= to_m;
    c->P1.at<double>(1, 3) *= to_m;
    c->P2.at<double>(0, 3) *= to_m;
    c->P2.at<double>(1, 3) *= to_m;
    c->Q.at<double>(3, 2) /= to_m;
    c->Q.at<double>(3, 3) /= to_m;
  } else if (Status s = ComputeRectification(c); !s) {
    return MakeError(ErrorCode::kCorrupt, file +
                                              ": keys M1 D1 M2 D2 R T cannot be rectified "
                                              "(cv::stereoRectify failed); check them");
  }
  return OkStatus();
}

// The rectification, given or computed by cv::stereoRectify from M1..T, whose values can
// overflow it (a focal length of 6e42 px reads as a number): every value finite, the focal
// length plausible, the cameras side by side, left and right in order.
Status CheckRectification(const std::string& file, bool has_rect, const StereoCalibration& c) {
  const char* rect_keys[] = {"R1", "R2", "P1", "P2", "Q"};
  const cv::Mat* rect_mats[] = {&c.R1, &c.R2, &c.P1, &c.P2, &c.Q};
  const std::string from = has_rect ? "" : " (computed from M1 D1 M2 D2 R T)";
  for (int i = 0; i < 5; ++i) {
    if (!cv::checkRange(*rect_mats[i])) {
      return MakeError(ErrorCode::kCorrupt,
                       file + ": key '" + rect_keys[i] + "'" + from + " holds a non-finite value");
    }
  }
  if (c.P1.at<double>(0, 0) <= 0 || c.P2.at<double>(0, 0) <= 0) {
    return MakeError(ErrorCode::kCorrupt, file + ": keys 'P1'/'P2' have no positive focal length");
  }
  const double max_focal_px =
      kMaxFocalImageWidths * std::max(c.image_size.width, c.image_size.height);
  if (c.P1.at<double>(0, 0) > max_focal_px || c.P2.at<double>(0, 0) > max_focal_px) {
    return MakeError(
        ErrorCode::kCorrupt,
        file + ": keys 'P1'/'P2'" + from + ": a focal length of " +
            cv::format("%.4g", std::max(c.P1.at<double>(0, 0), c.P2.at<double>(0, 0))) +
            " px is not plausible (at most " + std::to_string(kMaxFocalImageWidths) +
            " times the image width); check M1 and M2");
  }
  if (std::abs(c.P2.at<double>(1, 3)) > 1e-9 * std::abs(c.P2.at<double>(0, 3)) + 1e-12) {
    return MakeError(
        ErrorCode::kUnsupported,
        file + ": key 'P2' describes a vertical rig; stereodist needs the cameras side by side");
  }
  if (c.BaselineM() == 0.0) {
    return MakeError(ErrorCode::kCorrupt, file + ": key 'P2' has no baseline (P2[0][3] is 0)");
  }
  if (c.BaselineM() < 0.0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     file +
                         ": key 'P2' has a positive P2[0][3]: the rectified right camera is "
                         "left of the left one (cameras swapped?); calibrate again");
  }
  return OkStatus();
}

// Optional: the right timestamps' constant error (ms), for sync (README, sync).
Status ReadTimeOffset(const cv::FileStorage& fs, const std::string& file,
                      std::optional<double>* time_offset_ms) {
  const cv::FileNode n = fs["time_offset_ms"];
  if (n.empty()) return OkStatus();
  if (!n.isReal() && !n.isInt()) {
    return MakeError(ErrorCode::kCorrupt, file + ": key 'time_offset_ms' must be a number (ms)");
  }
  const double v = static_cast<double>(n);
  if (!(std::abs(v) <= 1000)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     file + ": key 'time_offset_ms' must be within +-1000 ms");
  }
  *time_offset_ms = v;
  return OkStatus();
}

// The other top-level keys, kept as metadata: strings, numbers (%.9g) and integers.
void ReadMetadata(const cv::FileStorage& fs, std::map<std::string, std::string>* metadata) {
  for (cv::FileNodeIterator it = fs.root().begin(); it != fs.root().end(); ++it) {
    cv::FileNode n = *it;
    std::string name = n.name();
    bool skip = false;
    for (const char* k : kMatrixKeys) skip |= name == k;
    for (const char* k : kMetaSkip) skip |= name == k;
    if (skip || IsOwnKey(name)) continue;
    // Kept only under a name cv::FileStorage can write back (SaveCalibration): a letter or
    // '_', then letters, digits, '-' and '_'. Other keys are not stereodist's and not kept.
    if (!IsWritableKey(name)) continue;
    if (n.isString()) {
      (*metadata)[name] = static_cast<std::string>(n);
    } else if (n.isReal()) {
      (*metadata)[name] = cv::format("%.9g", static_cast<double>(n));
    } else if (n.isInt()) {
      (*metadata)[name] = std::to_string(static_cast<int>(n));
    }
  }
}

Result<StereoCalibration> LoadCalibrationKeys(const cv::FileStorage& fs, const std::string& file) {
  StereoCalibration c;
  if (Status s = ReadMatrices(fs, file, &c); !s) return s.error();
  if (Status s = ReadImageSize(fs, file, &c.image_size); !s) return s.error();
  double to_m = 1.0;
  if (Status s = ReadUnits(fs, file, &to_m); !s) return s.error();
  const bool has_rect = HasRectification(c);
  if (has_rect) {
    if (Status s = CheckGivenRectification(file, c); !s) return s.error();
  }
  // Scale lengths to metres.
  c.T *= to_m;
  if (Status s = CheckRigGeometry(
          c, file,
          to_m == 1.0 ? "; if the file's lengths are in millimetres, add the key `units: mm`"
                      : "; the file says `units: mm`: if its lengths are in metres, remove it");
      !s) {
    return s.error();
  }
  if (Status s = CheckRawFocalLengths(file, c); !s) return s.error();
  if (Status s = RectificationInMetres(file, has_rect, to_m, &c); !s) return s.error();
  if (Status s = CheckRectification(file, has_rect, c); !s) return s.error();
  // A file written before the view-keeping projections (or by another tool) may hold an
  // rectification that magnifies and crops a rotated pair's view (stereoRectify's alpha 0 on
  // a toe-in rig): its P1 P2 Q are replaced, R1 R2 kept (positions keep their frame).
  if (has_rect && !RectificationKeepsView(MeasureRectificationView(c))) {
    if (Status s = KeepViewProjections(&c); !s) {
      return MakeError(ErrorCode::kInvalidArgument, file + ": " + s.error().message);
    }
  }
  if (Status s = ReadTimeOffset(fs, file, &c.time_offset_ms); !s) return s.error();
  if (Status s = ReadUncertainty(fs, file, &c.uncertainty); !s) return s.error();
  if (Status s = ReadReference(fs, file, &c.reference); !s) return s.error();
  ReadMetadata(fs, &c.metadata);
  return c;
}

}  // namespace

Status CheckImageSize(const StereoCalibration& calib, cv::Size size, const std::string& what) {
  if (size != calib.image_size) {
    return MakeError(ErrorCode::kInvalidArgument,
                     what + ": frames are " + std::to_string(size.width) + "x" +
                         std::to_string(size.height) + " but the calibration is for " +
                         std::to_string(calib.image_size.width) + "x" +
                         std::to_string(calib.image_size.height));
  }
  return OkStatus();
}

std::string CalibrationToYaml(const StereoCalibration& c) {
  cv::FileStorage fs(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  fs << "image_width" << c.image_size.width;
  fs << "image_height" << c.image_size.height;
  fs << "units"
     << "m";
  const cv::Mat* mats[] = {&c.M1, &c.D1, &c.M2, &c.D2, &c.R, &c.T,
                           &c.R1, &c.R2, &c.P1, &c.P2, &c.Q};
  for (int i = 0; i < 11; ++i) {
    if (!mats[i]->empty()) fs << kMatrixKeys[i] << *mats[i];
  }
  if (c.time_offset_ms) fs << "time_offset_ms" << *c.time_offset_ms;
  // An assumed uncertainty is not written: the file keeps saying it states none.
  const CalibrationUncertainty& u = c.uncertainty;
  if (u.source != CalibrationUncertainty::Source::kAssumed) {
    fs << kUncertaintyKey << u.SourceName();
    if (!u.method.empty()) fs << kUncertaintyMethodKey << u.method;
    for (const SigmaKey& k : kSigmaKeys) fs << k.name << u.*k.field;
    fs << kCorrKey << u.scale_offset_corr;
  }
  if (c.reference) {
    const ReferenceFrame& r = *c.reference;
    fs << "reference" << (r.kind == ReferenceFrame::Kind::kPoint ? "point" : "plane");
    fs << "reference_origin_m" << std::vector<double>(r.origin_m.begin(), r.origin_m.end());
    fs << "reference_rotation_deg"
       << std::vector<double>(r.rotation_deg.begin(), r.rotation_deg.end());
  }
  for (const auto& [k, v] : c.metadata) fs << k << v;
  return fs.releaseAndGetString();
}

Status SaveCalibration(const fs::path& path, const StereoCalibration& calib, bool force) {
  std::string text;
  try {
    text = CalibrationToYaml(calib);
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kInternal, path.string() + ": cannot serialise: " + e.what());
  }
  return WriteFileAtomic(path, text, force);
}

}  // namespace stereodist
