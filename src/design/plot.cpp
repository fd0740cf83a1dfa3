#include "stereodist/design/plot.h"

#include <fmt/printf.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <vector>

#include "stereodist/base/files.h"
#include "stereodist/io/image_codec.h"

namespace stereodist {

namespace {

struct Rgb {
  int r, g, b;
};

constexpr Rgb kBlack{0, 0, 0};
constexpr Rgb kGrid{220, 220, 220};
constexpr Rgb kCurve{31, 119, 180};
constexpr Rgb kBand{31, 119, 180};
constexpr Rgb kPoint{214, 39, 40};
constexpr Rgb kStep{44, 160, 44};

enum class Anchor { kStart, kMiddle, kEnd };

// A minimal drawing surface so that the PNG and the SVG figure come from one layout.
// Coordinates in pixels, origin top left.
class Canvas {
 public:
  virtual ~Canvas() = default;
  virtual void Polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) = 0;
  virtual void FillPolygon(const std::vector<cv::Point2d>& pts, Rgb c, double opacity) = 0;
  virtual void Dot(cv::Point2d p, double radius, Rgb c) = 0;
  // `p` is the baseline point at the anchor; vertical text reads bottom to top.
  virtual void Text(cv::Point2d p, const std::string& s, double size_px, Anchor a, bool vertical,
                    Rgb c) = 0;
};

class SvgCanvas : public Canvas {
 public:
  SvgCanvas(int w, int h) {
    out_ << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
         << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h
         << "\" viewBox=\"0 0 " << w << " " << h << "\">\n"
         << "<rect x=\"0\" y=\"0\" width=\"" << w << "\" height=\"" << h << "\" fill=\"white\"/>\n";
  }
  std::string Finish() {
    out_ << "</svg>\n";
    return out_.str();
  }
  void Polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override {
    out_ << "<polyline fill=\"none\" stroke=\"" << Color(c) << "\" stroke-width=\"" << width << "\""
         << (dashed ? " stroke-dasharray=\"8 5\"" : "") << " points=\"" << Points(pts) << "\"/>\n";
  }
  void FillPolygon(const std::vector<cv::Point2d>& pts, Rgb c, double opacity) override {
    out_ << "<polygon fill=\"" << Color(c) << "\" fill-opacity=\"" << opacity
         << "\" stroke=\"none\" points=\"" << Points(pts) << "\"/>\n";
  }
  void Dot(cv::Point2d p, double radius, Rgb c) override {
    out_ << "<circle cx=\"" << Num(p.x) << "\" cy=\"" << Num(p.y) << "\" r=\"" << radius
         << "\" fill=\"" << Color(c) << "\"/>\n";
  }
  void Text(cv::Point2d p, const std::string& s, double size_px, Anchor a, bool vertical,
            Rgb c) override {
    const char* anchor = a == Anchor::kStart ? "start" : a == Anchor::kMiddle ? "middle" : "end";
    out_ << "<text x=\"" << Num(p.x) << "\" y=\"" << Num(p.y)
         << "\" font-family=\"sans-serif\" font-size=\"" << size_px << "\" text-anchor=\"" << anchor
         << "\" fill=\"" << Color(c) << "\"";
    if (vertical) out_ << " transform=\"rotate(-90 " << Num(p.x) << " " << Num(p.y) << ")\"";
    out_ << ">" << Escape(s) << "</text>\n";
  }

 private:
  static std::string Num(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.2f", v);
    return buf;
  }
  static std::string Color(Rgb c) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
    return buf;
  }
  static std::string Points(const std::vector<cv::Point2d>& pts) {
    std::string s;
    for (const auto& p : pts) s += Num(p.x) + "," + Num(p.y) + " ";
    if (!s.empty()) s.pop_back();
    return s;
  }
  static std::string Escape(const std::string& s) {
    std::string o;
    for (char ch : s) {
      if (ch == '&') {
        o += "&amp;";
      } else if (ch == '<') {
        o += "&lt;";
      } else if (ch == '>') {
        o += "&gt;";
      } else {
        o += ch;
      }
    }
    return o;
  }
  std::ostringstream out_;
};

class MatCanvas : public Canvas {
 public:
  MatCanvas(int w, int h) : img_(h, w, CV_8UC3, cv::Scalar(255, 255, 255)) {}
  const cv::Mat& image() const { return img_; }

  void Polyline(const std::vector<cv::Point2d>& pts, Rgb c, double width, bool dashed) override {
    const int thickness = std::max(1, static_cast<int>(std::lround(width)));
    if (!dashed) {
      for (size_t i = 1; i < pts.size(); ++i) Segment(pts[i - 1], pts[i], c, thickness);
      return;
    }
    // Dashes of 8 px on, 5 px off along the path.
    double phase = 0.0;
    for (size_t i = 1; i < pts.size(); ++i) {
      cv::Point2d a = pts[i - 1], d = pts[i] - pts[i - 1];
      double len = std::hypot(d.x, d.y);
      double t = 0.0;
      while (t < len) {
        double period_pos = std::fmod(phase + t, 13.0);
        double run = period_pos < 8.0 ? 8.0 - period_pos : 13.0 - period_pos;
        double t1 = std::min(len, t + run);
        if (period_pos < 8.0) Segment(a + d * (t / len), a + d * (t1 / len), c, thickness);
        t = t1;
      }
      phase += len;
    }
  }
  void FillPolygon(const std::vector<cv::Point2d>& pts, Rgb c, double opacity) override {
    if (pts.size() < 3) return;
    std::vector<cv::Point> ip;
    for (const auto& p : pts) ip.push_back(Fixed(p));
    cv::Mat overlay = img_.clone();
    cv::fillPoly(overlay, std::vector<std::vector<cv::Point>>{ip}, Bgr(c), cv::LINE_AA, kShift);
    cv::addWeighted(overlay, opacity, img_, 1.0 - opacity, 0.0, img_);
  }
  void Dot(cv::Point2d p, double radius, Rgb c) override {
    cv::circle(img_, Fixed(p), static_cast<int>(radius * (1 << kShift)), Bgr(c), cv::FILLED,
               cv::LINE_AA, kShift);
  }
  void Text(cv::Point2d p, const std::string& s, double size_px, Anchor a, bool vertical,
            Rgb c) override {
    const int font = cv::FONT_HERSHEY_SIMPLEX;
    const double scale = size_px / 30.0;
    int baseline = 0;
    cv::Size ts = cv::getTextSize(s, font, scale, 1, &baseline);
    double shift = a == Anchor::kStart ? 0.0 : a == Anchor::kMiddle ? ts.width / 2.0 : ts.width;
    if (!vertical) {
      cv::putText(
          img_, s,
          cv::Point(static_cast<int>(std::lround(p.x - shift)), static_cast<int>(std::lround(p.y))),
          font, scale, Bgr(c), 1, cv::LINE_AA);
      return;
    }
    // Draw horizontally on a white patch, rotate it, and paste the dark pixels.
    cv::Mat patch(ts.height + baseline + 2, ts.width + 2, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(patch, s, cv::Point(1, ts.height + 1), font, scale, Bgr(c), 1, cv::LINE_AA);
    cv::Mat rotated;
    cv::rotate(patch, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    int x0 = static_cast<int>(std::lround(p.x)) - (ts.height + 1);
    int y0 = static_cast<int>(std::lround(p.y - (ts.width - shift))) - 1;
    cv::Rect dst(x0, y0, rotated.cols, rotated.rows);
    cv::Rect clipped = dst & cv::Rect(0, 0, img_.cols, img_.rows);
    if (clipped.empty()) return;
    cv::Mat src = rotated(clipped - dst.tl());
    cv::Mat gray;
    cv::cvtColor(src, gray, cv::COLOR_BGR2GRAY);
    src.copyTo(img_(clipped), gray < 250);
  }

 private:
  static constexpr int kShift = 4;  // sub-pixel bits for OpenCV drawing
  static cv::Scalar Bgr(Rgb c) { return cv::Scalar(c.b, c.g, c.r); }
  static cv::Point Fixed(cv::Point2d p) {
    return cv::Point(static_cast<int>(std::lround(p.x * (1 << kShift))),
                     static_cast<int>(std::lround(p.y * (1 << kShift))));
  }
  void Segment(cv::Point2d a, cv::Point2d b, Rgb c, int thickness) {
    cv::line(img_, Fixed(a), Fixed(b), Bgr(c), thickness, cv::LINE_AA, kShift);
  }
  cv::Mat img_;
};

// 1, 2, 2.5 or 5 times a power of ten, about range/target.
double NiceStep(double range, int target) {
  double raw = range / target;
  double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10.0 * p;
}

double NiceCeil(double v) {
  double step = NiceStep(v, 5);
  return std::ceil(v / step - 1e-9) * step;
}

std::string TickLabel(double v, double step) {
  char buf[32];
  int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  if (std::abs(step * std::pow(10.0, decimals) - std::round(step * std::pow(10.0, decimals))) >
      1e-6) {
    ++decimals;  // 2.5 steps need one more digit
  }
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// A rectangle of the figure with linear data axes.
struct Panel {
  double left, top, right, bottom;  // pixels
  double x_max, y_max;              // data ranges start at 0

  cv::Point2d Map(double x, double y) const {
    return {left + (right - left) * x / x_max, bottom - (bottom - top) * y / y_max};
  }
};

void DrawAxes(Canvas* c, const Panel& p, const std::string& x_label, const std::string& y_label) {
  const double xs = NiceStep(p.x_max, 8), ys = NiceStep(p.y_max, 6);
  for (double x = 0; x <= p.x_max * (1 + 1e-9); x += xs) {
    c->Polyline({p.Map(x, 0), p.Map(x, p.y_max)}, kGrid, 1, false);
    c->Text(p.Map(x, 0) + cv::Point2d(0, 18), TickLabel(x, xs), 13, Anchor::kMiddle, false, kBlack);
  }
  for (double y = 0; y <= p.y_max * (1 + 1e-9); y += ys) {
    c->Polyline({p.Map(0, y), p.Map(p.x_max, y)}, kGrid, 1, false);
    c->Text(p.Map(0, y) + cv::Point2d(-6, 5), TickLabel(y, ys), 13, Anchor::kEnd, false, kBlack);
  }
  c->Polyline({{p.left, p.top}, {p.left, p.bottom}, {p.right, p.bottom}}, kBlack, 1, false);
  c->Text({(p.left + p.right) / 2, p.bottom + 38}, x_label, 15, Anchor::kMiddle, false, kBlack);
  c->Text({p.left - 52, (p.top + p.bottom) / 2}, y_label, 15, Anchor::kMiddle, true, kBlack);
}

void DrawFigure(const DesignResult& r, const PlotLayout& l, int w, int h, Canvas* c) {
  const double f = r.focal_px, b = *r.baseline_m, sd = r.sigma_disparity_px;
  std::string title = "stereo design: f = " + fmt::sprintf("%.1f px", f) +
                      ", B = " + fmt::sprintf("%.1f mm", b * 1000.0) +
                      ", sigma_d = " + fmt::sprintf("%g px", sd);
  c->Text({w / 2.0, 24}, title, 17, Anchor::kMiddle, false, kBlack);

  const double left = 90, right = w - 30.0;
  const double split = 40 + (h - 40) * 0.58;
  Panel top{left, 50, right, split - 55, l.x_max_m, l.y_max_px};
  Panel bot{left, split + 5, right, h - 55.0, l.x_max_m, l.err_max_m};

  // Sample the curves densely in distance, denser near the camera where they bend.
  std::vector<double> zs;
  const int n = 400;
  for (int i = 0; i <= n; ++i) {
    double t = static_cast<double>(i) / n;
    zs.push_back(l.near_m * std::pow(l.far_m / l.near_m, t));
  }

  DrawAxes(c, top, "distance Z (m)", "disparity d (px)");
  std::vector<cv::Point2d> curve, band;
  for (double z : zs) curve.push_back(top.Map(z, std::min(l.y_max_px, f * b / z)));
  for (double z : zs) band.push_back(top.Map(z, std::min(l.y_max_px, f * b / z + sd)));
  for (auto it = zs.rbegin(); it != zs.rend(); ++it) {
    band.push_back(top.Map(*it, std::clamp(f * b / *it - sd, 0.0, l.y_max_px)));
  }
  c->FillPolygon(band, kBand, 0.30);
  c->Polyline(curve, kCurve, 2, false);
  c->Text({top.right - 8, top.top + 18}, "d = f B / Z, band: d +- sigma_d", 13, Anchor::kEnd, false,
          kCurve);
  if (r.max_disparity_px) {
    c->Polyline({top.Map(0, *r.max_disparity_px), top.Map(l.x_max_m, *r.max_disparity_px)}, kBlack,
                1, true);
    c->Text(top.Map(l.x_max_m, *r.max_disparity_px) + cv::Point2d(-6, -6),
            "search range " + fmt::sprintf("%g px", *r.max_disparity_px) + ", nearest " +
                fmt::sprintf("%.2f m", *r.min_depth_m),
            12, Anchor::kEnd, false, kBlack);
  }

  DrawAxes(c, bot, "distance Z (m)", "depth uncertainty (m)");
  std::vector<cv::Point2d> sigma_area, step_curve;
  sigma_area.push_back(bot.Map(zs.front(), 0));
  for (double z : zs) {
    sigma_area.push_back(bot.Map(z, std::min(l.err_max_m, SigmaDepthM(f, b, z, sd))));
    step_curve.push_back(bot.Map(z, std::min(l.err_max_m, DepthStepM(f, b, z))));
  }
  sigma_area.push_back(bot.Map(zs.back(), 0));
  c->FillPolygon(sigma_area, kBand, 0.30);
  std::vector<cv::Point2d> sigma_curve(sigma_area.begin() + 1, sigma_area.end() - 1);
  c->Polyline(sigma_curve, kCurve, 2, false);
  c->Polyline(step_curve, kStep, 2, true);
  c->Text({bot.left + 10, bot.top + 16}, "band: sigma_Z = Z^2 sigma_d / (f B)", 13, Anchor::kStart,
          false, kCurve);
  c->Text({bot.left + 10, bot.top + 34}, "dashed: one-pixel depth step Z^2 / (f B)", 13,
          Anchor::kStart, false, kStep);

  if (r.depth_m && r.disparity_px) {
    const double z = *r.depth_m, d = *r.disparity_px;
    cv::Point2d p = top.Map(z, std::min(d, l.y_max_px));
    c->Polyline({top.Map(z, 0), p, top.Map(0, std::min(d, l.y_max_px))}, kPoint, 1, true);
    // Horizontal error bar: the depth interval for +- sigma_d.
    c->Polyline({top.Map(std::max(0.0, z - *r.sigma_depth_m), d),
                 top.Map(std::min(l.x_max_m, z + *r.sigma_depth_m), d)},
                kPoint, 3, false);
    c->Dot(p, 5, kPoint);
    c->Text(p + cv::Point2d(10, -10),
            fmt::sprintf("d = %.2f px", d) + fmt::sprintf(" at Z = %.3f m", z) +
                fmt::sprintf(" +- %.3f m", *r.sigma_depth_m),
            14, Anchor::kStart, false, kPoint);
    cv::Point2d q = bot.Map(z, std::min(*r.sigma_depth_m, l.err_max_m));
    c->Polyline({bot.Map(z, 0), bot.Map(z, std::min(l.err_max_m, *r.depth_step_m))}, kPoint, 1,
                true);
    c->Dot(q, 5, kPoint);
  }
}

}  // namespace

bool PlotOptions::IsValid(std::string* error) const {
  if (width_px < 400 || height_px < 400 || width_px > 8000 || height_px > 8000) {
    if (error != nullptr) *error = "plot size must be between 400 and 8000 px on each side";
    return false;
  }
  return true;
}

Result<PlotLayout> ComputePlotLayout(const DesignResult& r) {
  if (!r.baseline_m || !(r.focal_px > 0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "--plot needs a baseline: give --baseline-mm, --baseline-m or --calib");
  }
  PlotLayout l;
  l.fb_px_m = r.focal_px * *r.baseline_m;
  double top_d = std::max(r.table_max_disparity_px, kDefaultTableMaxDisparityPx);
  if (r.max_disparity_px) top_d = std::max(top_d, *r.max_disparity_px * 1.1);
  if (r.disparity_px) top_d = std::max(top_d, *r.disparity_px * 1.15);
  l.y_max_px = NiceCeil(top_d);
  l.near_m = l.fb_px_m / l.y_max_px;
  double far = l.fb_px_m / kUsefulMinDisparityPx;
  if (r.depth_m) far = std::max(far, *r.depth_m * 1.15);
  l.x_max_m = NiceCeil(far);
  l.far_m = l.x_max_m;
  l.err_max_m = NiceCeil(DepthStepM(r.focal_px, *r.baseline_m, l.far_m) * 1.05);
  return l;
}

Result<std::string> RenderPlotSvg(const DesignResult& r, const PlotOptions& o) {
  std::string error;
  if (!o.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);
  Result<PlotLayout> l = ComputePlotLayout(r);
  if (!l) return l.error();
  SvgCanvas c(o.width_px, o.height_px);
  DrawFigure(r, *l, o.width_px, o.height_px, &c);
  return c.Finish();
}

Result<std::string> RenderPlotPng(const DesignResult& r, const PlotOptions& o) {
  std::string error;
  if (!o.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);
  Result<PlotLayout> l = ComputePlotLayout(r);
  if (!l) return l.error();
  MatCanvas c(o.width_px, o.height_px);
  DrawFigure(r, *l, o.width_px, o.height_px, &c);
  std::vector<uint8_t> bytes;
  if (Status s = EncodePng(c.image(), &bytes, 3); !s) {
    return MakeError(ErrorCode::kInternal, "PNG encoding of the plot failed: " + s.error().message);
  }
  return std::string(bytes.begin(), bytes.end());
}

Status WritePlot(const std::filesystem::path& path, const DesignResult& r, bool force,
                 const PlotOptions& o) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char ch) { return std::tolower(ch); });
  Result<std::string> data = ext == ".png" ? RenderPlotPng(r, o)
                             : ext == ".svg"
                                 ? RenderPlotSvg(r, o)
                                 : Result<std::string>(MakeError(
                                       ErrorCode::kInvalidArgument,
                                       path.string() + ": --plot file must end in .png or .svg"));
  if (!data) return data.error();
  return WriteFileAtomic(path, *data, force);
}

}  // namespace stereodist
