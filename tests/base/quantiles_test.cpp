// Quantiles of a stream in bounded memory: exact for short runs, within 0.2 % for long ones.
#include "stereodist/base/quantiles.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

namespace stereodist {
namespace {

double SortedAt(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

// The one quantile of a vector that benchmarks, tests and the summary use.
TEST(Quantile, IsTheSortedElementAtFloorQTimesN) {
  EXPECT_EQ(Quantile({}, 0.5), 0.0);
  EXPECT_EQ(Quantile({4.0, 1.0, 3.0, 2.0}, 0.5), 3.0);  // the upper median
  EXPECT_EQ(Quantile({4.0, 1.0, 3.0}, 0.5), 3.0);
  EXPECT_EQ(Quantile({4.0, 1.0, 3.0}, 1.0), 4.0);
  EXPECT_EQ(Quantile({4.0, 1.0, 3.0}, 0.0), 1.0);
  std::mt19937 rng(3);
  std::normal_distribution<double> value(5.0, 2.0);
  for (size_t n : {1, 2, 7, 100, 1001}) {
    std::vector<double> v(n);
    for (double& x : v) x = value(rng);
    for (double q : {0.0, 0.05, 0.5, 0.95, 1.0}) EXPECT_EQ(Quantile(v, q), SortedAt(v, q)) << n;
  }
}

TEST(StreamQuantiles, ExactWhileShort) {
  StreamQuantiles s;
  EXPECT_EQ(s.Quantile(0.5), 0.0);
  std::mt19937 rng(3);
  std::lognormal_distribution<double> d(1.5, 0.6);
  std::vector<double> all;
  for (size_t i = 0; i < StreamQuantiles::kExactSamples; ++i) {
    all.push_back(d(rng));
    s.Add(all.back());
  }
  for (double q : {0.0, 0.5, 0.95, 1.0}) EXPECT_EQ(s.Quantile(q), SortedAt(all, q)) << q;
  EXPECT_EQ(s.count(), all.size());
}

TEST(StreamQuantiles, WithinAFifthOfAPercentInBoundedMemoryWhenLong) {
  StreamQuantiles s;
  std::mt19937 rng(5);
  std::lognormal_distribution<double> d(1.5, 0.8);
  std::normal_distribution<double> latency(4.0, 6.0);  // some negative (clock offsets)
  StreamQuantiles l;
  std::vector<double> all, lat;
  size_t memory_at_switch = 0;
  for (int i = 0; i < 300000; ++i) {
    all.push_back(d(rng));
    s.Add(all.back());
    lat.push_back(latency(rng));
    l.Add(lat.back());
    if (i == static_cast<int>(StreamQuantiles::kExactSamples) + 1)
      memory_at_switch = s.MemoryBytes();
  }
  EXPECT_EQ(s.MemoryBytes(), memory_at_switch);  // nothing grows with the count
  EXPECT_LE(s.MemoryBytes(), 100u * 1024u);
  for (double q : {0.05, 0.5, 0.95, 0.99}) {
    const double want = SortedAt(all, q);
    EXPECT_NEAR(s.Quantile(q), want, 0.002 * want) << q;
    const double want_l = SortedAt(lat, q);
    EXPECT_NEAR(l.Quantile(q), want_l, 0.002 * std::abs(want_l) + 1e-3) << q;
  }
  double sum = 0;
  for (double v : all) sum += v;
  EXPECT_NEAR(s.sum(), sum, 1e-6 * sum);
}

TEST(StreamQuantiles, IgnoresValuesThatAreNotNumbers) {
  StreamQuantiles s;
  s.Add(std::numeric_limits<double>::quiet_NaN());
  s.Add(2.0);
  EXPECT_EQ(s.count(), 1u);
  EXPECT_EQ(s.Quantile(0.5), 2.0);
}

}  // namespace
}  // namespace stereodist
