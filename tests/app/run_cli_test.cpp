// `stereodist run` as a user runs it: output on stdout, exit codes for bad input, clean
// shutdown on SIGINT/SIGTERM, identical output from two runs.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "stereodist/base/files.h"
#include "stereodist/io/calibration.h"
#include "synth_eval.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kBinary = testing::StereodistBinary();
const fs::path kSession = testing::SynthSession("one_face");

using Outcome = testing::CommandResult;
using testing::CountLines;
using testing::PairLines;
using testing::TempDir;

// Runs the binary with `args`; optionally sends `signal` after `signal_after_ms` and reports
// how long the process took to exit after it.
Outcome RunBinary(const std::vector<std::string>& args, int signal = 0, int signal_after_ms = 0,
                  double* exit_after_signal_ms = nullptr) {
  if (signal == 0) return testing::RunStereodist(args);
  std::vector<std::string> argv = {kBinary.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  testing::Process p(argv, testing::TempDir("run_cli_io"));
  std::this_thread::sleep_for(std::chrono::milliseconds(signal_after_ms));
  // A slow start (a sanitizer build, a loaded machine) must not make the signal arrive before
  // the run has installed its handlers: it is sent once the run has printed a line.
  testing::WaitUntil(
      [&] {
        std::error_code ec;
        const auto size = fs::file_size(p.out_path(), ec);
        return (!ec && size > 0) || p.Exited(0);
      },
      std::chrono::seconds(60));
  const int64_t t0 = MonotonicNowNs();
  p.Signal(signal);
  Outcome r;
  r.exit_code = p.Wait();
  if (exit_after_signal_ms) *exit_after_signal_ms = (MonotonicNowNs() - t0) * 1e-6;
  r.out = p.out();
  r.err = p.err();
  return r;
}

class RunCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built";
    if (!fs::exists(kSession / "index.csv")) GTEST_SKIP() << kSession << " was not rendered";
  }
};

TEST_F(RunCli, PrintsOneTextLinePerPairAndASummary) {
  const Outcome r =
      RunBinary({"run", "--replay", kSession.string(), "--pace", "fast", "--max-frames", "10"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(CountLines(r.out), 10);
  EXPECT_EQ(r.out.rfind("frame 0  t=0.000 s  face 1: ", 0), 0u) << r.out;
  EXPECT_NE(r.err.find("summary: 10 frames, 10 with a face"), std::string::npos) << r.err;
}

TEST_F(RunCli, JsonlHasTheIssuesKeys) {
  const Outcome r = RunBinary({"run", "--replay", kSession.string(), "--pace", "fast",
                               "--max-frames", "3", "--format", "jsonl"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream in(r.out);
  std::string line;
  int n = 0;
  int events = 0;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line);
    if (j.contains("event")) {  // sync's status line (the default mode), after the first pair
      for (const char* k : {"frame", "t_ns", "time_offset_ms", "time_offset_sigma_ms",
                            "time_offset_state", "samples"}) {
        EXPECT_TRUE(j.contains(k)) << k;
      }
      ++events;
      continue;
    }
    for (const char* k : {"frame", "t_ns", "skew_ms", "faces"}) EXPECT_TRUE(j.contains(k)) << k;
    ASSERT_EQ(j["faces"].size(), 1u);
    for (const char* k :
         {"id", "box", "disparity_px", "depth_m", "sigma_m", "xyz_m", "confidence"}) {
      EXPECT_TRUE(j["faces"][0].contains(k)) << k;
    }
    EXPECT_EQ(j["faces"][0]["box"].size(), 4u);
    EXPECT_EQ(j["faces"][0]["xyz_m"][2], j["faces"][0]["depth_m"]);
    ++n;
  }
  EXPECT_EQ(n, 3);
  EXPECT_EQ(events, 1);  // at the start; the next when the offset's state changes, or in 2 s
}

TEST_F(RunCli, TwoRunsPrintIdenticalOutput) {
  const std::vector<std::string> args = {"run",    "--replay",     kSession.string(),
                                         "--pace", "fast",         "--format",
                                         "jsonl",  "--max-frames", "40"};
  const Outcome a = RunBinary(args), b = RunBinary(args);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_EQ(PairLines(a.out).size(), 40u);
  EXPECT_EQ(a.out, b.out);
}

TEST_F(RunCli, SigintEndsTheRunCleanlyWithinHalfASecond) {
  for (int sig : {SIGINT, SIGTERM}) {
    double after_ms = 0;
    const Outcome r =
        RunBinary({"run", "--replay", kSession.string(), "--pace", "realtime", "--loop"}, sig, 1500,
                  &after_ms);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    // tools/test.sh --sanitize sets the scale: an instrumented build is several times slower.
    const char* scale = std::getenv("STEREODIST_SANITIZER_TIME_SCALE");
    EXPECT_LT(after_ms, 500.0 * (scale ? std::atof(scale) : 1.0)) << "signal " << sig;
    EXPECT_NE(r.err.find("summary: "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("(interrupted)"), std::string::npos) << r.err;
    EXPECT_GT(CountLines(r.out), 0);
  }
}

TEST_F(RunCli, MissingCascadeIsExitCode2) {
  const fs::path cfg = TempDir("cascade") / "c.yaml";
  std::ofstream(cfg) << "detect:\n  cascade_path: /nonexistent/face.xml\n";
  const Outcome r = RunBinary({"run", "--replay", kSession.string(), "--config", cfg.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/nonexistent/face.xml"), std::string::npos) << r.err;
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
}

TEST_F(RunCli, UnknownConfigKeyIsExitCode2) {
  const fs::path cfg = TempDir("key") / "c.yaml";
  std::ofstream(cfg) << "depth:\n  max_meters: 2\n";
  const Outcome r = RunBinary({"run", "--replay", kSession.string(), "--config", cfg.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("'depth.max_meters'"), std::string::npos) << r.err;
}

TEST_F(RunCli, FramesOfAnotherSizeThanTheCalibrationAreExitCode2) {
  auto calib = LoadCalibration(kSession / "calibration.yaml");
  ASSERT_TRUE(calib.has_value());
  // The same rig at half resolution: rectifiable, but not for these frames.
  for (cv::Mat* m : {&calib->M1, &calib->M2}) m->rowRange(0, 2) *= 0.5;
  calib->image_size = cv::Size(320, 240);
  ASSERT_TRUE(ComputeRectification(&*calib).has_value());
  const fs::path p = TempDir("size") / "half.yaml";
  ASSERT_TRUE(SaveCalibration(p, *calib, true).has_value());
  const Outcome r =
      RunBinary({"run", "--replay", kSession.string(), "--pace", "fast", "--calib", p.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("frames are 640x480 but the calibration is for 320x240"), std::string::npos)
      << r.err;
}

TEST_F(RunCli, NonRectifiableCalibrationIsExitCode2) {
  auto calib = LoadCalibration(kSession / "calibration.yaml");
  ASSERT_TRUE(calib.has_value());
  // Cameras swapped: the "right" camera sits to the left.
  calib->T = -calib->T;
  ASSERT_TRUE(ComputeRectification(&*calib).has_value());
  const fs::path p = TempDir("swap") / "swapped.yaml";
  ASSERT_TRUE(SaveCalibration(p, *calib, true).has_value());
  const Outcome r = RunBinary({"run", "--replay", kSession.string(), "--calib", p.string()});
  EXPECT_EQ(r.exit_code, 2);
  // Refused when the file is loaded, naming the key and the cause.
  EXPECT_NE(r.err.find("key 'T' has a positive x"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("cameras are swapped"), std::string::npos) << r.err;
}

TEST_F(RunCli, UndecodableFrameIsSkippedAndCounted) {
  const fs::path copy = TempDir("broken") / "session";
  fs::remove_all(copy);
  fs::copy(kSession, copy, fs::copy_options::recursive);
  std::ofstream(copy / "left_000003.jpg", std::ios::trunc) << "not a jpeg";
  const Outcome r =
      RunBinary({"run", "--replay", copy.string(), "--pace", "fast", "--max-frames", "8"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("frame 3 "), std::string::npos) << "the broken pair must be skipped";
  EXPECT_NE(r.err.find("1 decode failures"), std::string::npos) << r.err;
}

TEST_F(RunCli, SwappedCameraFilesWarnOnceNamingTheLikelyCause) {
  // The devices plugged in the other way round: each camera's frames are the other's. Faces
  // are found, no disparity is ever valid, and the run says why instead of "no face" forever.
  const fs::path copy = TempDir("swapped_files") / "session";
  fs::remove_all(copy);
  fs::copy(kSession, copy, fs::copy_options::recursive);
  for (int i = 0; i < 60; ++i) {
    char l[32], r[32];
    std::snprintf(l, sizeof l, "left_%06d.jpg", i);
    std::snprintf(r, sizeof r, "right_%06d.jpg", i);
    fs::rename(copy / l, copy / "swap.tmp");
    fs::rename(copy / r, copy / l);
    fs::rename(copy / "swap.tmp", copy / r);
  }
  const Outcome swapped =
      RunBinary({"run", "--replay", copy.string(), "--pace", "fast", "--max-frames", "60"});
  EXPECT_EQ(swapped.exit_code, 0) << swapped.err;
  const std::string warning = "gave a valid disparity in";
  const size_t at = swapped.err.find(warning);
  ASSERT_NE(at, std::string::npos) << swapped.err;
  EXPECT_EQ(swapped.err.find(warning, at + 1), std::string::npos) << "once: " << swapped.err;
  EXPECT_NE(swapped.err.find("cameras swapped"), std::string::npos) << swapped.err;
  // The same frames the right way round: no warning.
  const Outcome good =
      RunBinary({"run", "--replay", kSession.string(), "--pace", "fast", "--max-frames", "60"});
  EXPECT_EQ(good.exit_code, 0) << good.err;
  EXPECT_EQ(good.err.find(warning), std::string::npos) << good.err;
}

TEST_F(RunCli, AnnotateWritesPicturesAndRefusesToOverwrite) {
  const fs::path dir = TempDir("annotate") / "pictures";
  fs::remove_all(dir);
  const Outcome r = RunBinary({"run", "--replay", kSession.string(), "--pace", "fast",
                               "--max-frames", "2", "--annotate", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir / "frame_000000.png"));
  EXPECT_TRUE(fs::exists(dir / "frame_000001.png"));
  const Outcome again = RunBinary({"run", "--replay", kSession.string(), "--pace", "fast",
                                   "--max-frames", "2", "--annotate", dir.string()});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
}

}  // namespace
}  // namespace stereodist
