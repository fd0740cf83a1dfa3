#include "stereodist/io/session.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "stereodist/base/files.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

Manifest TestManifest() {
  Manifest m;
  for (int i = 0; i < 2; ++i) {
    m.cameras[i].name = i == 0 ? "cam L" : "cam R";
    m.cameras[i].device = "/dev/v4l/by-id/usb-test-video-index" + std::to_string(i);
    m.cameras[i].bus = "usb-0000:00:14.0-" + std::to_string(i + 1);
    m.cameras[i].pixel_format = "MJPG";
    m.cameras[i].width = 640;
    m.cameras[i].height = 480;
    m.cameras[i].fps = 30.0;
  }
  m.calibration = "calibration.yaml";
  m.timestamp_source = "start-of-exposure";
  m.extra = {{"generator", "test"}};
  return m;
}

Status AppendPair(SessionWriter* w, uint64_t id) {
  std::vector<uint8_t> l(100 + id, static_cast<uint8_t>(id)), r(50, 7);
  IndexCamera lm{id, static_cast<int64_t>(1000000000 + id * 33333333), ""};
  IndexCamera rm{id, static_cast<int64_t>(1000000000 + id * 33333333 + 1500000), ""};
  return w->Append(id, lm, l, "jpg", rm, r, "jpg");
}

TEST(Session, ManifestAndIndexRoundTrip) {
  fs::path dir = TempDir("roundtrip");
  auto w = SessionWriter::Create(dir, TestManifest(), false);
  ASSERT_TRUE(w) << w.error().message;
  for (uint64_t i = 0; i < 5; ++i) ASSERT_TRUE(AppendPair(w->get(), i));
  GroundTruthFace g{3, 0, 0.874, {-0.052, 0.021, 0.874}, {10, 20, 100, 120}};
  ASSERT_TRUE((*w)->AppendGroundTruth(g));
  w->reset();

  auto s = ReadSession(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_TRUE(s->warnings.empty());
  Manifest expected = TestManifest();
  expected.created_utc = s->manifest.created_utc;
  EXPECT_EQ(ToJson(s->manifest).dump(), ToJson(expected).dump());
  EXPECT_EQ(s->manifest.cameras[1].device, "/dev/v4l/by-id/usb-test-video-index1");
  EXPECT_EQ(s->manifest.timestamp_source, "start-of-exposure");
  EXPECT_FALSE(s->manifest.created_utc.empty());
  ASSERT_EQ(s->entries.size(), 5u);
  EXPECT_EQ(s->entries[4].cams[0].file, "left_000004.jpg");
  EXPECT_EQ(s->entries[4].cams[1].timestamp_ns, 1000000000 + 4 * 33333333 + 1500000);
  auto bytes = ReadFileBytes(dir / s->entries[4].cams[0].file);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(bytes->size(), 104u);
  ASSERT_EQ(s->ground_truth.count(3), 1u);
  EXPECT_DOUBLE_EQ(s->ground_truth[3][0].depth_m, 0.874);
  EXPECT_DOUBLE_EQ(s->ground_truth[3][0].box_px[3], 120.0);
}

TEST(Session, IndexLineFormatIsStable) {
  IndexEntry e{12,
               {IndexCamera{12, 400000000, "left_000012.jpg"},
                IndexCamera{13, 401500000, "right_000012.jpg"}}};
  EXPECT_EQ(FormatIndexLine(e), "12,12,400000000,left_000012.jpg,13,401500000,right_000012.jpg\n");
  auto back = ParseIndexLine("12,12,400000000,left_000012.jpg,13,401500000,right_000012.jpg", "x");
  ASSERT_TRUE(back);
  EXPECT_EQ(back->cams[1].sequence, 13u);
  auto bad = ParseIndexLine("12,12,abc,left.jpg,13,1,right.jpg", "index.csv:3");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message, "index.csv:3: left_timestamp_ns 'abc' is not a number");
  EXPECT_FALSE(ParseIndexLine("1,1,1,../etc/passwd,1,1,r.jpg", "x"));
}

TEST(Session, NeverOverwritesWithoutForce) {
  fs::path dir = TempDir("noforce");
  ASSERT_TRUE(SessionWriter::Create(dir, TestManifest(), false));
  auto again = SessionWriter::Create(dir, TestManifest(), false);
  ASSERT_FALSE(again);
  EXPECT_NE(again.error().message.find("--force"), std::string::npos);
  EXPECT_TRUE(SessionWriter::Create(dir, TestManifest(), true));
  // A folder that is not a session is never removed, even with force.
  fs::path other = TempDir("notasession");
  fs::create_directories(other);
  std::ofstream(other / "precious.txt") << "keep";
  EXPECT_FALSE(SessionWriter::Create(other, TestManifest(), true));
  EXPECT_TRUE(fs::exists(other / "precious.txt"));
}

TEST(Session, TornLastLineIsIgnoredWithWarning) {
  fs::path dir = TempDir("torn");
  {
    auto w = SessionWriter::Create(dir, TestManifest(), false);
    ASSERT_TRUE(w);
    for (uint64_t i = 0; i < 3; ++i) ASSERT_TRUE(AppendPair(w->get(), i));
  }
  std::ofstream(dir / kIndexFile, std::ios::app) << "3,3,1099999999,left_000003.jp";
  auto s = ReadSession(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->entries.size(), 3u);
  ASSERT_EQ(s->warnings.size(), 1u);
  EXPECT_NE(s->warnings[0].find("torn last line"), std::string::npos);
}

TEST(Session, CorruptMiddleLineIsAnErrorNamingFileAndLine) {
  fs::path dir = TempDir("corrupt");
  {
    auto w = SessionWriter::Create(dir, TestManifest(), false);
    ASSERT_TRUE(w);
    for (uint64_t i = 0; i < 3; ++i) ASSERT_TRUE(AppendPair(w->get(), i));
  }
  auto text = ReadFile(dir / kIndexFile);
  std::string t = *text;
  t.replace(t.find("\n1,1,") + 1, 3, "x,1");
  std::ofstream(dir / kIndexFile, std::ios::trunc) << t;
  auto s = ReadSession(dir);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(s.error().message.find("index.csv:3"), std::string::npos) << s.error().message;
}

TEST(Session, MissingOrBadManifest) {
  auto missing = ReadSession("/nonexistent/session");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("/nonexistent/session"), std::string::npos);
  fs::path dir = TempDir("badmanifest");
  fs::create_directories(dir);
  std::ofstream(dir / kManifestFile) << "{\"format_version\": 2, \"cameras\": {}}";
  auto s = ReadSession(dir);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("format_version 2"), std::string::npos);
}

// --force replaced any folder holding a manifest.json, even "{}".
TEST(Session, ForceReplacesOnlyAFormatV1Session) {
  fs::path dir = TempDir("force_v1");
  for (const char* manifest : {"{}", "not json", "{\"format_version\": 1}", "[1, 2]"}) {
    std::ofstream(dir / kManifestFile, std::ios::trunc) << manifest;
    std::ofstream(dir / "left_000000.jpg") << "frame";
    auto w = SessionWriter::Create(dir, TestManifest(), true);
    ASSERT_FALSE(w) << manifest;
    EXPECT_EQ(ExitCodeFor(w.error()), 2);
    EXPECT_NE(w.error().message.find(kManifestFile), std::string::npos) << w.error().message;
    EXPECT_NE(w.error().message.find("refusing"), std::string::npos) << w.error().message;
    EXPECT_TRUE(fs::exists(dir / "left_000000.jpg")) << manifest;
    EXPECT_EQ(*ReadFile(dir / kManifestFile), manifest);
  }
}

// Replacing a session deleted a user's notes and sub-folders with it; now
// anything that is not a session file stops the replacement, named, and nothing is removed.
TEST(Session, ForceRefusesWhenSomethingElseIsInside) {
  for (const char* extra : {"notes.txt", "sub", "left_000001.jpg.bak", "left_12.jpg"}) {
    fs::path dir = TempDir("force_extra");
    {
      auto w = SessionWriter::Create(dir, TestManifest(), false);
      ASSERT_TRUE(w);
      for (uint64_t i = 0; i < 3; ++i) ASSERT_TRUE(AppendPair(w->get(), i));
    }
    if (std::string(extra) == "sub") {
      fs::create_directories(dir / extra / "deeper");
    } else {
      std::ofstream(dir / extra) << "mine";
    }
    auto w = SessionWriter::Create(dir, TestManifest(), true);
    ASSERT_FALSE(w) << extra;
    EXPECT_EQ(w.error().code, ErrorCode::kInvalidArgument);
    EXPECT_NE(w.error().message.find((dir / extra).string()), std::string::npos)
        << w.error().message;
    EXPECT_TRUE(fs::exists(dir / extra));
    auto s = ReadSession(dir);
    ASSERT_TRUE(s) << s.error().message;
    EXPECT_EQ(s->entries.size(), 3u) << extra;
    fs::remove_all(dir);
  }
}

// What --force removes is exactly a session's files, stale frames and torn temporaries too.
TEST(Session, ForceRemovesEverySessionFileAndKeepsTheFolder) {
  fs::path dir = TempDir("force_clean");
  {
    auto w = SessionWriter::Create(dir, TestManifest(), false);
    ASSERT_TRUE(w);
    for (uint64_t i = 0; i < 5; ++i) ASSERT_TRUE(AppendPair(w->get(), i));
    ASSERT_TRUE((*w)->AppendGroundTruth({1, 0, 1.0, {0, 0, 1}, {1, 2, 3, 4}}));
  }
  for (const char* f :
       {"calibration.yaml", "depth_truth.pfm", ".left_000005.jpg.tmpAb12Cd", "right_1234567.png"}) {
    std::ofstream(dir / f) << "x";
  }
  auto w = SessionWriter::Create(dir, TestManifest(), true);
  ASSERT_TRUE(w) << w.error().message;
  ASSERT_TRUE(AppendPair(w->get(), 0));
  w->reset();
  std::vector<std::string> left;
  for (const auto& e : fs::directory_iterator(dir)) left.push_back(e.path().filename().string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"index.csv", "left_000000.jpg", "manifest.json",
                                            "right_000000.jpg"}));
}

TEST(Session, SessionFileNames) {
  for (const char* n : {"manifest.json", "index.csv", "ground_truth.csv", "calibration.yaml",
                        "depth_truth.pfm", "left_000000.jpg", "right_000123.png",
                        "left_1000000.jpg", ".index.csv.tmpXy12Zq", ".left_000001.png.tmp000000"}) {
    EXPECT_TRUE(IsSessionFileName(n)) << n;
  }
  for (const char* n :
       {"notes.txt", "left_00001.jpg", "left_000001.jpeg", "left_00000a.jpg", "middle_000001.jpg",
        ".notes.txt.tmpXy12Zq", "manifest.json~", ".index.csv.tmp", "left_.jpg", ""}) {
    EXPECT_FALSE(IsSessionFileName(n)) << n;
  }
}

// Manifest type errors showed "[json.exception.type_error.302]" without the
// key; every bad field is now one line naming the file and the key.
TEST(Session, ManifestErrorsNameTheKey) {
  struct Case {
    std::string pointer, value, expect;
  };
  const std::vector<Case> cases = {
      {"/cameras/left/width", "\"640\"", "key 'cameras.left.width' must be an integer"},
      {"/cameras/right/height", "1e12", "key 'cameras.right.height' must be an integer"},
      {"/cameras/right/height", "2334244", "key 'cameras.right.height' is 2334244, must be in"},
      {"/cameras/left/width", "0", "key 'cameras.left.width' is 0"},
      {"/cameras/left/name", "5", "key 'cameras.left.name' must be a string"},
      {"/cameras/left/fps", "\"30\"", "key 'cameras.left.fps' must be a number"},
      {"/cameras/left/fps", "0", "key 'cameras.left.fps' must be a frame rate"},
      {"/cameras/right/fps", "-30", "key 'cameras.right.fps' must be a frame rate"},
      {"/cameras/left/pixel_format", "\"H264\"", "key 'cameras.left.pixel_format' is 'H264'"},
      {"/kind", "\"movie\"", "key 'kind' is 'movie', expected sequence or calibration"},
      {"/kind", "[]", "key 'kind' must be a string, found an array"},
      {"/timestamp_source", "\"wallclock\"", "key 'timestamp_source' is 'wallclock'"},
      {"/created_utc", "{}", "key 'created_utc' must be a string"},
      {"/cameras/left", "7", "key 'cameras.left' must be an object"},
  };
  const nlohmann::json good = ToJson(TestManifest());
  for (const Case& c : cases) {
    nlohmann::json j = good;
    j[nlohmann::json::json_pointer(c.pointer)] = nlohmann::json::parse(c.value);
    auto m = ManifestFromJson(j, "s/manifest.json");
    ASSERT_FALSE(m) << c.pointer << " = " << c.value;
    EXPECT_EQ(ExitCodeFor(m.error()), 2);
    EXPECT_EQ(m.error().message.rfind("s/manifest.json: " + c.expect, 0), 0u) << m.error().message;
    EXPECT_EQ(m.error().message.find("json.exception"), std::string::npos) << m.error().message;
  }
  // Unknown fps (0) is left out when writing, and absent is fine when reading.
  Manifest m = TestManifest();
  m.cameras[0].fps = 0;
  EXPECT_FALSE(ToJson(m)["cameras"]["left"].contains("fps"));
  EXPECT_TRUE(ManifestFromJson(ToJson(m), "x"));
}

// PNG bytes of a w x h gray image.
std::vector<uint8_t> PngOf(int w, int h) {
  std::vector<uint8_t> b;
  cv::imencode(".png", cv::Mat(h, w, CV_8U, cv::Scalar(90)), b);
  return b;
}

// Width/height/pixel_format are checked against the frames.
TEST(Session, ManifestSizeAndFormatMustMatchTheFrames) {
  for (const char* what : {"size", "format"}) {
    fs::path dir = TempDir("frame_size");
    Manifest m = TestManifest();
    for (auto& c : m.cameras) c.pixel_format = "GREY";
    {
      auto w = SessionWriter::Create(dir, m, false);
      ASSERT_TRUE(w);
      const std::vector<uint8_t> ok = PngOf(640, 480);
      std::vector<uint8_t> right = ok;
      if (std::string(what) == "size") right = PngOf(320, 240);
      if (std::string(what) == "format") {
        cv::imencode(".jpg", cv::Mat(480, 640, CV_8U, cv::Scalar(90)), right);
      }
      ASSERT_TRUE((*w)->Append(0, {0, 1000, ""}, ok, "png", {0, 1000, ""}, right,
                               std::string(what) == "format" ? "jpg" : "png"));
    }
    auto s = ReadSession(dir);
    ASSERT_FALSE(s) << what;
    EXPECT_EQ(ExitCodeFor(s.error()), 2);
    const std::string& msg = s.error().message;
    EXPECT_NE(msg.find((dir / kManifestFile).string() + ": key 'cameras.right."), std::string::npos)
        << msg;
    EXPECT_NE(msg.find("right_000000."), std::string::npos) << msg;
    fs::remove_all(dir);
  }
  // Matching frames read.
  fs::path dir = TempDir("frame_size_ok");
  Manifest m = TestManifest();
  for (auto& c : m.cameras) c.pixel_format = "GREY";
  {
    auto w = SessionWriter::Create(dir, m, false);
    ASSERT_TRUE(w);
    ASSERT_TRUE((*w)->Append(0, {0, 1000, ""}, PngOf(640, 480), "png", {0, 1000, ""},
                             PngOf(640, 480), "png"));
  }
  EXPECT_TRUE(ReadSession(dir));
}

// A timestamp going back, or jumping far ahead, is a warning with the line.
TEST(Session, TimestampStepsBackOrJumpsAreWarningsWithTheLine) {
  fs::path dir = TempDir("timestamps");
  {
    auto w = SessionWriter::Create(dir, TestManifest(), false);
    ASSERT_TRUE(w);
    const std::vector<uint8_t> f(10, 1);
    const int64_t t[] = {1'000'000'000, 1'033'000'000,   1'020'000'000,
                         1'053'000'000, 100'000'000'000, 100'033'000'000};
    for (uint64_t i = 0; i < 6; ++i) {
      IndexCamera l{i, t[i], ""}, r{i, t[i] + 1000, ""};
      ASSERT_TRUE((*w)->Append(i, l, f, "jpg", r, f, "jpg"));
    }
  }
  auto s = ReadSession(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->entries.size(), 6u);
  const std::string index = (dir / kIndexFile).string();
  std::vector<std::string> expected = {
      index + ":4: left_timestamp_ns goes back 13.000 ms from the line before",
      index + ":4: right_timestamp_ns goes back 13.000 ms from the line before",
      index + ":6: left_timestamp_ns jumps 98947.000 ms ahead of the line before",
      index + ":6: right_timestamp_ns jumps 98947.000 ms ahead of the line before"};
  EXPECT_EQ(s->warnings, expected);
}

// A recorder killed with SIGKILL mid-write leaves a session that replays every complete frame.
TEST(Session, SigkilledWriterLeavesReplayableSession) {
  fs::path dir = TempDir("sigkill");
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    auto w = SessionWriter::Create(dir, TestManifest(), false);
    if (!w) ::_exit(3);
    for (uint64_t i = 0;; ++i) {
      if (!AppendPair(w->get(), i)) ::_exit(4);
      if (i == 20) {
        char c = 1;
        [[maybe_unused]] auto n = ::write(ready[1], &c, 1);
      }
    }
  }
  char c;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  ::usleep(20000);
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  auto s = ReadSession(dir);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_GE(s->entries.size(), 21u);
  for (const IndexEntry& e : s->entries) {
    for (const IndexCamera& cam : e.cams) {
      auto bytes = ReadFileBytes(dir / cam.file);
      ASSERT_TRUE(bytes) << cam.file;
      EXPECT_EQ(bytes->size(), cam.file[0] == 'l' ? 100 + e.pair_id : 50u) << cam.file;
    }
  }
}

// The calibration to use: the flag, else the config key, else the session's own file, else
// the file its manifest names (relative to the session).
TEST(ResolveCalibration, FlagThenConfigThenSession) {
  const fs::path dir = TempDir("resolve_calib");
  Session session;
  session.dir = dir;
  EXPECT_EQ(*ResolveCalibration("flag.yaml", "config.yaml", &session), fs::path("flag.yaml"));
  EXPECT_EQ(*ResolveCalibration("", "config.yaml", &session), fs::path("config.yaml"));
  // The manifest's file, relative to the session; an absolute one as it is.
  session.manifest.calibration = "rig.yaml";
  EXPECT_EQ(*ResolveCalibration("", "", &session), dir / "rig.yaml");
  session.manifest.calibration = "/etc/rig.yaml";
  EXPECT_EQ(*ResolveCalibration("", "", &session), fs::path("/etc/rig.yaml"));
  // The session's own calibration.yaml comes before the manifest's name.
  ASSERT_TRUE(WriteFileAtomic(dir / kSessionCalibrationFile, "%YAML:1.0\n", false));
  EXPECT_EQ(*ResolveCalibration("", "", &session), dir / kSessionCalibrationFile);
}

TEST(ResolveCalibration, NoneIsAnErrorSayingToPassCalib) {
  auto none = ResolveCalibration("", "", nullptr);
  ASSERT_FALSE(none.has_value());
  EXPECT_EQ(none.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(none.error().message, "no calibration: pass --calib FILE");
  Session session;
  session.dir = TempDir("resolve_calib_none");
  auto empty = ResolveCalibration("", "", &session);
  ASSERT_FALSE(empty.has_value());
  EXPECT_EQ(empty.error().message, (session.dir / "calibration.yaml").string() +
                                       ": the session has no calibration; pass --calib FILE");
}

}  // namespace
}  // namespace stereodist
