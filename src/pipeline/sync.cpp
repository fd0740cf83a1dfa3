#include "stereodist/pipeline/sync.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "stereodist/base/quantiles.h"

namespace stereodist {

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
  if (!(offset_significance >= 0 && offset_significance <= 100))
    return fail("offset_significance must be in [0, 100]");
  if (!(vertical_alone_significance >= offset_significance && vertical_alone_significance <= 100))
    return fail("vertical_alone_significance must be in [offset_significance, 100]");
  if (!(offset_sigma_floor_ms >= 0 && offset_sigma_floor_ms <= 100))
    return fail("offset_sigma_floor_ms must be in [0, 100]");
  if (!(offset_sigma_scale >= 1 && offset_sigma_scale <= 100))
    return fail("offset_sigma_scale must be in [1, 100]");
  if (!(vertical_sigma_scale >= 1 && vertical_sigma_scale <= 100))
    return fail("vertical_sigma_scale must be in [1, 100]");
  if (!(vertical_sigma_floor_ms >= 0 && vertical_sigma_floor_ms <= 100))
    return fail("vertical_sigma_floor_ms must be in [0, 100]");
  if (!(vertical_skew_error >= 0 && vertical_skew_error <= 1))
    return fail("vertical_skew_error must be in [0, 1]");
  if (vertical_every_pairs < 1 || vertical_every_pairs > 30)
    return fail("vertical_every_pairs must be in [1, 30]");
  if (!(offset_prior_sigma_ms >= 0 && offset_prior_sigma_ms <= 100))
    return fail("offset_prior_sigma_ms must be in [0, 100]");
  if (!(skew_window >= 1 && skew_window <= 10000)) return fail("skew_window must be in [1, 10000]");
  if (!(max_bridge_frames > 0 && max_bridge_frames <= 2))
    return fail("max_bridge_frames must be in (0, 2]");
  if (!(prior_speed_mps >= 0 && prior_speed_mps <= 10))
    return fail("prior_speed_mps must be in [0, 10]");
  if (!(known_motion_shift_frac > 0 && known_motion_shift_frac <= 1))
    return fail("known_motion_shift_frac must be in (0, 1]");
  if (motion_inner_width_px < 16 || motion_inner_width_px > 256)
    return fail("motion_inner_width_px must be in [16, 256]");
  if (!(min_align_px >= 0 && min_align_px <= 100)) return fail("min_align_px must be in [0, 100]");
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
    scale = std::max(1.4826 * Quantile(absr, 0.5), 0.01);
    const double k = 1.345 * scale;
    for (int i = 0; i < n; ++i) w[i] = absr[i] <= k ? 1.0 : k / absr[i];
  }
  // The newest point of a line fitted to n points: about 2 sigma / sqrt(n).
  *sigma_ms = std::max(2.0 * scale / std::sqrt(static_cast<double>(n)), 0.01);
  return a;
}

TimeOffsetEstimator::TimeOffsetEstimator(const SyncOptions& options) : options_(options) {}

namespace {

void AddToWindow(std::deque<TimeOffsetEstimator::Sample>* samples,
                 const TimeOffsetEstimator::Sample& s, double window_s) {
  samples->push_back(s);
  while (!samples->empty() && samples->front().t_s < s.t_s - window_s) samples->pop_front();
}

}  // namespace

void TimeOffsetEstimator::Add(int id, double t_s, double d_px, double sigma_px, double v_px_s) {
  AddToWindow(&samples_, {id, t_s, d_px, sigma_px, v_px_s}, options_.offset_window_s);
}

void TimeOffsetEstimator::AddVertical(int id, double t_s, double dy_px, double sigma_px,
                                      double neg_velocity_px_s, double skew_ms) {
  AddToWindow(&vertical_samples_, {id, t_s, dy_px, sigma_px, neg_velocity_px_s, skew_ms},
              options_.offset_window_s);
}

namespace {

// The window's faces with each face's own smooth depth motion (a polynomial of `degree` in
// time) projected off the disparity and the velocity: what is left of the disparity can only
// follow the velocity through the time offset. Samples of one face are consecutive.
struct Detrended {
  std::vector<double> t, z, v,
      w;                  // time (s), residual disparity (px) and velocity (px/s), 1/sigma^2
  std::vector<int> face;  // index of the face the sample belongs to
};

// A face enters with at least this many samples and this much time behind it: a second where
// a cubic takes up its depth motion (sideways), 0.4 s where a line takes up the rectification's
// vertical error (vertical: the sigma carries the stamps' prior for 0.6 s less).
constexpr int kMinFaceSamples = 10;
double MinFaceSpanS(int degree) { return degree >= 3 ? 1.0 : 0.4; }

template <typename Sample>
Detrended Detrend(const std::map<int, std::vector<const Sample*>>& by_id, int degree) {
  Detrended out;
  int face = 0;
  for (const auto& [id, v] : by_id) {
    const int n = static_cast<int>(v.size());
    if (n < kMinFaceSamples || v.back()->t_s - v.front()->t_s < MinFaceSpanS(degree)) continue;
    const double tm = 0.5 * (v.front()->t_s + v.back()->t_s);
    const double half = std::max(0.5 * (v.back()->t_s - v.front()->t_s), 1e-3);
    Eigen::MatrixXd A(n, degree + 1);
    Eigen::VectorXd z(n), vel(n), w(n);
    for (int i = 0; i < n; ++i) {
      const double t = (v[i]->t_s - tm) / half;
      double p = 1;
      for (int k = 0; k <= degree; ++k, p *= t) A(i, k) = p;
      z(i) = v[i]->d_px;
      vel(i) = v[i]->v_px_s;
      w(i) = 1.0 / std::max(v[i]->sigma_px * v[i]->sigma_px, 1e-6);
    }
    const Eigen::MatrixXd Aw = w.asDiagonal() * A;
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(A.transpose() * Aw);
    const Eigen::VectorXd z_res = z - A * ldlt.solve(Aw.transpose() * z);
    const Eigen::VectorXd v_res = vel - A * ldlt.solve(Aw.transpose() * vel);
    for (int i = 0; i < n; ++i) {
      out.t.push_back(v[i]->t_s);
      out.z.push_back(z_res(i));
      out.v.push_back(v_res(i));
      out.w.push_back(w(i));
      out.face.push_back(face);
    }
    ++face;
  }
  return out;
}

// z = beta v (beta in s), with two standard uncertainties of beta that hold for residuals
// correlated in time (what the polynomial leaves of real depth motion is smooth): a HAC
// (Bartlett kernel over `lag_s` of time) sandwich within each face, and the classic variance
// inflated by the lag-1 autocorrelation of the score (effective sample count).
struct SlopeFit {
  bool ok = false;
  double beta_s = 0.0;
  double hac_sigma_s = 0.0;
  double ar1_sigma_s = 0.0;
  double sigma_s() const { return std::max(hac_sigma_s, ar1_sigma_s); }
};

// The weighted least-squares slope over the samples `use` selects, robust weights `rw`.
SlopeFit Slope(const Detrended& d, const std::vector<double>& rw, const std::vector<char>& use,
               double lag_s) {
  SlopeFit fit;
  const int n = static_cast<int>(d.z.size());
  double num = 0, den = 0, used = 0;
  for (int i = 0; i < n; ++i) {
    if (!use[i]) continue;
    num += rw[i] * d.w[i] * d.z[i] * d.v[i];
    den += rw[i] * d.w[i] * d.v[i] * d.v[i];
    used += rw[i] > 0;
  }
  if (!(den > 0) || used < 10) return fit;
  const double beta = num / den;
  double ss = 0, hac = 0, g0 = 0, g1 = 0;
  auto score = [&](int i) { return rw[i] * d.w[i] * d.v[i] * (d.z[i] - beta * d.v[i]); };
  for (int i = 0; i < n; ++i) {
    if (!use[i]) continue;
    const double e = d.z[i] - beta * d.v[i];
    ss += rw[i] * d.w[i] * e * e;
    const double gi = score(i);
    hac += gi * gi;
    g0 += gi * gi;
    for (int j = i + 1; j < n && use[j] && d.face[j] == d.face[i]; ++j) {
      const double dt = d.t[j] - d.t[i];
      if (dt >= lag_s) break;
      const double gj = score(j);
      hac += 2.0 * (1.0 - dt / lag_s) * gi * gj;
      if (j == i + 1) g1 += gi * gj;
    }
  }
  const double rho = g0 > 0 ? std::clamp(g1 / g0, 0.0, 0.98) : 0.0;
  const double classic_var = ss / std::max(used - 5.0, 1.0) / den;
  fit.ar1_sigma_s = std::sqrt(classic_var * (1 + rho) / (1 - rho));
  fit.hac_sigma_s = std::sqrt(std::max(hac, g0)) / den;
  fit.beta_s = beta;
  fit.ok = true;
  return fit;
}

// Tukey IRLS for the slope over all samples; `rw` gets the final robust weights.
SlopeFit RobustSlope(const Detrended& d, double lag_s, std::vector<double>* rw) {
  const int n = static_cast<int>(d.z.size());
  rw->assign(n, 1.0);
  const std::vector<char> all(n, 1);
  if (n < 10) return {};
  double beta = 0;
  std::vector<double> absr(n);
  for (int it = 0; it < 6; ++it) {
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i) {
      num += (*rw)[i] * d.w[i] * d.z[i] * d.v[i];
      den += (*rw)[i] * d.w[i] * d.v[i] * d.v[i];
    }
    if (!(den > 0)) return {};
    beta = num / den;
    for (int i = 0; i < n; ++i) absr[i] = std::abs(d.z[i] - beta * d.v[i]) * std::sqrt(d.w[i]);
    const double k = 4.685 * std::max(1.4826 * Quantile(absr, 0.5), 1e-6);
    for (int i = 0; i < n; ++i) {
      const double u = absr[i] / k;
      (*rw)[i] = u < 1 ? (1 - u * u) * (1 - u * u) : 0.0;
    }
  }
  return Slope(d, *rw, all, lag_s);
}

// Weighted residual sum of squares of the samples `use` selects with slope beta.
double Rss(const Detrended& d, const std::vector<double>& rw, const std::vector<char>& use,
           double beta_s) {
  double ss = 0;
  for (size_t i = 0; i < d.z.size(); ++i) {
    if (!use[i]) continue;
    const double e = d.z[i] - beta_s * d.v[i];
    ss += rw[i] * d.w[i] * e * e;
  }
  return ss;
}

}  // namespace

namespace {

using Window = TimeOffsetEstimator::Window;

// One signal's estimate over the window: faces' own smooth motion (a polynomial of `degree` in
// time per face) projected off, the robust slope, its sigma (statistical, the disagreement of a
// polynomial two degrees higher, a floor), the halves and the held-out check against `ref_ms`.
Window FitSignal(const std::deque<TimeOffsetEstimator::Sample>& samples, int degree,
                 bool with_model, double scale, double floor_ms, double window_s,
                 double significance, double ref_ms, int* count) {
  Window w;
  *count = 0;
  if (samples.empty()) return w;
  std::map<int, std::vector<const TimeOffsetEstimator::Sample*>> by_id;
  for (const TimeOffsetEstimator::Sample& s : samples) by_id[s.id].push_back(&s);
  const Detrended d = Detrend(by_id, degree);
  const int n = static_cast<int>(d.z.size());
  *count = n;
  if (n < 20) return w;
  constexpr double kLagS = 1.0;
  std::vector<double> rw, rw_alt;
  SlopeFit f = RobustSlope(d, kLagS, &rw);
  if (!f.ok) return w;
  const SlopeFit alt =
      with_model ? RobustSlope(Detrend(by_id, degree + 2), kLagS, &rw_alt) : SlopeFit{};
  // The sideways signal: a richer depth model's disagreement is part of its sigma (real depth
  // motion enters it). The vertical one has no depth model to disagree (the floor covers the
  // rest).
  const double model_s = !with_model ? 0.0 : alt.ok ? std::abs(alt.beta_s - f.beta_s) : f.sigma_s();
  auto sigma_ms = [&](const SlopeFit& fit) {
    return std::hypot(scale * std::hypot(fit.sigma_s(), model_s) * 1e3, floor_ms);
  };
  w.floor_ms = floor_ms;
  // Put to use (or the stamps confirmed) only from most of a window of faces: a shorter
  // stretch cannot tell sideways motion from depth (both are smooth).
  w.ok = samples.back().t_s - samples.front().t_s >= 0.8 * window_s;
  w.offset_ms = f.beta_s * 1e3;
  w.sigma_ms = sigma_ms(f);
  // The two halves of the window in time, each fitted alone (the motion model and the robust
  // weights are the whole window's).
  const double t_mid = 0.5 * (samples.front().t_s + samples.back().t_s);
  std::vector<char> first(n), second(n);
  for (int i = 0; i < n; ++i) {
    first[i] = d.t[i] < t_mid;
    second[i] = !first[i];
  }
  const SlopeFit h1 = Slope(d, rw, first, 0.5 * kLagS);
  const SlopeFit h2 = Slope(d, rw, second, 0.5 * kLagS);
  if (h1.ok && h2.ok) {
    w.first_half_ms = h1.beta_s * 1e3;
    w.second_half_ms = h2.beta_s * 1e3;
    w.first_half_sigma_ms = sigma_ms(h1);
    w.second_half_sigma_ms = sigma_ms(h2);
    w.halves_agree = std::abs(w.first_half_ms - w.second_half_ms) <=
                     significance * std::hypot(w.first_half_sigma_ms, w.second_half_sigma_ms);
    // Held out: each half's estimate predicts the other half better than the offset in use.
    const double ref_s = ref_ms * 1e-3;
    w.residuals_smaller = Rss(d, rw, second, h1.beta_s) < Rss(d, rw, second, ref_s) &&
                          Rss(d, rw, first, h2.beta_s) < Rss(d, rw, first, ref_s);
  }
  return w;
}

// Two estimates of one quantity, weighted by their variances (halves likewise).
Window Combine(const Window& a, const Window& b, double significance) {
  auto mean = [](double x, double sx, double y, double sy, double* s) {
    const double wx = 1.0 / (sx * sx), wy = 1.0 / (sy * sy);
    *s = 1.0 / std::sqrt(wx + wy);
    return (wx * x + wy * y) / (wx + wy);
  };
  Window w;
  w.ok = true;
  w.offset_ms = mean(a.offset_ms, a.sigma_ms, b.offset_ms, b.sigma_ms, &w.sigma_ms);
  double floor_sigma;  // the floors are weighted as the estimates are
  w.floor_ms = mean(a.floor_ms, a.sigma_ms, b.floor_ms, b.sigma_ms, &floor_sigma);
  const bool halves = a.first_half_sigma_ms > 0 && b.first_half_sigma_ms > 0;
  if (halves) {
    w.first_half_ms = mean(a.first_half_ms, a.first_half_sigma_ms, b.first_half_ms,
                           b.first_half_sigma_ms, &w.first_half_sigma_ms);
    w.second_half_ms = mean(a.second_half_ms, a.second_half_sigma_ms, b.second_half_ms,
                            b.second_half_sigma_ms, &w.second_half_sigma_ms);
    w.halves_agree = std::abs(w.first_half_ms - w.second_half_ms) <=
                     significance * std::hypot(w.first_half_sigma_ms, w.second_half_sigma_ms);
  }
  // The held-out check of the better determined signal.
  w.residuals_smaller = a.sigma_ms <= b.sigma_ms ? a.residuals_smaller : b.residuals_smaller;
  return w;
}

// The signals' estimates (each with sigma_ms > 0 taken) weighted by their variances, with a
// prior N(0, prior_ms) when prior_ms > 0; the variance widened by the Birge ratio where the two
// disagree beyond their sigmas. False when neither has an estimate (and no prior).
bool CombineSignals(const Window& a, const Window& b, double prior_ms, double* mean, double* var) {
  double precision = prior_ms > 0 ? 1.0 / (prior_ms * prior_ms) : 0.0, weighted = 0.0;
  for (const Window* x : {&a, &b}) {
    if (!(x->sigma_ms > 0)) continue;
    precision += 1.0 / (x->sigma_ms * x->sigma_ms);
    weighted += x->offset_ms / (x->sigma_ms * x->sigma_ms);
  }
  if (!(precision > 0)) return false;
  *mean = weighted / precision;
  *var = 1.0 / precision;
  if (a.sigma_ms > 0 && b.sigma_ms > 0) {
    const double r = std::abs(a.offset_ms - b.offset_ms) / std::hypot(a.sigma_ms, b.sigma_ms);
    *var *= std::max(1.0, r * r);
  }
  return true;
}

// The sigma the measurements carry for the stamps' offset while none is in use.
//  - Without the prior: what the signals show the stamps are at least off by: the offset's
//    posterior mean (prior N(0, prior_ms)) less two of its sigmas, at most the prior; 0 before
//    any estimate. It covers the stamps' error only once the data show it.
//  - With it (offset_prior_in_sigma): what is known of the offset, the root mean square about 0
//    of its posterior under the prior "the stamps are right, or (even odds) off by
//    N(0, prior_ms)": sqrt(1/2) prior_ms before any estimate, ~0.04 ms once both signals read
//    0 +- 0.2 ms.
double UnprovenSigma(const Window& a, const Window& b, double prior_ms, bool with_prior) {
  if (!(prior_ms > 0)) return 0.0;
  double x = 0.0, v = 0.0;
  if (!with_prior) {
    if (!CombineSignals(a, b, prior_ms, &x, &v)) return 0.0;
    return std::min(prior_ms, std::max(std::abs(x) - 2.0 * std::sqrt(v), 0.0));
  }
  if (!CombineSignals(a, b, 0.0, &x, &v)) return std::sqrt(0.5) * prior_ms;
  const double P = prior_ms * prior_ms;
  auto density = [](double x, double var) { return std::exp(-0.5 * x * x / var) / std::sqrt(var); };
  const double off = density(x, v + P), right = density(x, v);
  const double p_off = off / (off + right);
  // The offset's posterior if the stamps are off: N(m, w).
  const double m = x * P / (P + v), w = v * P / (P + v);
  return std::min(prior_ms, std::sqrt(p_off * (m * m + w)));
}

}  // namespace

const TimeOffsetEstimate& TimeOffsetEstimator::Update() {
  TimeOffsetEstimate& e = estimate_;
  if (options_.time_offset_ms) {
    e.offset_ms = e.used_ms = *options_.time_offset_ms;
    e.sigma_ms = e.used_sigma_ms = 0.0;
    e.fixed = true;
    e.determined = true;
    return e;
  }
  const SyncOptions& o = options_;
  // What the window says of the offset in use (the stamps' 0 while none is).
  const double ref_ms = e.determined ? e.offset_ms : 0.0;
  const double ref_sigma_ms = e.determined ? e.sigma_ms : 0.0;
  int n_side = 0, n_vertical = 0;
  const Window s = FitSignal(samples_, 3, true, o.offset_sigma_scale, o.offset_sigma_floor_ms,
                             o.offset_window_s, o.offset_significance, ref_ms, &n_side);
  double skew2 = 0.0;
  for (const Sample& x : vertical_samples_) skew2 += x.skew_ms * x.skew_ms;
  const double rms_skew_ms =
      vertical_samples_.empty() ? 0.0 : std::sqrt(skew2 / vertical_samples_.size());
  const Window v =
      FitSignal(vertical_samples_, 1, false, o.vertical_sigma_scale,
                std::hypot(o.vertical_sigma_floor_ms, o.vertical_skew_error * rms_skew_ms),
                o.offset_window_s, o.offset_significance, ref_ms, &n_vertical);
  e.samples = n_side;
  const bool have_s = s.sigma_ms > 0, have_v = v.sigma_ms > 0;
  if (!have_s && !have_v) {
    // Nothing seen yet: the stamps as they are.
    if (!e.determined) {
      e.used_sigma_ms = UnprovenSigma(s, v, o.offset_prior_sigma_ms, o.offset_prior_in_sigma);
    }
    return e;
  }
  // Both: combined where they agree; where they contradict each other the vertical one, which
  // depth motion cannot fool (the sideways one it can). An offset is proven where both are
  // determined, each on its own lies offset_significance sigmas from the offset in use, and
  // they agree: different causes disturb them (real depth motion the sideways one, the
  // rectification's error and slow head motion the vertical one), and on rendered walks with
  // true stamps each alone shows offsets of 1-3 ms that are not there at 3 of its sigmas. Or
  // where the vertical one alone lies vertical_alone_significance sigmas from it and the
  // sideways one does not contradict it: small faces moving little sideways leave the sideways
  // signal undetermined for good.
  Window w;
  auto shows = [&](const Window& x, double significance) {
    return std::abs(x.offset_ms - ref_ms) >= significance * std::hypot(x.sigma_ms, ref_sigma_ms);
  };
  // How many sigmas the estimate must lie from the offset in use to prove it (none: it cannot).
  double proof_significance = 0.0;
  // The signals agree unless both have an estimate and those lie apart beyond their sigmas.
  const bool agree = !have_s || !have_v ||
                     std::abs(s.offset_ms - v.offset_ms) <=
                         o.offset_significance * std::hypot(s.sigma_ms, v.sigma_ms);
  if (s.ok && v.ok) {
    w = agree ? Combine(s, v, o.offset_significance) : v;
    if (agree && shows(s, o.offset_significance) && shows(v, o.offset_significance)) {
      proof_significance = o.offset_significance;
    } else if (agree && shows(v, o.vertical_alone_significance)) {
      proof_significance = o.vertical_alone_significance;
    }
  } else if (v.ok || !have_s) {
    w = v;
    // The sideways signal has too little behind it to prove anything: the vertical one alone,
    // if the sideways one does not contradict it.
    if (v.ok && agree && shows(v, o.vertical_alone_significance)) {
      proof_significance = o.vertical_alone_significance;
    }
  } else if (s.ok || !have_v) {
    w = s;
  } else {
    w = s.sigma_ms <= v.sigma_ms ? s : v;
  }
  const double offset_ms = w.offset_ms, sigma_ms = w.sigma_ms;
  const double t_s = std::max(samples_.empty() ? 0.0 : samples_.back().t_s,
                              vertical_samples_.empty() ? 0.0 : vertical_samples_.back().t_s);
  const double apart_ms = std::abs(offset_ms - ref_ms);
  const bool proven =
      proof_significance > 0 && apart_ms >= proof_significance * std::hypot(sigma_ms, ref_sigma_ms);
  // Precise enough to be put to use: offset_use_sigma_ms, or a fifth of the error it corrects
  // (the stamps or an offset in use shown off by five of its sigmas or more: a step of the
  // exposure, a face whose motion determines it only loosely).
  const double use_sigma_ms = std::max(o.offset_use_sigma_ms, apart_ms / 5.0);
  if (w.ok && sigma_ms <= use_sigma_ms && proven && w.halves_agree && w.residuals_smaller) {
    blocks_.assign(1, {t_s, offset_ms, sigma_ms, w.floor_ms});
    e.offset_ms = e.used_ms = offset_ms;
    e.sigma_ms = e.used_sigma_ms = sigma_ms;
    e.determined = true;
    e.stamps_confirmed = false;
    e.changing = false;
    return e;
  }
  const bool well = w.ok && sigma_ms <= o.offset_use_sigma_ms;
  if (e.determined) {
    // In use. A window that agrees and no longer overlaps the last one taken joins the offset's
    // estimate; one that contradicts it without proving a new value (an exposure step under
    // way: its halves straddle the step, so it cannot prove one for a window's length) widens
    // its sigma to cover what it shows, however loosely it is determined: a contradiction
    // beyond its own sigmas is one.
    const bool consistent = apart_ms <= o.offset_significance * std::hypot(sigma_ms, ref_sigma_ms);
    e.changing = w.ok && !consistent;
    if (w.ok && w.halves_agree && consistent &&
        TakeWindow({t_s, offset_ms, sigma_ms, w.floor_ms})) {
      CombineBlocks(&e.offset_ms, &e.sigma_ms);
      e.used_ms = e.offset_ms;
    }
    e.used_sigma_ms = e.changing ? std::hypot(e.sigma_ms, apart_ms) : e.sigma_ms;
    return e;
  }
  // None in use: the stamps, with an uncertainty that covers what the signals show they are at
  // least off by (UnprovenSigma).
  e.offset_ms = offset_ms;
  e.sigma_ms = sigma_ms;
  e.used_ms = 0.0;
  e.stamps_confirmed = well && w.halves_agree && std::abs(offset_ms) <= 2.0 * sigma_ms;
  e.used_sigma_ms = UnprovenSigma(s, v, o.offset_prior_sigma_ms, o.offset_prior_in_sigma);
  return e;
}

bool TimeOffsetEstimator::TakeWindow(const OffsetBlock& b) {
  // Windows a window's length apart do not overlap: their errors are independent (up to the
  // floors, which CombineBlocks keeps).
  if (!blocks_.empty() && b.t_s - blocks_.back().t_s < options_.offset_window_s) return false;
  blocks_.push_back(b);
  if (static_cast<int>(blocks_.size()) > kMaxOffsetBlocks) blocks_.erase(blocks_.begin());
  return true;
}

void TimeOffsetEstimator::CombineBlocks(double* offset_ms, double* sigma_ms) const {
  // Weighted by their variances; the statistical parts average down, the floors (errors that
  // persist over a sequence) do not; the spread beyond their sigmas (Birge ratio) widens it.
  if (blocks_.empty()) return;
  double sw = 0, swx = 0, swf = 0, s_stat = 0;
  for (const OffsetBlock& b : blocks_) {
    const double w = 1.0 / (b.sigma_ms * b.sigma_ms);
    sw += w;
    swx += w * b.offset_ms;
    swf += w * b.floor_ms;
    const double stat =
        std::sqrt(std::max(b.sigma_ms * b.sigma_ms - b.floor_ms * b.floor_ms, 1e-6));
    s_stat += 1.0 / (stat * stat);
  }
  const double mean = swx / sw;
  double chi2 = 0;
  for (const OffsetBlock& b : blocks_) chi2 += std::pow((b.offset_ms - mean) / b.sigma_ms, 2);
  const int n = static_cast<int>(blocks_.size());
  const double birge = n > 1 ? std::max(1.0, std::sqrt(chi2 / (n - 1))) : 1.0;
  *offset_ms = mean;
  *sigma_ms = std::hypot(birge / std::sqrt(s_stat), swf / sw);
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
    // Model error: the quadratic's remainder, x''' / 6 * tau (tau^2 - 1), from the third
    // difference of the positions when the motion before is known; otherwise bounded by a
    // fraction of the second difference.
    const double model = prev ? std::abs(tau * (tau * tau - 1) / 6.0 * (n.x - 2 * c.x + prev->x))
                              : 0.25 * std::abs(n.x - c.x) * std::abs(tau * (1 - tau)) * 0.5;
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
