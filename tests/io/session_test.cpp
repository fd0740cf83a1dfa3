#include "stereodist/io/session.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>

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

}  // namespace
}  // namespace stereodist
