#include "stereodist/capture/live_source.h"

#include <poll.h>
#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <functional>
#include <mutex>
#include <new>
#include <opencv2/core.hpp>
#include <thread>

#include "stereodist/base/bounded_queue.h"
#include "stereodist/base/event.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/thread_name.h"
#include "stereodist/capture/device_list.h"
#include "stereodist/capture/frame_decoder.h"
#include "stereodist/capture/pairer.h"
#include "stereodist/capture/v4l2_camera.h"

namespace stereodist {

namespace fs = std::filesystem;

bool LiveOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = msg;
    return false;
  };
  std::string pf = pixel_format;
  std::transform(pf.begin(), pf.end(), pf.begin(),
                 [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  if (pf != "AUTO" && pf != "MJPG" && pf != "MJPEG" && pf != "YUYV" && pf != "GREY") {
    return fail("capture.pixel_format '" + pixel_format + "': expected auto, MJPG, YUYV or GREY");
  }
  if (width <= 0 || width > 8192) return fail("capture.width must be in 1..8192 px");
  if (height <= 0 || height > 8192) return fail("capture.height must be in 1..8192 px");
  if (!(fps > 0 && fps <= 1000)) return fail("capture.fps must be in (0, 1000]");
  if (buffer_count < 2 || buffer_count > 16) return fail("capture.buffer_count must be in 2..16");
  if (pair_tolerance_ms == 0 || std::isnan(pair_tolerance_ms)) {
    return fail("capture.pair_tolerance_ms must be > 0 (or negative for half a frame period)");
  }
  if (frame_timeout_ms < 100) return fail("capture.frame_timeout_ms must be >= 100");
  if (reopen_backoff_min_ms < 1) return fail("capture.reopen_backoff_min_ms must be >= 1");
  if (reopen_backoff_max_ms < reopen_backoff_min_ms) {
    return fail("capture.reopen_backoff_max_ms must be >= reopen_backoff_min_ms");
  }
  if (max_pairs < 0) return fail("max_pairs must be >= 0");
  const auto& c = controls;
  if (c.exposure != "auto" && c.exposure != "manual" && c.exposure != "leave") {
    return fail("capture.controls.exposure '" + c.exposure + "': expected auto, manual or leave");
  }
  if (c.white_balance != "auto" && c.white_balance != "manual" && c.white_balance != "leave") {
    return fail("capture.controls.white_balance '" + c.white_balance +
                "': expected auto, manual or leave");
  }
  if (c.power_line_frequency_hz != -1 && c.power_line_frequency_hz != 0 &&
      c.power_line_frequency_hz != 50 && c.power_line_frequency_hz != 60) {
    return fail("capture.controls.power_line_frequency_hz must be 0, 50, 60 or -1 (leave)");
  }
  if (!left_device.empty() && left_device == right_device) {
    return fail("left and right camera are the same device: " + left_device);
  }
  return true;
}

bool LiveCamerasPresent(const LiveOptions& options) {
  if (options.left_device.empty() || options.right_device.empty()) return false;
  std::error_code ec;
  return fs::exists(options.left_device, ec) && fs::exists(options.right_device, ec);
}

namespace {

constexpr const char* kSideName[2] = {"left", "right"};

// The live source. Threads: one capture thread per camera owns that camera's device (opened
// on the caller's thread and handed over before the thread starts); the pairer and the
// counters sit behind mutex_; Next() runs on the consumer's thread. Stop() from any thread.
class LiveSource final : public FrameSource {
 public:
  LiveSource(const LiveOptions& options, std::array<OpenedCamera, 2> cameras,
             std::array<CameraRequest, 2> requests, const PairerOptions& pairer_options)
      : options_(options),
        requests_(std::move(requests)),
        pairer_(pairer_options),
        tolerance_ms_(pairer_options.tolerance_ms),
        // The most frames of one camera alive at once: the pairer's pending ones (one more
        // while it trims), the one being decoded, the output queue's, and downstream the
        // reader's, the run queue's, the pair being measured and the one kept from before.
        max_frames_in_flight_(pairer_options.max_pending + 7),
        output_(1, QueueFullPolicy::kDropOldest) {
    for (int i = 0; i < 2; ++i) {
      info_[i] = cameras[i].info;
      format_[i] = cameras[i].format;
      capture_[i] = std::move(cameras[i].capture);
    }
  }

  ~LiveSource() override {
    Stop();
    for (size_t bytes : reserved_bytes_) FramePool::Shared().Release(bytes, max_frames_in_flight_);
  }

  Status Start() override {
    std::lock_guard start_lock(start_mutex_);
    if (started_) return OkStatus();
    if (stop_.IsSignalled()) return MakeError(ErrorCode::kCancelled, "live source stopped");
    for (int i = 0; i < 2; ++i) {
      if (Status s = capture_[i]->Start(); !s) {
        for (int j = 0; j < i; ++j) {
          if (Status off = capture_[j]->Stop(); !off) spdlog::debug("{}", off.error().message);
        }
        return s;
      }
    }
    ReserveFrameMemory();
    const int64_t now = MonotonicNowNs();
    {
      // LiveDetails() may already be polled from another thread (metrics, watchdog).
      std::lock_guard lock(mutex_);
      for (int i = 0; i < 2; ++i) {
        CameraState& cam = state_[i];
        cam.stream_start_ns = now;
        cam.last_frame_ns = now;
        stats_.cameras[i].streaming = true;
      }
      last_pair_ns_ = now;
    }
    for (int i = 0; i < 2; ++i) {
      threads_[i] = std::thread([this, i] { CaptureLoop(i); });
    }
    started_ = true;
    spdlog::info("live: streaming {} + {}, pairs within {:.1f} ms", requests_[0].device,
                 requests_[1].device, tolerance_ms_);
    return OkStatus();
  }

  Result<StereoFrame> Next(int timeout_ms) override {
    if (options_.max_pairs > 0 && delivered_.load() >= static_cast<uint64_t>(options_.max_pairs)) {
      return MakeError(ErrorCode::kEndOfStream,
                       "live: " + std::to_string(options_.max_pairs) + " pairs delivered (max)");
    }
    if (stop_.IsSignalled()) return StoppedError();
    auto pair = output_.Pop(std::chrono::milliseconds(std::max(timeout_ms, 0)));
    if (!pair) {
      if (stop_.IsSignalled()) return StoppedError();
      return MakeError(ErrorCode::kTimeout,
                       "live: no frame pair within " + std::to_string(timeout_ms) + " ms");
    }
    const double latency_ms =
        (MonotonicNowNs() - std::max(pair->left.timestamp_ns, pair->right.timestamp_ns)) / 1e6;
    {
      std::lock_guard lock(mutex_);
      ++delivered_;
      latency_sum_ms_ += latency_ms;
      if (delivered_.load() == 1 || latency_ms > stats_.delivery_latency_max_ms) {
        stats_.delivery_latency_max_ms = latency_ms;
      }
    }
    return std::move(*pair);
  }

  void Stop() override {
    stop_.Signal();
    output_.Stop();
    std::lock_guard start_lock(start_mutex_);
    for (auto& t : threads_) {
      if (t.joinable() && t.get_id() != std::this_thread::get_id()) t.join();
    }
    // Threads never started (Start() failed or was not called): the devices are still ours.
    for (auto& c : capture_) c.reset();
  }

  std::array<CameraInfo, 2> Cameras() const override { return info_; }

  std::string TimestampSource() const override { return timestamp_source_; }

  SourceStats Stats() const override {
    LiveStats ls = Detailed();
    SourceStats s;
    s.pairs_delivered = ls.pairs_delivered;
    s.pairs_skipped = ls.pairs_skipped;
    for (const auto& c : ls.cameras) {
      s.frames_dropped += c.sequence_gaps + c.unpartnered + c.discarded;
      s.decode_failures += c.decode_failures;
      s.wrong_size += c.wrong_size;
      s.device_errors += c.faults;
    }
    return s;
  }

  std::string Describe() const override {
    return "live " + requests_[0].device + " + " + requests_[1].device;
  }

  bool IsLive() const override { return true; }
  std::optional<LiveStats> LiveDetails() const override { return Detailed(); }

  bool DeferRightDecoding() override {
    std::lock_guard start_lock(start_mutex_);
    // A recording source (keep_stored) stores a PNG of each YUYV frame's grey: it decodes.
    if (started_ || options_.keep_stored) return false;
    defer_right_ = true;  // read by the capture threads, which start later
    return true;
  }

  bool AddDecodeFailure(int side) override {
    if (side != 0 && side != 1) return false;
    std::lock_guard lock(mutex_);
    ++stats_.cameras[side].decode_failures;
    return true;
  }

  LiveStats Detailed() const {
    std::lock_guard lock(mutex_);
    LiveStats s = stats_;
    const PairerStats& ps = pairer_.stats();
    for (int i = 0; i < 2; ++i) {
      s.cameras[i].unpartnered = ps.unpartnered[i];
      s.cameras[i].discarded = ps.discarded[i];
    }
    s.pairs_made = ps.pairs;
    s.pairs_delivered = delivered_.load();
    s.pairs_skipped = output_.dropped();
    s.tolerance_ms = tolerance_ms_;
    if (s.pairs_delivered > 0) s.delivery_latency_mean_ms = latency_sum_ms_ / s.pairs_delivered;
    return s;
  }

  void SetTimestampSource(std::string s) { timestamp_source_ = std::move(s); }

 private:
  // What one capture thread knows of its camera. Touched only by that thread, except where
  // noted.
  struct CameraState {
    int64_t stream_start_ns = 0;
    std::atomic<int64_t> last_frame_ns{
        0};                      // monotonic time of the last frame (read by the other thread)
    bool have_sequence = false;  // a frame of the current stream was seen
    uint32_t last_driver_sequence = 0;
    uint64_t sequence_base = 0;  // added to rebased sequence numbers (continues after reopen)
    uint64_t next_sequence = 0;
    int64_t lost_since_ns = 0;
    bool in_fault = false;  // between a fault and the next frame
    bool warned_clock = false;
    bool warned_decode = false;
    int backoff_ms = 0;
    std::atomic<bool> restart_requested{false};  // set by the other thread (pairing stall)
  };

  // kCancelled after Stop(), or the error that stopped a capture thread.
  Error StoppedError() const {
    std::lock_guard lock(mutex_);
    if (fatal_error_) return *fatal_error_;
    return MakeError(ErrorCode::kCancelled, "live source stopped");
  }

  std::string Name(int side) const {
    return std::string(kSideName[side]) + " camera " + requests_[side].device;
  }

  // Waits on the stop event; true if stopped.
  bool WaitStop(int ms) { return stop_.WaitFor(ms); }

  // The capture thread's top: no exception leaves it (std::terminate). One that arrives here
  // (cv::Exception, std::bad_alloc) stops the source; Next() then returns it as the run's
  // error, naming the camera and the frame.
  void CaptureLoop(int side) {
    SetThreadName(side == 0 ? "sd-cap-left" : "sd-cap-right");
    try {
      CaptureLoopBody(side);
      return;
    } catch (const cv::Exception& e) {
      FatalError(side, "OpenCV error: " + e.err + " in " + e.func);
    } catch (const std::bad_alloc&) {
      FatalError(side, "out of memory");
    } catch (const std::exception& e) {
      FatalError(side, e.what());
    } catch (...) {
      FatalError(side, "unknown exception");
    }
    capture_[side].reset();
    std::lock_guard lock(mutex_);
    stats_.cameras[side].streaming = false;
  }

  void FatalError(int side, const std::string& what) {
    Error e = MakeError(
        ErrorCode::kInternal,
        Name(side) + ": at frame " + std::to_string(state_[side].next_sequence) + ": " + what);
    {
      std::lock_guard lock(mutex_);
      if (!fatal_error_) fatal_error_ = e;
    }
    stop_.Signal();
    output_.Stop();
  }

  void CaptureLoopBody(int side) {
    CameraState& cam = state_[side];
    cam.backoff_ms = options_.reopen_backoff_min_ms;
    while (!stop_.IsSignalled()) {
      if (!capture_[side]) {
        if (WaitStop(cam.backoff_ms)) break;
        Reopen(side);
        continue;
      }
      if (cam.restart_requested.exchange(false)) {
        Fault(side, "restarting it to re-align the two cameras' timestamps", /*report=*/false);
        continue;
      }
      const int64_t now = MonotonicNowNs();
      const int64_t silent_ms = (now - cam.last_frame_ns.load()) / 1000000;
      if (silent_ms >= options_.frame_timeout_ms) {
        Fault(side, "no frame for " + std::to_string(silent_ms) + " ms (stalled)");
        continue;
      }
      // Wake at least every 100 ms to honour restart requests.
      int timeout = static_cast<int>(std::min<int64_t>(options_.frame_timeout_ms - silent_ms, 100));
      pollfd fds[2] = {{capture_[side]->device().fd(), POLLIN, 0}, {stop_.fd(), POLLIN, 0}};
      int r = ::poll(fds, 2, timeout);
      if (r < 0) {
        if (errno == EINTR) continue;
        Fault(side, std::string("poll failed: ") + std::strerror(errno));
        continue;
      }
      if (fds[1].revents & POLLIN) break;
      if (r == 0) continue;
      if (fds[0].revents & (POLLIN | POLLERR | POLLHUP | POLLNVAL)) {
        // One buffer per wake-up: poll returns at once if more are ready, and DQBUF is never
        // called on an empty queue (libv4l2 would complain about EAGAIN). On POLLERR still try
        // DQBUF: it gives the errno (EIO after a fatal streaming error, ENODEV after an
        // unplug) for the message.
        if (!ReadOne(side) && (fds[0].revents & (POLLERR | POLLHUP | POLLNVAL))) {
          if (capture_[side]) Fault(side, "device reported an error (POLLERR)");
        }
      }
    }
    capture_[side].reset();
    std::lock_guard lock(mutex_);
    stats_.cameras[side].streaming = false;
  }

  // The frame pool's blocks for the most frames in flight, mapped now: what the capture path
  // needs is resident from the start and never grows (an unplug, when the other camera's
  // frames wait for a partner, is when the most are alive at once). A camera that comes back
  // with another format is refused (Reopen), so the sizes hold for the whole run.
  void ReserveFrameMemory() {
    for (int side = 0; side < 2; ++side) {
      const V4l2DeviceFormat& f = format_[side];
      const size_t w = f.width, h = f.height;
      const bool plain = !options_.want_color && !options_.keep_stored;
      size_t bytes = w * h;  // the grey image
      if (side == 1 && defer_right_ && plain) {
        if (f.pixel_format.IsJpeg()) continue;  // the JPEG bytes, not a frame-sized image
        if (f.pixel_format.fourcc == V4L2_PIX_FMT_YUYV) {
          bytes = std::max<size_t>(f.bytes_per_line, 2 * w) * h;  // the packed rows
        }
      }
      reserved_bytes_.push_back(bytes);  // released by the destructor, mapped or not
      if (!FramePool::Shared().Reserve(bytes, max_frames_in_flight_)) {
        spdlog::debug("{}: cannot reserve {} frame buffers of {} bytes", Name(side),
                      max_frames_in_flight_, bytes);
      }
    }
  }

  // Dequeues one buffer if one is ready, decodes it and hands it to the pairer. Returns true if
  // a buffer came.
  bool ReadOne(int side) {
    {
      std::optional<Frame> frame;
      bool jpeg = format_[side].pixel_format.IsJpeg();
      const bool defer = side == 1 && defer_right_;
      bool failed_decode = false;
      auto got = capture_[side]->DequeueAndRequeue([&](const V4l2BufferView& buf) {
        if (buf.error()) {
          failed_decode = true;  // the driver says the data is corrupt (V4L2_BUF_FLAG_ERROR)
          NoteSequence(side, buf.sequence);
          return;
        }
        Frame f;
        if (jpeg) {
          // Copy only; decode after the buffer is back with the driver.
          f.stored.assign(buf.data, buf.data + buf.bytes_used);
          f.stored_ext = "jpg";
          f.pixel_format = format_[side].pixel_format.ToString();
        } else {
          DecodeOptions d;
          d.want_color = options_.want_color;
          d.pool = &FramePool::Shared();
          auto decoded = defer ? DeferFrame(format_[side], buf.data, buf.bytes_used, d)
                               : DecodeFrame(format_[side], buf.data, buf.bytes_used, d);
          if (!decoded) {
            LogDecodeFailure(side, decoded.error());
            failed_decode = true;
            NoteSequence(side, buf.sequence);
            return;
          }
          f = std::move(*decoded);
        }
        f.sequence = NoteSequence(side, buf.sequence);
        f.timestamp_ns = Timestamp(side, buf);
        frame = std::move(f);
      });
      if (!got) {
        Fault(side, got.error().message);
        return false;
      }
      if (!*got) return false;
      CameraState& cam = state_[side];
      cam.last_frame_ns = MonotonicNowNs();
      if (cam.in_fault) {
        // The episode ends with the first frame, not with a successful reopen: a camera that
        // reopens but stays silent is still the same fault.
        cam.in_fault = false;
        cam.backoff_ms = options_.reopen_backoff_min_ms;
        spdlog::info("{}: streaming again after {:.1f} s", Name(side),
                     (cam.last_frame_ns.load() - cam.lost_since_ns) / 1e9);
      }
      if (failed_decode) {
        std::lock_guard lock(mutex_);
        ++stats_.cameras[side].decode_failures;
        return true;
      }
      DecodeOptions d;
      d.want_color = options_.want_color;
      d.keep_stored = options_.keep_stored;
      d.pool = &FramePool::Shared();
      // A frame of another size than negotiated never reaches the pipeline (which would end
      // the run on it): checked from the JPEG header, skipped and counted.
      d.expected_width = static_cast<int>(format_[side].width);
      d.expected_height = static_cast<int>(format_[side].height);
      Status post = OkStatus();
      if (jpeg) {
        post = defer ? DeferStoredInPlace(&*frame, d) : DecodeJpegInPlace(&*frame, d);
      } else if (options_.keep_stored) {
        post = EncodeStoredPng(&*frame);
      }
      if (!post) {
        LogDecodeFailure(side, post.error());
        std::lock_guard lock(mutex_);
        ++(IsWrongSize(post.error()) ? stats_.cameras[side].wrong_size
                                     : stats_.cameras[side].decode_failures);
        return true;
      }
      if (options_.on_frame) options_.on_frame(side, *frame);
      Deliver(side, std::move(*frame));
      return true;
    }
  }

  // The first bad frame of a camera is a warning, the rest debug (a camera sending only bad
  // frames must not flood the log; the summary counts them).
  void LogDecodeFailure(int side, const Error& e) {
    CameraState& cam = state_[side];
    if (!cam.warned_decode) {
      cam.warned_decode = true;
      spdlog::warn("{}: frame {}: {}; skipped (further ones are counted, not logged)", Name(side),
                   cam.next_sequence, e.message);
    } else {
      spdlog::debug("{}: frame {}: {}; skipped", Name(side), cam.next_sequence, e.message);
    }
  }

  // Rebases the driver's sequence number and counts gaps. Returns the rebased number.
  uint64_t NoteSequence(int side, uint32_t driver_seq) {
    CameraState& cam = state_[side];
    if (!cam.have_sequence) {
      cam.have_sequence = true;
      cam.last_driver_sequence = driver_seq;
      cam.sequence_base = cam.next_sequence;
      cam.next_sequence = cam.sequence_base + 1;
      return cam.sequence_base;
    }
    // uint32 arithmetic handles a wrap of the driver's counter.
    uint32_t step = driver_seq - cam.last_driver_sequence;
    cam.last_driver_sequence = driver_seq;
    if (step == 0) step = 1;  // a driver that does not count
    if (step > 1) {
      std::lock_guard lock(mutex_);
      stats_.cameras[side].sequence_gaps += step - 1;
    }
    uint64_t seq = cam.next_sequence + step - 1;
    cam.next_sequence = seq + 1;
    return seq;
  }

  int64_t Timestamp(int side, const V4l2BufferView& buf) {
    CameraState& cam = state_[side];
    // A zero timestamp means the driver sets none; any other value is taken as it is (a
    // driver's jump must show up as a jump, not be papered over with arrival times).
    if (capture_[side]->monotonic() && buf.timestamp_ns != 0) return buf.timestamp_ns;
    if (!cam.warned_clock) {
      cam.warned_clock = true;
      spdlog::warn(
          "{}: the driver gives no CLOCK_MONOTONIC buffer timestamps; pairing by "
          "dequeue time instead (less exact)",
          Name(side));
    }
    return MonotonicNowNs();
  }

  void Deliver(int side, Frame frame) {
    std::vector<StereoFrame> pairs;
    bool restart = false;
    {
      std::lock_guard lock(mutex_);
      ++stats_.cameras[side].frames;
      last_timestamp_[side] = frame.timestamp_ns;
      pairer_.Push(static_cast<Pairer::Side>(side), std::move(frame), &pairs);
      const int64_t now = MonotonicNowNs();
      if (!pairs.empty()) {
        last_pair_ns_ = now;
        pairing_stall_reported_ = false;
      } else if (stats_.cameras[0].streaming && stats_.cameras[1].streaming &&
                 now - last_pair_ns_ > int64_t{options_.frame_timeout_ms} * 1000000 &&
                 now - state_[1 - side].last_frame_ns.load() <
                     int64_t{options_.frame_timeout_ms} * 1000000) {
        // Both cameras deliver but their timestamps never meet (a clock jump on one side).
        restart = true;
        last_pair_ns_ = now;
        ++stats_.pairing_restarts;
        if (!pairing_stall_reported_) {
          pairing_stall_reported_ = true;
          spdlog::warn(
              "live: both cameras deliver but no pair within {:.1f} ms for {} ms "
              "(timestamps {:.1f} ms apart); restarting both streams",
              tolerance_ms_, options_.frame_timeout_ms,
              (state_last_timestamp(0) - state_last_timestamp(1)) / 1e6);
        }
      }
      if (!restart) {
        for (auto& p : pairs) output_.Push(std::move(p));
      }
    }
    if (restart) {
      state_[0].restart_requested = true;
      state_[1].restart_requested = true;
    }
  }

  int64_t state_last_timestamp(int side) const { return last_timestamp_[side]; }

  // The camera failed: say so once per episode (an episode lasts until a frame comes again),
  // close it and forget its pending frames. `report` false: a deliberate restart.
  void Fault(int side, const std::string& what, bool report = true) {
    CameraState& cam = state_[side];
    capture_[side].reset();  // closing the last handle lets vivid (and USB) reconnect
    cam.have_sequence = false;
    const bool new_episode = report && !cam.in_fault;
    if (new_episode) {
      cam.in_fault = true;
      cam.lost_since_ns = MonotonicNowNs();
      cam.backoff_ms = options_.reopen_backoff_min_ms;
    }
    {
      std::lock_guard lock(mutex_);
      pairer_.ResetSide(static_cast<Pairer::Side>(side));
      stats_.cameras[side].streaming = false;
      if (new_episode) ++stats_.cameras[side].faults;
    }
    if (new_episode) {
      spdlog::warn("{}: {}; measurement paused, reopening it when it is back", Name(side), what);
    } else {
      spdlog::debug("{}: {}", Name(side), what);
    }
  }

  void Reopen(int side) {
    CameraState& cam = state_[side];
    auto opened = OpenCamera(requests_[side]);
    Status started = opened ? OkStatus() : Status(opened.error());
    if (opened) {
      const V4l2DeviceFormat& f = opened->format;
      if (!(f.pixel_format == format_[side].pixel_format) || f.width != format_[side].width ||
          f.height != format_[side].height) {
        started = MakeError(ErrorCode::kUnsupported, requests_[side].device + ": came back as " +
                                                         ToString(f) + " instead of " +
                                                         ToString(format_[side]));
      } else {
        started = opened->capture->Start();
      }
    }
    if (!started) {
      spdlog::debug("{}: reopen failed: {}", Name(side), started.error().message);
      cam.backoff_ms = std::min(cam.backoff_ms * 2, options_.reopen_backoff_max_ms);
      return;
    }
    capture_[side] = std::move(opened->capture);
    const int64_t now = MonotonicNowNs();
    cam.last_frame_ns = now;
    cam.stream_start_ns = now;
    cam.have_sequence = false;
    // A reopened camera that stays silent stalls again: back off further next time.
    cam.backoff_ms = std::min(cam.backoff_ms * 2, options_.reopen_backoff_max_ms);
    spdlog::debug("{}: reopened", Name(side));
    std::lock_guard lock(mutex_);
    stats_.cameras[side].streaming = true;
    ++stats_.cameras[side].reopens;
    last_pair_ns_ = now;
  }

  const LiveOptions options_;
  const std::array<CameraRequest, 2> requests_;
  std::array<CameraInfo, 2> info_;
  std::array<V4l2DeviceFormat, 2> format_;
  // capture_[i] belongs to capture thread i once Start() has run.
  std::array<std::unique_ptr<V4l2Capture>, 2> capture_;
  std::array<CameraState, 2> state_;
  std::array<int64_t, 2> last_timestamp_{};  // guarded by mutex_
  std::string timestamp_source_ = "end-of-frame";

  mutable std::mutex mutex_;          // guards pairer_, stats_, last_pair_ns_, fatal_error_
  std::optional<Error> fatal_error_;  // an exception that stopped a capture thread
  Pairer pairer_;
  LiveStats stats_;
  int64_t last_pair_ns_ = 0;
  double latency_sum_ms_ = 0.0;
  bool pairing_stall_reported_ = false;
  const double tolerance_ms_;
  const int max_frames_in_flight_;
  std::vector<size_t> reserved_bytes_;  // FramePool::Shared() reservations, one per camera

  BoundedQueue<StereoFrame> output_;
  std::atomic<uint64_t> delivered_{0};
  StopEvent stop_;
  std::mutex start_mutex_;
  bool started_ = false;
  bool defer_right_ = false;  // right frames' grey left undecoded (DeferRightDecoding)
  std::array<std::thread, 2> threads_;
};

}  // namespace

Result<std::unique_ptr<FrameSource>> OpenLiveSource(const LiveOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, why);
  if (options.left_device.empty() || options.right_device.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "live capture needs two cameras: set --left DEV and --right DEV "
                     "(see `stereodist devices`)");
  }
  std::error_code ec;
  auto l = fs::weakly_canonical(options.left_device, ec);
  auto r = fs::weakly_canonical(options.right_device, ec);
  if (!ec && l == r) {
    return MakeError(ErrorCode::kInvalidArgument,
                     options.left_device + " and " + options.right_device + " are the same camera");
  }
  const std::array<std::string, 2> paths = {options.left_device, options.right_device};
  std::array<std::unique_ptr<V4l2Device>, 2> devs;
  std::array<std::vector<V4l2PixelFormat>, 2> formats;
  for (int i = 0; i < 2; ++i) {
    auto d = V4l2Device::Open(paths[i]);
    if (!d) return d.error();
    if (Status s = CheckCaptureDevice(**d); !s) return s.error();
    formats[i] = (*d)->PixelFormats();
    devs[i] = std::move(*d);
  }
  auto chosen = ChoosePixelFormat(options.pixel_format, formats[0], formats[1], paths[0], paths[1]);
  if (!chosen) return chosen.error();

  std::array<CameraRequest, 2> requests;
  std::array<OpenedCamera, 2> cams;
  for (int i = 0; i < 2; ++i) {
    CameraRequest& req = requests[i];
    req.device = paths[i];
    req.pixel_format = *chosen;
    req.width = options.width;
    req.height = options.height;
    req.fps = options.fps;
    req.buffer_count = options.buffer_count;
    req.controls = options.controls;
    auto cam = ConfigureCamera(std::move(devs[i]), req);
    if (!cam) return cam.error();
    cams[i] = std::move(*cam);
    const OpenedCamera& c = cams[i];
    std::string asked;
    if (static_cast<int>(c.format.width) != options.width ||
        static_cast<int>(c.format.height) != options.height ||
        std::abs(c.fps - options.fps) > 0.01) {
      asked = fmt::format(" (asked {}x{} @ {:g} fps)", options.width, options.height, options.fps);
    }
    spdlog::info("{} camera {} ({}, {}): {} {}x{} @ {:.3g} fps, {} buffers, {} timestamps{}",
                 kSideName[i], paths[i], c.info.name, c.info.bus, c.format.pixel_format.ToString(),
                 c.format.width, c.format.height, c.fps, c.capture->buffer_count(),
                 TimestampSourceName(c.capture->timestamp_source()), asked);
    if (!c.unset_controls.empty()) {
      std::string list;
      for (const auto& u : c.unset_controls) list += (list.empty() ? "" : ", ") + u;
      spdlog::warn("{} camera {}: could not set {}", kSideName[i], paths[i], list);
    }
    if (!c.capture->monotonic()) {
      spdlog::warn("{} camera {}: buffer timestamps are not CLOCK_MONOTONIC", kSideName[i],
                   paths[i]);
    }
  }
  if (cams[0].format.width != cams[1].format.width ||
      cams[0].format.height != cams[1].format.height) {
    spdlog::warn("live: the cameras deliver different sizes ({}x{} and {}x{})",
                 cams[0].format.width, cams[0].format.height, cams[1].format.width,
                 cams[1].format.height);
  }
  const std::string ctl0 = UsbControllerOf(cams[0].info.bus);
  if (!chosen->IsJpeg() && !ctl0.empty() && ctl0 == UsbControllerOf(cams[1].info.bus)) {
    spdlog::info(
        "live: both cameras share USB controller {} with uncompressed {}; if streaming "
        "fails for bandwidth, use MJPG or a lower size or rate",
        ctl0, chosen->ToString());
  }
  const auto ts0 = cams[0].capture->timestamp_source();
  const auto ts1 = cams[1].capture->timestamp_source();
  if (ts0 != ts1) {
    spdlog::warn("live: the cameras timestamp differently ({} / {}); skews include exposure time",
                 TimestampSourceName(ts0), TimestampSourceName(ts1));
  }

  // Half the longer of the two frame periods the drivers gave (or asked for, if unreported).
  double period_ms = 0.0;
  for (const auto& c : cams) {
    double fps = c.fps > 0 ? c.fps : options.fps;
    period_ms = std::max(period_ms, 1000.0 / fps);
  }
  PairerOptions po;
  po.nominal_period_ms = period_ms;
  po.tolerance_ms = options.pair_tolerance_ms > 0 ? options.pair_tolerance_ms : period_ms / 2;
  po.max_pending = std::max(2, options.buffer_count + 1);
  auto source = std::make_unique<LiveSource>(options, std::move(cams), requests, po);
  source->SetTimestampSource(TimestampSourceName(ts0));
  return std::unique_ptr<FrameSource>(std::move(source));
}

}  // namespace stereodist
