#include "stereodist/service/metrics.h"

#include <gtest/gtest.h>

namespace stereodist::service {
namespace {

TEST(Histogram, CumulativeBucketsSumAndCount) {
  Histogram h({0.01, 0.1});
  h.Observe(0.005);
  h.Observe(0.05);
  h.Observe(0.05);
  h.Observe(2.0);
  std::string out;
  h.Render("x_seconds", "stage=\"a\"", &out);
  EXPECT_EQ(out,
            "x_seconds_bucket{stage=\"a\",le=\"0.01\"} 1\n"
            "x_seconds_bucket{stage=\"a\",le=\"0.1\"} 3\n"
            "x_seconds_bucket{stage=\"a\",le=\"+Inf\"} 4\n"
            "x_seconds_sum{stage=\"a\"} 2.105\n"
            "x_seconds_count{stage=\"a\"} 4\n");
}

TEST(ServiceMetrics, RecordsPairsFacesAndTheNearestFace) {
  ServiceMetrics m;
  const std::string empty = m.Render();
  EXPECT_NE(empty.find("stereodist_last_face_distance_meters NaN\n"), std::string::npos);
  EXPECT_NE(empty.find("stereodist_pairs_processed_total 0\n"), std::string::npos);
  FrameResult r;
  r.skew_ms = -1.5;
  r.times.total_ns = 30'000'000;
  r.times.detect_ns = 20'000'000;
  r.times.total_cpu_ns = 25'000'000;
  FaceMeasurement a, b;
  a.depth_m = 1.2;
  a.sigma_m = 0.01;
  b.depth_m = 0.8;
  b.sigma_m = 0.005;
  r.faces = {a, b};
  m.Record(r);
  r.faces.clear();
  m.Record(r);
  const std::string text = m.Render();
  EXPECT_NE(text.find("# TYPE stereodist_pairs_processed_total counter\n"
                      "stereodist_pairs_processed_total 2\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("stereodist_faces_total 2\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_pairs_with_face_total 1\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_faces 0\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_last_face_distance_meters 0.8\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_last_face_sigma_meters 0.005\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_pipeline_cpu_seconds_total 0.05\n"), std::string::npos);
  EXPECT_NE(text.find("stereodist_pair_skew_seconds_bucket{le=\"0.001\"} 0\n"
                      "stereodist_pair_skew_seconds_bucket{le=\"0.002\"} 2\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("stereodist_stage_seconds_bucket{stage=\"detect\",le=\"0.02\"} 2\n"),
            std::string::npos);
  EXPECT_NE(text.find("stereodist_stage_seconds_count{stage=\"total\"} 2\n"), std::string::npos);
}

}  // namespace
}  // namespace stereodist::service
