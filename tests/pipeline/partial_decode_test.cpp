// Issue 13: the pipeline decodes a deferred right frame only in the rows its face regions read
// (and a deferred left frame in full, into its own buffer). On the rendered MJPEG sessions that
// gives the same output, byte for byte, as whole frames decoded by the source, even with every row
// it did not decode overwritten; the rows it decoded are the full decode's bit for bit; a right
// frame that fails where it is decoded is a decode failure: the pair is skipped and counted.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "stereodist/base/files.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/output.h"
#include "stereodist/pipeline/runner.h"
#include "synth_eval.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

void CompareWithWholeFrames(const fs::path& dir, const PipelineOptions& options) {
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib) << calib.error().message;
  auto whole = FacePipeline::Create(*calib, options);
  auto partial = FacePipeline::Create(*calib, options);
  ASSERT_TRUE(whole && partial);
  (*partial)->set_scramble_undecoded_rows(true);
  auto a = OpenSessionReplay(dir, ReplayOptions{});
  auto b = OpenSessionReplay(dir, ReplayOptions{});
  ASSERT_TRUE(a && b);
  ASSERT_TRUE((*b)->DeferRightDecoding());
  ASSERT_TRUE((*b)->DeferLeftDecoding());  // as `run` asks: the pipeline decodes both
  ASSERT_TRUE((*a)->Start());
  ASSERT_TRUE((*b)->Start());
  int pairs = 0, faces = 0;
  int64_t rows_decoded = 0, rows_total = 0;
  for (;;) {
    auto pa = (*a)->Next(1000);
    auto pb = (*b)->Next(1000);
    ASSERT_EQ(pa.has_value(), pb.has_value());
    if (!pa) break;
    ASSERT_TRUE(pb->right.gray.empty()) << "the right frame comes undecoded";
    ASSERT_FALSE(pb->right.deferred.empty());
    ASSERT_TRUE(pb->left.gray.empty()) << "the left frame comes undecoded";
    ASSERT_FALSE(pb->left.deferred.empty());
    auto ra = (*whole)->Process(*pa);
    auto rb = (*partial)->Process(*pb);
    ASSERT_TRUE(ra && rb);
    ASSERT_EQ(FormatJsonl(*ra), FormatJsonl(*rb)) << "pair " << pa->pair_id;
    ++pairs;
    faces += static_cast<int>(ra->faces.size());
    const cv::Mat& part = (*partial)->right_decoded();
    for (const cv::Range& r : (*partial)->right_rows_decoded()) {
      ASSERT_EQ(cv::norm(part.rowRange(r), pa->right.gray.rowRange(r), cv::NORM_INF), 0.0)
          << "pair " << pa->pair_id << " rows " << r.start << ".." << r.end;
      rows_decoded += r.size();
    }
    rows_total += pa->right.gray.rows;
  }
  std::printf(
      "%s: %d pairs, %d faces, identical JSONL; %.1f %% of the right frames' rows decoded\n",
      dir.filename().c_str(), pairs, faces, 100.0 * rows_decoded / rows_total);
  EXPECT_GE(pairs, 90);
  EXPECT_GE(faces, pairs) << "faces must be measured for the comparison to mean something";
  EXPECT_LT(rows_decoded, rows_total) << "the right frames were not decoded in part";
}

TEST(PipelinePartialDecode, OneFaceGivesTheSameJsonlAsWholeFrames) {
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  CompareWithWholeFrames(dir, testing::RunDefaults());
}

TEST(PipelinePartialDecode, TwoFacesGiveTheSameJsonlAsWholeFrames) {
  const auto dir = testing::SynthSession("two_faces");
  REQUIRE_SESSION(dir);
  CompareWithWholeFrames(dir, testing::RunDefaults());
}

// The filter's and the coasting's state too: the same through a whole run.
TEST(PipelinePartialDecode, FilteredRunGivesTheSameJsonl) {
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  PipelineOptions o = testing::RunDefaults();
  o.filter.enabled = true;
  CompareWithWholeFrames(dir, o);
}

// A right frame cut short has a valid header, so the source hands it on; the pipeline finds the
// damage in the face rows: the pair is skipped and counted as a decode failure (issue 10), the
// run goes on.
TEST(PipelinePartialDecode, RightFrameFailingWhereDecodedIsSkippedAndCounted) {
  const auto src_dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(src_dir);
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("partial_decode_" + std::to_string(::getpid())) / "session";
  fs::remove_all(dir.parent_path());
  fs::create_directories(dir.parent_path());
  fs::copy(src_dir, dir, fs::copy_options::recursive);
  auto session = ReadSession(dir);
  ASSERT_TRUE(session);
  const fs::path broken = dir / session->entries.at(3).cams[1].file;
  fs::resize_file(broken, fs::file_size(broken) / 8);
  auto calib = LoadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calib);
  auto pipeline = FacePipeline::Create(*calib, testing::RunDefaults());
  ASSERT_TRUE(pipeline);
  ReplayOptions ro;
  ro.max_frames = 8;
  auto source = OpenSessionReplay(dir, ro);
  ASSERT_TRUE(source);
  ASSERT_TRUE((*source)->DeferRightDecoding());
  RunOptions run;
  run.newest_only = false;
  std::vector<uint64_t> frames;
  size_t faces = 0;
  auto summary = RunPipeline(
      source->get(), pipeline->get(), run,
      [&](const FrameResult& r) {
        frames.push_back(r.frame);
        faces += r.faces.size();
      },
      nullptr);
  ASSERT_TRUE(summary);
  EXPECT_FALSE(summary->error) << summary->error->message;
  EXPECT_EQ(summary->decode_failures, 1u);
  EXPECT_EQ(summary->drops.decode, 1u);
  EXPECT_EQ((*source)->Stats().decode_failures, 1u) << "counted where /metrics and MQTT read it";
  EXPECT_EQ(frames, (std::vector<uint64_t>{0, 1, 2, 4, 5, 6, 7}));
  EXPECT_GE(faces, 6u) << "the face must be measured, or nothing was decoded";
  fs::remove_all(dir.parent_path());
}

}  // namespace
}  // namespace stereodist
