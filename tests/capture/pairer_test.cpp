// Pairing by timestamp with simulated camera streams: two cameras of nominally equal rate,
// with jitter, clock drift, drops on either side, stalls and timestamp jumps. Each simulated
// frame carries its true capture instant index in `sequence`, so the right pairing is known.
#include "stereodist/capture/pairer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

namespace stereodist {
namespace {

constexpr double kPeriodMs = 1000.0 / 30.0;

struct SimFrame {
  Pairer::Side side;
  uint64_t index;        // true capture instant
  int64_t timestamp_ns;  // what the driver reports
  int64_t arrival_ns;    // when the capture thread hands it over
};

Frame MakeFrame(uint64_t index, int64_t ts) {
  Frame f;
  f.sequence = index;
  f.timestamp_ns = ts;
  return f;
}

struct StreamSpec {
  double period_ms = kPeriodMs;
  double offset_ms = 0.0;  // phase relative to the true instants
  double jitter_ms = 0.0;  // uniform +-jitter on each timestamp
  double drop_probability = 0.0;
  uint64_t stall_begin = 0, stall_end = 0;  // frames [begin, end) not delivered
  uint64_t jump_at = 0;                     // from this index on, timestamps shifted by jump_ms
  double jump_ms = 0.0;
  double arrival_lag_ms = 5.0;  // arrival = timestamp + lag (+ random extra up to a frame)
};

std::vector<SimFrame> Simulate(Pairer::Side side, const StreamSpec& s, uint64_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-s.jitter_ms, s.jitter_ms);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<SimFrame> out;
  const double base_ms = 1'000'000.0;  // a CLOCK_MONOTONIC-like origin, 1000 s
  for (uint64_t k = 0; k < n; ++k) {
    double t = base_ms + s.offset_ms + k * s.period_ms + (s.jitter_ms > 0 ? jitter(rng) : 0.0);
    if (s.jump_ms != 0.0 && k >= s.jump_at) t += s.jump_ms;
    bool dropped = u(rng) < s.drop_probability;
    if (dropped || (k >= s.stall_begin && k < s.stall_end)) continue;
    const double arrival = base_ms + k * s.period_ms + s.arrival_lag_ms + u(rng) * kPeriodMs;
    out.push_back({side, k, std::llround(t * 1e6), std::llround(arrival * 1e6)});
  }
  return out;
}

// Feeds both streams in arrival order (each side stays in its own order).
std::vector<StereoFrame> Feed(Pairer* pairer, std::vector<SimFrame> left,
                              std::vector<SimFrame> right) {
  std::vector<SimFrame> all = left;
  all.insert(all.end(), right.begin(), right.end());
  std::stable_sort(all.begin(), all.end(), [](const SimFrame& a, const SimFrame& b) {
    return a.arrival_ns < b.arrival_ns;
  });
  // Arrival times are random per frame; keep per-side order as a camera thread would.
  std::vector<SimFrame> ordered;
  size_t li = 0, ri = 0;
  for (const auto& f : all) {
    if (f.side == Pairer::kLeft) {
      ordered.push_back(left[li++]);
    } else {
      ordered.push_back(right[ri++]);
    }
  }
  std::vector<StereoFrame> pairs;
  for (const auto& f : ordered) pairer->Push(f.side, MakeFrame(f.index, f.timestamp_ns), &pairs);
  return pairs;
}

PairerOptions Options() {
  PairerOptions o;
  o.nominal_period_ms = kPeriodMs;
  o.tolerance_ms = kPeriodMs / 2;
  o.max_pending = 4;
  return o;
}

void ExpectWithinTolerance(const std::vector<StereoFrame>& pairs, double tol_ms) {
  for (const auto& p : pairs) {
    ASSERT_LE(std::abs(p.skew_ms), tol_ms) << "pair " << p.pair_id;
    ASSERT_NEAR(p.skew_ms, (p.right.timestamp_ns - p.left.timestamp_ns) / 1e6, 1e-9);
    ASSERT_EQ(p.timestamp_ns, p.left.timestamp_ns);
  }
}

// No frame left without a partner would have been a closer partner for a paired frame (a
// frame already in another pair may be: near half a period of skew, neighbours tie).
void ExpectNoCloserUnusedFrame(const std::vector<StereoFrame>& pairs,
                               const std::vector<SimFrame>& left,
                               const std::vector<SimFrame>& right) {
  std::set<uint64_t> used_left, used_right;
  for (const auto& p : pairs) {
    used_left.insert(p.left.sequence);
    used_right.insert(p.right.sequence);
  }
  for (const auto& p : pairs) {
    const int64_t d = std::llabs(p.right.timestamp_ns - p.left.timestamp_ns);
    for (const auto& r : right) {
      if (used_right.count(r.index)) continue;
      EXPECT_GE(std::llabs(r.timestamp_ns - p.left.timestamp_ns), d)
          << "left frame " << p.left.sequence << " has a closer unused right frame " << r.index;
    }
    for (const auto& l : left) {
      if (used_left.count(l.index)) continue;
      EXPECT_GE(std::llabs(l.timestamp_ns - p.right.timestamp_ns), d)
          << "right frame " << p.right.sequence << " has a closer unused left frame " << l.index;
    }
  }
}

TEST(PairerOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(PairerOptions{}.IsValid(&why)) << why;
  PairerOptions bad;
  bad.tolerance_ms = 0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("tolerance_ms"), std::string::npos);
}

TEST(Pairer, PairsSimultaneousFramesAtOnce) {
  Pairer pairer(Options());
  std::vector<StereoFrame> out;
  pairer.Push(Pairer::kLeft, MakeFrame(0, 1'000'000'000), &out);
  EXPECT_TRUE(out.empty());
  pairer.Push(Pairer::kRight, MakeFrame(0, 1'003'000'000), &out);
  // Both frames in: no waiting for later frames when the skew is well inside half a period.
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].pair_id, 0u);
  EXPECT_DOUBLE_EQ(out[0].skew_ms, 3.0);
  EXPECT_EQ(out[0].timestamp_ns, 1'000'000'000);
}

TEST(Pairer, JitterPairsSameInstants) {
  StreamSpec l, r;
  l.jitter_ms = r.jitter_ms = 3.0;
  r.offset_ms = 4.0;
  auto left = Simulate(Pairer::kLeft, l, 600, 1);
  auto right = Simulate(Pairer::kRight, r, 600, 2);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  // Skews stay within 4 +- 6 ms, far inside the tolerance: every instant pairs with itself.
  ASSERT_GE(pairs.size(), 599u);  // the last pair may still wait for nothing: it is complete
  for (const auto& p : pairs) EXPECT_EQ(p.left.sequence, p.right.sequence);
  EXPECT_EQ(pairer.stats().unpartnered[0] + pairer.stats().unpartnered[1], 0u);
}

TEST(Pairer, NeverPairsByArrivalOrder) {
  // The right camera's frames arrive a whole frame later than the left's, so arrival order
  // would pair left k with right k-1. Timestamps say k with k.
  StreamSpec l, r;
  r.offset_ms = 2.0;
  r.arrival_lag_ms = 5.0 + kPeriodMs;
  auto left = Simulate(Pairer::kLeft, l, 200, 3);
  auto right = Simulate(Pairer::kRight, r, 200, 4);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ASSERT_EQ(pairs.size(), 200u);
  for (const auto& p : pairs) {
    EXPECT_EQ(p.left.sequence, p.right.sequence);
    EXPECT_NEAR(p.skew_ms, 2.0, 1e-6);
  }
}

TEST(Pairer, ClockDriftSweepsThePhaseAndStaysNearest) {
  // The right camera runs 0.5 % fast: its phase slides by a whole period every 200 frames.
  StreamSpec l, r;
  r.period_ms = kPeriodMs / 1.005;
  l.jitter_ms = r.jitter_ms = 1.0;
  auto left = Simulate(Pairer::kLeft, l, 600, 5);
  auto right = Simulate(Pairer::kRight, r, 603, 6);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  ExpectNoCloserUnusedFrame(pairs, left, right);
  // The right side has 3 extra frames over the run; those (and little else) go unpartnered.
  EXPECT_GE(pairs.size(), 590u);
  EXPECT_GE(pairer.stats().unpartnered[1], 2u);
  std::set<uint64_t> used_left, used_right;
  for (const auto& p : pairs) {
    EXPECT_TRUE(used_left.insert(p.left.sequence).second) << "left frame used twice";
    EXPECT_TRUE(used_right.insert(p.right.sequence).second) << "right frame used twice";
  }
}

TEST(Pairer, DropsOnEitherSideLeaveTheOtherFrameUnpartnered) {
  StreamSpec l, r;
  l.drop_probability = 0.1;
  r.drop_probability = 0.15;
  l.jitter_ms = r.jitter_ms = 2.0;
  r.offset_ms = -3.0;
  auto left = Simulate(Pairer::kLeft, l, 1000, 7);
  auto right = Simulate(Pairer::kRight, r, 1000, 8);
  std::set<uint64_t> li, ri, both;
  for (const auto& f : left) li.insert(f.index);
  for (const auto& f : right) ri.insert(f.index);
  for (uint64_t k : li) {
    if (ri.count(k)) both.insert(k);
  }
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  // Skews of -3 +- 4 ms against a 16.7 ms tolerance: an instant missing on one side never
  // borrows a neighbouring frame, and every instant present on both sides pairs.
  ASSERT_EQ(pairs.size(), both.size());
  for (const auto& p : pairs) {
    EXPECT_EQ(p.left.sequence, p.right.sequence);
    EXPECT_TRUE(both.count(p.left.sequence));
  }
  const auto& st = pairer.stats();
  EXPECT_EQ(st.unpartnered[0], li.size() - both.size());
  // The last right frames may still be held, waiting (nothing came after them).
  EXPECT_LE(ri.size() - both.size() - st.unpartnered[1], 1u);
}

TEST(Pairer, StallOfOneCameraPairsNothingStaleAndResumes) {
  StreamSpec l, r;
  r.offset_ms = 5.0;
  r.stall_begin = 100;  // the right camera delivers nothing for 60 frames (2 s)
  r.stall_end = 160;
  auto left = Simulate(Pairer::kLeft, l, 300, 9);
  auto right = Simulate(Pairer::kRight, r, 300, 10);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  ASSERT_EQ(pairs.size(), 240u);
  for (const auto& p : pairs) {
    EXPECT_EQ(p.left.sequence, p.right.sequence);
    EXPECT_FALSE(p.left.sequence >= 100 && p.left.sequence < 160);
  }
  // While waiting, at most max_pending left frames were held; the rest were dropped.
  EXPECT_EQ(pairer.stats().unpartnered[0], 60u);
  EXPECT_LE(pairer.pending(Pairer::kLeft), 4u);
}

TEST(Pairer, StallWhileAFrameWaitsForItsNeighbour) {
  // A whole-period tolerance: right frames lie 20 ms after left ones, closer (13.3 ms) to the
  // next left frame, so the pairer waits for it... and the left camera stalls after frame 0.
  PairerOptions o = Options();
  o.tolerance_ms = kPeriodMs;
  Pairer pairer(o);
  std::vector<StereoFrame> out;
  const double p = kPeriodMs;
  auto ns = [](double ms) { return std::llround(ms * 1e6); };
  pairer.Push(Pairer::kLeft, MakeFrame(0, 0), &out);
  pairer.Push(Pairer::kRight, MakeFrame(0, ns(20)), &out);
  pairer.Push(Pairer::kRight, MakeFrame(1, ns(20 + p)), &out);
  EXPECT_TRUE(out.empty()) << "left 1 is not overdue yet";
  // Once the right camera is two periods past left 0, left 1 is overdue: the pair goes out.
  pairer.Push(Pairer::kRight, MakeFrame(2, ns(20 + 2 * p)), &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].skew_ms, 20.0, 1e-6);
  // The right camera goes on alone; what it holds stays bounded.
  for (int k = 3; k < 10; ++k) pairer.Push(Pairer::kRight, MakeFrame(k, ns(20 + k * p)), &out);
  EXPECT_EQ(out.size(), 1u);
  EXPECT_LE(pairer.pending(Pairer::kRight), 4u);
  // The left camera is back at instant 10: it pairs with right 9 (13.3 ms earlier, the
  // nearest), never with the older held frames.
  pairer.Push(Pairer::kLeft, MakeFrame(10, ns(10 * p)), &out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].left.sequence, 10u);
  EXPECT_EQ(out[1].right.sequence, 9u);
  EXPECT_NEAR(out[1].skew_ms, 20 - p, 1e-6);
}

TEST(Pairer, WaitsForACloserFrameOnlyWhenOneIsExpected) {
  // A wide tolerance (a whole period) makes the nearest-partner question real: right frame at
  // +20 ms of left 0 is closer to the coming left 1 (at +33.3 ms).
  PairerOptions o = Options();
  o.tolerance_ms = kPeriodMs;
  Pairer pairer(o);
  std::vector<StereoFrame> out;
  const int64_t p = std::llround(kPeriodMs * 1e6);
  pairer.Push(Pairer::kLeft, MakeFrame(0, 0), &out);
  pairer.Push(Pairer::kRight, MakeFrame(1, 20'000'000), &out);
  EXPECT_TRUE(out.empty()) << "must wait: left 1 is expected 13.3 ms from the right frame";
  pairer.Push(Pairer::kLeft, MakeFrame(1, p), &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].left.sequence, 1u);
  EXPECT_EQ(out[0].right.sequence, 1u);
  EXPECT_EQ(pairer.stats().unpartnered[0], 1u);  // left 0 had no partner of its own
}

TEST(Pairer, TimestampJumpOnOneSideNeverMixesAndBothJumpingResumes) {
  // At frame 200 the left camera's timestamps jump back by 10 s (a driver re-basing its clock).
  StreamSpec l, r;
  r.offset_ms = 3.0;
  l.jump_at = 200;
  l.jump_ms = -10'000.0;
  auto left = Simulate(Pairer::kLeft, l, 400, 11);
  auto right = Simulate(Pairer::kRight, r, 400, 12);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  for (const auto& p : pairs) {
    EXPECT_EQ(p.left.sequence, p.right.sequence);
    EXPECT_LT(p.left.sequence, 200u) << "no pair across the jump";
  }
  EXPECT_GE(pairs.size(), 195u);
  EXPECT_EQ(pairer.stats().jumps[0], 1u);

  // Both clocks jump together (the same clock re-based): pairing continues after the jump.
  StreamSpec l2 = l, r2 = r;
  r2.jump_at = 200;
  r2.jump_ms = -10'000.0;
  auto left2 = Simulate(Pairer::kLeft, l2, 400, 13);
  auto right2 = Simulate(Pairer::kRight, r2, 400, 14);
  Pairer pairer2(Options());
  auto pairs2 = Feed(&pairer2, left2, right2);
  ExpectWithinTolerance(pairs2, kPeriodMs / 2);
  uint64_t after = 0;
  for (const auto& p : pairs2) {
    EXPECT_EQ(p.left.sequence, p.right.sequence);
    after += p.left.sequence >= 200;
  }
  EXPECT_GE(after, 195u);
}

TEST(Pairer, ForwardTimestampJumpOnOneSideDropsInsteadOfPairing) {
  StreamSpec l, r;
  l.jump_at = 100;
  l.jump_ms = 5'000.0;  // left timestamps 5 s ahead from frame 100 on
  auto left = Simulate(Pairer::kLeft, l, 300, 15);
  auto right = Simulate(Pairer::kRight, r, 300, 16);
  Pairer pairer(Options());
  auto pairs = Feed(&pairer, left, right);
  ExpectWithinTolerance(pairs, kPeriodMs / 2);
  for (const auto& p : pairs) EXPECT_EQ(p.left.sequence, p.right.sequence);
  EXPECT_LE(pairer.pending(Pairer::kLeft), 4u);
}

TEST(Pairer, ResetSideForgetsStaleFrames) {
  Pairer pairer(Options());
  std::vector<StereoFrame> out;
  pairer.Push(Pairer::kLeft, MakeFrame(0, 1'000'000'000), &out);
  pairer.Push(Pairer::kLeft, MakeFrame(1, 1'033'000'000), &out);
  pairer.ResetSide(Pairer::kLeft);  // the left camera was unplugged
  EXPECT_EQ(pairer.pending(Pairer::kLeft), 0u);
  EXPECT_EQ(pairer.stats().discarded[0], 2u);
  pairer.Push(Pairer::kRight, MakeFrame(1, 1'034'000'000), &out);
  EXPECT_TRUE(out.empty());
  // Reopened, the left camera starts a new stream; timestamps earlier than before are fine.
  pairer.Push(Pairer::kLeft, MakeFrame(0, 1'030'000'000), &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].skew_ms, 4.0, 1e-9);
  EXPECT_EQ(pairer.stats().jumps[0], 0u);
}

TEST(Pairer, PeriodEstimateIgnoresDrops) {
  StreamSpec l;
  l.drop_probability = 0.2;
  auto left = Simulate(Pairer::kLeft, l, 100, 17);
  Pairer pairer(Options());
  std::vector<StereoFrame> out;
  for (const auto& f : left) pairer.Push(f.side, MakeFrame(f.index, f.timestamp_ns), &out);
  EXPECT_NEAR(pairer.period_ms(Pairer::kLeft), kPeriodMs, 0.01);
}

}  // namespace
}  // namespace stereodist
