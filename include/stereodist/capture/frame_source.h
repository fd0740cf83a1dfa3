// The one interface the pipeline, the daemon and the tests see for every frame backend.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/io/session.h"

namespace stereodist {

// Counters a source keeps; read at any time from any thread.
struct SourceStats {
  uint64_t pairs_delivered = 0;
  uint64_t frames_dropped = 0;   // sequence gaps and frames with no partner in time
  uint64_t decode_failures = 0;  // frames that could not be decoded (skipped)
  uint64_t wrong_size = 0;       // frames (replay: pairs) of another size than the stream's
  uint64_t device_errors = 0;    // unplug, stall, reopen events
  uint64_t pairs_skipped = 0;    // live: pairs replaced by a newer one before Next() took them
};

// Per-camera counters of a live source.
struct LiveCameraStats {
  uint64_t frames = 0;           // frames dequeued and decoded
  uint64_t sequence_gaps = 0;    // frames the driver dropped (gaps in its sequence numbers)
  uint64_t unpartnered = 0;      // frames dropped by the pairer (no partner within tolerance)
  uint64_t discarded = 0;        // frames dropped because the camera was lost or restarted
  uint64_t decode_failures = 0;  // truncated or corrupt frames (libjpeg warnings included)
  uint64_t wrong_size = 0;       // frames of another size than negotiated (skipped)
  uint64_t faults = 0;           // unplug, error or stall episodes
  uint64_t reopens = 0;          // successful restarts after a fault
  bool streaming = false;        // currently delivering
};

struct LiveStats {
  std::array<LiveCameraStats, 2> cameras;  // [0] left, [1] right
  uint64_t pairs_made = 0;                 // pairs the pairer formed
  uint64_t pairs_delivered = 0;            // pairs Next() handed out
  uint64_t pairs_skipped = 0;     // pairs replaced by a newer one (consumer slower than capture)
  uint64_t pairing_restarts = 0;  // both cameras delivered but no pair came for frame_timeout_ms
  double tolerance_ms = 0.0;      // the pair tolerance in use
  // From the later frame's kernel timestamp to Next() handing the pair out, ms (CLOCK_MONOTONIC
  // on both ends). Drivers stamping the end of frame in advance (vivid) make it negative. The
  // latency to a printed line is this plus the consumer's processing; a consumer measures it as
  // MonotonicNowNs() - max(left.timestamp_ns, right.timestamp_ns) when it prints.
  double delivery_latency_mean_ms = 0.0;
  double delivery_latency_max_ms = 0.0;
};

// A stream of stereo frame pairs. Next() is called from one consumer thread; Stop() is safe
// from any thread and makes a blocked Next() return kCancelled promptly.
class FrameSource {
 public:
  virtual ~FrameSource() = default;

  // Opens devices or files and starts streaming. Errors are one-line, naming the device/file.
  virtual Status Start() = 0;

  // The next pair. Errors: kEndOfStream (a finite source is done), kTimeout (nothing within
  // `timeout_ms`; a live source keeps going), kCancelled (Stop() was called), or a fatal error.
  virtual Result<StereoFrame> Next(int timeout_ms) = 0;

  // Ends streaming; thread-safe and idempotent.
  virtual void Stop() = 0;

  // What the cameras are (for the manifest of a recording). Valid after Start().
  virtual std::array<CameraInfo, 2> Cameras() const = 0;
  virtual std::string TimestampSource() const { return "end-of-frame"; }

  virtual SourceStats Stats() const = 0;

  // A short description for logs ("replay of DIR", "live /dev/video0 + /dev/video1").
  virtual std::string Describe() const = 0;

  // True for live cameras (pairs may be dropped to stay fresh).
  virtual bool IsLive() const { return false; }

  // The per-camera counters of live cameras; nullopt for a source without cameras (a replay).
  // Any thread.
  virtual std::optional<LiveStats> LiveDetails() const { return std::nullopt; }

  // The recorded session this source replays (its ground truth, its calibration); nullptr for
  // any other source. Valid as long as the source.
  virtual const Session* ReplayedSession() const { return nullptr; }

  // Asks the source to leave each right frame's grey image undecoded (Frame::deferred, the
  // bytes as delivered), for a consumer that decodes only the rows it reads (the face
  // pipeline). Call before Start(). False if this source cannot: its frames come decoded, as
  // without the call. A deferred frame's data is checked only as far as the consumer decodes.
  virtual bool DeferRightDecoding() { return false; }
  // The same for each left frame, for a consumer that decodes it in full itself, into a buffer
  // of its own reused pair to pair (the face pipeline: then no frame-sized image is allocated,
  // and none copied, per pair). Call before Start(). False if this source cannot.
  virtual bool DeferLeftDecoding() { return false; }

  // A consumer that failed to decode a deferred frame of `side` (0 left, 1 right) reports it
  // here, so that the source's counters, and what reads them (the run's summary, /metrics,
  // MQTT), count it as one of its own decode failures. Thread-safe. False if this source
  // keeps no such counter (it defers nothing): the caller counts it itself.
  virtual bool AddDecodeFailure(int /*side*/) { return false; }

  // Gives back a pair that Next() returned and the consumer is done with, for the source to
  // reuse its memory in the pairs to come (a replay reads each file into the byte buffer of an
  // earlier one: no allocation per frame). Optional: a pair that is only dropped is freed.
  // Thread-safe. The default frees it.
  virtual void Recycle(StereoFrame /*pair*/) {}
};

}  // namespace stereodist
