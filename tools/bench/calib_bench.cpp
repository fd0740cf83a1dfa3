// Benchmark (prints, asserts nothing; not part of ctest): calibrating 30 pairs, and the
// chessboard detection rate `record --calibration` sustains on one core.
//   build/tools/bench/stereodist-bench-calib [SESSION]   (default: the rendered chessboard
//       session of the test fixture, else 30 pairs rendered here)
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/board_render.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/stereo_calibrator.h"
#include "stereodist/calib/view_selector.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace stereodist;

namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

fs::path RenderSession(const fs::path& dir) {
  BoardSpec b;
  b.square_mm = 25;
  testing::RenderRig rig;
  Manifest m;
  m.kind = "calibration";
  m.extra = {{"board", "9x6"}, {"square_mm", 25.0}};
  for (auto& c : m.cameras) {
    c.name = "rendered";
    c.width = 640;
    c.height = 480;
    c.pixel_format = "GREY";
  }
  auto w = SessionWriter::Create(dir, m, true);
  uint64_t id = 0;
  for (const auto& pose : testing::RandomStereoPoses(b, rig, 30, 9)) {
    testing::RenderStyle s;
    s.blur_sigma_px = 0.8;
    s.noise_sigma = 1.5;
    s.jpeg_quality = 90;
    std::vector<uint8_t> l, r;
    cv::imencode(".jpg", testing::RenderBoard(b, rig.left, pose, s), l);
    cv::imencode(".jpg", testing::RenderBoard(b, rig.right, rig.RightPose(pose), s), r);
    IndexCamera lm{id, static_cast<int64_t>(id) * 33'000'000, ""}, rm = lm;
    (void)(*w)->Append(id++, lm, l, "jpg", rm, r, "jpg");
  }
  return dir;
}

}  // namespace

int main(int argc, char** argv) {
  fs::path session = argc > 1 ? fs::path(argv[1])
                              : fs::path(STEREODIST_BINARY_DIR) / "tests/calib/synth/chessboard";
  if (!fs::exists(session / "index.csv")) {
    session = RenderSession(fs::temp_directory_path() / "stereodist_calib_benchmark");
    std::printf("rendered 30 pairs into %s\n", session.c_str());
  }
  BoardSpec board;
  board.square_mm = 25;

  // 1. The calibrate command as a user runs it.
  auto t0 = std::chrono::steady_clock::now();
  const fs::path out = fs::temp_directory_path() / "stereodist_calib_benchmark.yaml";
  auto r = testing::RunCommand(testing::StereodistBinary() + " calibrate " + session.string() +
                               " --board 9x6 --square-mm 25 --force --out " + out.string());
  std::printf("stereodist calibrate: %.2f s wall (exit %d)\n", Since(t0), r.exit_code);

  // 2. The same in-process, by stage.
  auto src = OpenSessionReplay(session, ReplayOptions{});
  if (!src || !(*src)->Start()) return 1;
  t0 = std::chrono::steady_clock::now();
  auto views = CollectViews(src->get(), board, OfflineDetectorOptions(), {}, nullptr, true);
  const double detect_s = Since(t0);
  if (!views) return 1;
  t0 = std::chrono::steady_clock::now();
  auto cal = CalibrateStereo(views->views, board, views->image_size, CalibratorOptions());
  const double calib_s = Since(t0);
  CalibratorOptions no_fp;
  no_fp.fronto_parallel_rounds = 0;
  t0 = std::chrono::steady_clock::now();
  auto cal0 = CalibrateStereo(views->views, board, views->image_size, no_fp);
  const double calib0_s = Since(t0);
  std::printf(
      "%zu pairs: detection %.2f s (both views, offline detector, 2 threads), "
      "calibration %.2f s (%.2f s without the fronto-parallel round); stereo RMS "
      "%.4f px\n",
      views->views.size(), detect_s, calib_s, calib0_s, cal ? cal->report.stereo_rms_px : -1.0);
  (void)cal0;

  // 3. Live view selection on one core: pairs per second `record --calibration` keeps up with.
  cv::setNumThreads(1);
  std::vector<std::pair<cv::Mat, cv::Mat>> pairs;
  auto src2 = OpenSessionReplay(session, ReplayOptions{});
  if (!src2 || !(*src2)->Start()) return 1;
  while (auto p = (*src2)->Next(1000)) pairs.emplace_back(p->left.gray, p->right.gray);
  ViewSelector sel(board, ViewSelectorOptions());
  t0 = std::chrono::steady_clock::now();
  for (const auto& [l, rr] : pairs) sel.Feed(l, rr, 0.0);
  const double board_fps = pairs.size() / Since(t0);
  cv::Mat face = cv::imread(std::string(STEREODIST_TEST_DATA_DIR) + "/faces/grace_hopper.jpg",
                            cv::IMREAD_GRAYSCALE);
  cv::resize(face, face, cv::Size(640, 480));
  ViewSelector sel2(board, ViewSelectorOptions());
  t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 30; ++i) sel2.Feed(face, face, 0.0);
  const double empty_fps = 30 / Since(t0);
  std::printf(
      "record --calibration view selection, one core, 640x480 pairs: %.1f pairs/s with "
      "the board in view, %.1f pairs/s without\n",
      board_fps, empty_fps);
  return 0;
}
