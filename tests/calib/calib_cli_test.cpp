// The calibration commands end to end through the stereodist binary: record (plain and
// --calibration), calibrate, check-calib; their bad-input contract (one line, exit 2, nothing
// written).
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "board_render.h"
#include "session_builder.h"
#include "stereodist/base/files.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::RunCommand;
using testing::StereodistBinary;

const std::string kData = std::string(STEREODIST_TEST_DATA_DIR) + "/opencv-stereo-calib";
const char* kIds[] = {"01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"};

using testing::CountLines;

std::vector<uint8_t> Bytes(const fs::path& p) { return *ReadFileBytes(p); }

// A session holding OpenCV's sample pairs as recorded JPEGs.
fs::path SampleSession(const fs::path& dir) {
  Manifest m = testing::TwoCameraManifest("MJPG", 640, 480, "opencv sample");
  m.kind = "calibration";
  m.timestamp_source = "synthetic";
  testing::SessionBuilder session(dir, m, 33'000'000);
  EXPECT_TRUE(session.ok()) << session.error();
  for (const char* i : kIds) {
    EXPECT_TRUE(session.Add(testing::OpenCvSample("left", i), testing::OpenCvSample("right", i)))
        << session.error();
  }
  return dir;
}

std::vector<uint8_t> Png(const cv::Mat& m) {
  std::vector<uint8_t> b;
  cv::imencode(".png", m, b);
  return b;
}

// A rendered calibration recording as a person makes it: the board held still for three
// frames at each of `poses` places, moved in between (a frame without it).
fs::path HeldBoardSession(const fs::path& dir, int poses, BoardSpec b = BoardSpec(),
                          double min_visible = 1.0) {
  b.square_mm = 25;
  testing::RenderRig rig;
  Manifest m;
  m.timestamp_source = "synthetic";
  for (auto& c : m.cameras) {
    c.name = "rendered";
    c.pixel_format = "GREY";
    c.width = 640;
    c.height = 480;
  }
  auto w = SessionWriter::Create(dir, m, false);
  EXPECT_TRUE(w);
  uint64_t id = 0;
  cv::Mat blank(480, 640, CV_8U, cv::Scalar(120));
  auto add = [&](const cv::Mat& l, const cv::Mat& r) {
    IndexCamera lm{id, static_cast<int64_t>(id) * 33'333'333, ""}, rm = lm;
    EXPECT_TRUE((*w)->Append(id, lm, Png(l), "png", rm, Png(r), "png"));
    ++id;
  };
  for (const auto& pose : testing::RandomStereoPoses(b, rig, poses, 3, min_visible)) {
    for (int k = 0; k < 3; ++k) {
      testing::RenderStyle s;
      s.blur_sigma_px = 0.8;
      s.noise_sigma = 1.5;
      s.seed = static_cast<uint32_t>(id + 1);
      cv::Mat l = testing::RenderBoard(b, rig.left, pose, s);
      s.seed += 5000;
      add(l, testing::RenderBoard(b, rig.right, rig.RightPose(pose), s));
    }
    add(blank, blank);
  }
  return dir;
}

std::vector<nlohmann::json> JsonLines(const std::string& out) {
  std::vector<nlohmann::json> v;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << line;
    v.push_back(j);
  }
  return v;
}

class CalibCli : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::TempDir("calib_cli"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string B() const { return StereodistBinary(); }
  // Runs a command that must fail on bad input: exit 2, one line on stderr naming `what`.
  void ExpectBadInput(const std::string& cmd, const std::string& what) {
    auto r = RunCommand(cmd);
    EXPECT_EQ(r.exit_code, 2) << cmd << "\n" << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << cmd << "\n" << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << cmd << "\n" << r.err;
  }
  fs::path dir_;
};

// Acceptance through the binary: OpenCV's image list, all 13 pairs, stereo RMS <= 0.45 px,
// rectified mean |dy| <= 0.15 px; the file is a valid calibration with its metadata.
TEST_F(CalibCli, CalibratesOpenCvImageList) {
  const fs::path out = dir_ / "calib.yaml", png = dir_ / "report.png";
  auto r = RunCommand(B() + " calibrate --image-list " + kData +
                      "/stereo_calib.xml --board 9x6 --square-mm 25 --format json --out " +
                      out.string() + " --report " + png.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["views_used"], 13);
  EXPECT_EQ(j["views_given"], 13);
  EXPECT_LE(j["stereo_rms_px"].get<double>(), 0.45);
  EXPECT_LE(j["epipolar_dy_px"]["mean"].get<double>(), 0.15);
  EXPECT_EQ(j["verdict"], "good");
  EXPECT_EQ(j["depth_uncertainty"].size(), 3u);
  EXPECT_EQ(j["views"].size(), 13u);
  auto c = LoadCalibration(out);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->image_size, cv::Size(640, 480));
  EXPECT_NEAR(c->BaselineM() * 1e3, j["baseline_mm"].get<double>(), 1e-6);
  EXPECT_EQ(c->metadata["board"], "9x6");
  EXPECT_EQ(c->metadata["square_mm"], "25");
  EXPECT_EQ(c->metadata["views_used"], "13");
  EXPECT_FALSE(c->metadata["calibrated_utc"].empty());
  EXPECT_EQ(c->metadata["camera_left_name"], "image files");
  cv::Mat pic = cv::imread(png.string());
  EXPECT_EQ(pic.size(), cv::Size(1280, 960));
}

TEST_F(CalibCli, NeverOverwritesWithoutForceAndReportsInText) {
  const fs::path out = dir_ / "calib.yaml";
  ASSERT_TRUE(WriteFileAtomic(out, "precious\n", false));
  ExpectBadInput(B() + " calibrate --image-list " + kData +
                     "/stereo_calib.xml --board 9x6 --square-mm 25 --out " + out.string(),
                 "--force");
  EXPECT_EQ(*ReadFile(out), "precious\n");
  auto r = RunCommand(B() + " calibrate --image-list " + kData +
                      "/stereo_calib.xml --board 9x6 --square-mm 25 --force --out " + out.string());
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(LoadCalibration(out));
  // The text report names every quantity a person needs to judge the calibration.
  for (const char* key :
       {"RMS, camera alone", "stereo RMS", "focal fx", "baseline", "rectified |dy|", "95%",
        "depth uncertainty", "0.5 m", "1 m", "2 m", "from the calibration", "calibration sigma",
        "jackknife over 13 views", "per-view RMS", "left01.jpg+right01.jpg", "verdict: good",
        "poor coverage of the image corners"}) {
    EXPECT_NE(r.out.find(key), std::string::npos) << key << "\n" << r.out;
  }
}

TEST_F(CalibCli, BadInputIsOneLineExitTwoAndWritesNothing) {
  const fs::path out = dir_ / "calib.yaml";
  const std::string list = " --image-list " + kData + "/stereo_calib.xml --out " + out.string();
  ExpectBadInput(B() + " calibrate" + list + " --board 9x6 --square-mm 0", "--square-mm");
  ExpectBadInput(B() + " calibrate" + list + " --board 9x6 --square-mm -25", "--square-mm");
  ExpectBadInput(B() + " calibrate" + list + " --board 9x6", "--square-mm");
  ExpectBadInput(B() + " calibrate" + list + " --board 6x6 --square-mm 25", "90 degrees");
  ExpectBadInput(B() + " calibrate" + list + " --board charuco:12x9 --square-mm 25", "--marker-mm");
  ExpectBadInput(B() + " calibrate" + list + " --board charuco:12x9 --square-mm 25 --marker-mm 30",
                 "--marker-mm");
  ExpectBadInput(B() + " calibrate" + list +
                     " --board charuco:12x9 --square-mm 25 --marker-mm 18 --aruco-dict DICT_9X9",
                 "--aruco-dict");
  ExpectBadInput(B() + " calibrate" + list + " --board 9x6 --square-mm 25 --marker-mm 18",
                 "ChArUco");
  ExpectBadInput(B() + " calibrate" + list +
                     " --board 9x6 --square-mm 25 --reject-outliers "
                     "--keep-outliers",
                 "contradict");
  ExpectBadInput(B() + " calibrate" + list + " --board nine --square-mm 25", "--board");
  // A wrong board size: no board of that size in any view (three pairs are enough to show).
  ExpectBadInput(B() + " calibrate --left-images '" + kData + "/left0[1-3].jpg' --right-images '" +
                     kData + "/right0[1-3].jpg' --out " + out.string() +
                     " --board 7x4 --square-mm 25",
                 "no 7x4 board");
  // No board at all.
  const std::string face = std::string(STEREODIST_TEST_DATA_DIR) + "/faces/grace_hopper.jpg";
  ExpectBadInput(B() + " calibrate --left-images " + face + " --right-images " + face +
                     " --board 9x6 --square-mm 25 --out " + out.string(),
                 "no 9x6 board");
  // One camera missing frames: a glob with fewer right images, a session missing a frame.
  ExpectBadInput(B() + " calibrate --left-images '" + kData + "/left*.jpg' --right-images '" +
                     kData + "/right0*.jpg' --board 9x6 --square-mm 25 --out " + out.string(),
                 "missing frames");
  const fs::path session = SampleSession(dir_ / "session");
  fs::remove(session / "right_000005.jpg");
  ExpectBadInput(
      B() + " calibrate " + session.string() + " --board 9x6 --square-mm 25 --out " + out.string(),
      "right_000005.jpg");
  ExpectBadInput(B() + " calibrate --board 9x6 --square-mm 25 --out " + out.string(), "no input");
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(CalibCli, CalibratesASessionAndChecksIt) {
  const fs::path session = SampleSession(dir_ / "session");
  const fs::path out = dir_ / "calib.yaml";
  auto r = RunCommand(B() + " calibrate " + session.string() +
                      " --board 9x6 --square-mm 25 --format json --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["views_used"], 13);
  EXPECT_EQ(nlohmann::json::parse(r.out)["calibration_sigma"]["source"], "estimated");
  // The same rig: OK, by board corners and by matched features.
  auto ok = RunCommand(B() + " check-calib --calib " + out.string() + " " + session.string() +
                       " --board 9x6 --format json");
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  auto j = nlohmann::json::parse(ok.out);
  EXPECT_EQ(j["verdict"], "OK");
  EXPECT_EQ(j["method"], "board");
  EXPECT_LE(j["dy_px"]["mean"].get<double>(), 0.15);
  // The rows' bias is within the calibration's own uncertainty: noise, not drift.
  EXPECT_EQ(j["drift"]["state"], "noise") << ok.out;
  EXPECT_EQ(j["drift"]["calibration_uncertainty"], "estimated");
  EXPECT_GT(j["drift"]["calibration_sigma_px"].get<double>(), 0.0);
  auto feat = RunCommand(B() + " check-calib --calib " + out.string() + " " + session.string() +
                         " --format json");
  ASSERT_EQ(feat.exit_code, 0) << feat.err;
  auto jf = nlohmann::json::parse(feat.out);
  EXPECT_EQ(jf["verdict"], "OK") << feat.out;
  EXPECT_EQ(jf["method"], "features");
  // A rig that has shifted: the right camera tilted by 0.5 degrees about the baseline
  // (about 4.6 px of vertical offset at f = 530 px).
  auto calib = LoadCalibration(out);
  ASSERT_TRUE(calib);
  cv::Mat tilt;
  cv::Rodrigues(cv::Vec3d(0.5 * CV_PI / 180, 0, 0), tilt);
  calib->R = tilt * calib->R;
  ASSERT_TRUE(ComputeRectification(&*calib));
  const fs::path shifted = dir_ / "shifted.yaml";
  ASSERT_TRUE(SaveCalibration(shifted, *calib, false));
  for (const char* method : {" --board 9x6", ""}) {
    auto bad = RunCommand(B() + " check-calib --calib " + shifted.string() + " " +
                          session.string() + method);
    EXPECT_EQ(bad.exit_code, 1) << method << bad.out << bad.err;
    EXPECT_NE(bad.out.find("verdict: RECALIBRATE"), std::string::npos) << method << bad.out;
    EXPECT_NE(bad.out.find("DRIFT, the rig has moved"), std::string::npos) << method << bad.out;
  }
}

TEST_F(CalibCli, CheckCalibBadInput) {
  const fs::path session = SampleSession(dir_ / "session");
  ExpectBadInput(
      B() + " check-calib --calib " + (dir_ / "none.yaml").string() + " " + session.string(),
      "none.yaml");
  // A calibration for another image size.
  StereoCalibration c;
  c.M1 = (cv::Mat_<double>(3, 3) << 300, 0, 160, 0, 300, 120, 0, 0, 1);
  c.M2 = c.M1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = c.D1.clone();
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -0.06, 0, 0);
  c.image_size = {320, 240};
  ASSERT_TRUE(ComputeRectification(&c));
  const fs::path small = dir_ / "small.yaml";
  ASSERT_TRUE(SaveCalibration(small, c, false));
  ExpectBadInput(B() + " check-calib --calib " + small.string() + " " + session.string(),
                 "320x240");
}

TEST_F(CalibCli, RecordStoresFramesUnchangedAndNeverOverwrites) {
  const fs::path src = SampleSession(dir_ / "src"), out = dir_ / "rec";
  auto r = RunCommand(B() + " record --replay " + src.string() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("recorded 13 pairs"), std::string::npos) << r.out;
  auto s = ReadSession(out);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->manifest.kind, "sequence");
  EXPECT_EQ(s->manifest.cameras[0].name, "opencv sample");
  EXPECT_EQ(s->manifest.cameras[0].pixel_format, "MJPG");
  EXPECT_FALSE(s->manifest.created_utc.empty());
  EXPECT_EQ(s->manifest.extra["stopped"], "end of input");
  ASSERT_EQ(s->entries.size(), 13u);
  for (size_t i = 0; i < 13; ++i) {
    EXPECT_EQ(Bytes(out / s->entries[i].cams[0].file), Bytes(kData + "/left" + kIds[i] + ".jpg"))
        << i;
    EXPECT_EQ(Bytes(out / s->entries[i].cams[1].file), Bytes(kData + "/right" + kIds[i] + ".jpg"))
        << i;
  }
  ExpectBadInput(B() + " record --replay " + src.string() + " --out " + out.string(), "--force");
  EXPECT_EQ(ReadSession(out)->entries.size(), 13u);
  auto again = RunCommand(B() + " record --replay " + src.string() +
                          " --max-frames 4 --force --out " + out.string());
  EXPECT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(ReadSession(out)->entries.size(), 4u);
  // A folder that is not a session is never replaced.
  const fs::path other = dir_ / "other";
  fs::create_directories(other);
  ASSERT_TRUE(WriteFileAtomic(other / "notes.txt", "mine", false));
  ExpectBadInput(B() + " record --replay " + src.string() + " --force --out " + other.string(),
                 "not a stereodist session");
  EXPECT_TRUE(fs::exists(other / "notes.txt"));
}

TEST_F(CalibCli, RecordStopsCleanlyOnSigint) {
  const fs::path src = SampleSession(dir_ / "src"), out = dir_ / "rec";
  // A background job of a non-interactive shell starts with SIGINT ignored: the signal counts
  // only once `record` has installed its handler, so it is sent 1.5 s after the first pairs
  // are in the index (a sanitizer build can take longer than 1.5 s to get there).
  const std::string index = (out / "index.csv").string();
  auto r =
      RunCommand("(" + B() + " record --replay " + src.string() + " --pace realtime --loop --out " +
                 out.string() + " & p=$!; for i in $(seq 600); do [ \"$(wc -l < " + index +
                 " 2> /dev/null || echo 0)\" -ge 3 ] && break; sleep 0.1; done; sleep 1.5; "
                 "kill -INT $p; wait $p)");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  auto s = ReadSession(out);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_TRUE(s->warnings.empty());
  EXPECT_GE(s->entries.size(), 20u);  // ~30 pairs/s for 1.5 s
  EXPECT_EQ(s->manifest.extra["stopped"], "interrupted");
  EXPECT_EQ(s->manifest.extra["pairs_recorded"].get<size_t>(), s->entries.size());
}

TEST_F(CalibCli, RecordCalibrationKeepsStillNewViewsThenCalibrates) {
  const fs::path src = HeldBoardSession(dir_ / "held", 10), out = dir_ / "calib_session";
  auto r = RunCommand(B() + " record --calibration --board 9x6 --square-mm 25 --replay " +
                      src.string() + " --format jsonl --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto lines = JsonLines(r.out);
  ASSERT_FALSE(lines.empty());
  int views = 0;
  for (const auto& j : lines) {
    if (j["event"] != "view") continue;
    ++views;
    EXPECT_EQ(j["views"], views);
    for (const char* k : {"x", "y", "size", "skew"}) {
      EXPECT_GE(j["coverage"][k].get<double>(), 0.0);
      EXPECT_LE(j["coverage"][k].get<double>(), 1.0);
    }
  }
  const auto& done = lines.back();
  EXPECT_EQ(done["event"], "done");
  EXPECT_EQ(done["views"], views);
  // Each held pose gives one view (its second frame: the first has nothing still to compare
  // with, the third is the same view again), unless it resembles one already kept.
  EXPECT_GE(views, 8);
  EXPECT_LE(views, 10);
  auto s = ReadSession(out);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->manifest.kind, "calibration");
  EXPECT_EQ(static_cast<int>(s->entries.size()), views);
  EXPECT_EQ(s->manifest.extra["board"]["cols"], 9);
  EXPECT_EQ(s->manifest.extra["board"]["square_mm"], 25.0);
  for (const auto& e : s->entries) EXPECT_EQ(e.pair_id % 4, 1u) << e.pair_id;

  // The recording calibrates (board and square size from its manifest) to the rendered rig.
  const fs::path calib = dir_ / "calib.yaml";
  auto c =
      RunCommand(B() + " calibrate " + out.string() + " --format json --out " + calib.string());
  ASSERT_EQ(c.exit_code, 0) << c.err;
  auto j = nlohmann::json::parse(c.out);
  EXPECT_LT(j["stereo_rms_px"].get<double>(), 0.1);
  EXPECT_NEAR(j["baseline_mm"].get<double>(), 60.0, 0.06);
  EXPECT_NEAR(j["cameras"][0]["fx_px"].get<double>(), 600.0, 0.6);
}

// A ChArUco board, partly out of view: `record --calibration` keeps its views and stores the
// board in the manifest, from which `calibrate` takes it.
TEST_F(CalibCli, RecordsAndCalibratesAChArUcoBoard) {
  auto board = ParseBoardSize("charuco:12x9");
  ASSERT_TRUE(board);
  board->marker_mm = 17.5;
  const fs::path src = HeldBoardSession(dir_ / "held", 10, *board, 0.6), out = dir_ / "charuco";
  auto r = RunCommand(B() +
                      " record --calibration --board charuco:12x9 --square-mm 25 --marker-mm 17.5 "
                      "--replay " +
                      src.string() + " --format jsonl --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto s = ReadSession(out);
  ASSERT_TRUE(s);
  EXPECT_GE(s->entries.size(), 6u);
  EXPECT_EQ(s->manifest.extra["board"]["name"], "charuco:12x9");
  EXPECT_EQ(s->manifest.extra["board"]["marker_mm"], 17.5);
  EXPECT_EQ(s->manifest.extra["board"]["aruco_dictionary"], "DICT_5X5_100");
  const fs::path calib = dir_ / "charuco.yaml";
  auto c =
      RunCommand(B() + " calibrate " + out.string() + " --format json --out " + calib.string());
  ASSERT_EQ(c.exit_code, 0) << c.err;
  auto j = nlohmann::json::parse(c.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << c.out;
  EXPECT_EQ(j["board"], "charuco:12x9");
  EXPECT_LT(j["stereo_rms_px"].get<double>(), 0.1);
  auto loaded = LoadCalibration(calib);
  ASSERT_TRUE(loaded) << loaded.error().message;
  EXPECT_EQ(loaded->metadata["board"], "charuco:12x9");
  EXPECT_EQ(loaded->metadata["marker_mm"], "17.5");
  // Baseline of the rendered rig within 0.5 % (few views).
  EXPECT_NEAR(loaded->BaselineM(), 0.06, 0.003);
}

TEST_F(CalibCli, RecordCalibrationStopsAtMaxViews) {
  const fs::path src = HeldBoardSession(dir_ / "held", 5), out = dir_ / "calib_session";
  auto r = RunCommand(B() + " record --calibration --board 9x6 --max-views 3 --replay " +
                      src.string() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("recorded 3 calibration views"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("max views reached"), std::string::npos) << r.out;
  EXPECT_EQ(ReadSession(out)->entries.size(), 3u);
  // Coverage bars on stderr.
  EXPECT_NE(r.err.find("Skew  ["), std::string::npos) << r.err;
}

TEST_F(CalibCli, RecordBadInput) {
  const fs::path src = SampleSession(dir_ / "src"), out = dir_ / "rec";
  const std::string base = B() + " record --replay " + src.string() + " --out " + out.string();
  ExpectBadInput(base + " --calibration --board 6x6", "90 degrees");
  ExpectBadInput(base + " --calibration --board charuco:12x9 --square-mm 25", "--marker-mm");
  ExpectBadInput(base + " --calibration --board 9x6 --aruco-dict DICT_4X4_50", "ChArUco");
  ExpectBadInput(base + " --calibration", "--board");
  ExpectBadInput(base + " --board 9x6", "--calibration");
  ExpectBadInput(base + " --max-views 3", "--calibration");
  ExpectBadInput(base + " --calibration --board 9x6 --square-mm -1", "--square-mm");
  ExpectBadInput(B() + " record --replay " + (dir_ / "nope").string() + " --out " + out.string(),
                 "nope");
  EXPECT_FALSE(fs::exists(out / "index.csv"));
}

// `record --replay S --out S --force` deleted the session it was reading.
// Every spelling of the source, or a place inside it, is refused and S is left as it was.
TEST_F(CalibCli, WritersRefuseTheirOwnSource) {
  const fs::path src = SampleSession(dir_ / "src");
  fs::create_symlink(src, dir_ / "link");
  const std::string before = *ReadFile(src / kIndexFile);
  for (const std::string& out : {src.string(), src.string() + "/", (dir_ / "link").string(),
                                 (dir_ / "x" / ".." / "src").string(), (src / "copy").string()}) {
    ExpectBadInput(B() + " record --replay " + src.string() + " --force --out " + out,
                   "--replay " + src.string());
  }
  // calibrate --out / --report inside the session it reads.
  ExpectBadInput(B() + " calibrate " + src.string() + " --board 9x6 --square-mm 25 --out " +
                     (src / "calib.yaml").string(),
                 "lies inside --replay");
  ExpectBadInput(B() + " calibrate " + src.string() + " --board 9x6 --square-mm 25 --out " +
                     (dir_ / "c.yaml").string() + " --report " + (src / "r.png").string(),
                 "--report");
  // record from image files into the folder holding them.
  ExpectBadInput(B() + " record --left-images '" + (src / "left_*.jpg").string() +
                     "' --right-images '" + (src / "right_*.jpg").string() + "' --force --out " +
                     src.string(),
                 "--left-images");
  EXPECT_FALSE(fs::exists(dir_ / "c.yaml"));
  EXPECT_FALSE(fs::exists(src / "copy"));
  EXPECT_EQ(*ReadFile(src / kIndexFile), before);
  auto s = ReadSession(src);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->entries.size(), 13u);
  EXPECT_EQ(Bytes(src / s->entries[12].cams[1].file), Bytes(kData + "/right14.jpg"));
}

// --force took any folder with a manifest.json for a session (even "{}"),
// and replacing a real one deleted whatever else a user kept in it.
TEST_F(CalibCli, ForceReplacesOnlyASessionAndOnlyItsFiles) {
  const fs::path src = SampleSession(dir_ / "src");
  const fs::path fake = dir_ / "fake";
  fs::create_directories(fake);
  std::ofstream(fake / kManifestFile) << "{}";
  std::ofstream(fake / "thesis.tex") << "mine";
  ExpectBadInput(B() + " record --replay " + src.string() + " --force --out " + fake.string(),
                 (fake / kManifestFile).string());
  EXPECT_TRUE(fs::exists(fake / "thesis.tex"));

  const fs::path out = dir_ / "rec";
  ASSERT_EQ(
      RunCommand(B() + " record --replay " + src.string() + " --out " + out.string()).exit_code, 0);
  fs::create_directories(out / "photos");
  std::ofstream(out / "photos" / "a.jpg") << "mine";
  ExpectBadInput(
      B() + " record --replay " + src.string() + " --max-frames 2 --force --out " + out.string(),
      (out / "photos").string());
  EXPECT_TRUE(fs::exists(out / "photos" / "a.jpg"));
  EXPECT_EQ(ReadSession(out)->entries.size(), 13u);
  fs::remove_all(out / "photos");
  std::ofstream(out / "notes.txt") << "mine";
  ExpectBadInput(
      B() + " record --replay " + src.string() + " --max-frames 2 --force --out " + out.string(),
      (out / "notes.txt").string());
  fs::remove(out / "notes.txt");
  // Only session files left: replaced, and no frame of the longer recording remains.
  auto r = RunCommand(B() + " record --replay " + src.string() + " --max-frames 2 --force --out " +
                      out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadSession(out)->entries.size(), 2u);
  EXPECT_FALSE(fs::exists(out / "left_000002.jpg"));
}

// --square-mm far outside a real board, the missing session, check-calib's
// thresholds: one line naming the argument, exit 2.
TEST_F(CalibCli, ArgumentsOutOfRangeAreNamed) {
  const fs::path src = SampleSession(dir_ / "src"), out = dir_ / "c.yaml";
  for (const char* mm : {"0.0001", "25000", "nan"}) {
    ExpectBadInput(B() + " calibrate " + src.string() + " --board 9x6 --square-mm " + mm +
                       " --out " + out.string(),
                   "--square-mm");
    ExpectBadInput(B() + " record --calibration --board 9x6 --square-mm " + mm + " --replay " +
                       src.string() + " --out " + (dir_ / "r").string(),
                   "--square-mm");
  }
  // The missing session is what is wrong, not the missing --board.
  ExpectBadInput(B() + " calibrate " + (dir_ / "nope").string() + " --out " + out.string(),
                 (dir_ / "nope").string() + ": no such session directory");
  EXPECT_FALSE(fs::exists(out));

  StereoCalibration c;
  c.M1 = (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 500, 240, 0, 0, 1);
  c.M2 = c.M1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = c.D1.clone();
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -0.06, 0, 0);
  c.image_size = {640, 480};
  ASSERT_TRUE(ComputeRectification(&c));
  ASSERT_TRUE(SaveCalibration(out, c, false));
  const std::string check = B() + " check-calib --calib " + out.string() + " " + src.string();
  ExpectBadInput(check + " --ok-px -1", "--ok-px");
  ExpectBadInput(check + " --ok-px 0", "--ok-px");
  ExpectBadInput(check + " --fail-px nan", "--fail-px");
  ExpectBadInput(check + " --fail-px 1e9", "--fail-px");
  ExpectBadInput(check + " --ok-px 2 --fail-px 1", "--ok-px 2");

  // A calibration written in mm without `units: mm` (a 60 m baseline).
  {
    cv::FileStorage fs((dir_ / "mm.yaml").string(), cv::FileStorage::WRITE);
    fs << "image_width" << 640 << "image_height" << 480;
    fs << "M1" << c.M1 << "D1" << c.D1 << "M2" << c.M2 << "D2" << c.D2 << "R" << c.R << "T"
       << cv::Mat(c.T * 1000.0);
  }
  ExpectBadInput(B() + " check-calib --calib " + (dir_ / "mm.yaml").string() + " " + src.string(),
                 "units: mm");
}

// The same runtime failure exits with the same code in record and run (an
// output that cannot be created is a runtime failure, 1); bad input stays 2 in both.
TEST_F(CalibCli, RecordAndRunShareTheExitCodes) {
  const fs::path src = SampleSession(dir_ / "src");
  const fs::path blocker = dir_ / "blocker";
  std::ofstream(blocker) << "a file, not a folder";
  const std::string demo = std::string(STEREODIST_SOURCE_DIR) + "/config/demo";
  auto rec = RunCommand(B() + " record --replay " + src.string() + " --out " +
                        (blocker / "session").string());
  auto run = RunCommand(B() + " run --replay " + demo + " --max-frames 1 --annotate " +
                        (blocker / "annotated").string());
  EXPECT_EQ(rec.exit_code, 1) << rec.err;
  EXPECT_EQ(run.exit_code, 1) << run.err;
  EXPECT_NE(rec.err.find((blocker / "session").string()), std::string::npos) << rec.err;
  auto rec_bad = RunCommand(B() + " record --replay " + (dir_ / "nope").string() + " --out " +
                            (dir_ / "r").string());
  auto run_bad = RunCommand(B() + " run --replay " + (dir_ / "nope").string());
  EXPECT_EQ(rec_bad.exit_code, 2) << rec_bad.err;
  EXPECT_EQ(run_bad.exit_code, 2) << run_bad.err;
}

}  // namespace
}  // namespace stereodist
