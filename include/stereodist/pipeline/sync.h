// Free-running cameras: the right frame of a pair is exposed up to half a frame period before
// or after the left one. This brings each face's right-view position to the left frame's
// instant from the face's own image motion in the right camera (FaceMotion between its
// consecutive frames), and estimates a constant error of the timestamps' skew online.
//
// Modes (sync.mode):
//  - off: the disparity is taken between the frames as they are (the skew is ignored).
//  - extrapolate: the right view is moved from its frame time to the left instant with the
//    motion of the right frames up to the current one (a quadratic through the last three
//    right positions): no added latency; for a right frame later than the left one this
//    interpolates, for an earlier one it extrapolates up to half a frame.
//  - interpolate: as extrapolate when the right frame is the later one; when it is the earlier
//    one the pair waits for the next right frame and interpolates between the two: exact to
//    second order, at the cost of one frame period of latency for those pairs.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/stereo/face_motion.h"

namespace stereodist {

enum class SyncMode { kOff, kExtrapolate, kInterpolate };

// "off", "extrapolate", "interpolate"; anything else is kInvalidArgument naming sync.mode.
Result<SyncMode> ParseSyncMode(const std::string& name);
const char* SyncModeName(SyncMode mode);

struct SyncOptions {
  // See the top of this file. interpolate by default: ordinary webcams are free-running, and
  // a daemon can afford one frame of latency on half the pairs (README, sync).
  SyncMode mode = SyncMode::kInterpolate;
  // ms, a known error of the timestamps (right stamp skew minus true skew); unset: estimated
  // online (when estimate_time_offset) or 0.
  std::optional<double> time_offset_ms;
  bool estimate_time_offset = true;  // regress disparity on sideways image velocity online
  double offset_window_s = 2.5;      // s, sliding window of that regression
  // ms, an estimate is put to use only with a sigma below this, or below a fifth of how far it
  // lies from the offset in use (one that far off is corrected even by a loose estimate)
  double offset_use_sigma_ms = 0.5;
  double offset_significance = 3.0;  // sigmas it must lie from the offset in use (0: the stamps)
  // The same for the vertical signal alone, while the sideways one is not determined (small
  // faces, little sideways motion) or agrees without showing it. The vertical signal has slow
  // errors of its own (a right camera whose gamma drifts: a rendered sequence with true stamps
  // reaches 4.1 sigmas, a false 1.1 ms); no rendered sequence with true stamps reaches 5.
  double vertical_alone_significance = 5.0;
  // Each estimate's sigma is its statistical sigma times a scale, combined with a floor, for what
  // the statistics do not see: real depth motion partly looks like sideways velocity over a
  // window, and the vertical offset carries errors of its own that persist over a sequence
  // (below): the floors do not average down over windows. Calibrated on the rendered capture
  // scenarios' windows: with these, 98.7 % (sideways) and 97.0 % (vertical) of the windows with
  // a sigma up to 2 ms hold the truth within 2 sigma (docs/sync.md).
  double offset_sigma_scale = 2.0;  // sideways
  double offset_sigma_floor_ms = 0.2;
  double vertical_sigma_scale = 3.0;  // vertical
  double vertical_sigma_floor_ms = 0.2;
  // The vertical match reads the face's vertical displacement between the views a few per cent
  // off (its bilinear sampling: 1.01-1.03 x the truth on the rendered scenarios with true
  // stamps; 1.02-1.10 x before its smoothing was raised), so its offset is off by that fraction
  // of the skew the match spans: the floor grows by this times the window's rms skew in use.
  double vertical_skew_error = 0.05;
  // The vertical offset is measured on every this many pairs of a face (1: every pair). Its
  // errors are slow (correlated over about a second), so a sparser measurement loses little of
  // what the window knows, and each is a whole-face match (most of the estimator's CPU).
  int vertical_every_pairs = 1;
  // ms, the most the measurements' sigma carries for the stamps' offset while none is in use
  // (exposure midpoint against a start- or end-of-frame stamp: up to a third of a period). It
  // carries what the window shows the stamps are at least off by (its estimate less 2 sigma).
  double offset_prior_sigma_ms = 6.0;
  // Whether that sigma carries the prior itself (what is known of the offset: the stamps right
  // or, at even odds, off by N(0, offset_prior_sigma_ms)) rather than what the window shows
  // they are at least off by. Honest where the stamps are off (24 capture scenarios: 95.9 % of
  // the errors within 2 sigma instead of 87.8 %); on sequences of a few seconds with true stamps
  // it covers every error in their first second (docs/sync.md).
  bool offset_prior_in_sigma = false;
  double skew_window = 60;          // pairs over which the skew's stamping jitter is smoothed
  double max_bridge_frames = 0.75;  // frame periods; a larger gap to the left instant is
                                    // bridged with a sigma that grows with it
  double prior_speed_mps = 0.5;     // m/s, sideways speed assumed for a face with no motion yet
  FaceMotionOptions motion;         // right-camera whole-face matching between frames
  // Of the box width: the largest shift searched around the prediction once the face's motion
  // is known (motion.max_shift_frac before: a face seen for the first time).
  double known_motion_shift_frac = 0.1;
  // px, the inner face's width at the matching scale of the right-view motion match (the smaller
  // of this and motion.max_inner_width_px, which following uses; a few hundredths of a px).
  int motion_inner_width_px = 32;
  // px (rectified): the right frame is shifted vertically to the left instant around a face
  // before its disparity is taken once the face moves at least this far vertically in between.
  double min_align_px = 0.05;

  bool IsValid(std::string* error) const;
};

// Smooths the pairs' skew (right minus left timestamp): the clocks are stable, the stamps
// jitter. A robust line over the last pairs; a jump (skew wrap, re-pairing) restarts it.
// Thread-bound value.
class SkewSmoother {
 public:
  explicit SkewSmoother(int window = 60, double period_s = 1.0 / 30)
      : window_(window), period_s_(period_s) {}
  // Adds a pair at left time `t_s` with stamp skew `skew_ms`; returns the smoothed skew (ms)
  // and sets `sigma_ms` to its standard uncertainty.
  double Add(double t_s, double skew_ms, double* sigma_ms);
  void set_period_s(double p) { period_s_ = p; }

 private:
  int window_;
  double period_s_;
  std::deque<std::pair<double, double>> samples_;  // (t_s, skew_ms)
};

// The time offset estimate: right stamps' skew minus the true skew.
struct TimeOffsetEstimate {
  double offset_ms = 0.0;   // in use when fixed or determined; else the window's (unused) value
  double sigma_ms = 0.0;    // its standard uncertainty; 0 when fixed by configuration
  int samples = 0;          // face measurements in the window behind it
  bool fixed = false;       // from sync.time_offset_ms or the calibration file
  bool determined = false;  // in use: the data proved it (see TimeOffsetEstimator)
  // None in use and the window shows the stamps right (offset within 2 sigma of 0, sigma
  // below offset_use_sigma_ms, the halves agreeing).
  bool stamps_confirmed = false;
  // In use, but the window contradicts it without proving another value yet (an exposure
  // step under way): used_sigma_ms is widened to cover what the window shows.
  bool changing = false;
  double used_ms = 0.0;        // the offset the measurements use: offset_ms if in use, else 0
  double used_sigma_ms = 0.0;  // the uncertainty of used_ms that their sigma includes
};

// Online estimate of the timestamps' offset from two signals, each as the stamps' own skew
// would have corrected the view (in time, not samples: drops and re-pairing across a wrap
// change only how many samples there are):
//  - sideways: a wrong offset is a disparity error proportional to the right view's sideways
//    image velocity. Each face's real depth motion is taken up by a cubic in time per face over
//    the window (a quintic's disagreement is part of the sigma): depth motion in step with the
//    sideways motion can still look like an offset.
//  - vertical: in rectified views a point is on the same row in both cameras at one instant,
//    so the right view's vertical offset from the left, once brought to the left instant, is
//    the face's vertical velocity times the timing error, whatever the face does in depth (a
//    line in time per face takes up the rectification's own vertical error).
// Each is a robust (Tukey) regression with a sigma that holds for residuals correlated in time
// (HAC). Where both are determined and agree they are combined; where they contradict each
// other the vertical one, which depth motion cannot fool, is kept. An estimate replaces the
// offset in use (the stamps' 0 at first) only when (1) it lies offset_significance sigmas from
// the one in use (both signals, or the vertical one alone vertical_alone_significance) with a
// sigma below offset_use_sigma_ms or a fifth of that distance, (2) the window's two halves
// agree, and (3) each half's estimate makes the other half's residuals smaller than the offset
// in use. The offset in use is then the mean of the windows that agree with it a window apart
// (the last kMaxOffsetBlocks); a window that contradicts it widens its sigma. Until one is in
// use the measurements keep the stamps, with a sigma that covers what the window shows they are
// at least off by, or the offset's prior (offset_prior_in_sigma; UnprovenSigma in sync.cpp).
// Thread-bound.
class TimeOffsetEstimator {
 public:
  explicit TimeOffsetEstimator(const SyncOptions& options);
  // One face measurement: track `id`, left time `t_s`, disparity compensated with the stamps'
  // skew (px), its sigma (px), the right view's sideways velocity at the left instant (px/s).
  void Add(int id, double t_s, double disparity_px, double sigma_px, double velocity_px_s);
  // The same face's vertical offset, right view at the left instant (with the stamps' skew)
  // minus left (px), its sigma, and minus the face's vertical velocity (px/s): its slope on
  // that is the offset, as the disparity's on the sideways velocity.
  // skew_ms is the time between the views the match spans (the pair's skew as used).
  void AddVertical(int id, double t_s, double dy_px, double sigma_px, double neg_velocity_px_s,
                   double skew_ms);
  // Re-estimates from the window; keeps the state while the window says too little.
  const TimeOffsetEstimate& Update();
  const TimeOffsetEstimate& estimate() const { return estimate_; }

  // A window's estimate from one signal or both (whether or not put to use), with the checks'
  // outcome.
  struct Window {
    bool ok = false;  // enough motion over enough time to estimate
    double offset_ms = 0.0, sigma_ms = 0.0;
    double floor_ms = 0.0;  // the part of sigma_ms that persists over a sequence
    double first_half_ms = 0.0, first_half_sigma_ms = 0.0;
    double second_half_ms = 0.0, second_half_sigma_ms = 0.0;
    bool halves_agree = false, residuals_smaller = false;
  };

  struct Sample {
    int id;
    double t_s, d_px, sigma_px, v_px_s;
    double skew_ms = 0.0;  // vertical samples: the skew the match spanned
  };

 private:
  // A window taken into the offset in use: windows a window's length apart, so independent.
  struct OffsetBlock {
    double t_s, offset_ms, sigma_ms, floor_ms;
  };
  static constexpr int kMaxOffsetBlocks = 4;  // the offset in use: the last 10 s of windows
  // Takes a window that agrees with the offset in use into blocks_ if it does not overlap the
  // last one taken; true if it did.
  bool TakeWindow(const OffsetBlock& b);
  // The offset in use and its sigma from blocks_.
  void CombineBlocks(double* offset_ms, double* sigma_ms) const;

  SyncOptions options_;
  std::deque<Sample> samples_, vertical_samples_;
  std::vector<OffsetBlock> blocks_;  // since the offset in use was proven
  TimeOffsetEstimate estimate_;
};

// Displacement (px) of a right-view face point from its frame time to the left instant,
// from the point's per-frame displacements: `prev` (frame k-2 -> k-1), `cur` (k-1 -> k) and
// `next` (k -> k+1), each over one frame period, any may be missing. `tau` is the left
// instant minus the right frame's time in frame periods (the negative skew over the period).
struct Bridge {
  cv::Point2d shift_px;        // add to the right view's position
  double sigma_px = 0.0;       // its standard uncertainty along x (noise and model error)
  cv::Point2d velocity_px_pf;  // the point's velocity at the left instant, px per frame
  bool have_motion = false;    // false: no motion known, shift 0 and sigma from a prior
};
Bridge BridgeToLeftInstant(double tau, const std::optional<cv::Point2d>& prev,
                           const std::optional<cv::Point2d>& cur,
                           const std::optional<cv::Point2d>& next, double shift_sigma_px,
                           double prior_speed_px_pf);

}  // namespace stereodist
