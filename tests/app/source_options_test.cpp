// Source selection: which flags pick which source, conflicts, the fallback replay with a note
// on stderr, and one-line errors for bad input.
#include "stereodist/app/source_options.h"

#include <gtest/gtest.h>

#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
const fs::path kCalibData = fs::path(STEREODIST_TEST_DATA_DIR) / "opencv-stereo-calib";

TEST(SourceOptions, SelectedFollowsTheFlags) {
  SourceOptions o;
  EXPECT_EQ(o.Selected(), "");
  o.replay_dir = "x";
  EXPECT_EQ(o.Selected(), "replay");
  o = {};
  o.right_images = "r*.png";
  EXPECT_EQ(o.Selected(), "images");
  o = {};
  o.image_list = "l.xml";
  EXPECT_EQ(o.Selected(), "list");
  o = {};
  o.left_device = "/dev/video0";
  EXPECT_EQ(o.Selected(), "live");
}

TEST(SourceOptions, FlagsParse) {
  CLI::App app;
  SourceOptions o;
  AddSourceFlags(&app, &o);
  const char* argv[] = {"t", "--left", "/dev/video0", "--right", "/dev/video1", "--max-frames",
                        "5", "--pace", "realtime",    "--loop"};
  app.parse(10, const_cast<char**>(argv));
  EXPECT_EQ(o.left_device, "/dev/video0");
  EXPECT_EQ(o.right_device, "/dev/video1");
  EXPECT_EQ(o.max_frames, 5);
  EXPECT_EQ(o.pace, "realtime");
  EXPECT_TRUE(o.loop);
}

TEST(OpenSource, ConflictingSourcesAreRejected) {
  SourceOptions o;
  o.replay_dir = "somewhere";
  o.left_device = "/dev/video0";
  auto s = OpenSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("alternatives"), std::string::npos);
}

TEST(OpenSource, HalfAPairIsAnError) {
  SourceOptions o;
  o.left_device = "/dev/video0";
  auto s = OpenSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "--left needs --right");
  o = {};
  o.left_images = "l*.png";
  s = OpenSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "--left-images needs --right-images");
}

TEST(OpenSource, NothingGivenAndNothingConfiguredIsOneLine) {
  SourceOptions o;
  auto s = OpenSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("no frame source"), std::string::npos);
  EXPECT_EQ(s.error().message.find('\n'), std::string::npos);
}

TEST(OpenSource, ImageListReplay) {
  SourceOptions o;
  o.image_list = (kCalibData / "stereo_calib.xml").string();
  o.max_frames = 2;
  auto s = OpenSource(o);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_FALSE((*s)->IsLive());
}

TEST(OpenSource, AbsentCamerasFallBackToTheConfiguredReplayWithANote) {
  // The fallback is a recorded session; write a tiny one from the calibration images.
  auto dir = testing::TempDir("srcopt_fallback");
  {
    SourceOptions rec;
    rec.image_list = (kCalibData / "stereo_calib.xml").string();
    rec.keep_stored = true;
    rec.max_frames = 2;
    auto src = OpenSource(rec);
    ASSERT_TRUE(src) << src.error().message;
    ASSERT_TRUE((*src)->Start());
    Manifest m;
    m.cameras = (*src)->Cameras();
    auto w = SessionWriter::Create(dir / "session", m, false);
    ASSERT_TRUE(w) << w.error().message;
    for (;;) {
      auto p = (*src)->Next(1000);
      if (!p) break;
      ASSERT_TRUE((*w)->Append(p->pair_id, {p->left.sequence, p->left.timestamp_ns, ""},
                               p->left.stored, p->left.stored_ext,
                               {p->right.sequence, p->right.timestamp_ns, ""}, p->right.stored,
                               p->right.stored_ext));
    }
  }
  SourceOptions o;
  o.live.left_device = "/dev/stereodist-absent0";
  o.live.right_device = "/dev/stereodist-absent1";
  o.fallback_replay = (dir / "session").string();
  ::testing::internal::CaptureStderr();
  auto s = OpenSource(o);
  std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_FALSE((*s)->IsLive());
  EXPECT_NE(err.find("not both present"), std::string::npos) << err;
  EXPECT_NE(err.find("replaying " + o.fallback_replay), std::string::npos) << err;
  fs::remove_all(dir);
}

TEST(OpenSource, BadPaceIsNamed) {
  SourceOptions o;
  o.image_list = (kCalibData / "stereo_calib.xml").string();
  o.pace = "slow";
  auto s = OpenSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "--pace 'slow': expected realtime or fast");
}

}  // namespace
}  // namespace stereodist
