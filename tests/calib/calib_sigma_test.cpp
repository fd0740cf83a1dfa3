// The calibration's own error in sigma, end to end on rendered rigs: each rig (seed) is
// calibrated by `stereodist calibrate` from a dozen rendered board views, its estimated
// uncertainty is compared with the calibration's actual error against the rig's truth, and the
// face sequence of the same rig, run with that calibration, must keep the pipeline's accuracy
// with 90-99 % of its errors within the reported 2 sigma (pooled over the rigs). The sessions
// are rendered by ctest fixtures (tests/calib/CMakeLists.txt, calib_sigma_*).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "stereodist/calib/uncertainty.h"
#include "stereodist/io/calibration.h"
#include "synth_eval.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kRigs = fs::path(STEREODIST_BINARY_DIR) / "tests" / "calib" / "synth";
const std::vector<int> kSeeds = {41, 42, 43, 44, 45, 46, 47, 48};

// Actual error over predicted sigma (0 when both are 0).
double Z(double error, double sigma) { return sigma > 0 ? error / sigma : (error == 0 ? 0 : 1e9); }

TEST(CalibSigma, PredictedCalibrationErrorsAndFaceCoverageOnRenderedRigs) {
  std::vector<double> z_all;  // every calibration quantity's actual error / predicted sigma
  std::vector<testing::FaceError> errors;
  testing::EvalResult pooled;
  int rigs = 0;
  std::printf(
      "rig  views  f err/sigma (px)   B err/sigma (um)   scale err/sigma (%%)   offset "
      "err/sigma (px)   faces: median p95 2-sigma\n");
  for (int seed : kSeeds) {
    const fs::path rig = kRigs / ("sigma_rig" + std::to_string(seed));
    REQUIRE_SESSION(rig / "board");
    REQUIRE_SESSION(rig / "faces");
    const fs::path out = testing::TempDir("calib_sigma_" + std::to_string(seed)) / "estimated.yaml";
    auto r =
        testing::RunCommand(testing::StereodistBinary() + " calibrate " + (rig / "board").string() +
                            " --format json --force --out " + out.string());
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto est = LoadCalibration(out);
    auto truth = LoadCalibration(rig / "faces" / "calibration.yaml");
    auto board_truth = LoadCalibration(rig / "board" / "calibration.yaml");
    ASSERT_TRUE(est && truth && board_truth);
    ASSERT_LT(cv::norm(truth->T, board_truth->T, cv::NORM_INF), 1e-12) << "different rigs";
    // The rendered rig's own calibration says it is exact.
    EXPECT_EQ(truth->uncertainty.source, CalibrationUncertainty::Source::kExact);
    const CalibrationUncertainty& u = est->uncertainty;
    ASSERT_EQ(u.source, CalibrationUncertainty::Source::kEstimated) << u.method;
    const CalibrationDifference d = CompareCalibrations(*truth, *est);
    const double zs[] = {Z(d.focal_px, u.focal_px), Z(d.baseline_m, u.baseline_m),
                         Z(d.depth_scale, u.depth_scale),
                         Z(d.disparity_offset_px, u.disparity_offset_px)};
    z_all.insert(z_all.end(), std::begin(zs), std::end(zs));

    const testing::EvalResult ev =
        testing::EvaluateSession(rig / "faces", testing::RunDefaults(), false, nullptr, out);
    ASSERT_GT(ev.faces_found, 0) << rig;
    std::printf(
        "%3d  %s  %+6.2f/%5.2f %+5.1f   %+6.1f/%5.1f %+5.1f   %+6.3f/%5.3f %+5.1f   %+6.3f/%5.3f "
        "%+5.1f   %.3f%% %.3f%% %.1f%%\n",
        seed, u.method.c_str(), d.focal_px, u.focal_px, zs[0], d.baseline_m * 1e6,
        u.baseline_m * 1e6, zs[1], 100 * d.depth_scale, 100 * u.depth_scale, zs[2],
        d.disparity_offset_px, u.disparity_offset_px, zs[3], 100 * ev.RelErrorQuantile(0.5),
        100 * ev.RelErrorQuantile(0.95), 100 * ev.WithinTwoSigma());
    pooled.errors.insert(pooled.errors.end(), ev.errors.begin(), ev.errors.end());
    pooled.faces_expected += ev.faces_expected;
    pooled.faces_found += ev.faces_found;
    pooled.frames += ev.frames;
    ++rigs;
  }
  int within2 = 0;
  double ss = 0;
  for (double z : z_all) {
    within2 += std::abs(z) <= 2;
    ss += z * z;
  }
  std::printf("calibration errors: %d of %zu within 2 predicted sigma, RMS of error/sigma %.2f\n",
              within2, z_all.size(), std::sqrt(ss / z_all.size()));
  pooled.Print("faces with the estimated calibrations, pooled");
  ASSERT_GE(rigs, 6);
  // The pipeline's tolerances hold with an estimated calibration ...
  EXPECT_LE(pooled.RelErrorQuantile(0.5), 0.003);
  EXPECT_LE(pooled.RelErrorQuantile(0.95), 0.01);
  EXPECT_GE(pooled.FoundFraction(), 0.97);
  // ... and sigma is honest about it.
  EXPECT_GE(pooled.WithinTwoSigma(), 0.90);
  EXPECT_LE(pooled.WithinTwoSigma(), 0.99);
}

}  // namespace
}  // namespace stereodist
