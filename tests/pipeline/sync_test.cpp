// Units of the sync machinery: the bridge to the left instant, the skew smoother, the online
// time offset regression, and the whole-face matcher between frames of one camera.
#include "stereodist/pipeline/sync.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>

#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/output.h"
#include "stereodist/stereo/face_motion.h"

namespace stereodist {
namespace {

TEST(SyncOptions, DefaultsAreValid) {
  std::string e;
  EXPECT_TRUE(SyncOptions{}.IsValid(&e)) << e;
  EXPECT_TRUE(FaceMotionOptions{}.IsValid(&e)) << e;
  SyncOptions bad;
  bad.offset_window_s = 0;
  EXPECT_FALSE(bad.IsValid(&e));
  EXPECT_NE(e.find("offset_window_s"), std::string::npos);
}

TEST(SyncMode, ParsesItsNamesOnly) {
  for (SyncMode m : {SyncMode::kOff, SyncMode::kExtrapolate, SyncMode::kInterpolate}) {
    auto p = ParseSyncMode(SyncModeName(m));
    ASSERT_TRUE(p.has_value());
    EXPECT_EQ(*p, m);
  }
  auto bad = ParseSyncMode("on");
  ASSERT_FALSE(bad.has_value());
  EXPECT_NE(bad.error().message.find("sync.mode"), std::string::npos);
}

// Positions x(t) = a t + b t^2 (px, t in frames): every quadratic is bridged exactly.
TEST(Bridge, IsExactForConstantAcceleration) {
  auto x = [](double t) { return 3.0 * t + 0.4 * t * t; };
  const cv::Point2d prev(x(-1) - x(-2), 0), cur(x(0) - x(-1), 0), next(x(1) - x(0), 0);
  for (double tau : {-0.5, -0.25, 0.0, 0.3, 0.5}) {
    const Bridge b = BridgeToLeftInstant(tau, prev, cur, std::nullopt, 0.0, 1.0);
    EXPECT_NEAR(b.shift_px.x, x(tau) - x(0), 1e-9) << tau;
    EXPECT_NEAR(b.velocity_px_pf.x, 3.0 + 0.8 * tau, 1e-9) << tau;
    const Bridge bi = BridgeToLeftInstant(tau, prev, cur, next, 0.0, 1.0);
    EXPECT_NEAR(bi.shift_px.x, x(tau) - x(0), 1e-9) << tau;
  }
  // One interval only: linear; nothing known: no shift, a prior-speed sigma.
  const Bridge lin = BridgeToLeftInstant(0.5, std::nullopt, cur, std::nullopt, 0.0, 1.0);
  EXPECT_NEAR(lin.shift_px.x, 0.5 * cur.x, 1e-12);
  const Bridge none = BridgeToLeftInstant(0.5, std::nullopt, std::nullopt, std::nullopt, 0, 8.0);
  EXPECT_FALSE(none.have_motion);
  EXPECT_DOUBLE_EQ(none.shift_px.x, 0.0);
  EXPECT_DOUBLE_EQ(none.sigma_px, 4.0);
}

TEST(Bridge, SigmaGrowsWithNoiseAndExtrapolation) {
  const cv::Point2d prev(5, 0), cur(6, 0);
  const Bridge in = BridgeToLeftInstant(-0.5, prev, cur, std::nullopt, 0.05, 1.0);
  const Bridge out = BridgeToLeftInstant(0.5, prev, cur, std::nullopt, 0.05, 1.0);
  EXPECT_GT(in.sigma_px, 0.0);
  EXPECT_GT(out.sigma_px, in.sigma_px);
}

TEST(SkewSmoother, RemovesStampJitterAndFollowsADrift) {
  SkewSmoother s(60, 1.0 / 30);
  cv::RNG rng(3);
  double worst = 0, sigma = 0;
  for (int i = 0; i < 300; ++i) {
    const double t = i / 30.0;
    const double truth = -10.0 + 2.0 * t;  // ms: drifting 2 ms/s
    const double v = s.Add(t, truth + rng.gaussian(0.2), &sigma);
    if (i > 30) worst = std::max(worst, std::abs(v - truth));
  }
  EXPECT_LT(worst, 0.15);
  EXPECT_GT(sigma, 0.0);
  EXPECT_LT(sigma, 0.2);
  // A wrap (jump of a period) restarts it: the next value is the stamp itself.
  const double after = s.Add(10.0, 20.0 - 33.3, &sigma);
  EXPECT_DOUBLE_EQ(after, 20.0 - 33.3);
}

// The face's vertical offset (right view at the left instant minus left, px) for an offset of
// `offset_ms`, at a vertical velocity of a nod (px/s), with the L-R match's noise.
void AddVerticalSample(TimeOffsetEstimator* est, double t, double offset_ms, cv::RNG* rng) {
  const double vy = 80.0 * std::sin(2.1 * t) + 30.0 * std::sin(5.3 * t);
  est->AddVertical(1, t, 0.3 - vy * offset_ms * 1e-3 + rng->gaussian(0.01), 0.01, -vy, 0.0);
}

// Disparity = true depth motion (smooth) + offset * sideways velocity: the regression finds the
// offset whatever the depth motion, and a fixed offset is reported as it is.
TEST(TimeOffsetEstimator, RecoversTheOffsetWhenBothSignalsShowIt) {
  SyncOptions o;
  TimeOffsetEstimator est(o);
  cv::RNG rng(5);
  const double offset_s = 0.008;
  TimeOffsetEstimate e;
  for (int i = 0; i < 120; ++i) {
    const double t = i / 30.0;
    const double v = 300.0 * (0.7 * std::cos(1.5 * t) + 0.3 * std::cos(4.3 * t));  // px/s
    const double d = 40.0 + 5.0 * std::sin(0.45 * t) + 1.0 * std::sin(1.0 * t);
    est.Add(1, t, d + offset_s * v + rng.gaussian(0.02), 0.02, v);
    AddVerticalSample(&est, t, offset_s * 1e3, &rng);
    e = est.Update();
  }
  EXPECT_TRUE(e.determined);
  EXPECT_NEAR(e.offset_ms, 8.0, 1.0);
  EXPECT_GT(e.sigma_ms, 0.0);
  EXPECT_LT(e.sigma_ms, SyncOptions{}.offset_use_sigma_ms);
  // The sideways signal alone proves nothing (depth motion can fool it).
  TimeOffsetEstimator sideways_only(SyncOptions{});
  for (int i = 0; i < 120; ++i) {
    const double t = i / 30.0;
    const double v = 300.0 * (0.7 * std::cos(1.5 * t) + 0.3 * std::cos(4.3 * t));
    const double d = 40.0 + 5.0 * std::sin(0.45 * t) + 1.0 * std::sin(1.0 * t);
    sideways_only.Add(1, t, d + offset_s * v + rng.gaussian(0.02), 0.02, v);
    EXPECT_FALSE(sideways_only.Update().determined) << t;
  }
  EXPECT_NEAR(sideways_only.estimate().offset_ms, 8.0, 1.0);
  SyncOptions fixed;
  fixed.time_offset_ms = -3.5;
  TimeOffsetEstimator f(fixed);
  EXPECT_TRUE(f.Update().fixed);
  EXPECT_DOUBLE_EQ(f.estimate().offset_ms, -3.5);
}

// No offset, a face moving in depth and sideways at once (the depth motion partly looks like
// velocity over a short window): the estimate is not put to use unless it is clearly non-zero
// and well determined, and what is reported stays within its sigma of the truth.
TEST(TimeOffsetEstimator, DoesNotUseAnOffsetThatIsNotThere) {
  SyncOptions o;
  TimeOffsetEstimator est(o);
  cv::RNG rng(7);
  int used = 0;
  for (int i = 0; i < 240; ++i) {
    const double t = i / 30.0;
    // Depth motion at frequencies near the sideways ones; a face off the rig's axis also moves
    // sideways in the image as it comes nearer (here 3 x the disparity's rate).
    const double d = 40.0 + 6.0 * std::cos(0.45 * t) + 2.0 * std::cos(1.04 * t + 0.3);
    const double d_rate = -2.7 * std::sin(0.45 * t) - 2.08 * std::sin(1.04 * t + 0.3);
    const double v = 250.0 * (0.7 * std::cos(1.4 * t) + 0.3 * std::cos(4.1 * t)) + 3.0 * d_rate;
    est.Add(1, t, d + rng.gaussian(0.02), 0.02, v);
    const TimeOffsetEstimate& e = est.Update();
    if (e.determined) {
      ++used;
      EXPECT_LT(std::abs(e.offset_ms), 3.0 * e.sigma_ms + 0.05) << "t " << t;
    }
  }
  EXPECT_EQ(used, 0);
  const TimeOffsetEstimate& e = est.estimate();
  EXPECT_GT(e.samples, 60);
  EXPECT_GT(e.sigma_ms, 0.0);
  std::printf("zero offset: %d of 240 updates in use, last %.3f +- %.3f ms\n", used, e.offset_ms,
              e.sigma_ms);
}

// The synthetic face of the tests above: sideways velocity and smooth depth motion at t.
double TestVelocity(double t) {
  return 300.0 * (0.7 * std::cos(1.5 * t) + 0.3 * std::cos(4.3 * t));
}
double TestDisparity(double t) { return 40.0 + 5.0 * std::sin(0.45 * t) + 1.0 * std::sin(1.0 * t); }

// A small face moving little sideways: the sideways signal stays undetermined (its sigma tens of
// ms), and the vertical one alone proves a 6 ms offset once it lies 5 of its sigmas from 0.
// With true stamps it proves nothing, and a sideways signal that contradicts it (a determined
// one that shows 0: three times the velocity, a quarter of the noise) blocks it.
TEST(TimeOffsetEstimator, TheVerticalSignalAloneProvesAnOffsetTheSidewaysOneCannotSee) {
  for (const char* c : {"offset", "true stamps", "contradicted"}) {
    const std::string what = c;
    const double truth_ms = what == "true stamps" ? 0.0 : 6.0;
    TimeOffsetEstimator est{SyncOptions{}};
    cv::RNG rng(19);
    double first_use_s = -1;
    for (int i = 0; i < 180; ++i) {
      const double t = i / 30.0;
      if (what == "contradicted") {
        est.Add(1, t, TestDisparity(t) + rng.gaussian(0.005), 0.005, 3 * TestVelocity(t));
      } else {
        const double v = 15.0 * std::cos(1.5 * t);  // px/s: 6 ms is 0.09 px at most
        est.Add(1, t, 40.0 + truth_ms * 1e-3 * v + rng.gaussian(0.3), 0.3, v);
      }
      AddVerticalSample(&est, t, truth_ms, &rng);
      const TimeOffsetEstimate& e = est.Update();
      if (e.determined && first_use_s < 0) first_use_s = t;
      if (e.determined) {
        EXPECT_NEAR(e.used_ms, truth_ms, 2 * e.used_sigma_ms + 0.05) << what << t;
      }
    }
    if (what == "offset") {
      EXPECT_TRUE(est.estimate().determined);
      EXPECT_GT(first_use_s, 0.0);
      EXPECT_LT(first_use_s, 3.0);
    } else {
      EXPECT_LT(first_use_s, 0.0) << what << ": put to use at " << first_use_s << " s";
    }
  }
}

// The offset in use is the mean of the windows that agree with it a window apart: over 12 s its
// sigma shrinks (their statistical parts average down) but not below the floors, and it stays
// within 2 of its sigmas of the truth. A loose estimate (the vertical signal alone, noisy) far
// from the stamps is put to use although its sigma is above offset_use_sigma_ms.
TEST(TimeOffsetEstimator, TheOffsetInUseAveragesIndependentWindows) {
  for (const char* c : {"both signals", "vertical alone, loose"}) {
    const std::string what = c;
    const bool loose = what != "both signals";
    SyncOptions o;
    TimeOffsetEstimator est(o);
    cv::RNG rng(23);
    const double truth_ms = 8.0;
    double first_sigma = -1, last_sigma = -1, first_use_s = -1;
    for (int i = 0; i < 360; ++i) {
      const double t = i / 30.0;
      if (loose) {
        const double v = 15.0 * std::cos(1.5 * t);  // the sideways signal sees nothing
        est.Add(1, t, 40.0 + truth_ms * 1e-3 * v + rng.gaussian(0.3), 0.3, v);
        const double vy = 80.0 * std::sin(2.1 * t) + 30.0 * std::sin(5.3 * t);
        est.AddVertical(1, t, 0.3 - vy * truth_ms * 1e-3 + rng.gaussian(0.08), 0.08, -vy, 0.0);
      } else {
        const double v = TestVelocity(t);
        est.Add(1, t, TestDisparity(t) + truth_ms * 1e-3 * v + rng.gaussian(0.05), 0.05, v);
        AddVerticalSample(&est, t, truth_ms, &rng);
      }
      const TimeOffsetEstimate& e = est.Update();
      if (!e.determined) continue;
      if (first_use_s < 0) {
        first_use_s = t;
        first_sigma = e.used_sigma_ms;
      }
      last_sigma = e.used_sigma_ms;
      EXPECT_NEAR(e.used_ms, truth_ms, 2 * e.used_sigma_ms) << what << " " << t;
      EXPECT_GE(e.used_sigma_ms, o.offset_sigma_floor_ms) << what << " " << t;
    }
    std::printf("%s: in use from %.2f s, sigma %.3f ms then, %.3f ms at 12 s\n", c, first_use_s,
                first_sigma, last_sigma);
    ASSERT_GT(first_use_s, 0.0) << what;
    EXPECT_LT(last_sigma, first_sigma) << what;
    if (loose) {
      EXPECT_GT(first_sigma, o.offset_use_sigma_ms) << what;
    }
  }
}

// Until the data prove an offset none is used, and the measurements' sigma carries the prior
// (nothing seen yet) or what the window shows; a proven one is used with its own sigma.
TEST(TimeOffsetEstimator, UsesNoOffsetUntilProvenAndItsSigmaSaysSo) {
  SyncOptions o;
  TimeOffsetEstimator est(o);
  EXPECT_DOUBLE_EQ(est.estimate().used_ms, 0.0);
  EXPECT_DOUBLE_EQ(est.estimate().used_sigma_ms, 0.0);
  cv::RNG rng(11);
  bool seen_unproven = false;
  for (int i = 0; i < 150; ++i) {
    const double t = i / 30.0, v = TestVelocity(t);
    est.Add(1, t, TestDisparity(t) + 0.010 * v + rng.gaussian(0.02), 0.02, v);
    AddVerticalSample(&est, t, 10.0, &rng);
    const TimeOffsetEstimate& e = est.Update();
    if (!e.determined) {
      EXPECT_DOUBLE_EQ(e.used_ms, 0.0) << t;
      // The stamps are used: their sigma covers the 10 ms the faces show.
      if (e.sigma_ms > 0) {
        seen_unproven = true;
        EXPECT_GE(e.used_sigma_ms + 1e-9,
                  std::min(o.offset_prior_sigma_ms,
                           std::max(std::abs(e.offset_ms) - 2.0 * 1.5 * e.sigma_ms, 0.0)))
            << t;
      }
    } else {
      EXPECT_NEAR(e.used_ms, 10.0, 2 * e.used_sigma_ms + 0.05) << t;
    }
  }
  EXPECT_TRUE(est.estimate().determined);
  std::printf("10 ms: %s before it was put to use\n",
              seen_unproven ? "an unproven estimate was shown" : "the first full window proved it");
}

// Time, not samples: the same face seen at every pair, or with one pair in four never
// arriving, gives the same verdict at the same time, and an estimate within its sigmas.
TEST(TimeOffsetEstimator, DropsChangeOnlyTheNumberOfSamples) {
  SyncOptions o;
  double first_use_s[2] = {-1, -1};
  for (int drop = 0; drop < 2; ++drop) {
    TimeOffsetEstimator est(o);
    cv::RNG rng(13);
    for (int i = 0; i < 150; ++i) {
      const double t = i / 30.0, v = TestVelocity(t);
      const double noise = rng.gaussian(0.02);
      if (drop && i % 4 == 1) continue;
      est.Add(1, t, TestDisparity(t) - 0.006 * v + noise, 0.02, v);
      AddVerticalSample(&est, t, -6.0, &rng);
      if (est.Update().determined && first_use_s[drop] < 0) first_use_s[drop] = t;
    }
    EXPECT_TRUE(est.estimate().determined) << drop;
    EXPECT_NEAR(est.estimate().offset_ms, -6.0, 2 * est.estimate().sigma_ms + 0.05) << drop;
  }
  EXPECT_GT(first_use_s[0], 0.0);
  EXPECT_NEAR(first_use_s[1], first_use_s[0], 0.2);
}

// An exposure step: the offset in use is replaced within a window and a half of the step, and
// from then on it is within 2 of its sigmas of the truth.
TEST(TimeOffsetEstimator, FollowsAStep) {
  SyncOptions o;
  TimeOffsetEstimator est(o);
  cv::RNG rng(17);
  double replaced_s = -1;
  for (int i = 0; i < 300; ++i) {
    const double t = i / 30.0, v = TestVelocity(t);
    const double truth_ms = t < 5.0 ? 4.0 : 10.0;
    est.Add(1, t, TestDisparity(t) + truth_ms * 1e-3 * v + rng.gaussian(0.02), 0.02, v);
    AddVerticalSample(&est, t, truth_ms, &rng);
    const TimeOffsetEstimate& e = est.Update();
    if (t > 3.5 && t < 5.0) {
      EXPECT_NEAR(e.used_ms, 4.0, 1.0) << t;
    }
    if (t >= 5.0 && replaced_s < 0 && std::abs(e.used_ms - 10.0) < 1.0) replaced_s = t;
    if (t >= 5.0 + 1.5 * o.offset_window_s) {
      EXPECT_TRUE(e.determined) << t;
      EXPECT_LE(std::abs(e.used_ms - truth_ms), 2 * e.used_sigma_ms) << t;
    }
  }
  EXPECT_GT(replaced_s, 5.0);
  EXPECT_LT(replaced_s, 5.0 + 1.5 * o.offset_window_s);
}

// A smooth random texture, 640x480, to the matcher what a face's skin and features are.
cv::Mat Texture(cv::RNG& rng) {
  cv::Mat noise(120, 160, CV_32F), big, tex;
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::resize(noise, big, cv::Size(640, 480), 0, 0, cv::INTER_CUBIC);
  cv::GaussianBlur(big, big, cv::Size(0, 0), 1.5);
  big.convertTo(tex, CV_8U);
  return tex;
}

// The footprint tests' pair: Texture and the same shifted by (4.3, -1.7) px.
void ShiftedTexturePair(cv::RNG& rng, cv::Mat* prev, cv::Mat* cur) {
  *prev = Texture(rng);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, -4.3, 0, 1, 1.7);
  cv::warpAffine(*prev, *cur, shift, prev->size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP,
                 cv::BORDER_REPLICATE);
}

// `img` inside `keep` and fresh noise elsewhere: a buffer filled only around a face.
cv::Mat OnlyInside(const cv::Mat& img, const cv::Rect& keep, cv::RNG& rng) {
  cv::Mat out(img.size(), CV_8UC1);
  rng.fill(out, cv::RNG::UNIFORM, 0, 255);
  const cv::Rect r = keep & cv::Rect(0, 0, img.cols, img.rows);
  img(r).copyTo(out(r));
  return out;
}

// The match from the buffers filled only on its footprint is the match from the whole images,
// to the bit, and it found the pair's shift (to MatchesKnownShiftAndScale's precision).
void ExpectSameMotion(const FaceMotion& full, const FaceMotion& part, const cv::Rect2d& box) {
  ASSERT_EQ(full.status, part.status) << box;
  if (full.status != FaceMotionStatus::kOk) return;
  EXPECT_EQ(full.shift_px, part.shift_px) << box;
  EXPECT_EQ(full.scale, part.scale) << box;
  EXPECT_EQ(full.shift_sigma_px, part.shift_sigma_px) << box;
  EXPECT_NEAR(full.shift_px.x, 4.3, 0.15) << box;
  EXPECT_NEAR(full.shift_px.y, -1.7, 0.15) << box;
}

// A textured "face" shifted and scaled by known amounts is matched to a few hundredths of a
// pixel, and its sigma is of the size of the error.
TEST(FaceMotion, MatchesKnownShiftAndScale) {
  cv::RNG rng(9);
  const cv::Mat tex = Texture(rng);
  const cv::Rect2d box(250, 170, 120, 130);
  const cv::Point2d c(box.x + box.width / 2 - 0.5, box.y + box.height / 2 - 0.5);
  for (const auto& [tx, ty, s] :
       {std::tuple{3.37, -1.21, 1.0}, std::tuple{-9.6, 2.45, 1.03}, std::tuple{0.0, 0.0, 0.97}}) {
    // cur(c + s (x - c) + t) = prev(x)  <=>  cur(y) = prev(c + (y - c - t) / s).
    const cv::Mat m =
        (cv::Mat_<double>(2, 3) << 1 / s, 0, c.x - (c.x + tx) / s, 0, 1 / s, c.y - (c.y + ty) / s);
    cv::Mat cur;
    cv::warpAffine(tex, cur, m, tex.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP,
                   cv::BORDER_REPLICATE);
    const FaceMotion fm = MatchFaceBetweenFrames(tex, cur, box, {0, 0}, FaceMotionOptions{});
    ASSERT_EQ(fm.status, FaceMotionStatus::kOk) << FaceMotionStatusName(fm.status);
    EXPECT_NEAR(fm.shift_px.x, tx, 0.05);
    EXPECT_NEAR(fm.shift_px.y, ty, 0.05);
    EXPECT_NEAR(fm.scale, s, 0.002);
    EXPECT_GT(fm.zncc, 0.95);
    EXPECT_GT(fm.shift_sigma_px, 0.0);
    EXPECT_LT(fm.shift_sigma_px, 0.1);
  }
  // A flat image has nothing to match.
  const cv::Mat flat(480, 640, CV_8UC1, cv::Scalar(128));
  EXPECT_EQ(MatchFaceBetweenFrames(flat, flat, box, {0, 0}, FaceMotionOptions{}).status,
            FaceMotionStatus::kNoTexture);
  // Outside the image.
  EXPECT_EQ(
      MatchFaceBetweenFrames(tex, tex, cv::Rect2d(600, 10, 120, 130), {0, 0}, FaceMotionOptions{})
          .status,
      FaceMotionStatus::kOutsideImage);
}

// The matcher reads only its footprint: images filled only there (noise elsewhere, as in a
// buffer where only the region around a face is rectified) give bit-identical results.
TEST(FaceMotion, ReadsOnlyItsFootprint) {
  cv::RNG rng(9);
  cv::Mat prev, cur;
  ShiftedTexturePair(rng, &prev, &cur);
  for (const cv::Rect2d& box : {cv::Rect2d(250, 170, 120, 130), cv::Rect2d(10, 300, 90, 100),
                                cv::Rect2d(400, 60, 200, 210)}) {
    for (const cv::Point2d guess : {cv::Point2d(0, 0), cv::Point2d(4, -1)}) {
      FaceMotionOptions o;
      const FaceMotion full = MatchFaceBetweenFrames(prev, cur, box, guess, o);
      const FaceMatchFootprint fp = MatchFootprint(box, guess, o);
      const cv::Mat p2 = OnlyInside(prev, fp.prev, rng);
      const cv::Mat c2 = OnlyInside(cur, fp.cur, rng);
      ExpectSameMotion(full, MatchFaceBetweenFrames(p2, c2, box, guess, o), box);
    }
  }
}

// Refined from a guess a pixel or two off (a predicted motion), the match without its search
// finds what the search finds, to its convergence test; from a guess far off it finds the
// true motion or reports no match (then the caller searches), never a wrong motion.
TEST(FaceMotion, RefineFromAGoodGuessAgreesWithTheSearch) {
  cv::RNG rng(9);
  const cv::Mat tex = Texture(rng);
  const cv::Rect2d box(250, 170, 120, 130);
  const cv::Point2d c(box.x + box.width / 2 - 0.5, box.y + box.height / 2 - 0.5);
  int refused = 0;
  for (const auto& [tx, ty, s] :
       {std::tuple{3.37, -1.21, 1.0}, std::tuple{-9.6, 2.45, 1.03}, std::tuple{0.0, 0.0, 0.97}}) {
    const cv::Mat m =
        (cv::Mat_<double>(2, 3) << 1 / s, 0, c.x - (c.x + tx) / s, 0, 1 / s, c.y - (c.y + ty) / s);
    cv::Mat cur;
    cv::warpAffine(tex, cur, m, tex.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP,
                   cv::BORDER_REPLICATE);
    const FaceMotionOptions o;
    const FaceMotion searched = MatchFaceBetweenFrames(tex, cur, box, {tx, ty}, o);
    ASSERT_EQ(searched.status, FaceMotionStatus::kOk);
    for (const cv::Point2d off :
         {cv::Point2d(0, 0), cv::Point2d(1.3, -0.8), cv::Point2d(-2, 1.5)}) {
      const cv::Point2d guess(tx + off.x, ty + off.y);
      const FaceMotion fm = RefineFaceMotion(tex, cur, box, guess, o);
      ASSERT_EQ(fm.status, FaceMotionStatus::kOk) << guess;
      EXPECT_NEAR(fm.shift_px.x, searched.shift_px.x, 2e-3) << guess;
      EXPECT_NEAR(fm.shift_px.y, searched.shift_px.y, 2e-3) << guess;
      EXPECT_NEAR(fm.scale, searched.scale, 1e-4) << guess;
      EXPECT_NEAR(fm.shift_sigma_px, searched.shift_sigma_px, 0.1 * searched.shift_sigma_px);
    }
    for (const cv::Point2d off : {cv::Point2d(12, 0), cv::Point2d(0, -15), cv::Point2d(20, 20)}) {
      const FaceMotion fm = RefineFaceMotion(tex, cur, box, {tx + off.x, ty + off.y}, o);
      if (fm.status != FaceMotionStatus::kOk) {
        ++refused;
        continue;
      }
      EXPECT_NEAR(fm.shift_px.x, tx, 0.05) << off;
      EXPECT_NEAR(fm.shift_px.y, ty, 0.05) << off;
    }
  }
  EXPECT_GT(refused, 0);  // the search is not redundant
  // Flat: nothing to refine either.
  const cv::Mat flat(480, 640, CV_8UC1, cv::Scalar(128));
  EXPECT_EQ(RefineFaceMotion(flat, flat, box, {0, 0}, FaceMotionOptions{}).status,
            FaceMotionStatus::kNoTexture);
}

// RefineFaceMotion reads only RefineFootprint, which lies inside the search's footprint.
TEST(FaceMotion, RefineReadsOnlyItsFootprint) {
  cv::RNG rng(9);
  cv::Mat prev, cur;
  ShiftedTexturePair(rng, &prev, &cur);
  for (const cv::Rect2d& box : {cv::Rect2d(250, 170, 120, 130), cv::Rect2d(10, 300, 90, 100),
                                cv::Rect2d(400, 60, 200, 210)}) {
    for (const cv::Point2d guess : {cv::Point2d(4, -1), cv::Point2d(5, -2.5)}) {
      FaceMotionOptions o;
      const FaceMotion full = RefineFaceMotion(prev, cur, box, guess, o);
      const FaceMatchFootprint fp = RefineFootprint(box, guess, o);
      const FaceMatchFootprint search = MatchFootprint(box, guess, o);
      EXPECT_EQ(fp.prev & search.prev, fp.prev) << box;
      EXPECT_EQ(fp.cur & search.cur, fp.cur) << box;
      const cv::Mat p2 = OnlyInside(prev, fp.prev, rng);
      const cv::Mat c2 = OnlyInside(cur, fp.cur, rng);
      ExpectSameMotion(full, RefineFaceMotion(p2, c2, box, guess, o), box);
    }
  }
}

}  // namespace
}  // namespace stereodist

namespace stereodist {
namespace {

FrameResult SyncedResult(SyncMode mode) {
  FrameResult r;
  r.frame = 12;
  r.t_ns = 400000000;
  r.skew_ms = 8.25;
  r.sync_mode = mode;
  r.sync_skew_ms = 8.1;
  r.time_offset.offset_ms = 0.0;
  r.time_offset.sigma_ms = 0.0;
  r.time_offset.samples = 40;
  FaceMeasurement f;
  f.id = 1;
  f.box = cv::Rect2d(100, 80, 60, 60);
  f.disparity_px = 41.234;
  f.depth_m = 0.874;
  f.sigma_m = 0.006;
  f.xyz_m = {-0.052, 0.021, 0.874};
  f.confidence = 0.93;
  f.raw_disparity_px = 41.634;
  f.sync_correction_px = -0.4;
  f.sync_sigma_px = 0.012;
  f.right_velocity_px_s = -49.4;
  f.compensated = true;
  r.faces.push_back(f);
  return r;
}

// The JSONL contract: sync keys only with sync on, after the existing ones; off is today's line.
TEST(SyncOutput, JsonlKeysComeAfterTheExistingOnes) {
  const std::string today =
      "{\"frame\": 12, \"t_ns\": 400000000, \"skew_ms\": 8.250, \"faces\": [{\"id\": 1, \"box\": "
      "[100, 80, 60, 60], \"disparity_px\": 41.234, \"depth_m\": 0.8740, \"sigma_m\": 0.0060, "
      "\"xyz_m\": [-0.0520, 0.0210, 0.8740], \"confidence\": 0.93";
  const std::string calib = ", \"sigma_calib_m\": 0.0000";
  EXPECT_EQ(FormatJsonl(SyncedResult(SyncMode::kOff)), today + calib + "}]}");
  EXPECT_EQ(FormatJsonl(SyncedResult(SyncMode::kInterpolate)),
            today +
                ", \"raw_disparity_px\": 41.634, \"sync_correction_px\": -0.400, "
                "\"sync_sigma_px\": 0.012, \"right_velocity_px_s\": -49.4, \"compensated\": "
                "true" +
                calib +
                "}], \"sync_skew_ms\": 8.100, \"delayed\": false, \"time_offset_ms\": 0.000, "
                "\"time_offset_sigma_ms\": 0.000, \"time_offset_state\": \"estimating\"}");
  // The text line does not change with sync.
  EXPECT_EQ(FormatText(SyncedResult(SyncMode::kInterpolate)),
            FormatText(SyncedResult(SyncMode::kOff)));
  FrameResult fixed = SyncedResult(SyncMode::kExtrapolate);
  fixed.time_offset.offset_ms = 7.93;
  fixed.time_offset.sigma_ms = 0.24;
  fixed.time_offset.determined = true;
  EXPECT_EQ(FormatTimeOffsetEvent(fixed),
            "{\"event\": \"time_offset\", \"frame\": 12, \"t_ns\": 400000000, \"time_offset_ms\": "
            "7.930, \"time_offset_sigma_ms\": 0.240, \"time_offset_state\": \"estimated\", "
            "\"samples\": 40}");
  fixed.time_offset.fixed = true;
  EXPECT_STREQ(TimeOffsetStateName(fixed.time_offset), "fixed");
}

// The calibration file's optional time_offset_ms: read, written when set, checked.
TEST(SyncCalibrationKey, TimeOffsetIsReadWrittenAndChecked) {
  const std::filesystem::path demo =
      std::filesystem::path(STEREODIST_SOURCE_DIR) / "config/demo/calibration.yaml";
  auto calib = LoadCalibration(demo);
  ASSERT_TRUE(calib) << calib.error().message;
  EXPECT_FALSE(calib->time_offset_ms);
  EXPECT_EQ(CalibrationToYaml(*calib).find("time_offset_ms"), std::string::npos);
  calib->time_offset_ms = 1.25;
  const std::string yaml = CalibrationToYaml(*calib);
  EXPECT_NE(yaml.find("time_offset_ms: 1.25"), std::string::npos) << yaml;
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("stereodist_sync_calib_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(SaveCalibration(dir / "c.yaml", *calib, true));
  auto back = LoadCalibration(dir / "c.yaml");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_TRUE(back->time_offset_ms);
  EXPECT_DOUBLE_EQ(*back->time_offset_ms, 1.25);
  EXPECT_EQ(back->metadata.count("time_offset_ms"), 0u);
  for (const char* bad : {"\"soon\"", "5000"}) {
    std::string text = yaml;
    const size_t at = text.find("time_offset_ms: ");
    text.replace(at, text.find('\n', at) - at, std::string("time_offset_ms: ") + bad);
    {
      std::ofstream out(dir / "bad.yaml");
      out << text;
    }
    auto r = LoadCalibration(dir / "bad.yaml");
    ASSERT_FALSE(r) << bad;
    EXPECT_NE(r.error().message.find("time_offset_ms"), std::string::npos)
        << bad << ": " << r.error().message;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace stereodist
