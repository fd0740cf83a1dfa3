#include "stereodist/synth/generate.h"

#include <spdlog/spdlog.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/core/utility.hpp>

#include "output.h"
#include "stereodist/base/files.h"
#include "stereodist/capture/pairer.h"
#include "stereodist/io/pfm.h"
#include "stereodist/synth/textures.h"

namespace stereodist::synth {

namespace fs = std::filesystem;
using internal::FrameOutput;

namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

bool Fail(std::string* error, const std::string& m) {
  if (error) *error = m;
  return false;
}

constexpr double kDeg = M_PI / 180.0;

// Texture resolution of the background wall; texels stay finer than a pixel's footprint at
// the wall's distance for the default rig.
constexpr int kWallTexWidth = 1536;
constexpr int kWallTexHeight = 1152;

// A textured wall at depth `z_m` (world frame) covering both views with margin.
std::shared_ptr<TexturedPlane> MakeWall(const StereoRig& rig, double z_m, uint64_t seed,
                                        double contrast) {
  const RigSpec& s = rig.spec();
  const double f = rig.rect_focal_px();
  const double half_w =
      (std::max(rig.rect_cx_px(), s.width - rig.rect_cx_px()) / f * z_m + rig.baseline_m()) * 1.4;
  const double half_h = std::max(rig.rect_cy_px(), s.height - rig.rect_cy_px()) / f * z_m * 1.4;
  const double width_m = std::max(2 * half_w, 2 * half_h * kWallTexWidth / kWallTexHeight);
  auto tex = std::make_shared<MipTexture>(
      MakeProceduralTexture(kWallTexWidth, kWallTexHeight, seed, contrast),
      width_m / kWallTexWidth);
  Eigen::Vector3d origin(-width_m / 2 + rig.baseline_m() / 2, -tex->height_m() / 2, z_m);
  return std::make_shared<TexturedPlane>(tex, origin, Eigen::Vector3d::UnitX(),
                                         Eigen::Vector3d::UnitY(), true);
}

// One camera's image of a moving scene captured at `frame` (left frame periods; the centre
// row's exposure midpoint): with a rolling shutter each band of rows is rendered at its own
// instant, with an exposure time each band averages sub-frames spread over it.
template <typename SceneAt>
cv::Mat RenderAtCapture(const Renderer& renderer, const CommonOptions& o, double frame,
                        const SceneAt& scene_at) {
  if (o.rolling_shutter_ms <= 0 && o.exposure_ms <= 0) return renderer.Render(scene_at(frame));
  const int h = renderer.camera().height(), w = renderer.camera().width();
  const int band = o.rolling_shutter_ms > 0 ? 8 : h;
  const int samples =
      o.exposure_ms > 0 ? std::clamp(static_cast<int>(std::ceil(o.exposure_ms)) + 1, 3, 9) : 1;
  const double frames_per_ms = o.fps * 1e-3;
  cv::Mat out = cv::Mat::zeros(h, w, CV_32FC3);
  for (int y0 = 0; y0 < h; y0 += band) {
    const int y1 = std::min(h, y0 + band);
    const double row_frac = h > 1 ? (0.5 * (y0 + y1 - 1)) / (h - 1) - 0.5 : 0.0;
    const double t_row = frame + row_frac * o.rolling_shutter_ms * frames_per_ms;
    for (int k = 0; k < samples; ++k) {
      const double t = t_row + ((k + 0.5) / samples - 0.5) * o.exposure_ms * frames_per_ms;
      renderer.RenderRowsInto(scene_at(t), y0, y1, 1.0f / samples, &out);
    }
  }
  return out;
}

double Triangle(double p) {
  p -= std::floor(p);
  return 1.0 - std::abs(2.0 * p - 1.0);
}

// Card outline relative to the face box: a head-and-neck shaped superellipse.
CardGeometry CardFor(const FacePhoto& photo, const FacesOptions& o) {
  CardGeometry g;
  const double fw = o.face_width_m;
  g.radius_m = o.card_radius_m;
  g.mask_s_m = 0.0;
  g.mask_t_m = -0.08 * fw;
  g.mask_a_m = 0.85 * fw;
  g.mask_b_m = 1.15 * fw;
  const cv::Rect2d& b = photo.face_box_px;
  g.photo_s0_m = -(b.x + b.width / 2.0) * photo.texel_m;
  g.photo_t0_m = -(b.y + b.height / 2.0) * photo.texel_m;
  return g;
}

}  // namespace

bool CommonOptions::IsValid(std::string* error) const {
  if (out_dir.empty()) return Fail(error, "--out: an output directory is required");
  std::string e;
  if (!rig.IsValid(&e)) return Fail(error, "rig: " + e);
  if (!left_sensor.IsValid(&e)) return Fail(error, "left sensor: " + e);
  if (!right_sensor.IsValid(&e)) return Fail(error, "right sensor: " + e);
  if (!(fps > 0.5 && fps <= 1000)) return Fail(error, "fps must be in (0.5, 1000]");
  if (jpeg_quality < 1 || jpeg_quality > 100)
    return Fail(error, "--jpeg-quality must be in 1..100");
  const double period_ms = 1e3 / fps;
  if (!(std::abs(right_skew_ms) <= 0.5 * period_ms)) {
    return Fail(error, "--skew-ms must be within +-half a frame period");
  }
  if (!(std::abs(right_clock_ppm) <= 20000))
    return Fail(error, "--clock-ppm must be within +-20000");
  if (!(std::abs(timestamp_offset_ms) <= period_ms)) {
    return Fail(error, "--timestamp-offset-ms must be within +-one frame period");
  }
  if (!(timestamp_jitter_ms >= 0 && 3 * timestamp_jitter_ms < 0.25 * period_ms)) {
    return Fail(error,
                "--timestamp-jitter-ms must be >= 0 and 3 sigma below a quarter frame period");
  }
  if (!(rolling_shutter_ms >= 0 && rolling_shutter_ms <= period_ms)) {
    return Fail(error, "--rolling-shutter-ms must be in [0, one frame period]");
  }
  if (!(exposure_ms >= 0 && exposure_ms <= period_ms)) {
    return Fail(error, "--exposure-ms must be in [0, one frame period]");
  }
  return true;
}

bool FacesOptions::IsValid(std::string* error) const {
  if (!common.IsValid(error)) return false;
  if (frames < 1 || frames > 100000) return Fail(error, "--frames must be in 1..100000");
  if (faces < 0 || faces > 2) return Fail(error, "--faces must be 0, 1 or 2");
  if (!(min_depth_m >= 0.25)) return Fail(error, "--min-depth-m must be >= 0.25");
  if (!(max_depth_m > min_depth_m))
    return Fail(error, "--max-depth-m must be greater than --min-depth-m");
  if (!(max_depth_m <= 20.0)) return Fail(error, "--max-depth-m must be <= 20");
  if (!(face_width_m > 0.05 && face_width_m < 0.5))
    return Fail(error, "face width must be in (0.05, 0.5) m");
  if (!(card_radius_m > 0.6 * face_width_m))
    return Fail(error, "card radius too small for the face");
  if (!(background_depth_m > max_depth_m + 0.3)) {
    return Fail(error, "background depth must be at least 0.3 m beyond --max-depth-m");
  }
  if (!(max_yaw_deg >= 0 && max_yaw_deg <= 45))
    return Fail(error, "max yaw must be in [0, 45] deg");
  if (!faults.IsValid(common, error)) return false;
  if (right_sensor_end) {
    std::string e;
    if (!right_sensor_end->IsValid(&e)) return Fail(error, "right sensor at the end: " + e);
  }
  if (motion != "sweep" && motion != "walk" && motion != "stills" && motion != "path")
    return Fail(error, "--motion '" + motion + "' is not one of sweep, walk, stills, path");
  if (motion != "sweep" && faces != 1)
    return Fail(error, "--motion " + motion + " renders one face");
  if (motion == "path") {
    for (const auto* keys : {&path_x, &path_z}) {
      if (keys->empty() || keys->front().t_s != 0.0)
        return Fail(error, "path motion: keys must start at t = 0");
      for (size_t i = 1; i < keys->size(); ++i) {
        if (!((*keys)[i].t_s > (*keys)[i - 1].t_s))
          return Fail(error, "path motion: key times must increase");
      }
    }
    for (const PathKey& k : path_x) {
      if (!(std::abs(k.value) <= 1.0)) return Fail(error, "path motion: x keys must be in -1..1");
    }
    for (const PathKey& k : path_z) {
      if (!(k.value >= min_depth_m && k.value <= max_depth_m))
        return Fail(error, "path motion: depth keys must be in the depth range");
    }
  }
  if (!(lateral_speed_mps >= 0 && lateral_speed_mps <= 1.0))
    return Fail(error, "--lateral-speed-mps must be in [0, 1]");
  if (!(depth_speed_mps >= 0 && depth_speed_mps <= 1.0))
    return Fail(error, "--depth-speed-mps must be in [0, 1]");
  return true;
}

std::vector<PairCapture> PairCaptures(const CommonOptions& o, int left_frames) {
  const double period_s = 1.0 / o.fps;
  const double right_period_s = period_s * (1.0 + o.right_clock_ppm * 1e-6);
  const double skew0_s = o.right_skew_ms * 1e-3;
  std::vector<PairCapture> out;
  out.reserve(static_cast<size_t>(left_frames));
  // Right frame k is captured at skew0 + k * right_period; its sequence number is k rebased so
  // that the first pair's right frame is 0.
  int64_t k0 = 0;
  bool have_k0 = false;
  int64_t last_k = std::numeric_limits<int64_t>::min();
  for (int i = 0; i < left_frames; ++i) {
    const double tl = i * period_s;
    const int64_t k = std::llround((tl - skew0_s) / right_period_s);
    if (k <= last_k) continue;  // that right frame is taken: this left frame goes unpaired
    if (!have_k0) {
      k0 = k;
      have_k0 = true;
    }
    last_k = k;
    PairCapture c;
    c.left_sequence = static_cast<uint64_t>(i);
    c.right_sequence = static_cast<uint64_t>(k - k0);
    c.left_s = tl;
    c.right_s = skew0_s + static_cast<double>(k) * right_period_s;
    out.push_back(c);
  }
  return out;
}

bool CaptureFaults::Active() const {
  return drop_rate > 0 || drop_one_camera_rate > 0 || !timestamp_offset_steps.empty() ||
         live_pairing;
}

bool CaptureFaults::IsValid(const CommonOptions& common, std::string* error) const {
  const double period_ms = 1e3 / common.fps;
  if (!(drop_rate >= 0 && drop_one_camera_rate >= 0 && drop_rate + drop_one_camera_rate <= 0.5))
    return Fail(error, "--drop-rate plus --drop-one-camera-rate must be in [0, 0.5]");
  if (drop_burst < 1 || drop_burst > 30) return Fail(error, "--drop-burst must be in 1..30");
  if (!(pair_tolerance_ms < 0 || (pair_tolerance_ms > 0 && pair_tolerance_ms <= period_ms)))
    return Fail(error, "--pair-tolerance-ms must be in (0, one frame period], or < 0");
  double offset_ms = common.timestamp_offset_ms;
  for (size_t i = 0; i < timestamp_offset_steps.size(); ++i) {
    const OffsetStep& st = timestamp_offset_steps[i];
    if (!(st.t_s >= 0 && st.t_s <= 1e5) || (i && !(st.t_s > timestamp_offset_steps[i - 1].t_s)))
      return Fail(error, "--timestamp-offset-steps: times must be >= 0 and increasing");
    // Stamps stay increasing (a step back by half a period could reorder them).
    if (!(std::abs(st.delta_ms) < 0.5 * period_ms))
      return Fail(error, "--timestamp-offset-steps: a step must be under half a frame period");
    offset_ms += st.delta_ms;
    if (!(std::abs(offset_ms) <= period_ms))
      return Fail(error, "--timestamp-offset-steps: the offset must stay within +-one period");
  }
  return true;
}

double TimestampOffsetMsAt(const CommonOptions& common, const CaptureFaults& faults, double t_s) {
  double ms = common.timestamp_offset_ms;
  for (const OffsetStep& st : faults.timestamp_offset_steps) {
    if (t_s >= st.t_s) ms += st.delta_ms;
  }
  return ms;
}

namespace {

// Lost frames of `frames` consecutive ones: gaps of 1..burst frames (uniform), at least one
// frame apart, starting with the probability that loses `rate` of the frames on average.
std::vector<bool> DropPattern(int64_t frames, double rate, int burst, uint64_t seed) {
  std::vector<bool> lost(static_cast<size_t>(frames), false);
  if (rate <= 0) return lost;
  cv::RNG rng(seed);
  const double mean_len = 0.5 * (1 + burst);
  const double p_start = std::min(1.0, rate / (mean_len * (1.0 - rate)));
  for (int64_t i = 0; i < frames; ++i) {
    if (rng.uniform(0.0, 1.0) >= p_start) continue;
    const int len = rng.uniform(1, burst + 1);
    for (int64_t j = i; j < std::min(frames, i + len); ++j) lost[static_cast<size_t>(j)] = true;
    i += len;  // the frame after a gap arrives
  }
  return lost;
}

}  // namespace

std::vector<PairCapture> LivePairCaptures(const CommonOptions& o, const CaptureFaults& faults,
                                          int left_frames, std::array<int, 2>* lost_count) {
  const double period_s = 1.0 / o.fps;
  const double right_period_s = period_s * (1.0 + o.right_clock_ppm * 1e-6);
  const double skew0_s = o.right_skew_ms * 1e-3;
  // Two frames past the end on each side let the pairer settle the last pairs.
  const int n_left = left_frames + 2;
  const int64_t k_lo =
      static_cast<int64_t>(std::floor((-0.5 * period_s - skew0_s) / right_period_s));
  const int64_t k_hi =
      static_cast<int64_t>(std::ceil(((n_left - 1) * period_s - skew0_s) / right_period_s)) + 1;
  // Pairs that never arrive (both frames lost), then what each camera loses on its own.
  const std::vector<bool> pair_lost =
      DropPattern(left_frames, faults.drop_rate, faults.drop_burst, MixSeed(o.seed, 0xD809));
  std::vector<bool> left_lost =
      DropPattern(n_left, faults.drop_one_camera_rate, faults.drop_burst, MixSeed(o.seed, 0xD80A));
  std::vector<bool> right_lost = DropPattern(k_hi - k_lo + 1, faults.drop_one_camera_rate,
                                             faults.drop_burst, MixSeed(o.seed, 0xD80B));
  for (int i = 0; i < left_frames; ++i) {
    if (!pair_lost[static_cast<size_t>(i)]) continue;
    left_lost[static_cast<size_t>(i)] = true;
    // The right frame captured nearest this left frame.
    const int64_t k = std::llround((i * period_s - skew0_s) / right_period_s);
    if (k >= k_lo && k <= k_hi) right_lost[static_cast<size_t>(k - k_lo)] = true;
  }
  if (lost_count) {
    // Frames of the session's span: the left frames, the right ones captured within half a
    // period of them.
    *lost_count = {0, 0};
    for (int i = 0; i < left_frames; ++i) (*lost_count)[0] += left_lost[static_cast<size_t>(i)];
    for (int64_t k = k_lo; k <= k_hi; ++k) {
      const double t = skew0_s + static_cast<double>(k) * right_period_s;
      if (t >= -0.5 * period_s && t < (left_frames - 0.5) * period_s)
        (*lost_count)[1] += right_lost[static_cast<size_t>(k - k_lo)];
    }
  }
  // Each camera's frames in capture order with their stamps (jitter clamped to 3 sigma so the
  // stamps of a side stay increasing); every frame draws its jitter, lost or not.
  struct Shot {
    double capture_s;
    int64_t stamp_ns;
    int64_t index;
    int side;
  };
  cv::RNG rng(MixSeed(o.seed, 0x7158));
  const double sigma_ns = o.timestamp_jitter_ms * 1e6;
  auto jitter = [&]() { return std::clamp(rng.gaussian(1.0), -3.0, 3.0) * sigma_ns; };
  std::vector<Shot> shots;
  for (int i = 0; i < n_left; ++i) {
    const double t = i * period_s;
    const int64_t stamp = o.timestamp_base_ns + std::llround(t * 1e9 + jitter());
    if (!left_lost[static_cast<size_t>(i)]) shots.push_back({t, stamp, i, 0});
  }
  for (int64_t k = k_lo; k <= k_hi; ++k) {
    const double t = skew0_s + static_cast<double>(k) * right_period_s;
    const double offset_ms = TimestampOffsetMsAt(o, faults, t);
    const int64_t stamp = o.timestamp_base_ns + std::llround(t * 1e9 + offset_ms * 1e6 + jitter());
    if (!right_lost[static_cast<size_t>(k - k_lo)]) shots.push_back({t, stamp, k, 1});
  }
  // Frames reach the pairer in the order they are captured (the same latency on both).
  std::stable_sort(shots.begin(), shots.end(),
                   [](const Shot& a, const Shot& b) { return a.capture_s < b.capture_s; });

  PairerOptions po;
  po.nominal_period_ms = period_s * 1e3;
  po.tolerance_ms = faults.pair_tolerance_ms > 0 ? faults.pair_tolerance_ms : 0.5e3 * period_s;
  Pairer pairer(po);
  std::vector<StereoFrame> pairs;
  for (const Shot& s : shots) {
    Frame f;
    f.sequence = static_cast<uint64_t>(s.index - (s.side ? k_lo : 0));
    f.timestamp_ns = s.stamp_ns;
    pairer.Push(s.side ? Pairer::kRight : Pairer::kLeft, std::move(f), &pairs);
  }
  std::vector<PairCapture> out;
  for (const StereoFrame& p : pairs) {
    if (p.left.sequence >= static_cast<uint64_t>(left_frames)) break;
    PairCapture c;
    c.left_sequence = p.left.sequence;
    c.right_sequence = p.right.sequence;
    c.left_s = static_cast<double>(p.left.sequence) * period_s;
    c.right_s = skew0_s +
                static_cast<double>(static_cast<int64_t>(p.right.sequence) + k_lo) * right_period_s;
    c.stamped = true;
    c.left_stamp_ns = p.left.timestamp_ns;
    c.right_stamp_ns = p.right.timestamp_ns;
    out.push_back(c);
  }
  return out;
}

bool ChessboardOptions::IsValid(std::string* error) const {
  if (!common.IsValid(error)) return false;
  if (cols < 2 || rows < 2 || cols > 40 || rows > 40)
    return Fail(error, "--board: inner corners must be 2..40 each way");
  if (cols == rows && !charuco)
    return Fail(error,
                "--board: use different column and row counts (a square board is ambiguous)");
  if (!(turned_fraction >= 0 && turned_fraction <= 1))
    return Fail(error, "--turned-fraction must be in [0, 1]");
  if (charuco && !(marker_m > 0 && marker_m < square_m))
    return Fail(error, "--marker-mm must be above 0 and below --square-mm");
  if (charuco && !(min_visible_fraction > 0 && min_visible_fraction <= 1))
    return Fail(error, "--min-visible must be in (0, 1]");
  if (!(square_m >= 0.002 && square_m <= 0.5))
    return Fail(error, "--square-mm must be in [2, 500]");
  if (views < 1 || views > 1000) return Fail(error, "--views must be in 1..1000");
  if (!(min_distance_m > 0.1 && max_distance_m > min_distance_m))
    return Fail(error, "board distance range is empty");
  if (!(max_tilt_deg >= 0 && max_tilt_deg <= 60))
    return Fail(error, "max tilt must be in [0, 60] deg");
  if (!(background_depth_m > max_distance_m + 0.3))
    return Fail(error, "background must be behind the board");
  return true;
}

bool PlanesOptions::IsValid(std::string* error) const {
  if (!common.IsValid(error)) return false;
  if (common.images) return Fail(error, "planes: --images is not supported");
  return true;
}

namespace {

// Six per-face phases (radians) derived from the seed.
std::array<double, 6> FacePhases(uint64_t seed, int face) {
  cv::RNG rng(MixSeed(seed, 1000 + face));
  std::array<double, 6> ph;
  for (double& v : ph) v = rng.uniform(0.0, 2 * M_PI);
  return ph;
}

// Depth of face `face` at `frame`: one min -> max -> min sweep over the sequence (uniform in
// depth), face 1 half a period out of phase, with smooth and per-frame jitter of ~2 %.
double FaceDepth(const FacesOptions& o, int frame, int face) {
  const double p = (frame + 0.5) / o.frames;
  const std::array<double, 6> ph = FacePhases(o.common.seed, face);
  cv::RNG frame_rng(MixSeed(o.common.seed, 2000 + face, frame));
  double z = o.min_depth_m + (o.max_depth_m - o.min_depth_m) * Triangle(p + 0.5 * face);
  z *= 1.0 + 0.012 * std::sin(2 * M_PI * 3.3 * p + ph[0]) +
       0.006 * std::sin(2 * M_PI * 7.7 * p + ph[1]) +
       0.004 * std::clamp(frame_rng.gaussian(1.0), -3.0, 3.0);
  return std::clamp(z, o.min_depth_m, o.max_depth_m);
}

}  // namespace

namespace {

// The visible range of the face centre at depth z: u (px, rectified left) such that the
// face box plus a margin is inside both rectified views; likewise v.
struct VisibleRange {
  double u_lo, u_hi, v_lo, v_hi;
};
VisibleRange Visible(const FacesOptions& o, const StereoRig& rig, double z) {
  const double f = rig.rect_focal_px();
  const int w = rig.spec().width, h = rig.spec().height;
  const double margin_px = 4.0;
  const double half_box_m = 0.55 * o.face_width_m + 0.01;
  const double hw = f * half_box_m / z;
  return {margin_px + f * rig.baseline_m() / z + hw, w - 1 - margin_px - hw, margin_px + hw,
          h - 1 - margin_px - hw};
}

// Walk: smooth motion with seeded phases; `t_s` seconds since the first left frame.
FacePose WalkPose(const FacesOptions& o, const StereoRig& rig, double t_s) {
  const std::array<double, 6> ph = FacePhases(o.common.seed, 0);
  const double f = rig.rect_focal_px(), cx = rig.rect_cx_px(), cy = rig.rect_cy_px();
  // Depth: 0.75 cos(w t) + 0.25 cos(2.3 w t) spans [-1, 1] at most; peak speed <= 1.325 A w.
  const double az = 0.5 * (o.max_depth_m - o.min_depth_m),
               zc = 0.5 * (o.max_depth_m + o.min_depth_m);
  const double wz = o.depth_speed_mps / (1.325 * std::max(az, 1e-6));
  const double z =
      zc - az * (0.75 * std::cos(wz * t_s + ph[0]) + 0.25 * std::cos(2.3 * wz * t_s + ph[1]));
  // Sideways: the x range visible at the nearest depth (the narrowest in metres).
  const VisibleRange r = Visible(o, rig, o.min_depth_m);
  const double x_lo = (r.u_lo - cx) / f * o.min_depth_m, x_hi = (r.u_hi - cx) / f * o.min_depth_m;
  const double y_lo = (r.v_lo - cy) / f * o.min_depth_m, y_hi = (r.v_hi - cy) / f * o.min_depth_m;
  const double ax = 0.45 * std::max(x_hi - x_lo, 0.0), xc = 0.5 * (x_lo + x_hi);
  // 0.7 sin(w t) + 0.3 sin(2.9 w t): peak speed <= 1.57 A w.
  const double wx = o.lateral_speed_mps / (1.57 * std::max(ax, 1e-6));
  const double x =
      xc + ax * (0.7 * std::sin(wx * t_s + ph[2]) + 0.3 * std::sin(2.9 * wx * t_s + ph[3]));
  // A slow nod up and down, at most a third of the sideways speed.
  const double ay = 0.3 * std::max(y_hi - y_lo, 0.0), yc = 0.5 * (y_lo + y_hi);
  const double wy = o.lateral_speed_mps / (3.0 * std::max(ay, 1e-6));
  const double y = yc + ay * std::sin(wy * t_s + ph[4]);
  FacePose pose;
  pose.centre_world = Eigen::Vector3d(x, y, z);
  pose.yaw_rad =
      std::atan2(x - rig.baseline_m() / 2, z) + o.max_yaw_deg * kDeg * std::sin(0.6 * t_s + ph[5]);
  return pose;
}

// Value of a path at `t_s`: a cosine ease between consecutive keys, held after the last.
double PathValue(const std::vector<PathKey>& keys, double t_s) {
  if (t_s <= keys.front().t_s) return keys.front().value;
  for (size_t i = 1; i < keys.size(); ++i) {
    if (t_s < keys[i].t_s) {
      const double u = (t_s - keys[i - 1].t_s) / (keys[i].t_s - keys[i - 1].t_s);
      return keys[i - 1].value +
             (keys[i].value - keys[i - 1].value) * 0.5 * (1 - std::cos(M_PI * u));
    }
  }
  return keys.back().value;
}

// Path: sideways and depth from the keys, the nod and head turn of the walk.
FacePose PathPose(const FacesOptions& o, const StereoRig& rig, double t_s) {
  const std::array<double, 6> ph = FacePhases(o.common.seed, 0);
  const double f = rig.rect_focal_px(), cx = rig.rect_cx_px(), cy = rig.rect_cy_px();
  const VisibleRange r = Visible(o, rig, o.min_depth_m);
  const double x_lo = (r.u_lo - cx) / f * o.min_depth_m, x_hi = (r.u_hi - cx) / f * o.min_depth_m;
  const double y_lo = (r.v_lo - cy) / f * o.min_depth_m, y_hi = (r.v_hi - cy) / f * o.min_depth_m;
  const double ax = 0.45 * std::max(x_hi - x_lo, 0.0), xc = 0.5 * (x_lo + x_hi);
  const double x = xc + ax * PathValue(o.path_x, t_s);
  const double z = PathValue(o.path_z, t_s);
  const double ay = 0.3 * std::max(y_hi - y_lo, 0.0), yc = 0.5 * (y_lo + y_hi);
  const double wy = o.lateral_speed_mps / (3.0 * std::max(ay, 1e-6));
  const double y = yc + ay * std::sin(wy * t_s + ph[4]);
  FacePose pose;
  pose.centre_world = Eigen::Vector3d(x, y, z);
  pose.yaw_rad =
      std::atan2(x - rig.baseline_m() / 2, z) + o.max_yaw_deg * kDeg * std::sin(0.6 * t_s + ph[5]);
  return pose;
}

FacePose SweepPose(const FacesOptions& o, const StereoRig& rig, int frame, int face);

// Stills: pair `pair`'s face, still, at a depth drawn uniformly from the range and at a
// pixel drawn uniformly from the left camera's raw image, kept if the face box (with a margin)
// is inside both cameras' raw images and both rectified images.
FacePose StillPose(const FacesOptions& o, const StereoRig& rig, int pair) {
  cv::RNG rng(MixSeed(o.common.seed, 3000, static_cast<uint64_t>(pair)));
  const RigSpec& spec = rig.spec();
  const cv::Mat& p2 = rig.calibration().P2;
  const double margin_px = 4.0, half_box_m = 0.55 * o.face_width_m + 0.01;
  auto inside = [&](const Eigen::Vector2d& px) {
    return px.x() >= margin_px && px.y() >= margin_px && px.x() <= spec.width - 1 - margin_px &&
           px.y() <= spec.height - 1 - margin_px;
  };
  auto visible = [&](const Eigen::Vector3d& c) {
    for (int i = 0; i < 9; ++i) {
      const Eigen::Vector3d q = c + half_box_m * Eigen::Vector3d(i % 3 - 1, i / 3 - 1, 0);
      for (int cam = 0; cam < 2; ++cam) {
        const auto px = rig.camera(cam).Project(q);
        if (!px || !inside(*px)) return false;
      }
      if (!inside(rig.ProjectRectifiedLeft(q))) return false;
      const double w = p2.at<double>(2, 2) * q.z();
      const Eigen::Vector2d r(
          (p2.at<double>(0, 0) * q.x() + p2.at<double>(0, 2) * q.z() + p2.at<double>(0, 3)) / w,
          (p2.at<double>(1, 1) * q.y() + p2.at<double>(1, 2) * q.z()) / w);
      if (!inside(r)) return false;
    }
    return true;
  };
  FacePose pose;
  for (int attempt = 0; attempt < 10000; ++attempt) {
    const double z = rng.uniform(o.min_depth_m, o.max_depth_m);
    // One draw per statement, row first: x86-64's order of the arguments this was drawn as (a
    // call's argument order is the compiler's; arm64's GCC takes the column first).
    const double py = rng.uniform(0.0, spec.height - 1.0);
    const Eigen::Vector2d px(rng.uniform(0.0, spec.width - 1.0), py);
    const auto ray = rig.camera(0).RayWorld(px);
    if (!ray || !(ray->z() > 0)) continue;
    const Eigen::Vector3d c = *ray * (z / ray->z());
    if (!visible(c)) continue;
    pose.centre_world = c;
    pose.yaw_rad =
        std::atan2(c.x() - rig.baseline_m() / 2, z) + rng.uniform(-1.0, 1.0) * o.max_yaw_deg * kDeg;
    return pose;
  }
  // No place in view at that depth range (a rig whose views hardly overlap): in front.
  pose.centre_world = Eigen::Vector3d(rig.baseline_m() / 2, 0, o.min_depth_m);
  return pose;
}

}  // namespace

// The sideways amplitude of a path: x keys are fractions of it (see PathPose).
double PathLateralAmplitudeM(const FacesOptions& o, const StereoRig& rig) {
  const double f = rig.rect_focal_px();
  const VisibleRange r = Visible(o, rig, o.min_depth_m);
  return 0.45 * std::max((r.u_hi - r.u_lo) / f * o.min_depth_m, 0.0);
}

SensorSpec RightSensorAt(const FacesOptions& o, double t_s) {
  if (!o.right_sensor_end) return o.common.right_sensor;
  const double run_s = std::max(o.frames - 1, 1) / o.common.fps;
  const double a = std::clamp(t_s / run_s, 0.0, 1.0);
  const SensorSpec& s0 = o.common.right_sensor;
  const SensorSpec& s1 = *o.right_sensor_end;
  SensorSpec s = s0;
  s.gain = s0.gain + a * (s1.gain - s0.gain);
  s.offset_dn = s0.offset_dn + a * (s1.offset_dn - s0.offset_dn);
  s.gamma = s0.gamma + a * (s1.gamma - s0.gamma);
  s.noise_dn = s0.noise_dn + a * (s1.noise_dn - s0.noise_dn);
  return s;
}

double LateralMotionStartS(const FacesOptions& o) {
  if (o.motion != "path") return 0.0;
  for (size_t i = 1; i < o.path_x.size(); ++i) {
    if (o.path_x[i].value != o.path_x[i - 1].value) return o.path_x[i - 1].t_s;
  }
  return std::numeric_limits<double>::infinity();
}

FacePose FaceTrajectory(const FacesOptions& o, const StereoRig& rig, double frame, int face) {
  if (o.motion == "walk") return WalkPose(o, rig, frame / o.common.fps);
  if (o.motion == "stills") return StillPose(o, rig, static_cast<int>(std::lround(frame)));
  if (o.motion == "path") return PathPose(o, rig, frame / o.common.fps);
  const double f0 = std::floor(frame);
  const double a = frame - f0;
  const FacePose p0 = SweepPose(o, rig, static_cast<int>(f0), face);
  if (a == 0.0) return p0;
  const FacePose p1 = SweepPose(o, rig, static_cast<int>(f0) + 1, face);
  FacePose p;
  p.centre_world = (1 - a) * p0.centre_world + a * p1.centre_world;
  p.yaw_rad = (1 - a) * p0.yaw_rad + a * p1.yaw_rad;
  return p;
}

namespace {

FacePose SweepPose(const FacesOptions& o, const StereoRig& rig, int frame, int face) {
  const double p = (frame + 0.5) / o.frames;
  const double two_pi = 2 * M_PI;
  const std::array<double, 6> ph = FacePhases(o.common.seed, face);
  const double z = FaceDepth(o, frame, face);

  // Lateral: where the face box (plus margin) is inside both rectified images.
  const double f = rig.rect_focal_px(), cx = rig.rect_cx_px(), cy = rig.rect_cy_px();
  const double b = rig.baseline_m();
  const int w = rig.spec().width, h = rig.spec().height;
  const double margin_px = 4.0;
  const double half_box_m = 0.55 * o.face_width_m + 0.01;
  const double card_half_m = 0.85 * o.face_width_m;
  auto u_range = [&](double zz, double* lo, double* hi) {
    const double hw = f * half_box_m / zz;
    *lo = margin_px + f * b / zz + hw;
    *hi = w - 1 - margin_px - hw;
  };
  const double sx =
      std::sin(two_pi * 1.3 * p + ph[2]) * 0.7 + std::sin(two_pi * 3.1 * p + ph[3]) * 0.2;
  const double sy =
      std::sin(two_pi * 1.1 * p + ph[4]) * 0.7 + std::sin(two_pi * 2.7 * p + ph[5]) * 0.2;
  double u = 0;
  if (o.faces == 1) {
    double lo, hi;
    u_range(z, &lo, &hi);
    u = lo < hi ? 0.5 * (lo + hi) + 0.5 * (hi - lo) * sx : 0.5 * (lo + hi);
  } else {
    // Face 0 on the left, face 1 on the right, never covering each other in either view:
    // the gap must include the extra disparity of a nearer right-hand face.
    const double z0 = FaceDepth(o, frame, 0), z1 = FaceDepth(o, frame, 1);
    double lo0, hi0, lo1, hi1;
    u_range(z0, &lo0, &hi0);
    u_range(z1, &lo1, &hi1);
    const double d0 = f * b / z0, d1 = f * b / z1;
    const double sep = f * card_half_m / z0 + f * card_half_m / z1 + 10.0 + std::max(0.0, d1 - d0);
    const double slack = std::max(0.0, hi1 - lo0 - sep);
    const double a = 0.5 + 0.5 * sx;  // 0..1, this face's own wander
    if (face == 0) {
      u = std::min(lo0 + a * slack / 2, hi0);
    } else {
      u = std::max(hi1 - a * slack / 2, lo1);
    }
  }
  const double hh = f * half_box_m / z;
  const double vlo = margin_px + hh, vhi = h - 1 - margin_px - hh;
  const double v = vlo < vhi ? 0.5 * (vlo + vhi) + 0.5 * (vhi - vlo) * sy : 0.5 * (vlo + vhi);

  FacePose pose;
  pose.centre_world = Eigen::Vector3d((u - cx) / f * z, (v - cy) / f * z, z);
  // Facing the middle of the rig, plus a small head turn.
  pose.yaw_rad = std::atan2(pose.centre_world.x() - b / 2, z) +
                 o.max_yaw_deg * kDeg * std::sin(two_pi * 2.3 * p + ph[0] + ph[3]);
  return pose;
}

}  // namespace

namespace {

// manifest.extra entries that say what the capture did: the true time offset as a function of
// time, when the face starts moving sideways, the drops and pairing, the right sensor's ramp,
// the random scenario's draws.
void AddCaptureTruth(const FacesOptions& o, const std::array<int, 2>& lost, int pairs,
                     nlohmann::json* extra) {
  nlohmann::json offsets = nlohmann::json::array();
  offsets.push_back({{"from_s", 0.0}, {"offset_ms", TimestampOffsetMsAt(o.common, o.faults, 0.0)}});
  for (const OffsetStep& st : o.faults.timestamp_offset_steps) {
    offsets.push_back(
        {{"from_s", st.t_s}, {"offset_ms", TimestampOffsetMsAt(o.common, o.faults, st.t_s)}});
  }
  nlohmann::json steps = nlohmann::json::array();
  for (const OffsetStep& st : o.faults.timestamp_offset_steps)
    steps.push_back({st.t_s, st.delta_ms});
  const double lateral_start = LateralMotionStartS(o);
  nlohmann::json truth = {
      {"time_offset_ms", offsets},
      {"time_offset",
       "right stamp = the right frame's true capture instant (s since the first left frame) + "
       "offset_ms of the last entry whose from_s <= that instant + jitter; the true skew of a "
       "pair is right_skew_ms + drift, wrapped as the pairer paired it"},
      {"lateral_motion_start_s",
       std::isfinite(lateral_start) ? nlohmann::json(lateral_start) : nlohmann::json(nullptr)}};
  (*extra)["capture_truth"] = truth;
  if (o.faults.Active()) {
    const double period_ms = 1e3 / o.common.fps;
    (*extra)["capture_faults"] = {
        {"pairing",
         "each camera stamped at its own capture instants, lost frames removed, paired by the "
         "stamps with the live pairer"},
        {"drop_rate", o.faults.drop_rate},
        {"drop_burst", o.faults.drop_burst},
        {"drop_one_camera_rate", o.faults.drop_one_camera_rate},
        {"timestamp_offset_steps_s_ms", steps},
        {"pair_tolerance_ms",
         o.faults.pair_tolerance_ms > 0 ? o.faults.pair_tolerance_ms : 0.5 * period_ms},
        {"left_frames", o.frames},
        {"lost_left_frames", lost[0]},
        {"lost_right_frames", lost[1]},
        {"pairs", pairs}};
  }
  if (o.right_sensor_end) {
    const SensorSpec& s = *o.right_sensor_end;
    (*extra)["right_sensor_end"] = {
        {"gain", s.gain},
        {"offset_dn", s.offset_dn},
        {"gamma", s.gamma},
        {"noise_dn", s.noise_dn},
        {"ramp", "linear in time from rig.right_sensor at the first frame to this at the last"}};
  }
  if (!o.scenario.is_null()) (*extra)["scenario"] = o.scenario;
}

}  // namespace

namespace {

// The face photos: one per face, or for stills every photo (pair j shows photo j % n).
Result<std::vector<FacePhoto>> LoadFacePhotos(const FacesOptions& o, bool stills) {
  std::vector<fs::path> files = o.face_files.empty() ? BundledFacePhotos() : o.face_files;
  if (files.empty()) {
    return MakeError(ErrorCode::kNotFound,
                     "no face photos: pass --face FILE (bundled set missing)");
  }
  const int n_photos = stills ? static_cast<int>(files.size()) : o.faces;
  std::vector<FacePhoto> photos;
  for (int i = 0; i < n_photos; ++i) {
    auto p = LoadFacePhoto(files[i % files.size()], o.face_width_m);
    if (!p) return p.error();
    if (!p->detected) {
      spdlog::warn("{}: no face found by the Haar cascade; using a centred box", p->name);
    }
    photos.push_back(*p);
  }
  return photos;
}

// manifest.extra of a faces session: the options, the photos, the ground truth's meaning, the
// rig.
nlohmann::json FacesManifestExtra(const FacesOptions& o, const std::vector<FacePhoto>& photos,
                                  const StereoRig& rig) {
  nlohmann::json faces_json = nlohmann::json::array();
  for (const FacePhoto& p : photos) {
    faces_json.push_back(
        {{"photo", p.name},
         {"face_box_photo_px",
          {p.face_box_px.x, p.face_box_px.y, p.face_box_px.width, p.face_box_px.height}},
         {"detected", p.detected},
         {"texel_m", p.texel_m}});
  }
  return {{"generator", "stereodist-synth"},
          {"mode", "faces"},
          {"frames", o.frames},
          {"faces", o.faces},
          {"min_depth_m", o.min_depth_m},
          {"max_depth_m", o.max_depth_m},
          {"face_width_m", o.face_width_m},
          {"card", "vertical cylinder section, convex to the viewer"},
          {"card_radius_m", o.card_radius_m},
          {"background_depth_m", o.background_depth_m},
          {"max_yaw_deg", o.max_yaw_deg},
          {"face_photos", faces_json},
          {"ground_truth",
           "rectified left frame of calibration.yaml; point = face centre on the card "
           "(centre of the photo's Haar face box); box = that face box projected with P1; "
           "time = the LEFT frame's capture instant (its timestamp without the stamping "
           "jitter); each camera is rendered at its own capture instant"},
          {"motion", o.motion},
          {"lateral_speed_mps", o.motion == "walk" ? o.lateral_speed_mps : 0.0},
          {"depth_speed_mps", o.motion == "walk" ? o.depth_speed_mps : 0.0},
          {"rig", internal::RigJson(o.common, rig)}};
}

// The scene of a faces session at any instant: the wall and a card per face, each showing its
// photo, posed along the session's trajectory.
class FacesScene {
 public:
  FacesScene(const FacesOptions& o, const StereoRig& rig, std::vector<FacePhoto> photos,
             bool stills)
      : o_(o),
        rig_(rig),
        photos_(std::move(photos)),
        stills_(stills),
        wall_(MakeWall(rig, o.background_depth_m, MixSeed(o.common.seed, 11), 1.0)) {
    for (const FacePhoto& p : photos_) geometry_.push_back(CardFor(p, o));
  }

  // The photo face `k` shows at time `frame`.
  const FacePhoto& PhotoOf(double frame, int k) const { return photos_[PhotoIndex(frame, k)]; }

  // The scene as it is at time `frame` (left frame periods); `cards` gets the face cards.
  Scene At(double frame, std::vector<std::shared_ptr<CylinderCard>>* cards) const {
    Scene scene;
    scene.Add(wall_);
    for (int k = 0; k < o_.faces; ++k) {
      const FacePose pose = FaceTrajectory(o_, rig_, frame, k);
      const Eigen::Matrix3d rot =
          Eigen::AngleAxisd(pose.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
      const size_t i = PhotoIndex(frame, k);
      auto card =
          std::make_shared<CylinderCard>(photos_[i].texture, geometry_[i], rot, pose.centre_world);
      scene.Add(card);
      if (cards) cards->push_back(card);
    }
    return scene;
  }

 private:
  size_t PhotoIndex(double frame, int k) const {
    return stills_ ? static_cast<size_t>(std::lround(frame)) % photos_.size()
                   : static_cast<size_t>(k);
  }

  const FacesOptions& o_;
  const StereoRig& rig_;
  const std::vector<FacePhoto> photos_;
  const bool stills_;
  const std::shared_ptr<TexturedPlane> wall_;
  std::vector<CardGeometry> geometry_;
};

// Ground truth of face `k` of pair `pair_id`: its centre, and the face box outline of `photo`
// on its `card`, projected into the rectified left view.
GroundTruthFace FaceGroundTruth(const StereoRig& rig, const FacePhoto& photo,
                                const CylinderCard& card, const FacePose& pose, size_t pair_id,
                                int k) {
  const double bw = photo.face_box_px.width * photo.texel_m;
  const double bh = photo.face_box_px.height * photo.texel_m;
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  const int n = 24;
  for (int e = 0; e <= n; ++e) {
    const double a = -0.5 + static_cast<double>(e) / n;
    const Eigen::Vector3d pts[4] = {
        card.SurfacePoint(a * bw, -bh / 2), card.SurfacePoint(a * bw, bh / 2),
        card.SurfacePoint(-bw / 2, a * bh), card.SurfacePoint(bw / 2, a * bh)};
    for (const auto& q : pts) {
      Eigen::Vector2d px = rig.ProjectRectifiedLeft(q);
      x0 = std::min(x0, px.x());
      y0 = std::min(y0, px.y());
      x1 = std::max(x1, px.x());
      y1 = std::max(y1, px.y());
    }
  }
  GroundTruthFace gt;
  gt.pair_id = static_cast<uint64_t>(pair_id);
  gt.face = k;
  gt.depth_m = pose.centre_world.z();
  gt.xyz_m = {pose.centre_world.x(), pose.centre_world.y(), pose.centre_world.z()};
  gt.box_px = {x0, y0, x1 - x0, y1 - y0};
  return gt;
}

// Both cameras' images of pair `pair_id`, each rendered at its own capture instant and through
// its sensor (the right one ramped when asked). Adds the times taken to *render_ms, *sensor_ms.
void RenderFacePair(const FacesOptions& o, const FacesScene& scene, const Renderer (&renderers)[2],
                    const PairCapture& cap, size_t pair_id, cv::Mat (&img)[2], double* render_ms,
                    double* sensor_ms) {
  const SensorSpec* sensors[2] = {&o.common.left_sensor, &o.common.right_sensor};
  const double capture_s[2] = {cap.left_s, cap.right_s};
  for (int c = 0; c < 2; ++c) {
    auto t0 = Clock::now();
    const cv::Mat radiance =
        RenderAtCapture(renderers[c], o.common, capture_s[c] * o.common.fps,
                        [&](double frame) { return scene.At(frame, nullptr); });
    *render_ms += MsSince(t0);
    t0 = Clock::now();
    const SensorSpec sensor =
        c == 1 && o.right_sensor_end ? RightSensorAt(o, cap.right_s) : *sensors[c];
    img[c] = ApplySensor(radiance, sensor, MixSeed(o.common.seed, pair_id, 100 + c));
    *sensor_ms += MsSince(t0);
  }
}

// What every generator does first: its options checked, the output folder free (nothing a user
// made is overwritten without --force), the clock started, the rig made.
template <typename Options>
Result<StereoRig> StartGenerating(const Options& o, Clock::time_point* t_start) {
  std::string err;
  if (!o.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, err);
  if (Status s = internal::CheckOutputFree(o.common); !s) return s.error();
  *t_start = Clock::now();
  return StereoRig::Create(o.common.rig);
}

}  // namespace

Result<GenerateSummary> GenerateFaces(const FacesOptions& o) {
  Clock::time_point t_start;
  auto rig = StartGenerating(o, &t_start);
  if (!rig) return rig.error();
  // Stills show another photo in every pair, the other motions one per face.
  const bool stills = o.motion == "stills";
  auto photos = LoadFacePhotos(o, stills);
  if (!photos) return photos.error();

  Manifest m = internal::BaseManifest(o.common, "sequence");
  m.extra = FacesManifestExtra(o, *photos, *rig);
  std::array<int, 2> lost{};
  const std::vector<PairCapture> captures =
      o.faults.Active() ? LivePairCaptures(o.common, o.faults, o.frames, &lost)
                        : PairCaptures(o.common, o.frames);
  // What real captures do, only when asked for (sessions without it stay as they were).
  if (o.faults.Active() || o.right_sensor_end || o.motion == "path") {
    AddCaptureTruth(o, lost, static_cast<int>(captures.size()), &m.extra);
  }
  auto out = FrameOutput::Open(o.common, m, rig->calibration());
  if (!out) return out.error();

  const FacesScene scene(o, *rig, std::move(*photos), stills);
  Renderer renderers[2] = {Renderer(rig->camera(0)), Renderer(rig->camera(1))};
  GenerateSummary summary;
  summary.out_dir = o.common.out_dir;
  double render_ms = 0, sensor_ms = 0;
  bool warned = false;
  for (size_t j = 0; j < captures.size(); ++j) {
    const PairCapture& cap = captures[j];
    const double frame_left = cap.left_s * o.common.fps;
    std::vector<std::shared_ptr<CylinderCard>> cards;
    scene.At(frame_left, &cards);
    std::vector<GroundTruthFace> gts;
    for (int k = 0; k < o.faces; ++k) {
      gts.push_back(FaceGroundTruth(*rig, scene.PhotoOf(frame_left, k), *cards[k],
                                    FaceTrajectory(o, *rig, frame_left, k), j, k));
    }
    cv::Mat img[2];
    RenderFacePair(o, scene, renderers, cap, j, img, &render_ms, &sensor_ms);
    if (gts.size() == 2 && gts[0].box_px[0] + gts[0].box_px[2] > gts[1].box_px[0] && !warned) {
      spdlog::warn(
          "faces: the two faces overlap from frame {} on; the view is too narrow for "
          "both at --min-depth-m {}",
          j, o.min_depth_m);
      warned = true;
    }
    if (Status s = (*out)->Write(static_cast<uint64_t>(j), img[0], img[1], cap); !s) {
      return s.error();
    }
    for (const auto& gt : gts) {
      if (Status s = (*out)->WriteGroundTruth(gt); !s) return s.error();
    }
  }
  if (Status s = (*out)->Finish(); !s) return s.error();
  summary.frames = static_cast<int>(captures.size());
  const double n_cam = 2.0 * std::max<size_t>(captures.size(), 1);
  summary.render_ms_per_camera = render_ms / n_cam;
  summary.sensor_encode_ms_per_camera = (sensor_ms + (*out)->encode_ms()) / n_cam;
  summary.total_s = MsSince(t_start) / 1000.0;
  return summary;
}

namespace {

// Renders both views of `scene`, applies the sensors and writes the pair.
Status RenderPair(const Scene& scene, const Renderer (&renderers)[2], const CommonOptions& o,
                  uint64_t pair_id, FrameOutput* out, double* render_ms, double* sensor_ms) {
  const SensorSpec* sensors[2] = {&o.left_sensor, &o.right_sensor};
  cv::Mat img[2];
  for (int c = 0; c < 2; ++c) {
    auto t0 = Clock::now();
    cv::Mat radiance = renderers[c].Render(scene);
    *render_ms += MsSince(t0);
    t0 = Clock::now();
    img[c] = ApplySensor(radiance, *sensors[c], MixSeed(o.seed, pair_id, 100 + c));
    *sensor_ms += MsSince(t0);
  }
  return out->Write(pair_id, img[0], img[1]);
}

}  // namespace

namespace {

// The board's outline in its own frame (OpenCV: inner corner (i, j) at (i * sq, j * sq, 0), z
// away from the viewer): the outer corners of its white border and points along its edges.
struct BoardOutline {
  Eigen::Vector3d grid_centre;  // centre of the inner corners
  Eigen::Vector2d outer_min, outer_max;
  std::vector<Eigen::Vector3d> edge;
};

BoardOutline OutlineOf(const ChessboardOptions& o) {
  const double sq = o.square_m;
  const double b = o.border_squares;
  BoardOutline g;
  g.grid_centre = Eigen::Vector3d((o.cols - 1) * sq / 2, (o.rows - 1) * sq / 2, 0.0);
  g.outer_min = Eigen::Vector2d(-(1 + b) * sq, -(1 + b) * sq);
  g.outer_max = Eigen::Vector2d((o.cols + b) * sq, (o.rows + b) * sq);
  const int n_edge = 24;
  for (int k = 0; k <= n_edge; ++k) {
    const double a = static_cast<double>(k) / n_edge;
    const double x = g.outer_min.x() + a * (g.outer_max.x() - g.outer_min.x());
    const double y = g.outer_min.y() + a * (g.outer_max.y() - g.outer_min.y());
    g.edge.emplace_back(x, g.outer_min.y(), 0);
    g.edge.emplace_back(x, g.outer_max.y(), 0);
    g.edge.emplace_back(g.outer_min.x(), y, 0);
    g.edge.emplace_back(g.outer_max.x(), y, 0);
  }
  return g;
}

// Whether image point `p` is inside the image with a 3 px margin.
bool InsideImage(const RigSpec& spec, const Eigen::Vector2d& p) {
  const double margin_px = 3.0;
  return p.x() >= margin_px && p.y() >= margin_px && p.x() <= spec.width - 1 - margin_px &&
         p.y() <= spec.height - 1 - margin_px;
}

// The turned views, spread evenly: view v is turned when the running count of
// turned_fraction * views steps up at it.
bool TurnedView(const ChessboardOptions& o, int v) {
  return std::floor((v + 1) * o.turned_fraction) > std::floor(v * o.turned_fraction);
}

// A ChArUco board's share of inner corners inside both images at pose (r, t).
double VisibleInBoth(const ChessboardOptions& o, const StereoRig& rig, const Eigen::Matrix3d& r,
                     const Eigen::Vector3d& t) {
  const double sq = o.square_m;
  int n = 0;
  for (int j = 0; j < o.rows; ++j) {
    for (int i = 0; i < o.cols; ++i) {
      bool in = true;
      for (int c = 0; c < 2 && in; ++c) {
        auto p = rig.camera(c).Project(r * Eigen::Vector3d(i * sq, j * sq, 0) + t);
        in = p.has_value() && InsideImage(rig.spec(), *p);
      }
      n += in;
    }
  }
  return static_cast<double>(n) / (o.cols * o.rows);
}

// Whether the board at pose (r, t) (its centre at `centre`) shows its printed side to both
// cameras, not too obliquely, and is in both views: wholly with its white border, or a ChArUco
// board enough of it.
bool PoseKeepsBoardInView(const ChessboardOptions& o, const StereoRig& rig,
                          const BoardOutline& board, const Eigen::Vector3d& centre,
                          const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  bool ok = true;
  for (int c = 0; c < 2 && ok; ++c) {
    const Eigen::Vector3d view = (centre - rig.camera(c).CentreWorld()).normalized();
    ok = view.dot(r.col(2)) > std::cos(70.0 * kDeg);
    if (o.charuco) continue;
    for (size_t k = 0; k < board.edge.size() && ok; ++k) {
      auto p = rig.camera(c).Project(r * board.edge[k] + t);
      ok = p.has_value() && InsideImage(rig.spec(), *p);
    }
  }
  if (ok && o.charuco) ok = VisibleInBoth(o, rig, r, t) >= o.min_visible_fraction;
  return ok;
}

// The board's poses (world frame, board from world: X = R X_board + t), one per view.
struct BoardPoses {
  std::vector<Eigen::Matrix3d> rots;
  std::vector<Eigen::Vector3d> trans;
};

// Random poses that keep the board in both views (PoseKeepsBoardInView), o.views of them.
Result<BoardPoses> DrawBoardPoses(const ChessboardOptions& o, const StereoRig& rig,
                                  const BoardOutline& board) {
  const RigSpec& spec = rig.spec();
  const double f = rig.rect_focal_px(), cx = rig.rect_cx_px(), cy = rig.rect_cy_px();
  cv::RNG rng(MixSeed(o.common.seed, 0xC4E55));
  BoardPoses poses;
  for (int v = 0; v < o.views; ++v) {
    bool ok = false;
    for (int attempt = 0; attempt < 20000 && !ok; ++attempt) {
      const double z = rng.uniform(o.min_distance_m, o.max_distance_m);
      const double u = rng.uniform(0.0, static_cast<double>(spec.width));
      const double w = rng.uniform(0.0, static_cast<double>(spec.height));
      const Eigen::Vector3d centre((u - cx) / f * z, (w - cy) / f * z, z);
      const double tilt = rng.uniform(0.0, o.max_tilt_deg) * kDeg;
      const double psi = rng.uniform(0.0, 2 * M_PI);
      const double roll = rng.uniform(-20.0, 20.0) * kDeg;
      const double turn = TurnedView(o, v) ? M_PI : 0.0;
      const Eigen::Matrix3d r =
          (Eigen::AngleAxisd(tilt, Eigen::Vector3d(std::cos(psi), std::sin(psi), 0)) *
           Eigen::AngleAxisd(roll + turn, Eigen::Vector3d::UnitZ()))
              .toRotationMatrix();
      const Eigen::Vector3d t = centre - r * board.grid_centre;
      ok = PoseKeepsBoardInView(o, rig, board, centre, r, t);
      if (ok) {
        poses.rots.push_back(r);
        poses.trans.push_back(t);
      }
    }
    if (!ok) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "chessboard: no pose keeps the board in both views; use a smaller "
                       "--square-mm or board, or a wider view");
    }
  }
  return poses;
}

// The poses in the left camera's frame (rvec, tvec), into *board_poses and as manifest JSON.
nlohmann::json LeftCameraPoses(const StereoRig& rig, const BoardPoses& poses,
                               std::vector<BoardPose>* board_poses) {
  nlohmann::json json = nlohmann::json::array();
  for (size_t v = 0; v < poses.rots.size(); ++v) {
    const Eigen::Matrix3d rl = rig.left_from_world() * poses.rots[v];
    const Eigen::Vector3d tl = rig.left_from_world() * poses.trans[v];
    cv::Mat rl_cv, rvec;
    cv::eigen2cv(rl, rl_cv);
    cv::Rodrigues(rl_cv, rvec);
    BoardPose bp;
    for (int k = 0; k < 3; ++k) {
      bp.rvec_left[k] = rvec.at<double>(k);
      bp.tvec_left_m[k] = tl[k];
    }
    board_poses->push_back(bp);
    json.push_back({{"pair_id", v}, {"rvec_left", bp.rvec_left}, {"tvec_left_m", bp.tvec_left_m}});
  }
  return json;
}

// manifest.extra of a chessboard session: the board, the views and their poses, the rig.
nlohmann::json ChessboardManifestExtra(const ChessboardOptions& o, const nlohmann::json& poses,
                                       const StereoRig& rig) {
  nlohmann::json extra = {
      {"generator", "stereodist-synth"},
      {"mode", "chessboard"},
      {"board", o.charuco
                    ? "charuco:" + std::to_string(o.cols + 1) + "x" + std::to_string(o.rows + 1)
                    : std::to_string(o.cols) + "x" + std::to_string(o.rows)},
      {"board_cols", o.cols},
      {"board_rows", o.rows},
      {"square_mm", o.square_m * 1000.0},
      {"square_m", o.square_m},
      {"border_squares", o.border_squares},
      {"views", o.views},
      {"distance_m", {o.min_distance_m, o.max_distance_m}},
      {"max_tilt_deg", o.max_tilt_deg},
      {"board_poses",
       "X_left = R(rvec_left) * X_board + tvec_left_m; inner corner (i, j) at "
       "(i * square_m, j * square_m, 0)"},
      {"poses", poses},
      {"rig", internal::RigJson(o.common, rig)}};
  if (o.turned_fraction > 0) {
    nlohmann::json turned_views = nlohmann::json::array();
    for (int v = 0; v < o.views; ++v) {
      if (TurnedView(o, v)) turned_views.push_back(v);
    }
    extra["turned_views"] = turned_views;
  }
  if (o.charuco) {
    extra["marker_mm"] = o.marker_m * 1000.0;
    extra["aruco_dictionary"] = o.aruco_dictionary_name;
    extra["min_visible_fraction"] = o.min_visible_fraction;
  }
  return extra;
}

// Renders and writes a pair per pose: the board (chessboard or ChArUco texture) before a
// wall. Adds the times taken to *render_ms, *sensor_ms.
Status RenderBoards(const ChessboardOptions& o, const StereoRig& rig, const BoardOutline& board,
                    const BoardPoses& poses, FrameOutput* out, double* render_ms,
                    double* sensor_ms) {
  const double sq = o.square_m;
  const int px = 64;
  auto board_tex = std::make_shared<MipTexture>(
      o.charuco ? MakeCharucoTexture(o.cols, o.rows, px, o.border_squares, o.marker_m / sq,
                                     o.aruco_dictionary)
                : MakeChessboardTexture(o.cols, o.rows, px, o.border_squares),
      sq / px);
  auto wall = MakeWall(rig, o.background_depth_m, MixSeed(o.common.seed, 12), 0.6);
  const Renderer renderers[2] = {Renderer(rig.camera(0)), Renderer(rig.camera(1))};
  for (size_t v = 0; v < poses.rots.size(); ++v) {
    Scene scene;
    scene.Add(wall);
    const Eigen::Matrix3d& r = poses.rots[v];
    const Eigen::Vector3d origin =
        r * Eigen::Vector3d(board.outer_min.x(), board.outer_min.y(), 0) + poses.trans[v];
    scene.Add(std::make_shared<TexturedPlane>(board_tex, origin, r.col(0), r.col(1), false));
    if (Status s = RenderPair(scene, renderers, o.common, v, out, render_ms, sensor_ms); !s) {
      return s;
    }
  }
  return OkStatus();
}

}  // namespace

Result<GenerateSummary> GenerateChessboard(const ChessboardOptions& o) {
  Clock::time_point t_start;
  auto rig = StartGenerating(o, &t_start);
  if (!rig) return rig.error();
  const BoardOutline board = OutlineOf(o);
  auto poses = DrawBoardPoses(o, *rig, board);
  if (!poses) return poses.error();

  GenerateSummary summary;
  summary.out_dir = o.common.out_dir;
  Manifest m = internal::BaseManifest(o.common, "calibration");
  m.extra = ChessboardManifestExtra(o, LeftCameraPoses(*rig, *poses, &summary.board_poses), *rig);
  auto out = FrameOutput::Open(o.common, m, rig->calibration());
  if (!out) return out.error();
  double render_ms = 0, sensor_ms = 0;
  if (Status s = RenderBoards(o, *rig, board, *poses, out->get(), &render_ms, &sensor_ms); !s) {
    return s.error();
  }
  if (Status s = (*out)->Finish(); !s) return s.error();
  summary.frames = static_cast<int>(poses->rots.size());
  summary.render_ms_per_camera = render_ms / (2.0 * summary.frames);
  summary.sensor_encode_ms_per_camera = (sensor_ms + (*out)->encode_ms()) / (2.0 * summary.frames);
  summary.total_s = MsSince(t_start) / 1000.0;
  return summary;
}

Result<GenerateSummary> GeneratePlanes(const PlanesOptions& o) {
  Clock::time_point t_start;
  auto rig = StartGenerating(o, &t_start);
  if (!rig) return rig.error();
  const RigSpec& spec = rig->spec();
  const double f = rig->rect_focal_px(), cx = rig->rect_cx_px(), cy = rig->rect_cy_px();
  const double w = spec.width, h = spec.height;
  // World point of rectified-left pixel (u, v) at depth z.
  auto at = [&](double u, double v, double z) {
    return Eigen::Vector3d((u - cx) / f * z, (v - cy) / f * z, z);
  };

  Scene scene;
  nlohmann::json planes = nlohmann::json::array();
  // Far wall at 2.5 m behind everything.
  const double far_z = 2.5;
  scene.Add(MakeWall(*rig, far_z, MixSeed(o.common.seed, 21), 1.0));
  planes.push_back({{"name", "wall"}, {"z_m", far_z}, {"covers", "everything behind"}});
  // Fronto-parallel rectangles given by their rectified-left pixel extent and depth.
  struct Rect {
    const char* name;
    double u0, v0, u1, v1, z;
  };
  const Rect rects[] = {{"middle", -0.1 * w, 0.12 * h, 0.5 * w, 0.62 * h, 1.5},
                        {"near", 0.52 * w, 0.55 * h, 0.9 * w, 0.92 * h, 0.8}};
  int seed_k = 22;
  for (const Rect& r : rects) {
    const Eigen::Vector3d p0 = at(r.u0, r.v0, r.z), p1 = at(r.u1, r.v1, r.z);
    const double width_m = p1.x() - p0.x(), height_m = p1.y() - p0.y();
    const int cols = std::max(64, static_cast<int>(2.0 * (r.u1 - r.u0)));
    const int rows = std::max(32, static_cast<int>(std::lround(cols * height_m / width_m)));
    auto tex = std::make_shared<MipTexture>(
        MakeProceduralTexture(cols, rows, MixSeed(o.common.seed, seed_k++), 1.0), width_m / cols);
    scene.Add(std::make_shared<TexturedPlane>(tex, p0, Eigen::Vector3d::UnitX(),
                                              Eigen::Vector3d::UnitY(), false));
    planes.push_back({{"name", r.name},
                      {"z_m", r.z},
                      {"top_left_m", {p0.x(), p0.y(), p0.z()}},
                      {"size_m", {tex->width_m(), tex->height_m()}}});
  }
  // A slanted plane: turned 30 degrees about the vertical axis, centre at 1.2 m.
  {
    const Eigen::Vector3d centre = at(0.76 * w, 0.26 * h, 1.2);
    const double yaw = 30.0 * kDeg;
    const Eigen::Vector3d u_axis(std::cos(yaw), 0.0, std::sin(yaw));
    const double width_m = 0.36, height_m = 0.22;
    const int cols = 512, rows = static_cast<int>(std::lround(cols * height_m / width_m));
    auto tex = std::make_shared<MipTexture>(
        MakeProceduralTexture(cols, rows, MixSeed(o.common.seed, seed_k++), 1.0), width_m / cols);
    const Eigen::Vector3d origin =
        centre - u_axis * tex->width_m() / 2 - Eigen::Vector3d::UnitY() * tex->height_m() / 2;
    scene.Add(
        std::make_shared<TexturedPlane>(tex, origin, u_axis, Eigen::Vector3d::UnitY(), false));
    planes.push_back({{"name", "slanted"},
                      {"centre_m", {centre.x(), centre.y(), centre.z()}},
                      {"yaw_deg", 30.0},
                      {"size_m", {tex->width_m(), tex->height_m()}}});
  }

  Manifest m = internal::BaseManifest(o.common, "sequence");
  m.extra = {{"generator", "stereodist-synth"},
             {"mode", "planes"},
             {"planes", planes},
             {"depth_truth", std::string(kDepthTruthFile) +
                                 ": float32 PFM, Z (m) per rectified-left pixel, inf where no "
                                 "plane; rows stored bottom to top as PFM requires"},
             {"rig", internal::RigJson(o.common, *rig)}};
  auto out = FrameOutput::Open(o.common, m, rig->calibration());
  if (!out) return out.error();
  const Renderer renderers[2] = {Renderer(rig->camera(0)), Renderer(rig->camera(1))};
  double render_ms = 0, sensor_ms = 0;
  if (Status s = RenderPair(scene, renderers, o.common, 0, out->get(), &render_ms, &sensor_ms);
      !s) {
    return s.error();
  }
  if (Status s = (*out)->Finish(); !s) return s.error();

  // Depth truth on the rectified left pixel grid (the rectified left camera is the world
  // origin with intrinsics P1, no distortion).
  cv::Mat depth(spec.height, spec.width, CV_32F);
  cv::parallel_for_(cv::Range(0, spec.height), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      float* row = depth.ptr<float>(v);
      for (int u = 0; u < spec.width; ++u) {
        const Eigen::Vector3d d = Eigen::Vector3d((u - cx) / f, (v - cy) / f, 1.0).normalized();
        auto t = scene.FirstHit(Eigen::Vector3d::Zero(), d, 1.0 / f);
        row[u] = t ? static_cast<float>(*t * d.z()) : std::numeric_limits<float>::infinity();
      }
    }
  });
  if (Status s = WritePfm(o.common.out_dir / kDepthTruthFile, depth, false); !s) return s.error();

  GenerateSummary summary;
  summary.out_dir = o.common.out_dir;
  summary.frames = 1;
  summary.render_ms_per_camera = render_ms / 2.0;
  summary.sensor_encode_ms_per_camera = (sensor_ms + (*out)->encode_ms()) / 2.0;
  summary.total_s = MsSince(t_start) / 1000.0;
  return summary;
}

}  // namespace stereodist::synth
