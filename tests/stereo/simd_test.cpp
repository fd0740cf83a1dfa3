// Every SIMD path of module stereo against the portable code that the other targets (arm64)
// compile, to the bit, on random and adversarial inputs: both run here, the portable one with
// SetUseSimd(false).
#include "stereodist/stereo/simd.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "../../src/stereo/huber_weight.h"  // private to module stereo
#include "stereo_test_util.h"
#include "stereodist/stereo/face_motion.h"
#include "stereodist/stereo/order_statistic.h"
#include "stereodist/stereo/remap.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {
namespace {

using testing::Bits;

// Runs `f` with the SIMD paths and with the portable code; restores the switch.
template <typename F>
auto BothPaths(F f) {
  const bool before = UseSimd();
  SetUseSimd(true);
  auto simd = f();
  SetUseSimd(false);
  auto portable = f();
  SetUseSimd(before);
  return std::pair{simd, portable};
}

#define SKIP_WITHOUT_SIMD()                                          \
  if (!SimdCompiled())                                               \
  GTEST_SKIP() << "no SIMD paths on this target: the portable code " \
                  "is the only one (its results: the other tests)"

TEST(Simd, SwitchDefaultsToWhatIsCompiledAndCannotTurnOnWhatIsNot) {
  EXPECT_EQ(UseSimd(), SimdCompiled());
  SetUseSimd(false);
  EXPECT_FALSE(UseSimd());
  SetUseSimd(true);
  EXPECT_EQ(UseSimd(), SimdCompiled());
}

// Maps with points anywhere in int16 (inside, across every border, at the extremes) and
// fraction words with their unused high bits set, on sources of odd sizes down to 1x1 and
// with a step wider than the row.
TEST(Simd, RemapBilinearSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  cv::RNG rng(27);
  const cv::Mat big(40, 90, CV_8UC1);
  rng.fill(big, cv::RNG::UNIFORM, 0, 256);
  const std::vector<cv::Mat> sources = {big, big(cv::Rect(3, 2, 61, 33)), big(cv::Rect(0, 0, 1, 1)),
                                        big(cv::Rect(5, 5, 2, 1)), big(cv::Rect(7, 1, 1, 3))};
  int compared = 0;
  for (const cv::Mat& src : sources) {
    for (int trial = 0; trial < 4; ++trial) {
      const cv::Size size(4 * trial + 33, 7);  // widths 33, 37, 41, 45: every tail length
      cv::Mat map1(size, CV_16SC2), map2(size, CV_16UC1);
      for (int y = 0; y < size.height; ++y) {
        for (int x = 0; x < size.width; ++x) {
          int16_t px, py;
          switch (rng.uniform(0, 4)) {
            case 0:  // inside, or just past a border
              px = static_cast<int16_t>(rng.uniform(-2, src.cols + 2));
              py = static_cast<int16_t>(rng.uniform(-2, src.rows + 2));
              break;
            case 1:  // the extremes
              px = rng.uniform(0, 2) ? INT16_MAX : INT16_MIN;
              py = rng.uniform(0, 2) ? INT16_MAX : INT16_MIN;
              break;
            case 2:  // the last pixel whose 2x2 neighbourhood is inside, and the first not
              px = static_cast<int16_t>(src.cols - 1 - rng.uniform(0, 2));
              py = static_cast<int16_t>(src.rows - 1 - rng.uniform(0, 2));
              break;
            default:
              px = static_cast<int16_t>(rng.uniform(INT16_MIN, INT16_MAX + 1));
              py = static_cast<int16_t>(rng.uniform(INT16_MIN, INT16_MAX + 1));
          }
          map1.at<cv::Vec2s>(y, x) = cv::Vec2s(px, py);
          map2.at<uint16_t>(y, x) = static_cast<uint16_t>(rng.uniform(0, 65536));
        }
      }
      // Rows of points all inside too, where the four-pixel path runs.
      for (int x = 0; x < size.width; ++x) {
        // y drawn first (x86-64's order of these arguments; a call's is the compiler's).
        const auto y = static_cast<int16_t>(rng.uniform(0, src.rows));
        map1.at<cv::Vec2s>(0, x) = cv::Vec2s(static_cast<int16_t>(rng.uniform(0, src.cols)), y);
      }
      for (const int border : {cv::BORDER_REPLICATE, cv::BORDER_CONSTANT}) {
        const auto [simd, portable] = BothPaths([&] {
          cv::Mat dst;
          RemapBilinear(src, map1, map2, border, &dst);
          return dst;
        });
        ASSERT_EQ(simd.size(), portable.size());
        EXPECT_EQ(cv::countNonZero(simd != portable), 0) << src.size() << " border " << border;
        ++compared;
      }
    }
  }
  EXPECT_EQ(compared, 40);
}

std::vector<double> Adversarial() {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  return {0.0,
          -0.0,
          1.0,
          -1.0,
          kInf,
          -kInf,
          std::numeric_limits<double>::quiet_NaN(),
          5e-324,
          -5e-324,
          2.2250738585072014e-308,
          1e308,
          -1e308,
          1.345,
          0.5,
          3.0};
}

TEST(Simd, HuberWeightSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  std::vector<double> values = Adversarial();
  cv::RNG rng(5);
  for (int i = 0; i < 2000; ++i) values.push_back(rng.uniform(0.0, 10.0));
  int compared = 0;
  for (const double k : Adversarial()) {
    for (const double ar : values) {
      EXPECT_EQ(Bits(HuberWeight(ar, k, true)), Bits(HuberWeight(ar, k, false)))
          << "ar " << ar << " k " << k;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 15 * 2015);
}

// Lengths around the radix path's threshold and the 2-, 4- and 16-element steps; values with
// NaN, both zeros, infinities, denormals and many ties.
TEST(Simd, SelectRankSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  cv::RNG rng(11);
  const std::vector<double> special = Adversarial();
  std::vector<double> scratch;
  int compared = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const size_t n = 1 + static_cast<size_t>(trial % 200);
    std::vector<double> v(n);
    const int kind = trial % 5;
    for (double& x : v) {
      if (kind == 0) {
        x = rng.gaussian(3.0);
      } else if (kind == 1) {
        x = static_cast<double>(rng.uniform(-3, 4));  // ties, both zeros' neighbourhood
      } else if (kind == 2) {
        x = special[static_cast<size_t>(rng.uniform(0, static_cast<int>(special.size())))];
      } else if (kind == 3) {
        x = rng.uniform(0, 8) == 0 ? -0.0 : rng.uniform(0.0, 1e-300);
      } else {
        x = rng.uniform(0, 50) == 0 ? std::numeric_limits<double>::quiet_NaN() : rng.gaussian(1);
      }
    }
    for (const size_t k : {size_t{0}, n / 2, n - 1, static_cast<size_t>(trial) % n}) {
      const auto [simd, portable] = BothPaths([&] { return SelectRank(v.data(), n, k, &scratch); });
      EXPECT_EQ(Bits(simd), Bits(portable)) << "n " << n << " k " << k << " kind " << kind;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 1600);
}

void ExpectSame(const FaceDisparity& a, const FaceDisparity& b) {
  EXPECT_EQ(a.status, b.status);
  for (const auto field :
       {&FaceDisparity::disparity_px, &FaceDisparity::sigma_px, &FaceDisparity::noise_sigma_px,
        &FaceDisparity::slope_x, &FaceDisparity::slope_y, &FaceDisparity::spread_px,
        &FaceDisparity::zncc, &FaceDisparity::coarse_zncc, &FaceDisparity::valid_fraction,
        &FaceDisparity::confidence}) {
    EXPECT_EQ(Bits(a.*field), Bits(b.*field));
  }
  EXPECT_EQ(Bits(a.center_px.x), Bits(b.center_px.x));
  EXPECT_EQ(Bits(a.center_px.y), Bits(b.center_px.y));
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(a.level, b.level);
  EXPECT_EQ(a.iterations, b.iterations);
}

// Faces at several sizes (both surface bases, both refinement sizes, every level), slanted,
// with noise and a gain difference; one at the image's edge and one on a flat region.
TEST(Simd, MeasureFaceDisparitySameBothPaths) {
  SKIP_WITHOUT_SIMD();
  const cv::Size size(640, 480);
  // The right view: the left one at x + d(x, y), d slanted in x and y, with a gain, an offset
  // and noise of its own.
  cv::Mat l, r;
  testing::MakeTexture(size, 3).convertTo(l, CV_8U);
  const cv::Mat m =
      (cv::Mat_<double>(2, 3) << 1.02, -0.01, 31.3 - 0.02 * 320 + 0.01 * 240, 0, 1, 0);
  cv::Mat shifted(size, CV_32F), noise(size, CV_32F);
  cv::warpAffine(l, shifted, m, size, cv::INTER_CUBIC | cv::WARP_INVERSE_MAP, cv::BORDER_REFLECT);
  shifted.convertTo(shifted, CV_32F);
  cv::RNG(7).fill(noise, cv::RNG::NORMAL, 0.0, 2.0);
  cv::Mat(shifted * 1.1 - 5.0 + noise).convertTo(r, CV_8U);
  int ok = 0, compared = 0;
  for (const cv::Rect2d box : {cv::Rect2d(270, 190, 100, 100), cv::Rect2d(300, 200, 47, 53),
                               cv::Rect2d(200, 120, 230, 240), cv::Rect2d(560, 20, 120, 100),
                               cv::Rect2d(350, 180, 70, 90)}) {
    const RectifiedPair pair(l, r);
    for (const bool smooth_only : {false, true}) {
      RoiDisparityOptions o;
      if (smooth_only) o.refine_iterations = 0;
      const auto [simd, portable] =
          BothPaths([&] { return MeasureFaceDisparity(pair, box, 14.0, 95.0, o); });
      ExpectSame(simd, portable);
      ok += simd.status == DisparityStatus::kOk;
      ++compared;
    }
  }
  const cv::Mat flat(size, CV_8UC1, cv::Scalar(128));
  const RectifiedPair flat_pair(flat, flat);
  const auto [simd, portable] = BothPaths([&] {
    return MeasureFaceDisparity(flat_pair, cv::Rect2d(270, 190, 100, 100), 14.0, 95.0, {});
  });
  ExpectSame(simd, portable);
  EXPECT_EQ(compared, 10);
  EXPECT_GE(ok, 6);  // most faces measured: the refinement's paths ran, not only the rejections
}

// The surface fit on its own, with outliers, both bases, down to fewer samples than unknowns.
TEST(Simd, RobustSurfaceFitSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  cv::RNG rng(8);
  for (const int nb : {3, 6}) {
    for (const int n : {1, 2, 57, 400}) {
      std::vector<DenseSample> samples(static_cast<size_t>(n));
      for (DenseSample& s : samples) {
        s.xn = rng.uniform(-1.0, 1.0);
        s.yn = rng.uniform(-1.0, 1.0);
        s.d = 20 + 0.5 * s.xn - 0.2 * s.yn * s.yn + rng.gaussian(0.1) +
              (rng.uniform(0, 10) == 0 ? rng.uniform(-5.0, 5.0) : 0.0);
      }
      const auto [simd, portable] = BothPaths([&] {
        double scale = 0;
        std::vector<char> inlier;
        std::vector<double> c = RobustSurfaceFit(samples, nb, &scale, &inlier);
        c.push_back(scale);
        for (const char in : inlier) c.push_back(in);
        return c;
      });
      ASSERT_EQ(simd.size(), portable.size());
      for (size_t i = 0; i < simd.size(); ++i) {
        EXPECT_EQ(Bits(simd[i]), Bits(portable[i])) << "nb " << nb << " n " << n << " i " << i;
      }
    }
  }
}

void ExpectSame(const FaceMotion& a, const FaceMotion& b) {
  EXPECT_EQ(a.status, b.status);
  for (const double FaceMotion::*field : {&FaceMotion::scale, &FaceMotion::shift_sigma_px,
                                          &FaceMotion::scale_sigma, &FaceMotion::zncc}) {
    EXPECT_EQ(Bits(a.*field), Bits(b.*field));
  }
  EXPECT_EQ(Bits(a.shift_px.x), Bits(b.shift_px.x));
  EXPECT_EQ(Bits(a.shift_px.y), Bits(b.shift_px.y));
  EXPECT_EQ(Bits(a.center_px.x), Bits(b.center_px.x));
  EXPECT_EQ(a.level, b.level);
  EXPECT_EQ(a.iterations, b.iterations);
}

// Shifted and scaled textures, with the search and refined from a guess; faces of several
// sizes, one half outside the image.
TEST(Simd, FaceMotionSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  const cv::Mat tex32 = testing::MakeTexture(cv::Size(640, 480), 21, 2.0);
  cv::Mat prev;
  tex32.convertTo(prev, CV_8U);
  int ok = 0, compared = 0;
  for (const auto& [tx, ty, s] : {std::tuple{3.37, -1.21, 1.0}, std::tuple{-9.6, 2.45, 1.03}}) {
    const cv::Point2d c(320, 240);
    const cv::Mat m =
        (cv::Mat_<double>(2, 3) << 1 / s, 0, c.x - (c.x + tx) / s, 0, 1 / s, c.y - (c.y + ty) / s);
    cv::Mat cur;
    cv::warpAffine(prev, cur, m, prev.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP,
                   cv::BORDER_REPLICATE);
    for (const cv::Rect2d box : {cv::Rect2d(250, 170, 120, 130), cv::Rect2d(300, 220, 45, 50),
                                 cv::Rect2d(150, 60, 300, 320), cv::Rect2d(590, 200, 100, 110)}) {
      const auto [searched, searched_portable] = BothPaths([&] {
        return MatchFaceBetweenFrames(prev, cur, box, {0, 0}, FaceMotionOptions{});
      });
      ExpectSame(searched, searched_portable);
      const cv::Point2d guess(tx + 0.4, ty - 0.3);  // a lambda cannot capture tx in clang 14
      const auto [refined, refined_portable] =
          BothPaths([&] { return RefineFaceMotion(prev, cur, box, guess, FaceMotionOptions{}); });
      ExpectSame(refined, refined_portable);
      ok += searched.status == FaceMotionStatus::kOk;
      compared += 2;
    }
  }
  EXPECT_EQ(compared, 16);
  EXPECT_GE(ok, 4);
}

// The smoothing (SmoothFma beside OpenCV's filter) and the gradients at other smoothings and
// patch sizes than the default: their kernels of 5 (OpenCV's other filter: not SmoothFma's) to
// 41 taps, patches narrower than eight pixels.
TEST(Simd, FaceMotionSmoothingsSameBothPaths) {
  SKIP_WITHOUT_SIMD();
  const cv::Mat tex32 = testing::MakeTexture(cv::Size(640, 480), 5, 2.0);
  cv::Mat prev, cur;
  tex32.convertTo(prev, CV_8U);
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1.01, 0, -4.2, 0, 1.01, 0.8);
  cv::warpAffine(prev, cur, m, prev.size(), cv::INTER_CUBIC, cv::BORDER_REPLICATE);
  int ok = 0;
  for (const double sigma : {0.5, 1.0, 1.5, 2.2, 5.0}) {
    for (const int width : {16, 40, 90}) {
      FaceMotionOptions o;
      o.presmooth_sigma_px = sigma;
      o.max_inner_width_px = width;
      const cv::Rect2d box(240, 160, 150, 165);
      FaceMotionWorkspace ws;  // one per path: the kernels are tried once per workspace
      const auto [simd, portable] = BothPaths([&] {
        return RefineFaceMotion(prev, cur, box, {-4.0, 1.0}, o, &ws);
      });
      ExpectSame(simd, portable);
      ok += simd.status == FaceMotionStatus::kOk;
    }
  }
  EXPECT_GE(ok, 10);
}

}  // namespace
}  // namespace stereodist
