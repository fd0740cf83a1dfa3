// What the live source decides before touching a camera: option validation and the one-line
// errors for paths that are missing or not V4L2 capture devices. Streaming itself is tested
// against the real kernel driver (vivid_test, label vivid).
#include "stereodist/capture/live_source.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "stereodist/capture/v4l2_device.h"
#include "test_util.h"

namespace stereodist {
namespace {

TEST(LiveOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(LiveOptions{}.IsValid(&why)) << why;
  EXPECT_EQ(LiveOptions{}.buffer_count, 3);
}

TEST(LiveOptions, InvalidFieldsAreNamed) {
  auto check = [](LiveOptions o, const std::string& field) {
    std::string why;
    EXPECT_FALSE(o.IsValid(&why)) << field;
    EXPECT_NE(why.find(field), std::string::npos) << why;
  };
  LiveOptions o;
  o.pixel_format = "H264";
  check(o, "pixel_format");
  o = {};
  o.buffer_count = 1;
  check(o, "buffer_count");
  o = {};
  o.fps = 0;
  check(o, "fps");
  o = {};
  o.pair_tolerance_ms = 0;
  check(o, "pair_tolerance_ms");
  o = {};
  o.reopen_backoff_max_ms = 10;
  check(o, "reopen_backoff_max_ms");
  o = {};
  o.controls.exposure = "shutter";
  check(o, "exposure");
  o = {};
  o.controls.power_line_frequency_hz = 55;
  check(o, "power_line_frequency_hz");
  o = {};
  o.left_device = o.right_device = "/dev/video0";
  check(o, "same device");
}

TEST(OpenLiveSource, MissingDeviceIsNotFound) {
  LiveOptions o;
  o.left_device = "/dev/stereodist-no-such-camera0";
  o.right_device = "/dev/stereodist-no-such-camera1";
  EXPECT_FALSE(LiveCamerasPresent(o));
  auto s = OpenLiveSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kNotFound);
  EXPECT_EQ(s.error().message, "/dev/stereodist-no-such-camera0: no such device");
}

TEST(OpenLiveSource, NotAV4l2DeviceIsOneLine) {
  LiveOptions o;
  o.left_device = "/dev/null";
  o.right_device = "/dev/zero";
  auto s = OpenLiveSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(s.error().message.rfind("/dev/null: not a V4L2 device", 0), 0u) << s.error().message;
  EXPECT_EQ(s.error().message.find('\n'), std::string::npos);

  auto dir = testing::TempDir("live_notdev");
  std::ofstream(dir / "video0") << "not a device";
  auto d = V4l2Device::Open((dir / "video0").string());
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(d.error().message.find("not a device node"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(OpenLiveSource, NeedsBothCameras) {
  LiveOptions o;
  o.left_device = "/dev/video0";
  auto s = OpenLiveSource(o);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("--right"), std::string::npos);
}

size_t OpenFdCount() {
  size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) ++n;
  return n;
}

// Every descriptor V4l2Device::Open makes is owned (UniqueFd): failed opens leak none.
TEST(V4l2Device, FailedOpensLeakNoDescriptor) {
  // The first open may leave one descriptor the libraries keep for the process (seen in a
  // clean-clone CI run: 8 vs 7); a leak per failed open would show as 49 more after 50.
  ASSERT_FALSE(V4l2Device::Open("/dev/null"));
  const size_t before = OpenFdCount();
  for (int i = 0; i < 50; ++i) {
    auto d = V4l2Device::Open("/dev/null");  // a character device, but QUERYCAP fails
    ASSERT_FALSE(d);
  }
  EXPECT_EQ(OpenFdCount(), before);
}

}  // namespace
}  // namespace stereodist
