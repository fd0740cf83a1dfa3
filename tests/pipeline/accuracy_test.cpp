// Acceptance on synthetic sequences (issue 3): a 640x480 rig, f about 600 px, 60 mm baseline,
// a face on a head-shaped card moving over 0.4..2.5 m, sensor noise, a gain difference between
// the cameras and JPEG; ground truth from the renderer. Tolerances are the issue's.
#include <gtest/gtest.h>

#include <cstdlib>
#include <map>
#include <set>

#include "stereodist/pipeline/output.h"
#include "synth_eval.h"

namespace stereodist {
namespace {

bool Verbose() { return std::getenv("STEREODIST_VERBOSE") != nullptr; }

TEST(Accuracy, OneFaceAgainstGroundTruth) {
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  const testing::EvalResult ev = testing::EvaluateSession(dir, testing::RunDefaults(), Verbose());
  ev.Print("one face");
  ASSERT_GT(ev.frames, 0);
  EXPECT_GE(ev.FoundFraction(), 0.97);
  EXPECT_LE(ev.RelErrorQuantile(0.5), 0.003);
  EXPECT_LE(ev.RelErrorQuantile(0.95), 0.01);
  EXPECT_GE(ev.WithinTwoSigma(), 0.90);
  EXPECT_LE(ev.WithinTwoSigma(), 0.99);
}

// The temporal filter keeps the accuracy (and its sigma stays honest).
TEST(Accuracy, OneFaceWithTheTemporalFilter) {
  const auto dir = testing::SynthSession("one_face");
  REQUIRE_SESSION(dir);
  PipelineOptions o = testing::RunDefaults();
  o.filter.enabled = true;
  const testing::EvalResult ev = testing::EvaluateSession(dir, o, Verbose());
  ev.Print("one face, filtered");
  EXPECT_GE(ev.FoundFraction(), 0.97);
  EXPECT_LE(ev.RelErrorQuantile(0.5), 0.003);
  EXPECT_LE(ev.RelErrorQuantile(0.95), 0.01);
  EXPECT_GE(ev.WithinTwoSigma(), 0.90);
}

TEST(Accuracy, TwoFacesEachWithItsOwnDepth) {
  const auto dir = testing::SynthSession("two_faces");
  REQUIRE_SESSION(dir);
  const testing::EvalResult ev = testing::EvaluateSession(dir, testing::RunDefaults(), Verbose());
  ev.Print("two faces");
  ASSERT_GT(ev.frames, 0);
  EXPECT_GE(ev.FoundFraction(), 0.97);
  EXPECT_LE(ev.RelErrorQuantile(0.5), 0.003);
  EXPECT_LE(ev.RelErrorQuantile(0.95), 0.01);
  // Both faces in most frames, with distinct ids, largest box first.
  int both = 0;
  for (const FrameResult& r : ev.results) {
    if (r.faces.size() < 2) continue;
    ++both;
    EXPECT_NE(r.faces[0].id, r.faces[1].id);
    EXPECT_GE(r.faces[0].box.area(), r.faces[1].box.area());
  }
  EXPECT_GE(both, static_cast<int>(0.95 * ev.frames));
}

// Two runs over the same sequence print identical output.
TEST(Accuracy, TwoRunsPrintIdenticalOutput) {
  const auto dir = testing::SynthSession("two_faces");
  REQUIRE_SESSION(dir);
  const testing::EvalResult a = testing::EvaluateSession(dir, testing::RunDefaults());
  const testing::EvalResult b = testing::EvaluateSession(dir, testing::RunDefaults());
  ASSERT_EQ(a.results.size(), b.results.size());
  ASSERT_GT(a.results.size(), 0u);
  for (size_t i = 0; i < a.results.size(); ++i) {
    EXPECT_EQ(FormatJsonl(a.results[i]), FormatJsonl(b.results[i])) << "pair " << i;
    EXPECT_EQ(FormatText(a.results[i]), FormatText(b.results[i])) << "pair " << i;
  }
}

}  // namespace
}  // namespace stereodist
