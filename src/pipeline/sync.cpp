#include "stereodist/pipeline/sync.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace stereodist {

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(mid), v.end());
  return v[mid];
}

}  // namespace

Result<SyncMode> ParseSyncMode(const std::string& name) {
  if (name == "off") return SyncMode::kOff;
  if (name == "extrapolate") return SyncMode::kExtrapolate;
  if (name == "interpolate") return SyncMode::kInterpolate;
  return MakeError(ErrorCode::kInvalidArgument,
                   "sync.mode: '" + name + "' is not one of off, extrapolate, interpolate");
}

const char* SyncModeName(SyncMode mode) {
  switch (mode) {
    case SyncMode::kOff:
      return "off";
    case SyncMode::kExtrapolate:
      return "extrapolate";
    case SyncMode::kInterpolate:
      return "interpolate";
  }
  return "?";
}

bool SyncOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (time_offset_ms && !(std::abs(*time_offset_ms) <= 1000))
    return fail("time_offset_ms must be within +-1000");
  if (!(offset_window_s >= 0.5 && offset_window_s <= 60))
    return fail("offset_window_s must be in [0.5, 60]");
  if (!(offset_use_sigma_ms > 0 && offset_use_sigma_ms <= 100))
    return fail("offset_use_sigma_ms must be in (0, 100]");
  if (!(offset_prior_sigma_ms >= 0 && offset_prior_sigma_ms <= 100))
    return fail("offset_prior_sigma_ms must be in [0, 100]");
  if (!(skew_window >= 1 && skew_window <= 10000)) return fail("skew_window must be in [1, 10000]");
  if (!(max_bridge_frames > 0 && max_bridge_frames <= 2))
    return fail("max_bridge_frames must be in (0, 2]");
  if (!(prior_speed_mps >= 0 && prior_speed_mps <= 10))
    return fail("prior_speed_mps must be in [0, 10]");
  std::string e;
  if (!motion.IsValid(&e)) return fail("motion." + e);
  return true;
}

double SkewSmoother::Add(double t_s, double skew_ms, double* sigma_ms) {
  // A jump of more than a quarter period from the line is a new regime (wrap, re-pairing).
  const double quarter_ms = 250.0 * period_s_;
  if (!samples_.empty()) {
    const double last = samples_.back().second;
    if (std::abs(skew_ms - last) > quarter_ms) samples_.clear();
  }
  samples_.emplace_back(t_s, skew_ms);
  while (static_cast<int>(samples_.size()) > window_) samples_.pop_front();
  const int n = static_cast<int>(samples_.size());
  if (n < 4) {
    // Too few to smooth: the stamp as it is, with a typical USB stamping jitter.
    *sigma_ms = 0.3;
    return skew_ms;
  }
  // Robust line (Huber IRLS) in time through the window; value at the newest sample.
  const double t0 = samples_.back().first;
  std::vector<double> w(n, 1.0), res(n, 0.0);
  double a = 0, b = 0, scale = 0.1;
  for (int it = 0; it < 4; ++it) {
    double sw = 0, st = 0, sy = 0, stt = 0, sty = 0;
    for (int i = 0; i < n; ++i) {
      const double t = samples_[i].first - t0, y = samples_[i].second;
      sw += w[i];
      st += w[i] * t;
      sy += w[i] * y;
      stt += w[i] * t * t;
      sty += w[i] * t * y;
    }
    const double det = sw * stt - st * st;
    if (det > 1e-12) {
      b = (sw * sty - st * sy) / det;
      a = (sy - b * st) / sw;
    } else {
      b = 0;
      a = sy / sw;
    }
    std::vector<double> absr(n);
    for (int i = 0; i < n; ++i) {
      res[i] = samples_[i].second - (a + b * (samples_[i].first - t0));
      absr[i] = std::abs(res[i]);
    }
    scale = std::max(1.4826 * Median(absr), 0.01);
    const double k = 1.345 * scale;
    for (int i = 0; i < n; ++i) w[i] = absr[i] <= k ? 1.0 : k / absr[i];
  }
  // The newest point of a line fitted to n points: about 2 sigma / sqrt(n).
  *sigma_ms = std::max(2.0 * scale / std::sqrt(static_cast<double>(n)), 0.01);
  return a;
}

void TimeOffsetEstimator::Add(int id, double t_s, double d_px, double sigma_px, double v_px_s) {
  samples_.push_back({id, t_s, d_px, sigma_px, v_px_s});
  while (!samples_.empty() && samples_.front().t_s < t_s - options_.offset_window_s) {
    samples_.pop_front();
  }
}

const TimeOffsetEstimate& TimeOffsetEstimator::Update() {
  if (options_.time_offset_ms) {
    estimate_.offset_ms = *options_.time_offset_ms;
    estimate_.sigma_ms = 0.0;
    estimate_.fixed = true;
    estimate_.determined = true;
    return estimate_;
  }
  // Per face: project the disparity and the velocity off a cubic in time (the face's real
  // depth motion), then regress residual disparity on residual velocity.
  std::map<int, std::vector<const Sample*>> by_id;
  for (const Sample& s : samples_) by_id[s.id].push_back(&s);
  std::vector<double> zr, vr, wr;
  std::vector<char> block_end;  // last sample of a block of kBlock consecutive samples
  constexpr int kBlock = 8;
  for (auto& [id, v] : by_id) {
    const int n = static_cast<int>(v.size());
    if (n < 30) continue;
    const double tm = 0.5 * (v.front()->t_s + v.back()->t_s);
    const double half = std::max(0.5 * (v.back()->t_s - v.front()->t_s), 1e-3);
    Eigen::MatrixXd A(n, 4);
    Eigen::VectorXd z(n), vel(n), w(n);
    for (int i = 0; i < n; ++i) {
      const double t = (v[i]->t_s - tm) / half;
      A(i, 0) = 1;
      A(i, 1) = t;
      A(i, 2) = t * t;
      A(i, 3) = t * t * t;
      z(i) = v[i]->d_px;
      vel(i) = v[i]->v_px_s;
      w(i) = 1.0 / std::max(v[i]->sigma_px * v[i]->sigma_px, 1e-6);
    }
    const Eigen::MatrixXd Aw = w.asDiagonal() * A;
    const Eigen::MatrixXd N = A.transpose() * Aw;
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(N);
    const Eigen::VectorXd z_res = z - A * ldlt.solve(Aw.transpose() * z);
    const Eigen::VectorXd v_res = vel - A * ldlt.solve(Aw.transpose() * vel);
    for (int i = 0; i < n; ++i) {
      zr.push_back(z_res(i));
      vr.push_back(v_res(i));
      wr.push_back(w(i));
      block_end.push_back(i + 1 == n || (i + 1) % kBlock == 0);
    }
  }
  const int n = static_cast<int>(zr.size());
  estimate_.samples = n;
  // At least two seconds of faces: a shorter stretch cannot tell sideways motion from depth.
  if (n < 60 || samples_.back().t_s - samples_.front().t_s < 2.0) return estimate_;
  // Tukey IRLS of z = beta * v (beta in s); residual scale from the MAD.
  std::vector<double> rw(n, 1.0);
  double beta = 0, scale = 1;
  for (int it = 0; it < 6; ++it) {
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i) {
      num += rw[i] * wr[i] * zr[i] * vr[i];
      den += rw[i] * wr[i] * vr[i] * vr[i];
    }
    if (!(den > 0)) return estimate_;
    beta = num / den;
    std::vector<double> absr(n);
    for (int i = 0; i < n; ++i) absr[i] = std::abs(zr[i] - beta * vr[i]) * std::sqrt(wr[i]);
    scale = std::max(1.4826 * Median(absr), 1e-6);
    const double k = 4.685 * scale;
    for (int i = 0; i < n; ++i) {
      const double u = absr[i] / k;
      rw[i] = u < 1 ? (1 - u * u) * (1 - u * u) : 0.0;
    }
  }
  // Sandwich variance over blocks of consecutive samples of one face: the residuals (real
  // depth motion the cubic does not take up, box jitter) are correlated in time.
  double den = 0, meat = 0, block = 0;
  for (int i = 0; i < n; ++i) {
    const double e = zr[i] - beta * vr[i];
    den += rw[i] * wr[i] * vr[i] * vr[i];
    block += rw[i] * wr[i] * vr[i] * e;
    if (i + 1 == n || block_end[i]) {
      meat += block * block;
      block = 0;
    }
  }
  if (!(den > 0)) return estimate_;
  // Classic variance too; the larger of the two, doubled: the cubic's leftovers of real depth
  // motion are smooth in time and partly look like velocity.
  double ss = 0;
  for (int i = 0; i < n; ++i) ss += rw[i] * wr[i] * (zr[i] - beta * vr[i]) * (zr[i] - beta * vr[i]);
  const double classic = std::sqrt(ss / std::max(n - 5, 1) / den);
  const double sigma_s = 2.0 * std::max(std::sqrt(meat) / den, classic);
  const double offset_ms = beta * 1e3, sigma_ms = sigma_s * 1e3;
  // Used once well determined; afterwards only a better determined value replaces it (the
  // faces may stop moving sideways, or move in depth in step with it, and a window of that
  // says less than the one before).
  if (sigma_ms <= options_.offset_use_sigma_ms &&
      (!estimate_.determined || sigma_ms < estimate_.sigma_ms)) {
    estimate_.offset_ms = offset_ms;
    estimate_.sigma_ms = sigma_ms;
    estimate_.determined = true;
  } else if (!estimate_.determined) {
    estimate_.offset_ms = offset_ms;
    estimate_.sigma_ms = sigma_ms;
  }
  return estimate_;
}

Bridge BridgeToLeftInstant(double tau, const std::optional<cv::Point2d>& prev,
                           const std::optional<cv::Point2d>& cur,
                           const std::optional<cv::Point2d>& next, double shift_sigma_px,
                           double prior_speed_px_pf) {
  Bridge b;
  if (!cur) {
    // No motion known: no shift; the uncertainty is what a face moving at the prior speed
    // would have covered.
    b.sigma_px = std::abs(tau) * prior_speed_px_pf;
    return b;
  }
  b.have_motion = true;
  const cv::Point2d c = *cur;
  if (next && tau > 0) {
    // Quadratic through k-1, k, k+1: interpolation between k and k+1.
    const cv::Point2d n = *next;
    b.shift_px = 0.5 * tau * (c + n) + 0.5 * tau * tau * (n - c);
    b.velocity_px_pf = 0.5 * (c + n) + tau * (n - c);
    const double kc = 0.5 * tau - 0.5 * tau * tau, kn = 0.5 * tau + 0.5 * tau * tau;
    // Model error: the third-order term, bounded by a fraction of the second difference.
    const double model = 0.25 * std::abs(n.x - c.x) * std::abs(tau * (1 - tau)) * 0.5;
    b.sigma_px = std::hypot(shift_sigma_px * std::hypot(kc, kn), model);
    return b;
  }
  if (prev) {
    // Quadratic through k-2, k-1, k (Newton backward differences).
    const cv::Point2d p = *prev;
    const double q = 0.5 * tau * (tau + 1);
    b.shift_px = tau * c + q * (c - p);
    b.velocity_px_pf = c + (tau + 0.5) * (c - p);
    const double kc = tau + q, kp = -q;
    // Model error: grows with the change of velocity and, beyond the last frame, with the
    // distance extrapolated.
    const double model = std::abs(c.x - p.x) * std::abs(q) * (tau > 0 ? 0.5 + tau : 0.25);
    b.sigma_px = std::hypot(shift_sigma_px * std::hypot(kc, kp), model);
    return b;
  }
  b.shift_px = tau * c;
  b.velocity_px_pf = c;
  b.sigma_px = std::hypot(shift_sigma_px * tau, 0.25 * std::abs(tau * c.x));
  return b;
}

}  // namespace stereodist
