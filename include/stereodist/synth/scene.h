// Scene description for the ray caster: textured surfaces in the world (rectified left)
// frame, sampled through mip pyramids with a filter matched to the pixel footprint.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace stereodist::synth {

// A texture with its mip pyramid (Gaussian pyrDown), physical texel size, trilinear lookup.
// Immutable after construction; safe to use from any thread.
class MipTexture {
 public:
  // `image` CV_8UC3 (BGR) or CV_8UC1; `texel_m` is the size of one level-0 texel on the
  // surface (metres).
  MipTexture(const cv::Mat& image, double texel_m);

  // Colour (BGR, 0..255) at surface coordinates (s right, t down, metres from the top-left
  // corner of the image), filtered over a footprint of `footprint_m`. Clamps to the edge.
  cv::Vec3f Sample(double s_m, double t_m, double footprint_m) const;

  double width_m() const { return cols_ * texel_m_; }
  double height_m() const { return rows_ * texel_m_; }
  double texel_m() const { return texel_m_; }
  int cols() const { return cols_; }
  int rows() const { return rows_; }

 private:
  cv::Vec3f Bilinear(int level, float x, float y) const;
  std::vector<cv::Mat> levels_;  // CV_32FC3
  double texel_m_ = 1.0;
  int cols_ = 0;
  int rows_ = 0;
};

// One hit of a ray with a surface.
struct SurfaceHit {
  double t_m = 0.0;    // distance along the unit ray
  cv::Vec3f colour;    // BGR 0..255
  float alpha = 1.0f;  // coverage of the pixel footprint (antialiased edges), 0..1
};

// A surface the ray caster can intersect. Implementations are immutable and thread-safe.
class Surface {
 public:
  virtual ~Surface() = default;
  // Appends the hits of the ray o + t d (|d| = 1, t > 0) to `hits` (at most `max_hits`
  // total in the array); `pixel_angle_rad` is the angular size of the pixel (footprint).
  virtual void Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double pixel_angle_rad,
                         SurfaceHit* hits, int* n_hits, int max_hits) const = 0;
};

// A textured rectangle. `origin` is the world position of the texture's top-left corner,
// `u_axis` and `v_axis` the unit world directions of texture s (right) and t (down).
// If `infinite` the texture's edge texels extend forever (a background wall) and there are no
// edges; otherwise the rectangle ends with antialiased edges.
class TexturedPlane : public Surface {
 public:
  TexturedPlane(std::shared_ptr<const MipTexture> texture, const Eigen::Vector3d& origin,
                const Eigen::Vector3d& u_axis, const Eigen::Vector3d& v_axis, bool infinite);
  void Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double pixel_angle_rad,
                 SurfaceHit* hits, int* n_hits, int max_hits) const override;

 private:
  std::shared_ptr<const MipTexture> tex_;
  Eigen::Vector3d origin_, u_, v_, n_;
  bool infinite_;
};

// A head-shaped card: a section of a vertical cylinder (radius `radius_m`, convex towards the
// viewer) carrying a photo. Card-local frame: origin = the card's centre point on the surface,
// x right, y down, z away from the viewer; the cylinder axis is the line x = 0, z = radius.
// Surface coordinates: s = arc length from the centre (m), t = y (m).
// The card outline is a superellipse (|s|^3 + |t|^3 = 1 in units of the semi-axes) centred at
// (mask_s_m, mask_t_m) with semi-axes (mask_a_m, mask_b_m), cut to the photo's extent.
struct CardGeometry {
  double radius_m = 0.20;
  double mask_s_m = 0.0;
  double mask_t_m = -0.02;
  double mask_a_m = 0.14;
  double mask_b_m = 0.20;
  // Surface (s, t) of the photo's top-left corner: photo pixel (i, j) sits at
  // s = photo_s0_m + (i + 0.5) * texel, t = photo_t0_m + (j + 0.5) * texel.
  double photo_s0_m = 0.0;
  double photo_t0_m = 0.0;
};

class CylinderCard : public Surface {
 public:
  // `world_from_card` rotation and `centre_world` (the card-local origin in the world).
  CylinderCard(std::shared_ptr<const MipTexture> photo, const CardGeometry& geometry,
               const Eigen::Matrix3d& world_from_card, const Eigen::Vector3d& centre_world);
  void Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double pixel_angle_rad,
                 SurfaceHit* hits, int* n_hits, int max_hits) const override;

  // World point of surface coordinates (s, t).
  Eigen::Vector3d SurfacePoint(double s_m, double t_m) const;

 private:
  std::shared_ptr<const MipTexture> photo_;
  CardGeometry g_;
  Eigen::Matrix3d world_from_card_;
  Eigen::Vector3d centre_;
};

// A set of surfaces. Ray casting composites hits front to back by coverage.
class Scene {
 public:
  void Add(std::shared_ptr<const Surface> s) { surfaces_.push_back(std::move(s)); }
  // Colour seen along a ray (black where nothing is hit).
  cv::Vec3f Trace(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double pixel_angle_rad) const;
  // Distance along the ray to the first surface covering >= half the footprint.
  std::optional<double> FirstHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                 double pixel_angle_rad) const;

 private:
  std::vector<std::shared_ptr<const Surface>> surfaces_;
};

}  // namespace stereodist::synth
