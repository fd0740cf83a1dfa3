// Pairs the frames of two cameras by their timestamps. Pure logic: no threads, no clocks.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "stereodist/capture/frame.h"

namespace stereodist {

struct PairerOptions {
  double tolerance_ms = 16.7;       // max |right - left| timestamp difference of a pair
  double nominal_period_ms = 33.3;  // frame period asked for; seeds the period estimate
  int max_pending = 4;              // frames held per side waiting for a partner

  bool IsValid(std::string* error) const;
};

struct PairerStats {
  uint64_t pairs = 0;
  std::array<uint64_t, 2> unpartnered{};  // frames dropped for lack of a partner in time
  std::array<uint64_t, 2> discarded{};    // frames dropped by Reset/ResetSide or a jump back
  std::array<uint64_t, 2> jumps{};        // timestamps that went backwards
};

// Feed frames of each side in the order that side delivers them (timestamps increasing per
// side); pairs come out as soon as the match is certain. A pair joins the two frames with the
// nearest timestamps when they are within the tolerance, never by arrival order: a frame is
// held only while a frame still to come on the other side could be a closer partner. Frames
// left without a partner are dropped and counted. Thread-bound (the caller serialises).
class Pairer {
 public:
  enum Side { kLeft = 0, kRight = 1 };

  explicit Pairer(const PairerOptions& options);

  // Adds a frame and appends the pairs it completes to `out` (pair_id, skew_ms and
  // timestamp_ns filled; pair ids count up from 0).
  void Push(Side side, Frame frame, std::vector<StereoFrame>* out);

  // Forgets the frames held for `side` (its camera was lost or restarted: what it sent
  // before must not be paired with what the other one sends later).
  void ResetSide(Side side);
  void Reset();

  const PairerStats& stats() const { return stats_; }
  size_t pending(Side side) const { return pending_[side].size(); }
  // Current frame period estimate of a side (median of recent intervals), ms.
  double period_ms(Side side) const;

 private:
  void Match(std::vector<StereoFrame>* out);
  void DropFront(Side side, uint64_t* counter);
  void NoteInterval(Side side, int64_t timestamp_ns);
  int64_t JitterMarginNs(Side side) const;

  PairerOptions options_;
  int64_t tolerance_ns_;
  std::array<std::deque<Frame>, 2> pending_;
  std::array<int64_t, 2> last_timestamp_ns_{};
  std::array<bool, 2> has_last_{};
  std::array<std::deque<int64_t>, 2> intervals_ns_;
  uint64_t next_pair_id_ = 0;
  PairerStats stats_;
};

}  // namespace stereodist
