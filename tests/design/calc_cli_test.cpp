// `stereodist calc` as a user runs it: the built binary, its exit codes and its output.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "stereodist/io/calibration.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::CountLines;
using testing::RunStereodist;

class CalcCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(testing::StereodistBinary())) {
      GTEST_SKIP() << "the stereodist binary is not built at " << testing::StereodistBinary();
    }
  }
};

nlohmann::json ParseJson(const std::string& s) {
  return nlohmann::json::parse(s, nullptr, /*allow_exceptions=*/false);
}

TEST_F(CalcCli, WorkedExampleSixMillimetreLensJson) {
  auto r = RunStereodist({"calc", "--focal-mm", "6", "--pixel-um", "3", "--baseline-mm", "60",
                          "--disparity-px", "30", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = ParseJson(r.out);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_NEAR(j["focal_px"].get<double>(), 2000.0, 1e-9);
  EXPECT_NEAR(j["depth_m"].get<double>(), 4.0, 1e-9);
  EXPECT_NEAR(j["depth_step_m"].get<double>(), 0.133, 0.0005);
  EXPECT_NEAR(j["sigma_depth_m"].get<double>(), 0.033, 0.0005);
  EXPECT_TRUE(j["hfov_deg"].is_null());
  EXPECT_TRUE(j["min_depth_m"].is_null());
}

TEST_F(CalcCli, WorkedExampleSensorWidthJson) {
  auto r =
      RunStereodist({"calc", "--focal-mm", "3.6", "--sensor-width-mm", "4.8", "--width-px", "1280",
                     "--baseline-mm", "100", "--distance-m", "1.5", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = ParseJson(r.out);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_NEAR(j["focal_px"].get<double>(), 960.0, 1e-9);
  EXPECT_NEAR(j["hfov_deg"].get<double>(), 67.38, 0.005);
  EXPECT_NEAR(j["disparity_px"].get<double>(), 64.0, 1e-9);
}

TEST_F(CalcCli, RoundTripThroughTheCommandLine) {
  auto fwd = RunStereodist({"calc", "--focal-px", "960", "--baseline-m", "0.1", "--distance-m",
                            "2.37", "--format", "json"});
  ASSERT_EQ(fwd.exit_code, 0) << fwd.err;
  double d = ParseJson(fwd.out)["disparity_px"].get<double>();
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", d);
  auto back = RunStereodist({"calc", "--focal-px", "960", "--baseline-m", "0.1", "--disparity-px",
                             buf, "--format", "json"});
  ASSERT_EQ(back.exit_code, 0) << back.err;
  EXPECT_NEAR(ParseJson(back.out)["depth_m"].get<double>(), 2.37, 1e-12);
}

TEST_F(CalcCli, TextOutputHasTheNumbersAndATable) {
  auto r = RunStereodist({"calc", "--focal-mm", "6", "--pixel-um", "3", "--baseline-mm", "60",
                          "--disparity-px", "30", "--max-disparity", "128"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("2000.0 px"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("4.000 m"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0.133 m"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0.033 m"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0.938 m"), std::string::npos) << r.out;  // 120 / 128
  EXPECT_NE(r.out.find("disparity_px"), std::string::npos) << r.out;
  EXPECT_TRUE(r.err.empty()) << r.err;
}

TEST_F(CalcCli, OnlyFocalLengthPrintsNullsInJson) {
  auto r = RunStereodist({"calc", "--focal-px", "700", "--width-px", "640", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = ParseJson(r.out);
  EXPECT_TRUE(j["depth_m"].is_null());
  EXPECT_TRUE(j["disparity_px"].is_null());
  EXPECT_NEAR(j["hfov_deg"].get<double>(), 2 * std::atan(320.0 / 700.0) * 180 / M_PI, 1e-9);
  EXPECT_TRUE(j["table"].empty());
}

TEST_F(CalcCli, CalibrationFileGivesFocalAndBaseline) {
  fs::path dir = testing::TempDir("calc_cli_calib");
  StereoCalibration c;
  c.image_size = cv::Size(640, 480);
  c.M1 = (cv::Mat_<double>(3, 3) << 800, 0, 320, 0, 800, 240, 0, 0, 1);
  c.M2 = c.M1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = c.D1.clone();
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -0.075, 0, 0);
  c.R1 = cv::Mat::eye(3, 3, CV_64F);
  c.R2 = cv::Mat::eye(3, 3, CV_64F);
  c.P1 = (cv::Mat_<double>(3, 4) << 800, 0, 320, 0, 0, 800, 240, 0, 0, 0, 1, 0);
  c.P2 = (cv::Mat_<double>(3, 4) << 800, 0, 320, -800 * 0.075, 0, 800, 240, 0, 0, 0, 1, 0);
  c.Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -320, 0, 1, 0, -240, 0, 0, 0, 800, 0, 0, 1 / 0.075, 0);
  ASSERT_TRUE(SaveCalibration(dir / "calib.yaml", c, false));
  auto r = RunStereodist({"calc", "--calib", (dir / "calib.yaml").string(), "--disparity-px", "40",
                          "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = ParseJson(r.out);
  EXPECT_NEAR(j["focal_px"].get<double>(), 800.0, 1e-9);
  EXPECT_NEAR(j["depth_m"].get<double>(), 800 * 0.075 / 40, 1e-9);
  EXPECT_NEAR(j["hfov_deg"].get<double>(), 2 * std::atan(320.0 / 800.0) * 180 / M_PI, 1e-9);
  EXPECT_NEAR(j["vfov_deg"].get<double>(), 2 * std::atan(240.0 / 800.0) * 180 / M_PI, 1e-9);
  // An explicit baseline overrides the file's.
  r = RunStereodist({"calc", "--calib", (dir / "calib.yaml").string(), "--baseline-mm", "150",
                     "--disparity-px", "40", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(ParseJson(r.out)["depth_m"].get<double>(), 800 * 0.150 / 40, 1e-9);
  // A missing calibration file is bad input naming the file.
  r = RunStereodist({"calc", "--calib", (dir / "nope.yaml").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("nope.yaml"), std::string::npos) << r.err;
  fs::remove_all(dir);
}

TEST_F(CalcCli, BadInputIsOneLineAndExitTwo) {
  struct Case {
    std::vector<std::string> args;
    const char* expected;  // part of the message
  };
  const std::vector<Case> cases = {
      {{"calc", "--focal-px", "2000", "--baseline-mm", "0", "--disparity-px", "30"},
       "--baseline-mm"},
      {{"calc", "--focal-px", "2000", "--baseline-mm", "-60", "--disparity-px", "30"},
       "--baseline-mm"},
      {{"calc", "--focal-px", "2000", "--baseline-mm", "60", "--disparity-px", "0"},
       "--disparity-px"},
      {{"calc", "--baseline-mm", "60", "--disparity-px", "30"}, "missing focal length"},
      {{"calc", "--focal-mm", "6", "--baseline-mm", "60"}, "--pixel-um"},
      {{"calc", "--focal-px", "2000", "--disparity-px", "30"}, "needs a baseline"},
      {{"calc", "--focal-px", "2000", "--baseline-mm", "60", "--baseline-m", "0.06"},
       "--baseline-m"},
      {{"calc", "--focal-px", "0"}, "--focal-px"},
      {{"calc", "--focal-px", "abc"}, "--focal-px"},
      {{"calc", "--focal-px", "2000", "--format", "xml"}, "--format"},
      {{"calc", "--focal-px", "2000", "--sigma-d", "0"}, "--sigma-d"},
      {{"calc", "--focal-px", "2000", "--plot", "x.svg"}, "baseline"},
  };
  for (const Case& c : cases) {
    auto r = RunStereodist(c.args);
    std::string joined;
    for (const auto& a : c.args) joined += a + " ";
    EXPECT_EQ(r.exit_code, 2) << joined << "\n" << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << joined << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << joined << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << joined << "\n" << r.out;
  }
}

// Extreme values printed overflowed results (null depth, a 1e+299 px table)
// with exit 0; each is now refused naming its flag.
TEST_F(CalcCli, ExtremeValuesAreRefusedNamingTheFlag) {
  struct Case {
    std::vector<std::string> args;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {{"--focal-px", "1e308", "--baseline-m", "0.06", "--disparity-px", "1"}, "--focal-px"},
      {{"--focal-px", "700", "--baseline-m", "1e308", "--disparity-px", "1"}, "--baseline"},
      {{"--focal-px", "700", "--baseline-mm", "60", "--distance-m", "1e-300"}, "--distance-m"},
      {{"--focal-px", "700", "--baseline-mm", "60", "--max-disparity", "1e300"}, "--max-disparity"},
      {{"--focal-px", "700", "--baseline-mm", "60", "--disparity-px", "1e-320"}, "--disparity-px"},
      {{"--focal-px", "700", "--width-px", "2000000000"}, "--width-px"},
      {{"--focal-px", "700", "--baseline-mm", "60", "--sigma-d", "1e300"}, "--sigma-d"},
      {{"--focal-mm", "1e300", "--pixel-um", "3"}, "--focal-mm"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"calc"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    args.insert(args.end(), {"--format", "json"});
    auto r = RunStereodist(args);
    std::string joined;
    for (const auto& a : args) joined += a + " ";
    EXPECT_EQ(r.exit_code, 2) << joined << "\n" << r.out;
    EXPECT_EQ(CountLines(r.err), 1) << joined << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << joined << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << joined << "\n" << r.out;
  }
  // Large but real values still compute, with finite numbers.
  auto ok = RunStereodist({"calc", "--focal-px", "20000", "--baseline-m", "2", "--distance-m",
                           "1000", "--max-disparity", "4096", "--format", "json"});
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  const auto j = ParseJson(ok.out);
  for (const char* k :
       {"depth_m", "disparity_px", "depth_step_m", "sigma_depth_m", "min_depth_m"}) {
    EXPECT_TRUE(j[k].is_number()) << k << ": " << ok.out;
  }
  EXPECT_NEAR(j["disparity_px"].get<double>(), 40.0, 1e-9);
}

TEST_F(CalcCli, PlotIsWrittenAndNotOverwrittenWithoutForce) {
  fs::path dir = testing::TempDir("calc_cli_plot");
  const std::vector<std::string> base = {
      "calc", "--focal-mm", "6", "--pixel-um", "3", "--baseline-mm", "60", "--disparity-px", "30"};
  for (const char* name : {"design.png", "design.svg"}) {
    std::vector<std::string> args = base;
    args.insert(args.end(), {"--plot", (dir / name).string()});
    auto r = RunStereodist(args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_GT(fs::file_size(dir / name), 1000u) << name;
    auto again = RunStereodist(args);
    EXPECT_EQ(again.exit_code, 2) << name;
    EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
    args.push_back("--force");
    EXPECT_EQ(RunStereodist(args).exit_code, 0) << name;
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace stereodist
