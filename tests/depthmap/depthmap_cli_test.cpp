// `stereodist depthmap` as a user runs it: the built binary on image pairs, on a recorded
// session, on stereodist-synth's planes scene and on the real Middlebury Aloe pair.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "depthmap/planes_scene.h"
#include "stereodist/base/files.h"
#include "stereodist/depthmap/outputs.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/pfm.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::CountLines;
using testing::RunStereodist;
using testing::TempDir;

std::vector<uint8_t> PngBytes(const cv::Mat& img) {
  std::vector<uchar> b;
  cv::imencode(".png", img, b);
  return {b.begin(), b.end()};
}

// Median relative depth error over valid pixels and the valid share of `mask` pixels.
struct Score {
  double median_rel_error = 1.0;
  double valid_fraction = 0.0;
  int measured = 0;
};

Score ScoreAgainstTruth(const cv::Mat& depth, const cv::Mat& truth, const cv::Mat& mask) {
  std::vector<double> errs;
  int considered = 0;
  for (int y = 0; y < truth.rows; ++y) {
    for (int x = 0; x < truth.cols; ++x) {
      if (!mask.at<uint8_t>(y, x)) continue;
      ++considered;
      const float z = depth.at<float>(y, x), t = truth.at<float>(y, x);
      if (std::isfinite(z)) errs.push_back(std::abs(z - t) / t);
    }
  }
  Score s;
  s.measured = static_cast<int>(errs.size());
  if (errs.empty() || considered == 0) return s;
  std::nth_element(errs.begin(), errs.begin() + errs.size() / 2, errs.end());
  s.median_rel_error = errs[errs.size() / 2];
  s.valid_fraction = static_cast<double>(errs.size()) / considered;
  return s;
}

// Pixels with a surface whose match lies inside the right image (the rest no stereo
// method can measure): finite truth and x - d_true >= 0.
cv::Mat MeasurableMask(const cv::Mat& truth, double fb, double doffs) {
  cv::Mat m = cv::Mat::zeros(truth.size(), CV_8U);
  for (int y = 0; y < truth.rows; ++y) {
    for (int x = 0; x < truth.cols; ++x) {
      const float t = truth.at<float>(y, x);
      if (std::isfinite(t) && t > 0 && x - (fb / t + doffs) >= 0) m.at<uint8_t>(y, x) = 1;
    }
  }
  return m;
}

// Reads PREFIX_disparity.pfm and PREFIX.ply back and checks them against each other: the
// cloud has one point per finite disparity, in raster order, at Z = f B / (d - doffs) and
// X = (x - cx) Z / f, Y = (y - cy) Z / f. Returns the disparity map.
cv::Mat CheckPfmAndPly(const std::string& prefix, const StereoCalibration& calib) {
  DepthMapOutputPaths paths = OutputPathsFor(prefix);
  Result<cv::Mat> disp = ReadPfm(paths.disparity_pfm);
  EXPECT_TRUE(disp) << (disp ? "" : disp.error().message);
  if (!disp) return cv::Mat();
  EXPECT_EQ(disp->size(), calib.image_size);
  Result<PointCloud> cloud = ReadPly(paths.ply);
  EXPECT_TRUE(cloud) << (cloud ? "" : cloud.error().message);
  if (!cloud) return *disp;
  const double f = calib.FocalPx(), b = calib.BaselineM();
  const double cx = calib.P1.at<double>(0, 2), cy = calib.P1.at<double>(1, 2);
  const double doffs = cx - calib.P2.at<double>(0, 2);
  size_t k = 0, mismatches = 0;
  for (int y = 0; y < disp->rows; ++y) {
    for (int x = 0; x < disp->cols; ++x) {
      const float d = disp->at<float>(y, x);
      if (!std::isfinite(d)) continue;
      if (k >= cloud->xyz_m.size()) {
        ++mismatches;
        continue;
      }
      const cv::Point3f p = cloud->xyz_m[k++];
      const double z = f * b / (d - doffs);
      if (std::abs(p.z - z) > 1e-4 * z || std::abs(p.x - (x - cx) * z / f) > 1e-4 * z ||
          std::abs(p.y - (y - cy) * z / f) > 1e-4 * z) {
        ++mismatches;
      }
    }
  }
  EXPECT_EQ(k, cloud->xyz_m.size()) << "one point per valid disparity";
  // The header says the geometry the points are in, so a user can map them back to pixels.
  double hf = 0, hcx = 0, hcy = 0, hb = 0, hdoffs = 1e9;
  int hw = 0, hh = 0;
  for (const std::string& c : cloud->comments) {
    std::sscanf(c.c_str(),
                "stereodist geometry: rectified left image %dx%d, focal_px %lf, cx_px %lf, "
                "cy_px %lf, baseline_m %lf, doffs_px %lf",
                &hw, &hh, &hf, &hcx, &hcy, &hb, &hdoffs);
  }
  EXPECT_EQ(cv::Size(hw, hh), calib.image_size);
  EXPECT_NEAR(hf, f, 1e-9 * f);
  EXPECT_NEAR(hcx, cx, 1e-9);
  EXPECT_NEAR(hcy, cy, 1e-9);
  EXPECT_NEAR(hb, b, 1e-12);
  EXPECT_NEAR(hdoffs, doffs, 1e-9);
  EXPECT_TRUE(std::any_of(cloud->comments.begin(), cloud->comments.end(), [](const auto& c) {
    return c.rfind("stereodist geometry: R1 ", 0) == 0 && c.find("(none)") == std::string::npos;
  }));
  EXPECT_EQ(mismatches, 0u);
  EXPECT_EQ(cloud->rgb.size(), cloud->xyz_m.size());
  // The 16-bit depth PNG agrees with the PFM where both are valid.
  cv::Mat mm = cv::imread(paths.depth_png.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(mm.type(), CV_16UC1);
  if (mm.type() == CV_16UC1) {
    int checked = 0, bad = 0;
    for (int y = 0; y < mm.rows; y += 7) {
      for (int x = 0; x < mm.cols; x += 7) {
        const float d = disp->at<float>(y, x);
        if (!std::isfinite(d)) {
          bad += mm.at<uint16_t>(y, x) != 0;
          continue;
        }
        ++checked;
        bad += std::abs(mm.at<uint16_t>(y, x) - 1000.0 * f * b / (d - doffs)) > 0.51;
      }
    }
    EXPECT_GT(checked, 0);
    EXPECT_EQ(bad, 0);
  }
  EXPECT_FALSE(cv::imread(paths.color_png.string()).empty());
  return *disp;
}

class DepthmapCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(testing::StereodistBinary())) {
      GTEST_SKIP() << "the stereodist binary is not built at " << testing::StereodistBinary();
    }
    dir_ = TempDir(std::string("depthmap_cli_") +
                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override {
    std::error_code ec;
    if (!dir_.empty()) fs::remove_all(dir_, ec);
  }
  // The planes scene as PNG files and an identity calibration file.
  void WritePlanesPair() {
    scene_ = depthmap_test::DefaultPlanesScene();
    calib_ = depthmap_test::IdentityCalibration(scene_.size, scene_.focal_px, scene_.baseline_m);
    ASSERT_TRUE(SaveCalibration(dir_ / "calib.yaml", calib_, false));
    ASSERT_TRUE(cv::imwrite((dir_ / "left.png").string(), depthmap_test::RenderView(scene_, 0)));
    ASSERT_TRUE(cv::imwrite((dir_ / "right.png").string(), depthmap_test::RenderView(scene_, 1)));
  }
  std::vector<std::string> PairArgs(const std::string& prefix) const {
    return {"depthmap",
            "--calib",
            (dir_ / "calib.yaml").string(),
            "--left",
            (dir_ / "left.png").string(),
            "--right",
            (dir_ / "right.png").string(),
            "--out",
            (dir_ / prefix).string(),
            "--min-depth-m",
            "0.6",
            "--max-depth-m",
            "4"};
  }

  fs::path dir_;
  depthmap_test::PlanesScene scene_;
  StereoCalibration calib_;
};

TEST_F(DepthmapCli, PlanesPairGivesAccurateDepthAndConsistentFiles) {
  WritePlanesPair();
  std::vector<std::string> args = PairArgs("out/scene");
  args.push_back("--ply");
  auto r = RunStereodist(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("valid pixels:"), std::string::npos) << r.out;
  std::printf("%s", r.out.c_str());
  cv::Mat disp = CheckPfmAndPly((dir_ / "out/scene").string(), calib_);
  ASSERT_FALSE(disp.empty());
  cv::Mat depth = DisparityToDepth(disp, scene_.focal_px, scene_.baseline_m, 0.0);
  cv::Mat truth = depthmap_test::TrueDepth(scene_);
  Score s = ScoreAgainstTruth(depth, truth,
                              MeasurableMask(truth, scene_.focal_px * scene_.baseline_m, 0.0));
  std::printf("own planes scene: median depth error %.3f%%, %.1f%% of measurable pixels valid\n",
              100 * s.median_rel_error, 100 * s.valid_fraction);
  EXPECT_LT(s.median_rel_error, 0.01);
  EXPECT_GE(s.valid_fraction, 0.90);
}

TEST_F(DepthmapCli, RefusesToOverwriteWithoutForce) {
  WritePlanesPair();
  ASSERT_EQ(RunStereodist(PairArgs("scene")).exit_code, 0);
  const auto before = fs::last_write_time(dir_ / "scene_depth.png");
  auto again = RunStereodist(PairArgs("scene"));
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_EQ(CountLines(again.err), 1) << again.err;
  EXPECT_NE(again.err.find("scene_disparity.pfm"), std::string::npos) << again.err;
  EXPECT_EQ(fs::last_write_time(dir_ / "scene_depth.png"), before);
  // --ply alone adds a new file but the others exist: still refused.
  std::vector<std::string> ply = PairArgs("scene");
  ply.push_back("--ply");
  EXPECT_EQ(RunStereodist(ply).exit_code, 2);
  EXPECT_FALSE(fs::exists(dir_ / "scene.ply"));
  ply.push_back("--force");
  EXPECT_EQ(RunStereodist(ply).exit_code, 0);
  EXPECT_TRUE(fs::exists(dir_ / "scene.ply"));
  // No temporary files are left behind.
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
}

TEST_F(DepthmapCli, BadInputIsOneLineAndExitTwo) {
  WritePlanesPair();
  // A calibration for another image size.
  StereoCalibration other = depthmap_test::IdentityCalibration({640, 480}, 300, 0.1);
  ASSERT_TRUE(SaveCalibration(dir_ / "other.yaml", other, false));
  ASSERT_TRUE(WriteFileAtomic(dir_ / "broken.yaml", "%YAML:1.0\nM1: 3\n", false));
  ASSERT_TRUE(WriteFileAtomic(dir_ / "notimage.png", "not an image", false));
  const std::string calib = (dir_ / "calib.yaml").string();
  const std::string left = (dir_ / "left.png").string(), right = (dir_ / "right.png").string();
  const std::string out = (dir_ / "bad").string();
  struct Case {
    std::vector<std::string> args;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {{"depthmap", "--calib", calib, "--left", left, "--right", right}, "--out"},
      {{"depthmap", "--calib", calib, "--left", left, "--out", out}, "--right"},
      {{"depthmap", "--calib", calib, "--out", out}, "--left"},
      {{"depthmap", "--left", left, "--right", right, "--out", out}, "--calib"},
      {{"depthmap", "--calib", calib, "--left", (dir_ / "nope.png").string(), "--right", right,
        "--out", out},
       "nope.png"},
      {{"depthmap", "--calib", calib, "--left", (dir_ / "notimage.png").string(), "--right", right,
        "--out", out},
       "notimage.png"},
      {{"depthmap", "--calib", (dir_ / "other.yaml").string(), "--left", left, "--right", right,
        "--out", out},
       "640x480"},
      {{"depthmap", "--calib", (dir_ / "broken.yaml").string(), "--left", left, "--right", right,
        "--out", out},
       "broken.yaml"},
      {{"depthmap", "--calib", calib, "--left", left, "--right", right, "--out", out,
        "--num-disparities", "40"},
       "--num-disparities"},
      {{"depthmap", "--calib", calib, "--left", left, "--right", right, "--out", out,
        "--block-size", "4"},
       "--block-size"},
      {{"depthmap", "--calib", calib, "--left", left, "--right", right, "--out", out,
        "--min-depth-m", "-1"},
       "--min-depth-m"},
      {{"depthmap", "--calib", calib, "--left", left, "--right", right, "--out", out, "--wls",
        "maybe"},
       "--wls"},
      {{"depthmap", "--calib", calib, "--left", left, "--right", right, "--out", out, "--frame",
        "3"},
       "--frame"},
      {{"depthmap", "--replay", (dir_ / "nosession").string(), "--out", out}, "nosession"},
  };
  for (const Case& c : cases) {
    auto r = RunStereodist(c.args);
    std::string joined;
    for (const auto& a : c.args) joined += a + " ";
    EXPECT_EQ(r.exit_code, 2) << joined << "\n" << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << joined << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << joined << "\n" << r.err;
    EXPECT_FALSE(fs::exists(out + "_disparity.pfm")) << joined;
  }
}

TEST_F(DepthmapCli, ReplaySessionFrame) {
  WritePlanesPair();
  Manifest m;
  m.calibration = "calibration.yaml";  // relative to the session
  m.timestamp_source = "synthetic";
  for (auto& cam : m.cameras) {
    cam.name = "synthetic";
    cam.pixel_format = "GREY";
    cam.width = scene_.size.width;
    cam.height = scene_.size.height;
  }
  const fs::path session = dir_ / "session";
  auto writer = SessionWriter::Create(session, m, false);
  ASSERT_TRUE(writer) << writer.error().message;
  cv::Mat left = depthmap_test::RenderView(scene_, 0), right = depthmap_test::RenderView(scene_, 1);
  cv::Mat blank(left.size(), CV_8UC1, cv::Scalar(128));
  IndexCamera meta;
  ASSERT_TRUE((*writer)->Append(0, meta, PngBytes(blank), "png", meta, PngBytes(blank), "png"));
  ASSERT_TRUE((*writer)->Append(5, meta, PngBytes(left), "png", meta, PngBytes(right), "png"));
  writer->reset();
  ASSERT_TRUE(SaveCalibration(session / "calibration.yaml", calib_, false));

  const std::string out = (dir_ / "replay").string();
  auto r = RunStereodist({"depthmap", "--replay", session.string(), "--frame", "5", "--out", out,
                          "--min-depth-m", "0.6", "--max-depth-m", "4", "--ply"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("pair 5"), std::string::npos) << r.out;
  cv::Mat disp = CheckPfmAndPly(out, calib_);
  ASSERT_FALSE(disp.empty());
  cv::Mat truth = depthmap_test::TrueDepth(scene_);
  Score s = ScoreAgainstTruth(DisparityToDepth(disp, scene_.focal_px, scene_.baseline_m, 0.0),
                              truth, MeasurableMask(truth, scene_.focal_px * scene_.baseline_m, 0));
  EXPECT_LT(s.median_rel_error, 0.01);
  EXPECT_GE(s.valid_fraction, 0.90);

  auto missing = RunStereodist(
      {"depthmap", "--replay", session.string(), "--frame", "3", "--out", (dir_ / "x").string()});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("no pair id 3"), std::string::npos) << missing.err;
}

// Acceptance: stereodist-synth's rendered planes scene (lens distortion, a small rotation
// between the cameras, noise, gain and offset differences, JPEG), read through the session,
// against its depth_truth.pfm. `rig_flags` go to stereodist-synth; with `use_manifest` the
// calibration comes from the session's manifest instead of --calib.
void RunSynthPlanes(const fs::path& dir, const std::string& rig_flags, bool use_manifest) {
  const std::string synth = testing::SynthBinary();
  if (!fs::exists(synth)) GTEST_SKIP() << "stereodist-synth is not built at " << synth;
  const fs::path session = dir / "planes";
  const auto rendered =
      testing::RunCommand(testing::ShellQuote(synth) + " planes --out " +
                          testing::ShellQuote(session.string()) + " " + rig_flags + " 2>&1");
  const std::string& log = rendered.out;
  if (rendered.exit_code != 0 && log.find("not implemented") != std::string::npos) {
    GTEST_SKIP() << "stereodist-synth planes is not implemented yet: " << log;
  }
  ASSERT_EQ(rendered.exit_code, 0) << log;
  const fs::path calib_path = session / "calibration.yaml";
  Result<StereoCalibration> calib = LoadCalibration(calib_path);
  ASSERT_TRUE(calib) << calib.error().message;
  Result<cv::Mat> truth = ReadPfm(session / "depth_truth.pfm");
  ASSERT_TRUE(truth) << truth.error().message;
  ASSERT_EQ(truth->size(), calib->image_size);
  double zmin = 1e9;
  for (auto it = truth->begin<float>(); it != truth->end<float>(); ++it) {
    if (std::isfinite(*it) && *it > 0) zmin = std::min<double>(zmin, *it);
  }
  ASSERT_LT(zmin, 1e9) << "the truth has no finite depth";
  // The default search range (down to 0.4 m) unless the scene comes nearer.
  char min_depth[32];
  std::snprintf(min_depth, sizeof min_depth, "%.3f", std::min(0.4, 0.85 * zmin));

  const std::string out = (dir / "planes_out").string();
  std::vector<std::string> args = {"depthmap", "--replay",      session.string(), "--out",
                                   out,        "--min-depth-m", min_depth,        "--ply"};
  if (!use_manifest) args.insert(args.end(), {"--calib", calib_path.string()});
  const auto t0 = std::chrono::steady_clock::now();
  auto r = RunStereodist(args);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  cv::Mat disp = CheckPfmAndPly(out, *calib);
  ASSERT_FALSE(disp.empty());
  const double f = calib->FocalPx(), b = calib->BaselineM();
  const double doffs = calib->P1.at<double>(0, 2) - calib->P2.at<double>(0, 2);
  Score s = ScoreAgainstTruth(DisparityToDepth(disp, f, b, doffs), *truth,
                              MeasurableMask(*truth, f * b, doffs));
  std::printf(
      "%ssynth planes [%s]: median depth error %.3f%% over %d valid pixels, %.1f%% of "
      "textured measurable pixels valid, %.0f ms for the command\n",
      r.out.c_str(), rig_flags.c_str(), 100 * s.median_rel_error, s.measured,
      100 * s.valid_fraction, ms);
  EXPECT_LT(s.median_rel_error, 0.01);  // the issue: under 1% on valid pixels
  EXPECT_GE(s.valid_fraction, 0.90);    // the issue: at least 90% of textured pixels valid
}

TEST_F(DepthmapCli, SynthPlanesSceneAcceptance) { RunSynthPlanes(dir_, "--seed 7", false); }

// A baseline that puts the wall at 14.7 px, where SGBM's pixel locking is worst (1.2% depth
// error before sub-pixel refinement); the calibration comes from the session's manifest.
TEST_F(DepthmapCli, SynthPlanesSceneOtherRig) {
  RunSynthPlanes(dir_, "--seed 3 --baseline-mm 61.3", true);
}

// The real Middlebury Aloe pair (already rectified: identity calibration with the real image
// size, focal length and baseline chosen freely). No ground truth ships with it, so the test
// asserts density and keeps the colour image in the build folder for a person to look at.
TEST_F(DepthmapCli, MiddleburyAloeIsDense) {
  const fs::path data = fs::path(STEREODIST_TEST_DATA_DIR) / "opencv-stereo-calib";
  cv::Mat left = cv::imread((data / "aloeL.jpg").string());
  ASSERT_FALSE(left.empty()) << "missing " << (data / "aloeL.jpg");
  StereoCalibration calib = depthmap_test::IdentityCalibration(left.size(), 1000.0, 0.1);
  ASSERT_TRUE(SaveCalibration(dir_ / "aloe.yaml", calib, false));
  const fs::path keep = fs::path(STEREODIST_BINARY_DIR) / "tests" / "depthmap";
  fs::create_directories(keep);
  const std::string prefix = (keep / "aloe").string();
  // f B = 100 px m; 0.33 m searches up to about 300 px, beyond Aloe's largest disparity.
  auto r = RunStereodist({"depthmap", "--calib", (dir_ / "aloe.yaml").string(), "--left",
                          (data / "aloeL.jpg").string(), "--right", (data / "aloeR.jpg").string(),
                          "--out", prefix, "--min-depth-m", "0.33", "--force"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::printf("%sAloe colour depth image: %s_color.png\n", r.out.c_str(), prefix.c_str());
  Result<cv::Mat> disp = ReadPfm(prefix + "_disparity.pfm");
  ASSERT_TRUE(disp) << disp.error().message;
  ASSERT_EQ(disp->size(), left.size());
  const int valid = cv::countNonZero(*disp < std::numeric_limits<float>::infinity());
  const double fraction = static_cast<double>(valid) / disp->total();
  std::printf("Aloe: %.1f%% of pixels valid\n", 100 * fraction);
  EXPECT_GE(fraction, 0.75);  // dense: occlusions at the leaf edges and the left border remain
  cv::Mat color = cv::imread(prefix + "_color.png");
  EXPECT_EQ(color.rows, left.rows);
  EXPECT_GT(color.cols, left.cols);  // with the scale bar
}

}  // namespace
}  // namespace stereodist
