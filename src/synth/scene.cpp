#include "stereodist/synth/scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace stereodist::synth {

namespace {
constexpr int kMaxHits = 8;
constexpr float kInvPow2[17] = {1.f,
                                0.5f,
                                0.25f,
                                0.125f,
                                0.0625f,
                                0.03125f,
                                0.015625f,
                                0.0078125f,
                                0.00390625f,
                                0.001953125f,
                                0.0009765625f,
                                0.00048828125f,
                                0.000244140625f,
                                1.220703125e-4f,
                                6.103515625e-5f,
                                3.0517578125e-5f,
                                1.52587890625e-5f};

float EdgeAlpha(double inside_m, double footprint_m) {
  // Coverage of a footprint-wide box filter by a straight edge `inside_m` inside.
  double a = 0.5 + inside_m / std::max(footprint_m, 1e-12);
  return static_cast<float>(std::clamp(a, 0.0, 1.0));
}
}  // namespace

MipTexture::MipTexture(const cv::Mat& image, double texel_m) : texel_m_(texel_m) {
  cv::Mat f;
  if (image.channels() == 1) {
    cv::cvtColor(image, f, cv::COLOR_GRAY2BGR);
  } else {
    f = image;
  }
  f.convertTo(f, CV_32FC3);
  cols_ = f.cols;
  rows_ = f.rows;
  levels_.push_back(f);
  // pyrDown centres level-k texel j on level-0 texel 2^k j, so all levels share one
  // continuous coordinate system (no drift between levels, which would bias geometry).
  while (levels_.back().cols > 2 && levels_.back().rows > 2 && levels_.size() < 16) {
    cv::Mat next;
    cv::pyrDown(levels_.back(), next, cv::Size(), cv::BORDER_REFLECT101);
    levels_.push_back(next);
  }
}

cv::Vec3f MipTexture::Bilinear(int level, float x, float y) const {
  const cv::Mat& m = levels_[level];
  const float fx = std::floor(x), fy = std::floor(y);
  const float ax = x - fx, ay = y - fy;
  int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  int x1 = x0 + 1, y1 = y0 + 1;
  x0 = std::clamp(x0, 0, m.cols - 1);
  x1 = std::clamp(x1, 0, m.cols - 1);
  y0 = std::clamp(y0, 0, m.rows - 1);
  y1 = std::clamp(y1, 0, m.rows - 1);
  const cv::Vec3f* r0 = m.ptr<cv::Vec3f>(y0);
  const cv::Vec3f* r1 = m.ptr<cv::Vec3f>(y1);
  cv::Vec3f top = r0[x0] * (1.f - ax) + r0[x1] * ax;
  cv::Vec3f bot = r1[x0] * (1.f - ax) + r1[x1] * ax;
  return top * (1.f - ay) + bot * ay;
}

cv::Vec3f MipTexture::Sample(double s_m, double t_m, double footprint_m) const {
  // Level-0 texel coordinates (centres at integers). Float is ample: textures are < 2^14
  // texels, so the coordinate error stays below 1e-3 texel.
  const float x0 = static_cast<float>(s_m / texel_m_ - 0.5);
  const float y0 = static_cast<float>(t_m / texel_m_ - 0.5);
  const int max_level = static_cast<int>(levels_.size()) - 1;
  const float lod =
      std::clamp(std::log2(std::max(static_cast<float>(footprint_m / texel_m_), 1e-6f)), 0.f,
                 static_cast<float>(max_level));
  const int l = std::min(static_cast<int>(lod), max_level);
  const float frac = lod - static_cast<float>(l);
  const float sc0 = kInvPow2[l];
  cv::Vec3f c0 = Bilinear(l, x0 * sc0, y0 * sc0);
  if (frac <= 1e-3f || l == max_level) return c0;
  const float sc1 = kInvPow2[l + 1];
  cv::Vec3f c1 = Bilinear(l + 1, x0 * sc1, y0 * sc1);
  return c0 * (1.f - frac) + c1 * frac;
}

TexturedPlane::TexturedPlane(std::shared_ptr<const MipTexture> texture,
                             const Eigen::Vector3d& origin, const Eigen::Vector3d& u_axis,
                             const Eigen::Vector3d& v_axis, bool infinite)
    : tex_(std::move(texture)),
      origin_(origin),
      u_(u_axis.normalized()),
      v_(v_axis.normalized()),
      infinite_(infinite) {
  n_ = u_.cross(v_).normalized();
}

void TexturedPlane::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                              double pixel_angle_rad, SurfaceHit* hits, int* n_hits,
                              int max_hits) const {
  if (*n_hits >= max_hits) return;
  const double dn = d.dot(n_);
  if (std::abs(dn) < 1e-9) return;
  const double t = (origin_ - o).dot(n_) / dn;
  if (t <= 1e-6) return;
  Eigen::Vector3d p = o + t * d - origin_;
  const double s = p.dot(u_), tt = p.dot(v_);
  // Footprint: the pixel's cone at distance t, stretched by the slant (geometric mean of the
  // two axes of the footprint ellipse, so slanted textures are neither aliased nor smeared).
  const double fp = t * pixel_angle_rad / std::sqrt(std::max(std::abs(dn), 0.05));
  float alpha = 1.f;
  if (!infinite_) {
    const double inside = std::min({s, tex_->width_m() - s, tt, tex_->height_m() - tt});
    alpha = EdgeAlpha(inside, fp);
    if (alpha <= 0.f) return;
  }
  SurfaceHit& h = hits[(*n_hits)++];
  h.t_m = t;
  h.alpha = alpha;
  h.colour = tex_->Sample(s, tt, fp);
}

CylinderCard::CylinderCard(std::shared_ptr<const MipTexture> photo, const CardGeometry& geometry,
                           const Eigen::Matrix3d& world_from_card,
                           const Eigen::Vector3d& centre_world)
    : photo_(std::move(photo)),
      g_(geometry),
      world_from_card_(world_from_card),
      centre_(centre_world) {}

Eigen::Vector3d CylinderCard::SurfacePoint(double s_m, double t_m) const {
  const double phi = s_m / g_.radius_m;
  Eigen::Vector3d local(g_.radius_m * std::sin(phi), t_m, g_.radius_m * (1.0 - std::cos(phi)));
  return centre_ + world_from_card_ * local;
}

void CylinderCard::Intersect(const Eigen::Vector3d& o_w, const Eigen::Vector3d& d_w,
                             double pixel_angle_rad, SurfaceHit* hits, int* n_hits,
                             int max_hits) const {
  const Eigen::Vector3d o = world_from_card_.transpose() * (o_w - centre_);
  const Eigen::Vector3d d = world_from_card_.transpose() * d_w;
  const double r = g_.radius_m;
  const double a = d.x() * d.x() + d.z() * d.z();
  if (a < 1e-12) return;
  const double oz = o.z() - r;
  const double b = 2.0 * (o.x() * d.x() + oz * d.z());
  const double c = o.x() * o.x() + oz * oz - r * r;
  const double disc = b * b - 4.0 * a * c;
  if (disc < 0) return;
  const double sq = std::sqrt(disc);
  const double roots[2] = {(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)};
  for (double t : roots) {
    if (*n_hits >= max_hits) return;
    if (t <= 1e-6) continue;
    Eigen::Vector3d p = o + t * d;
    if (p.z() >= r) continue;  // the card is only the front half of the cylinder
    const double tt = p.y();
    // Cheap rejection above and below the outline before the trigonometry.
    const double fp_max = t * pixel_angle_rad * 4.5;
    if (std::abs(tt - g_.mask_t_m) > g_.mask_b_m + fp_max) continue;
    const double phi = std::atan2(p.x(), r - p.z());
    const double s = r * phi;
    if (std::abs(s - g_.mask_s_m) > g_.mask_a_m + fp_max) continue;
    Eigen::Vector3d n(p.x() / r, 0.0, (p.z() - r) / r);
    const double cosang = std::abs(n.dot(d));
    const double fp = t * pixel_angle_rad / std::sqrt(std::max(cosang, 0.05));
    // Superellipse (exponent 3) outline: approximate signed distance via the level set.
    const double u = std::abs(s - g_.mask_s_m) / g_.mask_a_m;
    const double v = std::abs(tt - g_.mask_t_m) / g_.mask_b_m;
    const double lvl = std::cbrt(u * u * u + v * v * v);
    double inside = (1.0 - lvl) * std::min(g_.mask_a_m, g_.mask_b_m);
    const double ps = s - g_.photo_s0_m, pt = tt - g_.photo_t0_m;
    inside = std::min({inside, ps, photo_->width_m() - ps, pt, photo_->height_m() - pt});
    const float alpha = EdgeAlpha(inside, fp);
    if (alpha <= 0.f) continue;
    SurfaceHit& h = hits[(*n_hits)++];
    h.t_m = t;
    h.alpha = alpha;
    h.colour = photo_->Sample(ps, pt, fp);
  }
}

cv::Vec3f Scene::Trace(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                       double pixel_angle_rad) const {
  SurfaceHit hits[kMaxHits];
  int n = 0;
  for (const auto& s : surfaces_) s->Intersect(o, d, pixel_angle_rad, hits, &n, kMaxHits);
  if (n == 0) return cv::Vec3f(0, 0, 0);
  for (int i = 1; i < n; ++i) {  // insertion sort by distance; n is tiny
    for (int j = i; j > 0 && hits[j].t_m < hits[j - 1].t_m; --j) std::swap(hits[j], hits[j - 1]);
  }
  cv::Vec3f acc(0, 0, 0);
  float cover = 0.f;
  for (int i = 0; i < n && cover < 0.9999f; ++i) {
    const float w = (1.f - cover) * hits[i].alpha;
    acc += hits[i].colour * w;
    cover += w;
  }
  return acc;
}

std::optional<double> Scene::FirstHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                      double pixel_angle_rad) const {
  SurfaceHit hits[kMaxHits];
  int n = 0;
  for (const auto& s : surfaces_) s->Intersect(o, d, pixel_angle_rad, hits, &n, kMaxHits);
  std::optional<double> best;
  for (int i = 0; i < n; ++i) {
    if (hits[i].alpha >= 0.5f && (!best || hits[i].t_m < *best)) best = hits[i].t_m;
  }
  return best;
}

}  // namespace stereodist::synth
