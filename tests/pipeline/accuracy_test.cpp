// Acceptance on synthetic sequences (issue 3): a 640x480 rig, f about 600 px, 60 mm baseline,
// a face on a head-shaped card over 0.4..2.5 m, sensor noise, gain difference, JPEG.
#include <gtest/gtest.h>

#include <cstdlib>

#include "synth_eval.h"

namespace stereodist {
namespace {

PipelineOptions SynthOptions() {
  PipelineOptions o;
  o.depth.min_m = 0.3;
  o.depth.max_m = 3.0;
  return o;
}

TEST(Accuracy, OneFaceAgainstGroundTruth) {
  const auto dir = testing::SynthSession("one_face");
  if (!std::filesystem::exists(dir / "index.csv")) GTEST_SKIP() << dir << " was not generated";
  const testing::EvalResult ev =
      testing::EvaluateSession(dir, SynthOptions(), std::getenv("SD_VERBOSE"));
  ev.Print("one face");
  ASSERT_GT(ev.frames, 0);
  EXPECT_GE(ev.FoundFraction(), 0.97);
  EXPECT_LE(ev.RelErrorQuantile(0.5), 0.003);
  EXPECT_LE(ev.RelErrorQuantile(0.95), 0.01);
  EXPECT_GE(ev.WithinTwoSigma(), 0.90);
  EXPECT_LE(ev.WithinTwoSigma(), 0.99);
}

}  // namespace
}  // namespace stereodist
