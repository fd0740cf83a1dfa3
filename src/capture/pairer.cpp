#include "stereodist/capture/pairer.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace stereodist {
namespace {
constexpr size_t kIntervalHistory = 15;
}  // namespace

bool PairerOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* msg) {
    if (error) *error = msg;
    return false;
  };
  if (!(tolerance_ms > 0)) return fail("pair tolerance_ms must be > 0");
  if (!(nominal_period_ms > 0)) return fail("nominal_period_ms must be > 0");
  if (max_pending < 1) return fail("max_pending must be >= 1");
  return true;
}

Pairer::Pairer(const PairerOptions& options)
    : options_(options), tolerance_ns_(std::llround(options.tolerance_ms * 1e6)) {}

double Pairer::period_ms(Side side) const {
  const auto& iv = intervals_ns_[side];
  if (iv.size() < 3) return options_.nominal_period_ms;
  std::vector<int64_t> sorted(iv.begin(), iv.end());
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  return sorted[sorted.size() / 2] / 1e6;
}

int64_t Pairer::JitterMarginNs(Side side) const {
  const auto& iv = intervals_ns_[side];
  if (iv.size() < 5) return 0;
  std::vector<int64_t> v(iv.begin(), iv.end());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  const int64_t median = v[v.size() / 2];
  for (auto& x : v) x = std::llabs(x - median);
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  // 3 sigma of the interval jitter (sigma = 1.4826 MAD), at most half the tolerance.
  const double sigma_ns = 1.4826 * static_cast<double>(v[v.size() / 2]);
  return std::min<int64_t>(std::llround(3 * sigma_ns), tolerance_ns_ / 2);
}

void Pairer::NoteInterval(Side side, int64_t timestamp_ns) {
  auto& iv = intervals_ns_[side];
  iv.push_back(timestamp_ns - last_timestamp_ns_[side]);
  if (iv.size() > kIntervalHistory) iv.pop_front();
}

void Pairer::DropFront(Side side, uint64_t* counter) {
  pending_[side].pop_front();
  ++*counter;
}

void Pairer::Push(Side side, Frame frame, std::vector<StereoFrame>* out) {
  const int64_t t = frame.timestamp_ns;
  if (has_last_[side] && t <= last_timestamp_ns_[side]) {
    // The side's clock went backwards (a driver's timestamp wrap, a restarted stream): frames
    // held from before are not comparable with the ones coming now.
    ++stats_.jumps[side];
    stats_.discarded[side] += pending_[side].size();
    pending_[side].clear();
    intervals_ns_[side].clear();
  } else if (has_last_[side]) {
    NoteInterval(side, t);
  }
  last_timestamp_ns_[side] = t;
  has_last_[side] = true;
  pending_[side].push_back(std::move(frame));
  Match(out);
  // The other camera is silent (stalled, unplugged) or its timestamps are far off: keep only
  // the newest frames so none goes stale waiting.
  while (pending_[side].size() > static_cast<size_t>(options_.max_pending)) {
    DropFront(side, &stats_.unpartnered[side]);
  }
}

void Pairer::Match(std::vector<StereoFrame>* out) {
  auto& left = pending_[kLeft];
  auto& right = pending_[kRight];
  while (!left.empty() && !right.empty()) {
    const int64_t tl = left.front().timestamp_ns;
    const int64_t tr = right.front().timestamp_ns;
    const int64_t d = tr - tl;
    // Timestamps only grow per side, so a frame too old for the other side's oldest frame is
    // too old for all of that side's frames to come.
    if (d > tolerance_ns_) {
      DropFront(kLeft, &stats_.unpartnered[kLeft]);
      continue;
    }
    if (d < -tolerance_ns_) {
      DropFront(kRight, &stats_.unpartnered[kRight]);
      continue;
    }
    // Within tolerance. The earlier frame's best partner is certainly the later one (all other
    // frames of the later side are later still). But the later frame could be closer to the
    // earlier side's *next* frame.
    const Side early = d >= 0 ? kLeft : kRight;
    const Side late = d >= 0 ? kRight : kLeft;
    auto& early_q = pending_[early];
    auto& late_q = pending_[late];
    const int64_t t_early = early_q.front().timestamp_ns;
    const int64_t t_late = late_q.front().timestamp_ns;
    const int64_t gap = t_late - t_early;  // >= 0
    if (early_q.size() > 1) {
      const int64_t next_gap = std::llabs(early_q[1].timestamp_ns - t_late);
      if (next_gap < gap) {
        DropFront(early, &stats_.unpartnered[early]);
        continue;
      }
    } else {
      const int64_t period_ns = std::llround(period_ms(early) * 1e6);
      const int64_t expected_gap = std::llabs(t_early + period_ns - t_late);
      // Wait for the early side's next frame only if it may be the closer partner (given its
      // timing jitter) and is not overdue (the late side has moved on by two periods: the
      // early camera stalled or dropped it). Otherwise the pair goes out with no added delay.
      const bool overdue = late_q.back().timestamp_ns > t_early + 2 * period_ns;
      if (expected_gap - JitterMarginNs(early) < gap && !overdue) break;
    }
    StereoFrame pair;
    pair.pair_id = next_pair_id_++;
    pair.left = std::move(left.front());
    pair.right = std::move(right.front());
    pair.skew_ms = static_cast<double>(tr - tl) / 1e6;
    pair.timestamp_ns = tl;
    pair.captured_ns = std::max(tl, tr);
    left.pop_front();
    right.pop_front();
    ++stats_.pairs;
    out->push_back(std::move(pair));
  }
}

void Pairer::ResetSide(Side side) {
  stats_.discarded[side] += pending_[side].size();
  pending_[side].clear();
  has_last_[side] = false;
}

void Pairer::Reset() {
  ResetSide(kLeft);
  ResetSide(kRight);
}

}  // namespace stereodist
