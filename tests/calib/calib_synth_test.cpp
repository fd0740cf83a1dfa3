// Acceptance on rendered sessions from stereodist-synth: a chessboard session of a
// known rig (30 views, 640x480, sensor noise and JPEG) must calibrate to the truth, and the
// face sequence of the same rig, run with that calibration, must keep the pipeline's accuracy.
// The sessions are rendered once per build tree by ctest fixtures (tests/calib/CMakeLists.txt,
// and tests/pipeline's synth_faces for the face sequence).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::RunCommand;
using testing::StereodistBinary;

const fs::path kChessboard =
    fs::path(STEREODIST_BINARY_DIR) / "tests" / "calib" / "synth" / "chessboard";
const fs::path kChessboard97 =
    fs::path(STEREODIST_BINARY_DIR) / "tests" / "calib" / "synth" / "chessboard97";
const fs::path kCharuco = fs::path(STEREODIST_BINARY_DIR) / "tests" / "calib" / "synth" / "charuco";
const fs::path kFaces =
    fs::path(STEREODIST_BINARY_DIR) / "tests" / "pipeline" / "synth" / "one_face";

#define REQUIRE_SESSION(dir)                                                         \
  if (!fs::exists((dir) / "index.csv") || !fs::exists((dir) / "calibration.yaml")) { \
    GTEST_SKIP() << (dir)                                                            \
                 << " was not rendered (run it through ctest: its fixture renders "  \
                    "it with stereodist-synth)";                                     \
  }

// Calibrates the rendered chessboard session with `stereodist calibrate` (board and square
// size from its manifest); returns the report.
nlohmann::json Calibrate(const fs::path& out, double* seconds,
                         const fs::path& session = kChessboard) {
  const auto t0 = std::chrono::steady_clock::now();
  auto r = RunCommand(StereodistBinary() + " calibrate " + session.string() +
                      " --format json --force --out " + out.string());
  *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

double Rel(double a, double truth) { return std::abs(a - truth) / std::abs(truth); }

// Calibrates `session` and checks the acceptance tolerances against its truth: focal within
// 0.1 %, principal point within 1 px, baseline within 0.1 %, stereo RMS below 0.1 px.
// `views`: the pairs that must be used (`min_views`: at least that many, for a board whose
// views may lack enough corners seen by both cameras).
void RecoversTheRig(const fs::path& session, const std::string& name, int views,
                    int min_views = 0) {
  const fs::path dir = testing::TempDir("calib_synth_rig_" + name);
  double seconds = 0;
  nlohmann::json rep = Calibrate(dir / "mine.yaml", &seconds, session);
  auto mine = LoadCalibration(dir / "mine.yaml");
  auto truth = LoadCalibration(session / "calibration.yaml");
  ASSERT_TRUE(mine) << mine.error().message;
  ASSERT_TRUE(truth) << truth.error().message;
  if (min_views > 0) {
    EXPECT_GE(rep["views_used"].get<int>(), min_views);
    views = rep["views_used"].get<int>();
  } else {
    EXPECT_EQ(rep["views_used"], views);
  }
  const cv::Mat* M[2] = {&mine->M1, &mine->M2};
  const cv::Mat* T[2] = {&truth->M1, &truth->M2};
  for (int c = 0; c < 2; ++c) {
    const double fx = M[c]->at<double>(0, 0), fy = M[c]->at<double>(1, 1);
    const double tfx = T[c]->at<double>(0, 0), tfy = T[c]->at<double>(1, 1);
    const double dcx = M[c]->at<double>(0, 2) - T[c]->at<double>(0, 2);
    const double dcy = M[c]->at<double>(1, 2) - T[c]->at<double>(1, 2);
    std::printf(
        "%s %s: fx %.3f (truth %.3f, %+.3f%%) fy %.3f (truth %.3f, %+.3f%%) principal "
        "point off by (%+.2f, %+.2f) px\n",
        name.c_str(), c ? "right" : "left", fx, tfx, 100 * (fx / tfx - 1), fy, tfy,
        100 * (fy / tfy - 1), dcx, dcy);
    EXPECT_LE(Rel(fx, tfx), 1e-3) << c;
    EXPECT_LE(Rel(fy, tfy), 1e-3) << c;
    EXPECT_LE(std::abs(dcx), 1.0) << c;
    EXPECT_LE(std::abs(dcy), 1.0) << c;
  }
  const double b = cv::norm(mine->T), tb = cv::norm(truth->T);
  std::printf(
      "%s: baseline %.4f mm (truth %.4f, %+.3f%%); stereo RMS %.4f px; rectified |dy| "
      "mean %.4f px p95 %.4f px; `calibrate` took %.1f s for %d pairs\n",
      name.c_str(), b * 1e3, tb * 1e3, 100 * (b / tb - 1), rep["stereo_rms_px"].get<double>(),
      rep["epipolar_dy_px"]["mean"].get<double>(), rep["epipolar_dy_px"]["p95"].get<double>(),
      seconds, views);
  EXPECT_LE(Rel(b, tb), 1e-3);
  EXPECT_LT(rep["stereo_rms_px"].get<double>(), 0.1);
  EXPECT_EQ(rep["verdict"], "good");
}

TEST(CalibSynth, RecoversTheRenderedRig) {
  REQUIRE_SESSION(kChessboard);
  RecoversTheRig(kChessboard, "9x6", 30);
}

// A 9x7 board (10x8 squares, the same turned by 180 degrees), a third of its views turned.
TEST(CalibSynth, RecoversTheRigFromAnOddByOddBoardWithTurnedViews) {
  REQUIRE_SESSION(kChessboard97);
  auto session = ReadSession(kChessboard97);
  ASSERT_TRUE(session);
  ASSERT_GE(session->manifest.extra["turned_views"].size(), 5u);
  RecoversTheRig(kChessboard97, "9x7", 20);
}

// A ChArUco board, in most views with part of it out of view. Of the 20 pairs rendered, 2 show
// too few corners to both cameras and one is dropped as an outlier (its right view's RMS is
// 2.0 px).
TEST(CalibSynth, RecoversTheRigFromAChArUcoBoardPartlyOutOfView) {
  REQUIRE_SESSION(kCharuco);
  RecoversTheRig(kCharuco, "charuco", 20, 16);
}

// End to end: the calibration made from the rendered chessboard session, used on the face
// sequence of the same rig. The pipeline's acceptance must hold: median |dZ|/Z at
// most 0.3 %, 95th percentile at most 1 %, the face found in at least 97 % of the frames.
TEST(CalibSynth, FaceSequenceWithTheCalibrationMadeHere) {
  REQUIRE_SESSION(kChessboard);
  REQUIRE_SESSION(kFaces);
  auto help = RunCommand(StereodistBinary() + " run --help");
  if (help.exit_code != 0 || help.out.find("--calib") == std::string::npos) {
    GTEST_SKIP() << "`stereodist run` is not built yet";
  }
  // Same rig in both sessions, or the comparison means nothing.
  auto t_chess = LoadCalibration(kChessboard / "calibration.yaml");
  auto t_faces = LoadCalibration(kFaces / "calibration.yaml");
  ASSERT_TRUE(t_chess && t_faces);
  ASSERT_LT(cv::norm(t_chess->M1, t_faces->M1, cv::NORM_INF), 1e-9) << "different rigs";
  ASSERT_LT(cv::norm(t_chess->T, t_faces->T, cv::NORM_INF), 1e-12) << "different rigs";

  const fs::path dir = testing::TempDir("calib_synth_e2e");
  double seconds = 0;
  Calibrate(dir / "mine.yaml", &seconds);
  auto r = RunCommand(StereodistBinary() + " run --replay " + kFaces.string() +
                      " --pace fast --calib " + (dir / "mine.yaml").string() + " --format jsonl");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto session = ReadSession(kFaces);
  ASSERT_TRUE(session);
  std::vector<double> rel;
  int expected = 0, found = 0;
  std::istringstream in(r.out);
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.contains("frame") || j.contains("event")) continue;  // pairs only
    auto gt = session->ground_truth.find(j["frame"].get<uint64_t>());
    if (gt == session->ground_truth.end()) continue;
    for (const GroundTruthFace& g : gt->second) {
      ++expected;
      const double cx = g.box_px[0] + g.box_px[2] / 2, cy = g.box_px[1] + g.box_px[3] / 2;
      for (const auto& f : j["faces"]) {
        const auto& b = f["box"];
        if (cx < b[0].get<double>() || cy < b[1].get<double>() ||
            cx > b[0].get<double>() + b[2].get<double>() ||
            cy > b[1].get<double>() + b[3].get<double>()) {
          continue;
        }
        ++found;
        rel.push_back(std::abs(f["depth_m"].get<double>() - g.depth_m) / g.depth_m);
        break;
      }
    }
  }
  ASSERT_GT(expected, 0);
  ASSERT_FALSE(rel.empty());
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2];
  const double p95 = rel[std::min(rel.size() - 1, static_cast<size_t>(0.95 * rel.size()))];
  const double found_fraction = static_cast<double>(found) / expected;
  std::printf(
      "faces with our calibration: found %d/%d (%.1f%%), |dZ|/Z median %.3f%% p95 "
      "%.3f%% max %.3f%%\n",
      found, expected, 100 * found_fraction, 100 * median, 100 * p95, 100 * rel.back());
  EXPECT_GE(found_fraction, 0.97);
  EXPECT_LE(median, 0.003);
  EXPECT_LE(p95, 0.01);
}

}  // namespace
}  // namespace stereodist
