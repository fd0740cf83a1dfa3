// In steady state the pipeline reuses its buffers instead of allocating per pair. A
// counting allocator (every malloc-family call of this test program, which operator new and
// cv::fastMalloc end in, counted per thread) counts the allocations of each pair after a
// warm-up. The disparity and the whole-face matching allocate nothing of their own any more
// (their workspaces); what is left is OpenCV's scratch inside the functions they call and in
// detection. Where the one-face pairs' ~250 come from (valgrind DHAT, bench-pair on a rendered
// 640x480 session, 2026-12-18; before the workspaces: ~690): GaussianBlur ~67 (its filter
// engine, six calls a face), matchTemplate ~58 (DFT plans, integral images), Sobel ~24, the
// detector's motion regions (morphologyEx, dilate, findContours, resize, absdiff) ~45, the
// cascade ~8, the rectifier's region remap ~12, the JPEG decoder ~4, the tracker's and
// detector's small vectors and the result's faces ~8. The bounds below are those counts with
// about 20 % headroom: a stage that allocated per face again (the disparity's map of covariance
// blocks alone made ~150 a pair) fails them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

#include "counting_allocator.h"
#include "stereodist/base/quantiles.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/stereo/face_motion.h"
#include "stereodist/stereo/roi_disparity.h"
#include "synth_eval.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

#define REQUIRE_COUNTING()                                                             \
  if (!testing::CountingAllocatorActive()) {                                           \
    GTEST_SKIP() << "sanitizer build: the sanitizer's allocator cannot be interposed"; \
  }
using testing::CountAllocations;

PipelineOptions Options(SyncMode mode) {
  PipelineOptions o = testing::RunDefaults();
  o.sync.mode = mode;
  return o;
}

struct Counts {
  std::vector<uint64_t> per_pair;  // after the warm-up
  int faces = 0;
  uint64_t Median() const {
    return static_cast<uint64_t>(
        Quantile(std::vector<double>(per_pair.begin(), per_pair.end()), 0.5));
  }
  uint64_t Max() const {
    return per_pair.empty() ? 0 : *std::max_element(per_pair.begin(), per_pair.end());
  }
};

// The allocations of each Process() of the session's pairs after `warmup` pairs, on one thread.
Counts CountSession(const fs::path& dir, const PipelineOptions& options, int warmup) {
  Counts c;
  cv::setNumThreads(1);  // OpenCV's work on this thread, where it is counted
  auto calib = LoadCalibration(dir / "calibration.yaml");
  EXPECT_TRUE(calib) << calib.error().message;
  if (!calib) return c;
  auto pipeline = FacePipeline::Create(*calib, options);
  auto source = OpenSessionReplay(dir, ReplayOptions{});
  EXPECT_TRUE(pipeline && source);
  if (!pipeline || !source || !(*source)->Start()) return c;
  int index = 0;
  while (auto pair = (*source)->Next(1000)) {
    Result<FrameResult> r = MakeError(ErrorCode::kInvalidArgument, "not run");
    const uint64_t n = CountAllocations([&] { r = (*pipeline)->Process(*pair); });
    EXPECT_TRUE(r) << r.error().message;
    if (!r) break;
    if (index++ < warmup) continue;
    c.per_pair.push_back(n);
    c.faces += static_cast<int>(r->faces.size());
  }
  return c;
}

// One face at 640x480, sync off (`run`'s default). Measured 2026-12-18: median 250, max 345.
TEST(PipelineAllocations, OneFaceSteadyStateIsBounded) {
  REQUIRE_COUNTING();
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  const Counts c = CountSession(dir, Options(SyncMode::kOff), 20);
  std::printf(
      "one face, sync off: %zu pairs, %d faces: allocations per pair median %llu, max %llu\n",
      c.per_pair.size(), c.faces, static_cast<unsigned long long>(c.Median()),
      static_cast<unsigned long long>(c.Max()));
  ASSERT_GE(c.faces, static_cast<int>(c.per_pair.size()) * 9 / 10) << "faces must be measured";
  EXPECT_LE(c.Median(), 300u);
}

// The same with sync interpolate: the right view's motion matched every pair adds a whole-face
// match (its GaussianBlur, matchTemplate and Sobel calls, ~130) and the rectifier's region
// remaps. Measured 2026-12-18: median 465, max 645 (on sync_skew_p8, +8 ms skew: 511, 640).
TEST(PipelineAllocations, SyncSteadyStateIsBounded) {
  REQUIRE_COUNTING();
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  const Counts c = CountSession(dir, Options(SyncMode::kInterpolate), 20);
  std::printf(
      "one face, sync interpolate: %zu pairs, %d faces: allocations per pair median %llu, "
      "max %llu\n",
      c.per_pair.size(), c.faces, static_cast<unsigned long long>(c.Median()),
      static_cast<unsigned long long>(c.Max()));
  ASSERT_GE(c.faces, static_cast<int>(c.per_pair.size()) * 9 / 10) << "faces must be measured";
  EXPECT_LE(c.Median(), 600u);
}

// The stages themselves: with a warm workspace a face's disparity and its whole-face match
// allocate only inside the OpenCV calls they make, far less than with a temporary workspace,
// and give the same results to the last bit. Measured 2026-12-18: MeasureFaceDisparity 159
// allocations alone, 93 warm (two GaussianBlur, one matchTemplate; before the workspace ~490 a
// pair); MatchFaceBetweenFrames 177 alone, 127 warm (four GaussianBlur, matchTemplate, two Sobel).
TEST(StageAllocations, WorkspacesReuseTheirBuffers) {
  REQUIRE_COUNTING();
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  cv::setNumThreads(1);
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib);
  auto rect = Rectifier::Create(*calib);
  ASSERT_TRUE(rect);
  auto source = OpenSessionReplay(dir, ReplayOptions{});
  ASSERT_TRUE(source && (*source)->Start());
  auto first = (*source)->Next(1000);
  auto second = (*source)->Next(1000);
  ASSERT_TRUE(first && second);
  cv::Mat l0, r0, l1;
  rect->RectifyPair(first->left.gray, first->right.gray, &l0, &r0);
  rect->Rectify(Side::kLeft, second->left.gray, &l1);
  auto session = ReadSession(dir);
  ASSERT_TRUE(session);
  const auto& gt = session->ground_truth.at(first->pair_id).at(0);
  const cv::Rect2d box(gt.box_px[0], gt.box_px[1], gt.box_px[2], gt.box_px[3]);
  const RectifiedPair pair(l0, r0);
  const StereoGeometry& g = rect->geometry();
  const double dmin = g.DisparityFromDepth(3.0), dmax = g.DisparityFromDepth(0.3);
  const RoiDisparityOptions o;

  FaceDisparity alone, warm;
  const uint64_t n_alone =
      CountAllocations([&] { alone = MeasureFaceDisparity(pair, box, dmin, dmax, o); });
  RoiDisparityWorkspace ws;
  MeasureFaceDisparity(pair, box, dmin, dmax, o, &ws);
  const uint64_t n_warm =
      CountAllocations([&] { warm = MeasureFaceDisparity(pair, box, dmin, dmax, o, &ws); });
  ASSERT_EQ(alone.status, DisparityStatus::kOk);
  EXPECT_EQ(warm.disparity_px, alone.disparity_px);
  EXPECT_EQ(warm.sigma_px, alone.sigma_px);
  EXPECT_EQ(warm.samples, alone.samples);

  const FaceMotionOptions mo;
  FaceMotion m_alone, m_warm;
  const uint64_t m_n_alone = CountAllocations([&] {
    m_alone = MatchFaceBetweenFrames(l0, l1, box, {0, 0}, mo);
  });
  FaceMotionWorkspace mws;
  MatchFaceBetweenFrames(l0, l1, box, {0, 0}, mo, &mws);
  const uint64_t m_n_warm = CountAllocations([&] {
    m_warm = MatchFaceBetweenFrames(l0, l1, box, {0, 0}, mo, &mws);
  });
  ASSERT_EQ(m_alone.status, FaceMotionStatus::kOk);
  EXPECT_EQ(m_warm.shift_px, m_alone.shift_px);
  EXPECT_EQ(m_warm.scale, m_alone.scale);
  EXPECT_EQ(m_warm.shift_sigma_px, m_alone.shift_sigma_px);

  std::printf(
      "MeasureFaceDisparity: %llu allocations alone, %llu with a warm workspace; "
      "MatchFaceBetweenFrames: %llu, %llu\n",
      static_cast<unsigned long long>(n_alone), static_cast<unsigned long long>(n_warm),
      static_cast<unsigned long long>(m_n_alone), static_cast<unsigned long long>(m_n_warm));
  EXPECT_LT(n_warm, n_alone);
  EXPECT_LT(m_n_warm, m_n_alone);
  EXPECT_LE(n_warm, 110u);
  EXPECT_LE(m_n_warm, 150u);
}

}  // namespace
}  // namespace stereodist
