// Value types of the V4L2 layer and the decisions made before any ioctl: fourcc text, frame
// intervals, format printing, capability predicates, the pixel format choice, USB controllers.
#include "stereodist/capture/v4l2_format.h"

#include <gtest/gtest.h>

#include <cstring>
#include <sstream>

#include "stereodist/capture/device_list.h"
#include "stereodist/capture/v4l2_camera.h"
#include "stereodist/capture/v4l2_capability.h"
#include "stereodist/capture/v4l2_capture.h"

namespace stereodist {
namespace {

TEST(V4l2PixelFormat, RoundTripsFourcc) {
  EXPECT_EQ(V4l2PixelFormat::FromString("YUYV").fourcc, static_cast<uint32_t>(V4L2_PIX_FMT_YUYV));
  EXPECT_EQ(V4l2PixelFormat::FromString("MJPG").fourcc, static_cast<uint32_t>(V4L2_PIX_FMT_MJPEG));
  EXPECT_EQ(V4l2PixelFormat{V4L2_PIX_FMT_GREY}.ToString(), "GREY");
  EXPECT_EQ(V4l2PixelFormat{V4L2_PIX_FMT_Y16}.ToString(), "Y16");  // "Y16 " padded
  EXPECT_EQ(V4l2PixelFormat::FromString("Y16").fourcc, static_cast<uint32_t>(V4L2_PIX_FMT_Y16));
  EXPECT_TRUE(V4l2PixelFormat{V4L2_PIX_FMT_MJPEG}.IsJpeg());
  EXPECT_FALSE(V4l2PixelFormat{V4L2_PIX_FMT_YUYV}.IsJpeg());
  std::ostringstream os;
  os << V4l2PixelFormat{V4L2_PIX_FMT_MJPEG};
  EXPECT_EQ(os.str(), "MJPG");
}

TEST(V4l2Format, FrameIntervals) {
  v4l2_fract f = IntervalFromFps(30);
  EXPECT_EQ(f.numerator, 1u);
  EXPECT_EQ(f.denominator, 30u);
  f = IntervalFromFps(29.97);
  EXPECT_EQ(f.numerator, 100u);  // 1000/29970 reduced
  EXPECT_EQ(f.denominator, 2997u);
  EXPECT_NEAR(FpsFromInterval(f), 29.97, 1e-9);
  EXPECT_DOUBLE_EQ(FpsFromInterval(v4l2_fract{2, 25}), 12.5);
  EXPECT_DOUBLE_EQ(FpsFromInterval(v4l2_fract{0, 1}), 0.0);
}

TEST(V4l2Format, PrintsWhatTheDriverGave) {
  v4l2_pix_format pix{};
  pix.pixelformat = V4L2_PIX_FMT_YUYV;
  pix.width = 640;
  pix.height = 480;
  pix.bytesperline = 1280;
  pix.sizeimage = 614400;
  EXPECT_EQ(ToString(V4l2DeviceFormat::FromV4l2(pix)), "YUYV 640x480 (stride 1280, 614400 bytes)");
  pix.pixelformat = V4L2_PIX_FMT_MJPEG;
  pix.bytesperline = 0;
  pix.sizeimage = 307200;
  EXPECT_EQ(ToString(V4l2DeviceFormat::FromV4l2(pix)), "MJPG 640x480 (up to 307200 bytes)");
}

TEST(V4l2Capability, PredicatesUseDeviceCaps) {
  V4l2Capability c;
  std::strcpy(reinterpret_cast<char*>(c.raw.card), "HD Webcam C525");
  std::strcpy(reinterpret_cast<char*>(c.raw.bus_info), "usb-0000:00:14.0-2");
  // A UVC metadata node: the device has capture, this node only metadata.
  c.raw.capabilities =
      V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING | V4L2_CAP_DEVICE_CAPS;
  c.raw.device_caps = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;
  EXPECT_FALSE(c.IsCapture());
  EXPECT_TRUE(c.IsMetadata());
  EXPECT_TRUE(c.CanStream());
  c.raw.device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  EXPECT_TRUE(c.IsCapture());
  EXPECT_EQ(c.Card(), "HD Webcam C525");
  EXPECT_EQ(c.BusInfo(), "usb-0000:00:14.0-2");
  c.raw.device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_READWRITE;
  EXPECT_FALSE(c.CanStream());
}

const V4l2PixelFormat kMjpg{V4L2_PIX_FMT_MJPEG}, kYuyv{V4L2_PIX_FMT_YUYV}, kGrey{V4L2_PIX_FMT_GREY};

TEST(ChoosePixelFormat, AutoPrefersMjpegWhenBothCan) {
  auto f = ChoosePixelFormat("auto", {kYuyv, kMjpg}, {kMjpg, kYuyv}, "L", "R");
  ASSERT_TRUE(f);
  EXPECT_EQ(*f, kMjpg);
  f = ChoosePixelFormat("auto", {kYuyv, kMjpg}, {kYuyv, kGrey}, "L", "R");
  ASSERT_TRUE(f);
  EXPECT_EQ(*f, kYuyv);
  f = ChoosePixelFormat("auto", {kGrey}, {kGrey, kYuyv}, "L", "R");
  ASSERT_TRUE(f);
  EXPECT_EQ(*f, kGrey);
}

TEST(ChoosePixelFormat, NamesTheCameraThatLacksTheFormat) {
  auto f = ChoosePixelFormat("MJPG", {kYuyv, kMjpg}, {kYuyv}, "/dev/video0", "/dev/video2");
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().code, ErrorCode::kUnsupported);
  EXPECT_EQ(f.error().message, "/dev/video2: does not offer pixel format MJPG (offers YUYV)");
  f = ChoosePixelFormat("auto", {V4l2PixelFormat::FromString("RGB3")}, {kYuyv}, "/dev/a", "/dev/b");
  ASSERT_FALSE(f);
  EXPECT_NE(f.error().message.find("no format in common"), std::string::npos);
  f = ChoosePixelFormat("H264", {kYuyv}, {kYuyv}, "L", "R");
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().code, ErrorCode::kInvalidArgument);
  f = ChoosePixelFormat("mjpeg", {kMjpg}, {kMjpg}, "L", "R");
  ASSERT_TRUE(f);
  EXPECT_EQ(*f, kMjpg);
}

TEST(V4l2Errors, StreamonEnospcNamesUsbBandwidthAndWhatToDo) {
  Error e = StreamOnError("/dev/v4l/by-id/usb-cam-video-index0", -ENOSPC);
  EXPECT_EQ(e.code, ErrorCode::kBandwidth);
  EXPECT_EQ(e.message,
            "/dev/v4l/by-id/usb-cam-video-index0: VIDIOC_STREAMON failed: not enough USB "
            "bandwidth (ENOSPC) for this format, size and rate; use pixel_format MJPG, a lower "
            "size or frame rate, or plug the cameras into different USB controllers");
  e = StreamOnError("/dev/video0", -EINVAL);
  EXPECT_EQ(e.code, ErrorCode::kUnsupported);
  EXPECT_EQ(e.message, "/dev/video0: VIDIOC_STREAMON failed: EINVAL (Invalid argument)");
  e = V4l2IoctlError("/dev/video0", "VIDIOC_S_FMT", -EBUSY);
  EXPECT_EQ(e.code, ErrorCode::kBusy);
  EXPECT_EQ(e.message,
            "/dev/video0: VIDIOC_S_FMT failed: EBUSY (Device or resource busy); is "
            "another program using the camera?");
  e = V4l2IoctlError("/dev/video2", "VIDIOC_DQBUF", -ENODEV);
  EXPECT_EQ(e.code, ErrorCode::kNoDevice);
}

TEST(DeviceList, UsbControllerOfBusInfo) {
  EXPECT_EQ(UsbControllerOf("usb-0000:00:14.0-1"), "0000:00:14.0");
  EXPECT_EQ(UsbControllerOf("usb-0000:00:14.0-1.2"), "0000:00:14.0");
  EXPECT_EQ(UsbControllerOf("usb-xhci-hcd.1.auto-1"), "xhci-hcd.1.auto");
  EXPECT_EQ(UsbControllerOf("platform:vivid-000"), "");
}

TEST(DeviceList, TextNamesFormatsSizesRatesAndSharedControllers) {
  CaptureDeviceDescription a;
  a.node = "/dev/video0";
  a.name = "HD Webcam C525";
  a.driver = "uvcvideo";
  a.bus = "usb-0000:00:14.0-1";
  a.stable_paths = {"/dev/v4l/by-id/usb-046d_HD_Webcam_C525-video-index0"};
  V4l2FormatDescription mj;
  mj.pixel_format = kMjpg;
  mj.description = "Motion-JPEG";
  mj.sizes = {{640, 480, {30, 15}, false}, {1280, 720, {30}, false}};
  V4l2FormatDescription nv;
  nv.pixel_format = V4l2PixelFormat::FromString("NV12");
  a.formats = {mj, nv};
  CaptureDeviceDescription b = a;
  b.node = "/dev/video2";
  b.bus = "usb-0000:00:14.0-2";
  b.stable_paths = {};
  std::ostringstream os;
  PrintDeviceList({a, b}, os);
  EXPECT_EQ(os.str(),
            "/dev/video0: HD Webcam C525 (driver uvcvideo, bus usb-0000:00:14.0-1)\n"
            "  stable path: /dev/v4l/by-id/usb-046d_HD_Webcam_C525-video-index0\n"
            "  MJPG  Motion-JPEG\n"
            "        640x480 @ 30/15 fps\n"
            "        1280x720 @ 30 fps\n"
            "  other formats (not used by stereodist): NV12\n"
            "\n"
            "/dev/video2: HD Webcam C525 (driver uvcvideo, bus usb-0000:00:14.0-2)\n"
            "  stable path: none (no udev /dev/v4l links); use /dev/video2\n"
            "  MJPG  Motion-JPEG\n"
            "        640x480 @ 30/15 fps\n"
            "        1280x720 @ 30 fps\n"
            "  other formats (not used by stereodist): NV12\n"
            "\n"
            "Pick two cameras of the same model as --left and --right (or "
            "capture.left_device/right_device); prefer the stable paths, they survive "
            "replugging.\n"
            "Note: /dev/video0, /dev/video2 share USB controller 0000:00:14.0; two uncompressed "
            "streams rarely fit one USB 2 bus: use MJPG, or another controller.\n");
  auto j = DeviceListToJson({a});
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["usb_controller"], "0000:00:14.0");
  EXPECT_EQ(j[0]["formats"][0]["fourcc"], "MJPG");
  EXPECT_EQ(j[0]["formats"][0]["sizes"][0]["fps"][0], 30.0);
  EXPECT_EQ(j[0]["formats"][1]["usable"], false);
}

TEST(DeviceList, EmptyFolderListsNothing) {
  auto dir = std::filesystem::temp_directory_path() / "stereodist_devlist_empty";
  std::filesystem::create_directories(dir);
  EXPECT_TRUE(ListCaptureDevices(dir.string()).empty());
  std::ostringstream os;
  PrintDeviceList({}, os);
  EXPECT_EQ(os.str(), "No video capture devices found (no /dev/video* capture node).\n");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace stereodist
