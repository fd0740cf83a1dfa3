#include "stereodist/pipeline/tracker.h"

#include <algorithm>
#include <cmath>

namespace stereodist {

bool TrackerOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (max_coast_frames < 0 || max_coast_frames > 30)
    return fail("max_coast_frames must be in [0, 30]");
  if (max_lost_frames < max_coast_frames || max_lost_frames > 1000) {
    return fail("max_lost_frames must be in [max_coast_frames, 1000]");
  }
  if (!(velocity_gain >= 0 && velocity_gain <= 1)) return fail("velocity_gain must be in [0, 1]");
  if (!(box_smoothing >= 0 && box_smoothing < 1)) return fail("box_smoothing must be in [0, 1)");
  if (follow_frames < 0 || follow_frames > 30) return fail("follow_frames must be in [0, 30]");
  if (!(follow_min_zncc >= 0.5 && follow_min_zncc < 1)) {
    return fail("follow_min_zncc must be in [0.5, 1)");
  }
  if (follow_inner_width_px < 16 || follow_inner_width_px > 256) {
    return fail("follow_inner_width_px must be in [16, 256]");
  }
  if (!(follow_max_shift_frac >= 0.05 && follow_max_shift_frac <= 1)) {
    return fail("follow_max_shift_frac must be in [0.05, 1]");
  }
  return true;
}

bool FilterOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(accel_sigma_mps2 > 0 && accel_sigma_mps2 < 1000))
    return fail("accel_sigma_mps2 must be in (0, 1000)");
  if (!(reset_innovation_sigma > 1)) return fail("reset_innovation_sigma must be > 1");
  return true;
}

std::pair<double, double> DepthFilter::Update(int64_t t_ns, double z, double sigma) {
  if (!options_.enabled) return {z, sigma};
  const double r = sigma * sigma;
  if (!initialised_) {
    initialised_ = true;
    t_ns_ = t_ns;
    z_ = z;
    v_ = 0.0;
    p00_ = r;
    p01_ = 0.0;
    p11_ = 1.0;  // (m/s)^2: a head moves at most about a metre per second
    return {z, sigma};
  }
  const double dt = std::max(0.0, (t_ns - t_ns_) * 1e-9);
  t_ns_ = t_ns;
  // Predict with constant velocity, white-noise acceleration q.
  const double q = options_.accel_sigma_mps2 * options_.accel_sigma_mps2;
  const double zp = z_ + v_ * dt;
  const double a00 = p00_ + 2 * dt * p01_ + dt * dt * p11_ + q * dt * dt * dt * dt / 4;
  const double a01 = p01_ + dt * p11_ + q * dt * dt * dt / 2;
  const double a11 = p11_ + q * dt * dt;
  const double s = a00 + r;
  const double innov = z - zp;
  if (innov * innov > options_.reset_innovation_sigma * options_.reset_innovation_sigma * s) {
    initialised_ = false;  // the model does not hold (a jump): start again from this value
    return Update(t_ns, z, sigma);
  }
  const double k0 = a00 / s, k1 = a01 / s;
  z_ = zp + k0 * innov;
  v_ = v_ + k1 * innov;
  p00_ = (1 - k0) * a00;
  p01_ = (1 - k0) * a01;
  p11_ = a11 - k1 * a01;
  return {z_, std::sqrt(std::max(p00_, 0.0))};
}

std::vector<cv::Rect2d> FaceTracker::Predict() const {
  std::vector<cv::Rect2d> out;
  out.reserve(tracks_.size());
  for (const Track& t : tracks_) {
    // The size is not extrapolated: box sizes jitter more than faces grow between frames,
    // and the search near a face covers sizes from track_min_scale to track_max_scale.
    const double w = t.box.width * t.scale_per_frame;
    const double h = w * t.box.height / std::max(t.box.width, 1.0);
    const double cx = t.box.x + 0.5 * t.box.width + t.velocity_px.x;
    const double cy = t.box.y + 0.5 * t.box.height + t.velocity_px.y;
    out.emplace_back(cx - 0.5 * w, cy - 0.5 * h, w, h);
  }
  return out;
}

std::vector<size_t> FaceTracker::Update(const std::vector<std::optional<cv::Rect2d>>& tracked,
                                        const std::vector<cv::Rect2d>& found) {
  const std::vector<cv::Rect2d> predicted = Predict();
  std::vector<size_t> measure;
  const double g = options_.velocity_gain;
  for (size_t i = 0; i < tracks_.size() && i < tracked.size(); ++i) {
    Track& t = tracks_[i];
    ++t.frames;
    if (tracked[i]) {
      cv::Rect2d b = *tracked[i];
      if (options_.box_smoothing > 0) {
        const double a = options_.box_smoothing;
        b = cv::Rect2d(a * predicted[i].x + (1 - a) * b.x, a * predicted[i].y + (1 - a) * b.y,
                       a * predicted[i].width + (1 - a) * b.width,
                       a * predicted[i].height + (1 - a) * b.height);
      }
      const cv::Point2d c_old(t.box.x + 0.5 * t.box.width, t.box.y + 0.5 * t.box.height);
      const cv::Point2d c_new(b.x + 0.5 * b.width, b.y + 0.5 * b.height);
      const double steps = 1.0 + t.missed;
      t.velocity_px = (1 - g) * t.velocity_px + g * (c_new - c_old) / steps;
      t.box = b;
      t.missed = 0;
      measure.push_back(i);
    } else {
      ++t.missed;
      t.box = predicted[i];
      // Past coasting the face is only looked for where it was last seen.
      if (t.missed > options_.max_coast_frames) {
        t.velocity_px = cv::Point2d(0, 0);
        t.scale_per_frame = 1.0;
      }
      if (t.missed <= options_.max_coast_frames) measure.push_back(i);
    }
  }
  for (const cv::Rect2d& f : found) {
    Track t;
    t.id = next_id_++;
    t.box = f;
    t.filter = DepthFilter(filter_options_);
    tracks_.push_back(t);
    measure.push_back(tracks_.size() - 1);
  }
  return measure;
}

void FaceTracker::MarkMeasured(size_t index, bool measured, double depth_m) {
  Track& t = tracks_[index];
  t.unmeasured = measured ? 0 : t.unmeasured + 1;
  ++t.frames_since_depth;
  if (measured && depth_m > 0) {
    if (t.last_depth_m > 0) {
      const double per_frame = std::pow(t.last_depth_m / depth_m, 1.0 / t.frames_since_depth);
      const double g = options_.velocity_gain;
      t.scale_per_frame = std::clamp((1 - g) * t.scale_per_frame + g * per_frame, 0.8, 1.25);
    }
    t.last_depth_m = depth_m;
    t.frames_since_depth = 0;
  }
}

void FaceTracker::Prune() {
  const int lost = options_.max_lost_frames;
  tracks_.erase(
      std::remove_if(tracks_.begin(), tracks_.end(),
                     [lost](const Track& t) { return t.missed > lost || t.unmeasured > lost; }),
      tracks_.end());
}

}  // namespace stereodist
