// The capture path's frame buffers: reused rather than allocated, wherever the image is
// dropped, and the same pixels as without the pool.
#include "stereodist/capture/frame_pool.h"

#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <thread>

#include "stereodist/capture/frame_decoder.h"

namespace stereodist {
namespace {

TEST(FramePool, AFreedBlockIsTheNextImagesMemory) {
  FramePool pool;
  const uchar* first = nullptr;
  {
    cv::Mat a;
    CreateFromPool(&pool, 480, 640, CV_8UC1, &a);
    first = a.data;
    a.setTo(7);
    EXPECT_EQ(pool.Stats().blocks_mapped, 1u);
    EXPECT_EQ(pool.Stats().bytes_in_use, 640u * 480u);
  }
  EXPECT_EQ(pool.Stats().bytes_in_use, 0u);
  EXPECT_EQ(pool.Stats().bytes_held, 640u * 480u);
  cv::Mat b;
  CreateFromPool(&pool, 480, 640, CV_8UC1, &b);
  EXPECT_EQ(b.data, first);
  EXPECT_EQ(pool.Stats().blocks_mapped, 1u);
  EXPECT_EQ(pool.Stats().blocks_reused, 1u);
  // Calling again on an image of that size from this pool keeps it.
  CreateFromPool(&pool, 480, 640, CV_8UC1, &b);
  EXPECT_EQ(b.data, first);
  EXPECT_EQ(pool.Stats().blocks_reused, 1u);
}

TEST(FramePool, ImagesDroppedOnAnotherThreadComeBack) {
  FramePool pool;
  std::vector<cv::Mat> images(6);
  for (cv::Mat& m : images) CreateFromPool(&pool, 480, 1280, CV_8UC1, &m);
  // Shared headers keep a block in use until the last one goes.
  cv::Mat view = images[0](cv::Rect(10, 10, 20, 20));
  std::thread([moved = std::move(images)]() mutable { moved.clear(); }).join();
  EXPECT_EQ(pool.Stats().bytes_held, 5u * 480u * 1280u);
  view.release();
  EXPECT_EQ(pool.Stats().bytes_held, 6u * 480u * 1280u);
  EXPECT_EQ(pool.Stats().bytes_in_use, 0u);
  // A steady stream of frames needs no new block.
  for (int i = 0; i < 100; ++i) {
    cv::Mat m;
    CreateFromPool(&pool, 480, 1280, CV_8UC1, &m);
  }
  EXPECT_EQ(pool.Stats().blocks_mapped, 6u);
}

TEST(FramePool, SmallImagesAndUserDataAreNotPooled) {
  FramePool pool;
  cv::Mat small;
  CreateFromPool(&pool, 10, 10, CV_8UC1, &small);
  small.setTo(1);
  EXPECT_EQ(pool.Stats().blocks_mapped, 0u);
  uint8_t data[16] = {};
  cv::Mat user(4, 4, CV_8UC1, data);
  user.allocator = &pool;
  cv::Mat copy;
  copy.allocator = &pool;
  user.copyTo(copy);
  EXPECT_EQ(copy.at<uint8_t>(3, 3), 0);
  EXPECT_EQ(pool.Stats().blocks_mapped, 0u);
}

TEST(FramePool, BlocksBeyondTheCapAreUnmapped) {
  FramePool pool(FramePool::kDefaultMinBlockBytes, FramePool::kDefaultMaxHeldBytes,
                 /*max_held_per_size=*/2);
  {
    std::vector<cv::Mat> images(5);
    for (cv::Mat& m : images) CreateFromPool(&pool, 480, 640, CV_8UC1, &m);
  }
  const FramePoolStats s = pool.Stats();
  EXPECT_EQ(s.blocks_mapped, 5u);
  EXPECT_EQ(s.blocks_unmapped, 3u);
  EXPECT_EQ(s.bytes_held, 2u * 640u * 480u);
}

TEST(FramePool, ReservedBlocksAreMappedAtOnceAndKeptBeyondTheCaps) {
  FramePool pool(FramePool::kDefaultMinBlockBytes, /*max_held_bytes=*/1,
                 /*max_held_per_size=*/1);
  ASSERT_TRUE(pool.Reserve(640 * 480, 6));
  EXPECT_EQ(pool.Stats().blocks_mapped, 6u);
  EXPECT_EQ(pool.Stats().bytes_held, 6u * 640u * 480u);
  {
    std::vector<cv::Mat> images(6);
    for (cv::Mat& m : images) CreateFromPool(&pool, 480, 640, CV_8UC1, &m);
    EXPECT_EQ(pool.Stats().blocks_mapped, 6u);  // all six from the reservation
    EXPECT_EQ(pool.Stats().blocks_reused, 6u);
    cv::Mat seventh;
    CreateFromPool(&pool, 480, 640, CV_8UC1, &seventh);  // beyond it: mapped, then unmapped
    EXPECT_EQ(pool.Stats().blocks_mapped, 7u);
  }
  const FramePoolStats s = pool.Stats();
  EXPECT_EQ(s.blocks_unmapped, 1u);  // the caps (1 block, 1 byte) hold for what is not reserved
  EXPECT_EQ(s.bytes_held, 6u * 640u * 480u);
  // A second reservation of the size adds to the first.
  ASSERT_TRUE(pool.Reserve(640 * 480, 2));
  EXPECT_EQ(pool.Stats().bytes_held, 8u * 640u * 480u);
  // Released, the blocks beyond what is still reserved and the caps go back to the kernel:
  // sources made one after another (a test program, a service that restarts its capture) do
  // not pile up reservations.
  pool.Release(640 * 480, 6);
  EXPECT_EQ(pool.Stats().bytes_held, 2u * 640u * 480u);
  pool.Release(640 * 480, 2);
  EXPECT_EQ(pool.Stats().bytes_held, 0u);
  EXPECT_EQ(pool.Stats().blocks_unmapped, 9u);
}

// YUYV with neutral chroma and Y = a pattern, `stride` bytes a row.
std::vector<uint8_t> Yuyv(int w, int h, int stride) {
  std::vector<uint8_t> buf(static_cast<size_t>(stride) * h, 0xEE);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      buf[y * stride + 2 * x] = static_cast<uint8_t>((x * 5 + y * 11) & 0xff);
      buf[y * stride + 2 * x + 1] = 128;
    }
  }
  return buf;
}

TEST(FramePool, DecodedFramesAreTheSameAndReuseBlocks) {
  FramePool pool;
  V4l2DeviceFormat f;
  f.pixel_format.fourcc = V4L2_PIX_FMT_YUYV;
  f.width = 640;
  f.height = 480;
  f.bytes_per_line = 1344;
  f.size_image = f.bytes_per_line * f.height;
  const std::vector<uint8_t> buf = Yuyv(640, 480, 1344);
  DecodeOptions plain, pooled;
  pooled.pool = &pool;
  auto want = DecodeFrame(f, buf.data(), buf.size(), plain);
  ASSERT_TRUE(want) << want.error().message;
  for (int i = 0; i < 20; ++i) {
    auto got = DecodeFrame(f, buf.data(), buf.size(), pooled);
    ASSERT_TRUE(got) << got.error().message;
    EXPECT_EQ(cv::norm(got->gray, want->gray, cv::NORM_INF), 0.0);
    EXPECT_EQ(got->gray.u->currAllocator, &pool);
    // The right frame: its packed rows deferred in a pool block, the Y of any row the same.
    auto deferred = DeferFrame(f, buf.data(), buf.size(), pooled);
    ASSERT_TRUE(deferred) << deferred.error().message;
    ASSERT_EQ(deferred->deferred.kind, EncodedImage::Kind::kYuyv);
    EXPECT_EQ(deferred->deferred.packed.u->currAllocator, &pool);
    ASSERT_TRUE(DecodeDeferredInPlace(&*deferred));
    EXPECT_EQ(cv::norm(deferred->gray, want->gray, cv::NORM_INF), 0.0);
  }
  // Grey and packed rows in flight at once, one block each, reused every frame after that.
  EXPECT_LE(pool.Stats().blocks_mapped, 3u);
  EXPECT_GE(pool.Stats().blocks_reused, 37u);
  EXPECT_EQ(pool.Stats().bytes_in_use, 0u);
}

}  // namespace
}  // namespace stereodist
