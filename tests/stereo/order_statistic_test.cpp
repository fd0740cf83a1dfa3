#include "stereodist/stereo/order_statistic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "stereo_test_util.h"

namespace stereodist {
namespace {

using testing::Bits;

// What the fits computed before: the element nth_element leaves at rank k of a copy.
double NthElement(std::vector<double> v, size_t k) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

// SelectRank against nth_element, to the bit, at ranks 0, n/2 (through Median), n-1 and a
// few more; and the input unchanged.
void ExpectSameAsNthElement(const std::vector<double>& v, std::vector<double>* scratch) {
  const std::vector<double> copy = v;
  const size_t n = v.size();
  if (n == 0) {
    EXPECT_EQ(Bits(Median(v.data(), 0, scratch)), Bits(0.0));
    return;
  }
  EXPECT_EQ(Bits(Median(v.data(), n, scratch)), Bits(NthElement(v, n / 2))) << "n " << n;
  for (size_t k : {size_t{0}, n / 4, n / 3, (3 * n) / 4, n - 1}) {
    EXPECT_EQ(Bits(SelectRank(v.data(), n, k, scratch)), Bits(NthElement(v, k)))
        << "n " << n << " k " << k;
  }
  EXPECT_TRUE(std::equal(v.begin(), v.end(), copy.begin(),
                         [](double a, double b) { return Bits(a) == Bits(b); }));
}

std::vector<double> AbsNormal(size_t n, std::mt19937_64* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = std::abs(normal(*rng));
  return v;
}

TEST(OrderStatistic, MedianOfNothingIsZero) {
  std::vector<double> scratch;
  EXPECT_EQ(Median(nullptr, 0, &scratch), 0.0);
}

TEST(OrderStatistic, SmallSizes) {
  std::mt19937_64 rng(1);
  std::vector<double> scratch;
  for (size_t n = 0; n <= 5; ++n) {
    for (int rep = 0; rep < 50; ++rep) ExpectSameAsNthElement(AbsNormal(n, &rng), &scratch);
  }
  EXPECT_EQ(Median(std::vector<double>{3.0}.data(), 1, &scratch), 3.0);
  const std::vector<double> two = {5.0, 1.0};
  EXPECT_EQ(Median(two.data(), 2, &scratch), 5.0);  // the upper median
}

TEST(OrderStatistic, RandomResidualsOfAllSizes) {
  std::mt19937_64 rng(2);
  std::vector<double> scratch;
  for (size_t n = 0; n < 300; ++n) ExpectSameAsNthElement(AbsNormal(n, &rng), &scratch);
  for (size_t n : {1000, 2017, 3700, 20000}) {
    for (int rep = 0; rep < 5; ++rep) ExpectSameAsNthElement(AbsNormal(n, &rng), &scratch);
  }
}

TEST(OrderStatistic, SignedValuesOutliersAndExtremes) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> scratch;
  const double kInf = std::numeric_limits<double>::infinity();
  const double kMax = std::numeric_limits<double>::max();
  const double kDenorm = std::numeric_limits<double>::denorm_min();
  for (size_t n : {7, 40, 64, 333, 2000}) {
    for (int rep = 0; rep < 20; ++rep) {
      std::vector<double> v(n);
      for (double& x : v) {
        x = normal(rng) * std::pow(10.0, static_cast<int>(rng() % 9) - 4);
        switch (rng() % 16) {
          case 0:
            x = kInf;
            break;
          case 1:
            x = -kInf;
            break;
          case 2:
            x = kMax;
            break;
          case 3:
            x = kDenorm;
            break;
          case 4:
            x = 1e300;
            break;
          default:
            break;
        }
      }
      ExpectSameAsNthElement(v, &scratch);
    }
  }
}

TEST(OrderStatistic, DuplicatesAndAllEqual) {
  std::mt19937_64 rng(4);
  std::vector<double> scratch;
  for (size_t n : {3, 31, 32, 33, 100, 1000, 5000}) {
    ExpectSameAsNthElement(std::vector<double>(n, 0.25), &scratch);
    ExpectSameAsNthElement(std::vector<double>(n, 0.0), &scratch);
    std::vector<double> few(n);
    for (double& x : few) x = static_cast<double>(rng() % 3) * 0.5;
    ExpectSameAsNthElement(few, &scratch);
    // Neighbouring doubles: the radix passes down to the last bit.
    std::vector<double> close(n);
    for (double& x : close) x = std::nextafter(1.0, 2.0 + static_cast<double>(rng() % 5));
    for (size_t i = 0; i < n; i += 3) close[i] = std::nextafter(close[i], 2.0);
    ExpectSameAsNthElement(close, &scratch);
  }
}

TEST(OrderStatistic, SortedAndReversed) {
  std::mt19937_64 rng(5);
  std::vector<double> scratch;
  for (size_t n : {4, 5, 50, 64, 999, 4096}) {
    std::vector<double> v = AbsNormal(n, &rng);
    std::sort(v.begin(), v.end());
    ExpectSameAsNthElement(v, &scratch);
    std::reverse(v.begin(), v.end());
    ExpectSameAsNthElement(v, &scratch);
    std::vector<double> organ(n);  // up then down
    for (size_t i = 0; i < n; ++i) organ[i] = static_cast<double>(std::min(i, n - i));
    ExpectSameAsNthElement(organ, &scratch);
  }
}

// 0.0 and -0.0 compare equal, so which of them nth_element leaves at rank k depends on its
// order of comparisons: SelectRank gives the same one.
TEST(OrderStatistic, SignedZeros) {
  std::mt19937_64 rng(6);
  std::vector<double> scratch;
  for (size_t n : {2, 5, 33, 100, 1001, 4000}) {
    for (int rep = 0; rep < 20; ++rep) {
      std::vector<double> v = AbsNormal(n, &rng);
      for (double& x : v) {
        const uint64_t r = rng() % 4;
        if (r == 0) x = 0.0;
        if (r == 1) x = -0.0;
      }
      ExpectSameAsNthElement(v, &scratch);
      std::vector<double> zeros(n);
      for (double& x : zeros) x = rng() % 2 ? 0.0 : -0.0;
      ExpectSameAsNthElement(zeros, &scratch);
    }
  }
}

// With a NaN nth_element's result depends on its order of comparisons: the same.
TEST(OrderStatistic, NaN) {
  std::mt19937_64 rng(7);
  std::vector<double> scratch;
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  for (size_t n : {1, 5, 40, 500, 3000}) {
    for (int rep = 0; rep < 10; ++rep) {
      std::vector<double> v = AbsNormal(n, &rng);
      v[rng() % n] = kNaN;
      if (rep % 2) v[rng() % n] = -kNaN;
      ExpectSameAsNthElement(v, &scratch);
    }
    ExpectSameAsNthElement(std::vector<double>(n, kNaN), &scratch);
  }
}

TEST(OrderStatistic, ScratchKeepsNoState) {
  std::mt19937_64 rng(8);
  std::vector<double> scratch(10000, -1.0);
  const std::vector<double> v = AbsNormal(777, &rng);
  const double a = Median(v.data(), v.size(), &scratch);
  ExpectSameAsNthElement(AbsNormal(5000, &rng), &scratch);
  EXPECT_EQ(Bits(Median(v.data(), v.size(), &scratch)), Bits(a));
}

}  // namespace
}  // namespace stereodist
