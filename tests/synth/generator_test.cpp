#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "stereodist/base/files.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/pfm.h"
#include "stereodist/io/session.h"
#include "stereodist/synth/generate.h"
#include "test_util.h"

namespace stereodist::synth {
namespace {

namespace fs = std::filesystem;
using stereodist::testing::TempDir;

FacesOptions SmallFaces(const fs::path& dir, int frames) {
  FacesOptions o;
  o.common.out_dir = dir;
  o.frames = frames;
  return o;
}

bool SameFiles(const fs::path& a, const fs::path& b, std::string* why) {
  std::vector<std::string> na, nb;
  for (const auto& e : fs::directory_iterator(a)) na.push_back(e.path().filename().string());
  for (const auto& e : fs::directory_iterator(b)) nb.push_back(e.path().filename().string());
  std::sort(na.begin(), na.end());
  std::sort(nb.begin(), nb.end());
  if (na != nb) {
    *why = "different file lists";
    return false;
  }
  for (const auto& n : na) {
    if (*ReadFile(a / n) != *ReadFile(b / n)) {
      *why = n + " differs";
      return false;
    }
  }
  return true;
}

TEST(SynthFaces, OptionsDefaultsAreValid) {
  FacesOptions o;
  std::string err;
  EXPECT_FALSE(o.IsValid(&err));  // no output directory
  EXPECT_NE(err.find("--out"), std::string::npos);
  o.common.out_dir = "/tmp/x";
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.faces = 3;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("--faces"), std::string::npos);
  ChessboardOptions b;
  b.common.out_dir = "/tmp/x";
  EXPECT_TRUE(b.IsValid(&err)) << err;
  PlanesOptions p;
  p.common.out_dir = "/tmp/x";
  EXPECT_TRUE(p.IsValid(&err)) << err;
}

// The session is readable, carries the exact calibration, and its ground truth matches the
// configured trajectory in the rectified left frame.
TEST(SynthFaces, SessionGroundTruthMatchesTrajectory) {
  const fs::path dir = TempDir("synth_faces") / "s";
  FacesOptions o = SmallFaces(dir, 20);
  auto summary = GenerateFaces(o);
  ASSERT_TRUE(summary.has_value()) << summary.error().message;
  std::printf("ray casting %.1f ms per camera frame, sensor+encode %.1f ms\n",
              summary->render_ms_per_camera, summary->sensor_encode_ms_per_camera);

  auto session = ReadSession(dir);
  ASSERT_TRUE(session.has_value()) << session.error().message;
  EXPECT_TRUE(session->warnings.empty());
  ASSERT_EQ(session->entries.size(), 20u);
  EXPECT_EQ(session->manifest.kind, "sequence");
  EXPECT_EQ(session->manifest.calibration, "calibration.yaml");
  EXPECT_EQ(session->manifest.cameras[0].pixel_format, "MJPG");
  EXPECT_EQ(session->manifest.extra.value("mode", ""), "faces");

  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib.has_value()) << calib.error().message;
  auto rig = StereoRig::Create(o.common.rig);
  ASSERT_TRUE(rig.has_value());
  for (const auto& [a, b] : {std::pair{calib->M1, rig->calibration().M1},
                             {calib->D2, rig->calibration().D2},
                             {calib->R, rig->calibration().R},
                             {calib->T, rig->calibration().T},
                             {calib->P2, rig->calibration().P2}}) {
    EXPECT_LT(cv::norm(a, b, cv::NORM_INF), 1e-9);
  }
  EXPECT_NEAR(calib->BaselineM(), 0.060, 0.001);

  double zmin = 1e9, zmax = 0;
  int64_t prev_l = 0;
  for (const IndexEntry& e : session->entries) {
    const auto& l = e.cams[0];
    const auto& r = e.cams[1];
    EXPECT_GT(l.timestamp_ns, prev_l);
    prev_l = l.timestamp_ns;
    EXPECT_NEAR((r.timestamp_ns - l.timestamp_ns) / 1e6, 0.0, 1.0);  // skew 0 +- jitter, ms
    auto gts = session->ground_truth.find(e.pair_id);
    ASSERT_NE(gts, session->ground_truth.end());
    ASSERT_EQ(gts->second.size(), 1u);
    const GroundTruthFace& g = gts->second[0];
    FacePose pose = FaceTrajectory(o, *rig, static_cast<int>(e.pair_id), 0);
    EXPECT_NEAR(g.depth_m, pose.centre_world.z(), 1e-6);
    EXPECT_NEAR(g.xyz_m[0], pose.centre_world.x(), 1e-6);
    EXPECT_NEAR(g.xyz_m[1], pose.centre_world.y(), 1e-6);
    EXPECT_DOUBLE_EQ(g.depth_m, g.xyz_m[2]);
    EXPECT_GE(g.depth_m, o.min_depth_m);
    EXPECT_LE(g.depth_m, o.max_depth_m);
    zmin = std::min(zmin, g.depth_m);
    zmax = std::max(zmax, g.depth_m);
    // The GT face centre projects (P1) inside the GT box, and the box is in the image.
    Eigen::Vector2d px = rig->ProjectRectifiedLeft({g.xyz_m[0], g.xyz_m[1], g.xyz_m[2]});
    EXPECT_GT(px.x(), g.box_px[0]);
    EXPECT_LT(px.x(), g.box_px[0] + g.box_px[2]);
    EXPECT_GT(px.y(), g.box_px[1]);
    EXPECT_LT(px.y(), g.box_px[1] + g.box_px[3]);
    EXPECT_GE(g.box_px[0], 0.0);
    EXPECT_GE(g.box_px[1], 0.0);
    EXPECT_LE(g.box_px[0] + g.box_px[2], 640.0);
    EXPECT_LE(g.box_px[1] + g.box_px[3], 480.0);
    // Box width ~ f * 0.16 m / Z (yaw and curvature shrink it a little).
    EXPECT_NEAR(g.box_px[2], rig->rect_focal_px() * o.face_width_m / g.depth_m,
                0.15 * rig->rect_focal_px() * o.face_width_m / g.depth_m);
  }
  // One sweep over 20 frames covers the range.
  EXPECT_LT(zmin, 0.6);
  EXPECT_GT(zmax, 2.25);

  cv::Mat left = cv::imread((dir / session->entries[0].cams[0].file).string());
  ASSERT_FALSE(left.empty());
  EXPECT_EQ(left.size(), cv::Size(640, 480));
  fs::remove_all(dir.parent_path());
}

// The rendered face is where the ground truth says: the Haar cascade finds it in the
// rectified left image overlapping the GT box.
TEST(SynthFaces, HaarFindsTheFaceAtTheGroundTruthBox) {
  cv::CascadeClassifier cascade;
  const std::string file =
      std::string("/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml");
  if (!cascade.load(file)) GTEST_SKIP() << "no Haar cascade at " << file << " (opencv-data)";
  const fs::path dir = TempDir("synth_haar") / "s";
  FacesOptions o = SmallFaces(dir, 10);
  o.max_depth_m = 1.6;
  auto summary = GenerateFaces(o);
  ASSERT_TRUE(summary.has_value()) << summary.error().message;
  auto session = ReadSession(dir);
  ASSERT_TRUE(session.has_value());
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib.has_value());
  cv::Mat m1, m2;
  cv::initUndistortRectifyMap(calib->M1, calib->D1, calib->R1, calib->P1, calib->image_size,
                              CV_32FC1, m1, m2);
  int found = 0;
  for (const IndexEntry& e : session->entries) {
    cv::Mat img = cv::imread((dir / e.cams[0].file).string(), cv::IMREAD_GRAYSCALE), rect;
    cv::remap(img, rect, m1, m2, cv::INTER_LINEAR);
    std::vector<cv::Rect> faces;
    cascade.detectMultiScale(rect, faces, 1.1, 4, 0, cv::Size(30, 30));
    const auto& b = session->ground_truth[e.pair_id][0].box_px;
    cv::Rect2d gt(b[0], b[1], b[2], b[3]);
    double best = 0;
    for (const cv::Rect& f : faces) {
      cv::Rect2d fd(f);
      best = std::max(best, (fd & gt).area() / (fd | gt).area());
    }
    found += best > 0.5;
  }
  EXPECT_GE(found, 8) << "Haar boxes overlapping the GT box (IoU > 0.5) in " << found << "/10";
  fs::remove_all(dir.parent_path());
}

TEST(SynthFaces, TwoFacesSideBySide) {
  const fs::path dir = TempDir("synth_two") / "s";
  FacesOptions o = SmallFaces(dir, 12);
  o.faces = 2;
  ASSERT_TRUE(GenerateFaces(o).has_value());
  auto session = ReadSession(dir);
  ASSERT_TRUE(session.has_value());
  int differ = 0;
  for (const auto& [id, faces] : session->ground_truth) {
    ASSERT_EQ(faces.size(), 2u);
    const auto& a = faces[0].box_px;
    const auto& b = faces[1].box_px;
    EXPECT_LT(a[0] + a[2], b[0]) << "face 0 is left of face 1, boxes apart, pair " << id;
    differ += std::abs(faces[0].depth_m - faces[1].depth_m) > 0.2;
  }
  EXPECT_GE(differ, 8);
  fs::remove_all(dir.parent_path());
}

TEST(SynthFaces, DeterministicGivenSeed) {
  const fs::path root = TempDir("synth_det");
  for (const char* name : {"a", "b"}) {
    FacesOptions o = SmallFaces(root / name, 2);
    ASSERT_TRUE(GenerateFaces(o).has_value());
  }
  FacesOptions o = SmallFaces(root / "c", 2);
  o.common.seed = 2;
  ASSERT_TRUE(GenerateFaces(o).has_value());
  std::string why;
  EXPECT_TRUE(SameFiles(root / "a", root / "b", &why)) << why;
  EXPECT_FALSE(SameFiles(root / "a", root / "c", &why));
  fs::remove_all(root);
}

TEST(SynthFaces, NeverOverwritesWithoutForce) {
  const fs::path root = TempDir("synth_force");
  FacesOptions o = SmallFaces(root / "s", 1);
  ASSERT_TRUE(GenerateFaces(o).has_value());
  auto again = GenerateFaces(o);
  ASSERT_FALSE(again.has_value());
  EXPECT_EQ(again.error().code, ErrorCode::kInvalidArgument);
  o.common.force = true;
  EXPECT_TRUE(GenerateFaces(o).has_value());
  // Images mode: same rule.
  FacesOptions im = SmallFaces(root / "img", 2);
  im.common.images = true;
  ASSERT_TRUE(GenerateFaces(im).has_value());
  EXPECT_TRUE(fs::exists(root / "img" / "left_0000.png"));
  EXPECT_TRUE(fs::exists(root / "img" / "right_0001.png"));
  EXPECT_TRUE(fs::exists(root / "img" / "calibration.yaml"));
  EXPECT_TRUE(fs::exists(root / "img" / "ground_truth.csv"));
  EXPECT_FALSE(GenerateFaces(im).has_value());
  im.common.force = true;
  EXPECT_TRUE(GenerateFaces(im).has_value());
  fs::remove_all(root);
}

TEST(SynthFaces, BadFacePhotoIsAnError) {
  const fs::path root = TempDir("synth_badface");
  FacesOptions o = SmallFaces(root / "s", 2);
  o.face_files = {root / "missing.jpg"};
  auto r = GenerateFaces(o);
  ASSERT_FALSE(r.has_value());
  EXPECT_NE(r.error().message.find("missing.jpg"), std::string::npos);
  fs::remove_all(root);
}

TEST(SynthPfm, RoundTrip) {
  const fs::path root = TempDir("synth_pfm");
  cv::Mat m(3, 4, CV_32F);
  for (int i = 0; i < 12; ++i) m.at<float>(i / 4, i % 4) = i * 0.5f;
  m.at<float>(1, 2) = std::numeric_limits<float>::infinity();
  ASSERT_TRUE(WritePfm(root / "d.pfm", m, false).has_value());
  auto r = ReadPfm(root / "d.pfm");
  ASSERT_TRUE(r.has_value()) << r.error().message;
  EXPECT_EQ(cv::norm(*r != m, cv::NORM_L1), 0.0);
  auto text = ReadFile(root / "d.pfm");
  EXPECT_EQ(text->substr(0, 11), "Pf\n4 3\n-1.0");
  fs::remove_all(root);
}

}  // namespace
}  // namespace stereodist::synth

namespace stereodist::synth {
namespace {

// Chessboard sessions: the board is found in every view of both cameras, and its corners
// lie where the true pose and the exact calibration put them.
TEST(SynthChessboard, CornersMatchTrueCalibrationAndPose) {
  const fs::path dir = TempDir("synth_board") / "s";
  ChessboardOptions o;
  o.common.out_dir = dir;
  o.views = 8;
  auto summary = GenerateChessboard(o);
  ASSERT_TRUE(summary.has_value()) << summary.error().message;
  ASSERT_EQ(summary->board_poses.size(), 8u);
  auto session = ReadSession(dir);
  ASSERT_TRUE(session.has_value()) << session.error().message;
  EXPECT_EQ(session->manifest.kind, "calibration");
  EXPECT_EQ(session->manifest.extra.value("board", ""), "9x6");
  EXPECT_DOUBLE_EQ(session->manifest.extra.value("square_mm", 0.0), 25.0);
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib.has_value()) << calib.error().message;
  const cv::Size pattern(9, 6);
  std::vector<cv::Point3d> obj;
  for (int j = 0; j < pattern.height; ++j) {
    for (int i = 0; i < pattern.width; ++i) obj.emplace_back(i * 0.025, j * 0.025, 0.0);
  }
  double sum2 = 0;
  int n = 0;
  for (size_t v = 0; v < session->entries.size(); ++v) {
    const BoardPose& pose = summary->board_poses[v];
    cv::Mat rl(3, 1, CV_64F), tl(3, 1, CV_64F);
    for (int k = 0; k < 3; ++k) {
      rl.at<double>(k) = pose.rvec_left[k];
      tl.at<double>(k) = pose.tvec_left_m[k];
    }
    for (int cam = 0; cam < 2; ++cam) {
      cv::Mat img =
          cv::imread((dir / session->entries[v].cams[cam].file).string(), cv::IMREAD_GRAYSCALE);
      std::vector<cv::Point2f> corners;
      ASSERT_TRUE(cv::findChessboardCorners(
          img, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
          << "view " << v << " camera " << cam;
      cv::cornerSubPix(img, corners, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 1e-3));
      std::vector<cv::Point2d> proj;
      if (cam == 0) {
        cv::projectPoints(obj, rl, tl, calib->M1, calib->D1, proj);
      } else {
        cv::Mat rr, rvec_r;
        cv::Rodrigues(rl, rr);
        cv::Mat r_right = calib->R * rr, t_right = calib->R * tl + calib->T;
        cv::Rodrigues(r_right, rvec_r);
        cv::projectPoints(obj, rvec_r, t_right, calib->M2, calib->D2, proj);
      }
      // OpenCV may report the corners in reverse order (a 9x6 board is 180-degree symmetric).
      double fwd = 0, rev = 0;
      for (size_t k = 0; k < proj.size(); ++k) {
        fwd += std::pow(cv::norm(cv::Point2d(corners[k]) - proj[k]), 2);
        rev += std::pow(cv::norm(cv::Point2d(corners[proj.size() - 1 - k]) - proj[k]), 2);
      }
      sum2 += std::min(fwd, rev);
      n += static_cast<int>(proj.size());
    }
  }
  const double rms = std::sqrt(sum2 / n);
  std::printf("chessboard corner rms vs truth: %.3f px over %d corners\n", rms, n);
  EXPECT_LT(rms, 0.15);
  fs::remove_all(dir.parent_path());
}

}  // namespace
}  // namespace stereodist::synth

namespace stereodist::synth {
namespace {

// Zero-mean SSD between an 11x11 patch of `l` at (x, y) and of `r` at (x - d, y).
double PatchCost(const cv::Mat& l, const cv::Mat& r, int x, int y, double d) {
  cv::Mat pl, pr;
  cv::getRectSubPix(l, cv::Size(11, 11), cv::Point2f(x, y), pl, CV_32F);
  cv::getRectSubPix(r, cv::Size(11, 11), cv::Point2f(static_cast<float>(x - d), y), pr, CV_32F);
  pl -= cv::mean(pl);
  pr -= cv::mean(pr);
  return cv::norm(pl, pr, cv::NORM_L2SQR);
}

// The planes scene: depth_truth.pfm holds the planes' depths, and the rectified pair shows
// each textured plane at the disparity f * B / Z its truth implies.
TEST(SynthPlanes, DepthTruthAndStereoConsistency) {
  const fs::path dir = TempDir("synth_planes") / "s";
  PlanesOptions o;
  o.common.out_dir = dir;
  o.common.png = true;
  auto summary = GeneratePlanes(o);
  ASSERT_TRUE(summary.has_value()) << summary.error().message;
  auto session = ReadSession(dir);
  ASSERT_TRUE(session.has_value()) << session.error().message;
  ASSERT_EQ(session->entries.size(), 1u);
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib.has_value());
  auto depth = ReadPfm(dir / kDepthTruthFile);
  ASSERT_TRUE(depth.has_value()) << depth.error().message;
  ASSERT_EQ(depth->size(), cv::Size(640, 480));
  int n_far = 0, n_mid = 0, n_near = 0, n_slant = 0;
  for (int y = 0; y < depth->rows; ++y) {
    for (int x = 0; x < depth->cols; ++x) {
      const float z = depth->at<float>(y, x);
      ASSERT_FALSE(std::isnan(z));
      n_far += std::abs(z - 2.5f) < 1e-4f;
      n_mid += std::abs(z - 1.5f) < 1e-4f;
      n_near += std::abs(z - 0.8f) < 1e-4f;
      n_slant += z > 1.0f && z < 1.45f;
    }
  }
  const int total = depth->rows * depth->cols;
  EXPECT_GT(n_far, total / 20);
  EXPECT_GT(n_mid, total / 10);
  EXPECT_GT(n_near, total / 20);
  EXPECT_GT(n_slant, total / 50);

  cv::Mat rect[2];
  for (int cam = 0; cam < 2; ++cam) {
    cv::Mat img =
        cv::imread((dir / session->entries[0].cams[cam].file).string(), cv::IMREAD_GRAYSCALE);
    cv::Mat m1, m2;
    cv::initUndistortRectifyMap(cam == 0 ? calib->M1 : calib->M2, cam == 0 ? calib->D1 : calib->D2,
                                cam == 0 ? calib->R1 : calib->R2, cam == 0 ? calib->P1 : calib->P2,
                                calib->image_size, CV_32FC1, m1, m2);
    cv::remap(img, rect[cam], m1, m2, cv::INTER_LINEAR);
  }
  const double fb = calib->FocalPx() * calib->BaselineM();
  std::vector<double> errs;
  for (int y = 20; y < 460; y += 17) {
    for (int x = 120; x < 620; x += 17) {
      cv::Mat win = (*depth)(cv::Rect(x - 8, y - 8, 17, 17));
      double zmin, zmax;
      cv::minMaxLoc(win, &zmin, &zmax);
      if (!std::isfinite(zmax) || zmax - zmin > 0.02) continue;  // depth edge
      const double d = fb / depth->at<float>(y, x);
      if (x - d < 10) continue;
      double c[3];
      for (int k = -1; k <= 1; ++k) c[k + 1] = PatchCost(rect[0], rect[1], x, y, d + k);
      const double denom = c[0] - 2 * c[1] + c[2];
      if (!(c[1] <= c[0] && c[1] <= c[2]) || denom <= 0) {
        errs.push_back(1.0);  // the minimum is not at the true disparity
        continue;
      }
      errs.push_back(std::abs(0.5 * (c[0] - c[2]) / denom));
    }
  }
  ASSERT_GT(errs.size(), 200u);
  std::sort(errs.begin(), errs.end());
  const double median = errs[errs.size() / 2];
  const double p90 = errs[errs.size() * 9 / 10];
  std::printf("planes: %zu patches, |disparity - truth| median %.3f px, 90th pct %.3f px\n",
              errs.size(), median, p90);
  EXPECT_LT(median, 0.15);
  EXPECT_LT(p90, 0.5);
  fs::remove_all(dir.parent_path());
}

// Free-running clocks: a constant skew either way, a drift that sweeps the whole +-half period
// and wraps (dropping the left frame whose right partner is taken), each pair's instants exact.
TEST(PairCaptures, ConstantSkewDriftAndWrap) {
  CommonOptions o;
  o.out_dir = "unused";
  o.fps = 30;
  for (double skew : {8.0, -8.0, 16.0}) {
    o.right_skew_ms = skew;
    o.right_clock_ppm = 0;
    const auto caps = PairCaptures(o, 30);
    ASSERT_EQ(caps.size(), 30u);
    for (const auto& c : caps) {
      EXPECT_NEAR(c.skew_ms(), skew, 1e-9);
      EXPECT_EQ(c.left_sequence, c.right_sequence);
    }
  }
  o.right_skew_ms = -16;
  o.right_clock_ppm = 6700;  // +0.223 ms per frame
  const auto caps = PairCaptures(o, 150);
  ASSERT_GE(caps.size(), 148u);
  ASSERT_LT(caps.size(), 150u);  // the wrap drops a left frame
  double lo = 1e9, hi = -1e9;
  for (size_t i = 0; i < caps.size(); ++i) {
    lo = std::min(lo, caps[i].skew_ms());
    hi = std::max(hi, caps[i].skew_ms());
    EXPECT_LE(std::abs(caps[i].skew_ms()), 0.5e3 / 30 * (1 + 6700e-6) + 1e-9);
    if (i) {
      EXPECT_GT(caps[i].left_sequence, caps[i - 1].left_sequence);
      EXPECT_GT(caps[i].right_sequence, caps[i - 1].right_sequence);
    }
  }
  EXPECT_LT(lo, -15.5);
  EXPECT_GT(hi, 16.0);
  o.right_skew_ms = 20;
  std::string e;
  EXPECT_FALSE(o.IsValid(&e));
}

// The walk stays in the depth range and moves at (up to) its configured speeds.
TEST(FaceTrajectory, WalkIsSmoothWithinItsSpeeds) {
  FacesOptions o;
  o.common.out_dir = "unused";
  o.motion = "walk";
  o.min_depth_m = 0.5;
  o.max_depth_m = 1.5;
  std::string e;
  ASSERT_TRUE(o.IsValid(&e)) << e;
  auto rig = StereoRig::Create(o.common.rig);
  ASSERT_TRUE(rig.has_value());
  double vx_max = 0, vz_max = 0;
  const double dt_frames = 0.1;
  for (double f = 0; f < 300; f += dt_frames) {
    const FacePose a = FaceTrajectory(o, *rig, f, 0);
    const FacePose b = FaceTrajectory(o, *rig, f + dt_frames, 0);
    const Eigen::Vector3d v = (b.centre_world - a.centre_world) / (dt_frames / o.common.fps);
    vx_max = std::max(vx_max, std::abs(v.x()));
    vz_max = std::max(vz_max, std::abs(v.z()));
    EXPECT_GE(a.centre_world.z(), o.min_depth_m - 1e-9);
    EXPECT_LE(a.centre_world.z(), o.max_depth_m + 1e-9);
  }
  EXPECT_LE(vx_max, o.lateral_speed_mps * 1.01);
  EXPECT_GT(vx_max, o.lateral_speed_mps * 0.6);
  EXPECT_LE(vz_max, o.depth_speed_mps * 1.01);
  EXPECT_GT(vz_max, o.depth_speed_mps * 0.6);
  o.faces = 2;
  EXPECT_FALSE(o.IsValid(&e));
  o.faces = 1;
  o.motion = "run";
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("--motion"), std::string::npos);
}

}  // namespace
}  // namespace stereodist::synth
