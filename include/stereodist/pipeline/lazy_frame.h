// A camera frame decoded on demand: a deferred (still encoded) JPEG or YUYV frame is decoded
// only in the rows its readers ask for, and the last pair's frame is kept for the next pair.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"

namespace stereodist {

// One frame, decoded into a reused full-size buffer in the rows read (all of them if it came
// decoded). Thread-bound.
class LazyFrame {
 public:
  // Starts the frame as `image` (not owned: it must outlive the pair, or Keep be called) with
  // nothing decoded; `size` is its size in px.
  void BeginDeferred(const EncodedImage& image, cv::Size size);
  // Starts the frame as `gray` (CV_8UC1): every row is valid, its pixels shared until Keep.
  void BeginDecoded(const cv::Mat& gray);
  // Makes the rows of `want` (any order, may overlap; sorted here) valid, decoding those that
  // are missing in one pass (a JPEG's entropy data is read from the top every pass), counted in
  // *passes. Fails, and so does every later Need with rows missing, if they cannot be decoded
  // (or nothing is left to decode them from).
  Status Need(std::vector<cv::Range>* want, uint64_t* passes);
  // Makes the frame outlive its pair: a deferred frame's encoded form is kept (a JPEG's bytes
  // copied into a reused vector, YUYV's packed rows shared: they are never written), a decoded
  // frame's pixels are copied into the reused buffer.
  void Keep();
  // Overwrites the rows that are not valid with `value` (tests: a read outside them shows).
  void ScrambleInvalidRows(uint8_t value);

  const cv::Mat& raw() const { return raw_; }  // CV_8UC1, valid in rows_valid()
  std::vector<cv::Range> rows_valid() const;
  bool deferred() const { return source_ != nullptr; }
  // CPU time (ns) spent decoding since the last call.
  int64_t TakeDecodeCpuNs();

 private:
  cv::Mat buffer_;                        // reused full-size buffer
  cv::Mat raw_;                           // buffer_, or a decoded frame's own pixels
  std::vector<uint8_t> row_valid_;        // per raw row: 1 if valid
  const EncodedImage* source_ = nullptr;  // what is left to decode from; null: nothing
  EncodedImage kept_;                     // the encoded form after Keep
  bool failed_ = false;                   // a decode failed: no rows are added
  int64_t decode_cpu_ns_ = 0;
  std::vector<cv::Range> missing_;  // Need's scratch
};

// Decoding passes over deferred frames so far: the one per pair planned before the faces are
// measured, and the extra ones for rows a later stage found missing (of this pair's frame; of
// the previous pair's, which sync's motion reads).
struct DecodePasses {
  uint64_t planned = 0;
  uint64_t extra_current = 0;
  uint64_t extra_previous = 0;
};

// A pair's frame and the previous pair's, in two reused frames that swap roles (no copy).
// Thread-bound.
class LazyFrameHistory {
 public:
  // Starts a pair: with `keep_previous` its frame goes into the other buffer than the previous
  // one's (which stays readable); otherwise into the same one.
  LazyFrame& Begin(bool keep_previous) {
    cur_ = keep_previous ? 1 - last_ : last_;
    TakeDecodeCpuNs();  // what a failed pair spent is not this one's
    return frames_[cur_];
  }
  // CPU time (ns) spent decoding either frame since the last call.
  int64_t TakeDecodeCpuNs() { return frames_[0].TakeDecodeCpuNs() + frames_[1].TakeDecodeCpuNs(); }
  LazyFrame& current() { return frames_[cur_]; }
  // The previous pair's frame, once a pair committed with `keep_previous`.
  LazyFrame& previous() { return frames_[1 - cur_]; }
  bool have_previous() const { return have_previous_; }
  // The pair is accepted: its frame is the last one, and (with keep_previous) kept as the next
  // pair's previous frame.
  void Commit(bool keep_previous) {
    last_ = cur_;
    if (!keep_previous) return;
    frames_[cur_].Keep();
    have_previous_ = true;
  }
  // The last accepted pair's frame (after a failed pair: still the one before it).
  const LazyFrame& last() const { return frames_[last_]; }
  DecodePasses& passes() { return passes_; }
  const DecodePasses& passes() const { return passes_; }

 private:
  LazyFrame frames_[2];
  int cur_ = 0, last_ = 0;
  bool have_previous_ = false;
  DecodePasses passes_;
};

}  // namespace stereodist
