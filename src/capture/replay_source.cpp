#include "stereodist/capture/replay_source.h"

#include <fcntl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>

#include "stereodist/base/event.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/unique_fd.h"
#include "stereodist/capture/frame_decoder.h"
#include "stereodist/io/image_codec.h"

namespace stereodist {

namespace fs = std::filesystem;

bool ReplayOptions::IsValid(std::string* error) const {
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    *error = "fps must be a positive number of frames per second";
    return false;
  }
  if (max_frames < 0) {
    *error = "max_frames must be >= 0 (0 = all)";
    return false;
  }
  return true;
}

namespace {

// One pair to replay: two files and their recorded metadata.
struct ReplayItem {
  uint64_t pair_id = 0;
  std::array<std::string, 2> files;  // relative to the source's folder (ReplayFolder)
  std::array<uint64_t, 2> sequence{};
  std::array<int64_t, 2> timestamp_ns{};
};

// Where a replay's files are: a session's folder, opened once so that each frame's open(2)
// looks up one name, not the whole path again; or, for image files named on their own, the
// working directory (AT_FDCWD, the names as given).
struct ReplayFolder {
  fs::path path;  // empty: the working directory
  UniqueFd fd;    // of `path` (invalid: AT_FDCWD)

  int Fd() const { return fd.valid() ? fd.get() : AT_FDCWD; }
  // `file` named as in messages (the folder and the name).
  std::string Name(const std::string& file) const {
    return path.empty() ? file : (path / file).string();
  }
};

// The lower-case extension of a file name without its dot, "jpeg" as "jpg".
std::string ExtOf(const fs::path& p) {
  std::string e = p.extension().string();
  if (!e.empty() && e[0] == '.') e.erase(0, 1);
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (e == "jpeg") e = "jpg";
  return e;
}

// Replays a list of file pairs. Thread-bound to its consumer except Stop(), Stats(),
// AddDecodeFailure() and Recycle().
class ReplaySource final : public FrameSource {
 public:
  ReplaySource(ReplayFolder folder, std::vector<ReplayItem> items,
               std::array<CameraInfo, 2> cameras, std::string timestamp_source,
               std::string description, ReplayOptions options, std::optional<Session> session)
      : folder_(std::move(folder)),
        items_(std::move(items)),
        cameras_(std::move(cameras)),
        timestamp_source_(std::move(timestamp_source)),
        description_(std::move(description)),
        options_(options),
        session_(std::move(session)) {}

  Status Start() override {
    if (items_.empty()) {
      return MakeError(ErrorCode::kInvalidArgument, description_ + ": has no frames to replay");
    }
    started_ = true;
    return OkStatus();
  }

  Result<StereoFrame> Next(int /*timeout_ms*/) override {
    for (;;) {
      if (stop_.IsSignalled()) return MakeError(ErrorCode::kCancelled, "stopped");
      if (!started_) return MakeError(ErrorCode::kInternal, "Next() before Start()");
      if (options_.max_frames > 0 && delivered_ >= static_cast<uint64_t>(options_.max_frames)) {
        return MakeError(ErrorCode::kEndOfStream, "max frames reached");
      }
      if (index_ >= items_.size()) {
        if (!options_.loop) return MakeError(ErrorCode::kEndOfStream, "end of " + description_);
        index_ = 0;
        ++loops_;
      }
      const ReplayItem& item = items_[index_++];
      const int64_t span = items_.back().timestamp_ns[0] - items_.front().timestamp_ns[0] +
                           static_cast<int64_t>(std::llround(1e9 / options_.fps));
      const int64_t offset = loops_ * span;

      StereoFrame pair;
      pair.pair_id = loops_ * (items_.back().pair_id + 1) + item.pair_id;
      bool ok = true;
      bool wrong_size = false;
      for (int i = 0; i < 2 && ok; ++i) {
        Frame& f = i == 0 ? pair.left : pair.right;
        f.sequence = item.sequence[i] + static_cast<uint64_t>(loops_) * items_.size();
        f.timestamp_ns = item.timestamp_ns[i] + offset;
        f.pixel_format = cameras_[i].pixel_format;
        f.stored = TakeBuffer();
        if (Status read = ReadFileInto(folder_.Fd(), item.files[i].c_str(), &f.stored);
            !read || f.stored.empty()) {
          spdlog::warn("{}: cannot read frame; skipped", folder_.Name(item.files[i]));
          ok = false;
          break;
        }
        f.stored_ext = ExtOf(item.files[i]);
        DecodeOptions d;
        d.want_color = options_.want_color;
        d.keep_stored = options_.keep_stored;
        // The stream's size: the manifest's, else the first frame's. A frame of another size
        // is skipped like an undecodable one (a pipeline would refuse it and end the run).
        d.expected_width = cameras_[i].width > 0 ? cameras_[i].width : first_size_[i].width;
        d.expected_height = cameras_[i].height > 0 ? cameras_[i].height : first_size_[i].height;
        const bool defer = i == 0 ? defer_left_ : defer_right_;
        const Status decoded = defer ? DeferStoredInPlace(&f, d) : DecodeStoredInPlace(&f, d);
        if (Status s = decoded; !s) {
          wrong_size = IsWrongSize(s.error());
          spdlog::warn("{}: {}; skipped", folder_.Name(item.files[i]), s.error().message);
          ok = false;
          break;
        }
        if (first_size_[i].empty()) first_size_[i] = f.size();
      }
      if (ok && pair.left.size() != pair.right.size()) {
        spdlog::warn("{}: is {}x{} but {} is {}x{}; pair skipped", folder_.Name(item.files[1]),
                     pair.right.size().width, pair.right.size().height, folder_.Name(item.files[0]),
                     pair.left.size().width, pair.left.size().height);
        ok = false;
        wrong_size = true;
      }
      if (!ok) {
        {
          std::lock_guard lock(stats_mutex_);
          ++(wrong_size ? stats_.wrong_size : stats_.decode_failures);
        }
        // A looped replay in which no pair can be used would spin for ever.
        if (++failed_in_a_row_ >= items_.size()) {
          return MakeError(ErrorCode::kCorrupt,
                           description_ + ": no frame pair of it can be used (all skipped)");
        }
        continue;
      }
      failed_in_a_row_ = 0;
      pair.timestamp_ns = pair.left.timestamp_ns;
      pair.skew_ms = static_cast<double>(pair.right.timestamp_ns - pair.left.timestamp_ns) * 1e-6;
      if (options_.pace == Pace::kRealtime) {
        // Wait until this pair's recorded time, relative to the first pair delivered.
        const int64_t now = MonotonicNowNs();
        if (delivered_ == 0) {
          wall_start_ns_ = now;
          stream_start_ns_ = pair.timestamp_ns;
        }
        const int64_t due = wall_start_ns_ + (pair.timestamp_ns - stream_start_ns_);
        if (due > now && stop_.WaitFor(static_cast<int>((due - now + 999999) / 1000000))) {
          return MakeError(ErrorCode::kCancelled, "stopped");
        }
        pair.captured_ns =
            due + std::max<int64_t>(0, pair.right.timestamp_ns - pair.left.timestamp_ns);
      }
      ++delivered_;
      {
        std::lock_guard lock(stats_mutex_);
        stats_.pairs_delivered = delivered_;
      }
      return pair;
    }
  }

  void Stop() override { stop_.Signal(); }
  bool DeferRightDecoding() override {
    // Colour is decoded by the source anyway; only the grey is left to the consumer.
    defer_right_ = !started_;
    return defer_right_;
  }
  bool DeferLeftDecoding() override {
    defer_left_ = !started_;
    return defer_left_;
  }
  bool AddDecodeFailure(int /*side*/) override {
    std::lock_guard lock(stats_mutex_);
    ++stats_.decode_failures;
    return true;
  }
  void Recycle(StereoFrame pair) override {
    std::lock_guard lock(spare_mutex_);
    for (Frame* f : {&pair.left, &pair.right}) {
      for (std::vector<uint8_t>* bytes : {&f->deferred.bytes, &f->stored}) {
        if (bytes->capacity() > 0 && spare_.size() < kMaxSpare) {
          spare_.push_back(std::move(*bytes));
        }
      }
    }
  }
  std::array<CameraInfo, 2> Cameras() const override { return cameras_; }
  std::string TimestampSource() const override { return timestamp_source_; }
  SourceStats Stats() const override {
    std::lock_guard lock(stats_mutex_);
    return stats_;
  }
  std::string Describe() const override { return description_; }

  const Session* ReplayedSession() const override { return session_ ? &*session_ : nullptr; }

 private:
  // Byte buffers kept for reuse: the files of the pairs in flight (a queue of a few pairs, the
  // one being processed, the one being read), two each.
  static constexpr size_t kMaxSpare = 8;

  // A recycled byte buffer (its size kept, see ReadFileInto), or an empty one.
  std::vector<uint8_t> TakeBuffer() {
    std::lock_guard lock(spare_mutex_);
    if (spare_.empty()) return {};
    std::vector<uint8_t> bytes = std::move(spare_.back());
    spare_.pop_back();
    return bytes;
  }

  ReplayFolder folder_;
  std::vector<ReplayItem> items_;
  std::array<CameraInfo, 2> cameras_;
  std::string timestamp_source_;
  std::string description_;
  ReplayOptions options_;
  std::optional<Session> session_;
  StopEvent stop_;
  bool started_ = false;
  bool defer_right_ = false;  // right frames' grey left undecoded (DeferRightDecoding)
  bool defer_left_ = false;   // and the left frames' (DeferLeftDecoding)
  size_t index_ = 0;
  int64_t loops_ = 0;
  uint64_t delivered_ = 0;
  int64_t wall_start_ns_ = 0;
  int64_t stream_start_ns_ = 0;
  size_t failed_in_a_row_ = 0;          // pairs skipped since the last delivered one
  std::array<cv::Size, 2> first_size_;  // of each side's first decoded frame
  mutable std::mutex stats_mutex_;
  SourceStats stats_;
  std::mutex spare_mutex_;                   // guards spare_
  std::vector<std::vector<uint8_t>> spare_;  // from Recycle(), for TakeBuffer()
};

Status CheckOptions(const ReplayOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, why);
  return OkStatus();
}

// Reads the first image of each side to fill CameraInfo and check the sizes agree.
Result<std::array<CameraInfo, 2>> ProbeImages(const fs::path& left, const fs::path& right,
                                              const std::string& device_left,
                                              const std::string& device_right, double fps) {
  std::array<CameraInfo, 2> cams;
  const fs::path* paths[2] = {&left, &right};
  const std::string* devs[2] = {&device_left, &device_right};
  for (int i = 0; i < 2; ++i) {
    auto read = ReadImage(*paths[i], ImageRead::kGray);
    if (!read) return MakeError(ErrorCode::kInvalidArgument, read.error().message);
    const cv::Mat& img = *read;
    cams[i].name = "image files";
    cams[i].device = *devs[i];
    cams[i].pixel_format = ExtOf(*paths[i]) == "jpg" ? "MJPG" : "GREY";
    cams[i].width = img.cols;
    cams[i].height = img.rows;
    cams[i].fps = fps;
  }
  if (cams[0].width != cams[1].width || cams[0].height != cams[1].height) {
    return MakeError(ErrorCode::kInvalidArgument,
                     right.string() + ": is " + std::to_string(cams[1].width) + "x" +
                         std::to_string(cams[1].height) + " but " + left.string() + " is " +
                         std::to_string(cams[0].width) + "x" + std::to_string(cams[0].height));
  }
  return cams;
}

std::vector<ReplayItem> ItemsFromPairs(const std::vector<fs::path>& left,
                                       const std::vector<fs::path>& right, double fps) {
  std::vector<ReplayItem> items;
  const size_t n = std::min(left.size(), right.size());
  for (size_t i = 0; i < n; ++i) {
    ReplayItem it;
    it.pair_id = i;
    it.files = {left[i].string(), right[i].string()};
    it.sequence = {i, i};
    const int64_t t = static_cast<int64_t>(std::llround(static_cast<double>(i) * 1e9 / fps));
    it.timestamp_ns = {t, t};
    items.push_back(it);
  }
  return items;
}

}  // namespace

Result<std::unique_ptr<FrameSource>> OpenSessionReplay(const fs::path& dir,
                                                       const ReplayOptions& options) {
  if (Status s = CheckOptions(options); !s) return s.error();
  auto session = ReadSession(dir);
  if (!session) return session.error();
  for (const std::string& w : session->warnings) spdlog::warn("{}", w);
  if (session->entries.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     dir.string() + ": session has no complete frames");
  }
  // O_PATH: a folder whose files can be read can be opened so, whatever its own permissions.
  ReplayFolder folder;
  folder.fd.Reset(::open(dir.c_str(), O_PATH | O_DIRECTORY | O_CLOEXEC));
  if (folder.fd.valid()) folder.path = dir;  // else the files are named with their folder
  std::vector<ReplayItem> items;
  items.reserve(session->entries.size());
  for (const IndexEntry& e : session->entries) {
    ReplayItem it;
    it.pair_id = e.pair_id;
    for (int i = 0; i < 2; ++i) {
      it.files[i] = folder.fd.valid() ? e.cams[i].file : (dir / e.cams[i].file).string();
      it.sequence[i] = e.cams[i].sequence;
      it.timestamp_ns[i] = e.cams[i].timestamp_ns;
    }
    items.push_back(std::move(it));
  }
  std::array<CameraInfo, 2> cams = session->manifest.cameras;
  std::string ts_source = session->manifest.timestamp_source;
  std::unique_ptr<FrameSource> src =
      std::make_unique<ReplaySource>(std::move(folder), std::move(items), cams, ts_source,
                                     "replay of " + dir.string(), options, std::move(*session));
  return src;
}

Result<std::unique_ptr<FrameSource>> OpenImageSequenceReplay(const std::string& left_glob,
                                                             const std::string& right_glob,
                                                             const ReplayOptions& options) {
  if (Status s = CheckOptions(options); !s) return s.error();
  auto left = ExpandGlob(left_glob);
  if (!left) return MakeError(ErrorCode::kInvalidArgument, "--left-images " + left.error().message);
  auto right = ExpandGlob(right_glob);
  if (!right)
    return MakeError(ErrorCode::kInvalidArgument, "--right-images " + right.error().message);
  if (left->size() != right->size()) {
    spdlog::warn("--left-images matches {} files but --right-images {}; stopping at the shorter",
                 left->size(), right->size());
  }
  std::vector<fs::path> l(left->begin(), left->end()), r(right->begin(), right->end());
  auto cams = ProbeImages(l[0], r[0], left_glob, right_glob, options.fps);
  if (!cams) return cams.error();
  std::unique_ptr<FrameSource> src = std::make_unique<ReplaySource>(
      ReplayFolder(), ItemsFromPairs(l, r, options.fps), *cams, "synthetic",
      "images " + left_glob + " + " + right_glob, options, std::nullopt);
  return src;
}

Result<std::unique_ptr<FrameSource>> OpenImageListReplay(const fs::path& list,
                                                         const ReplayOptions& options) {
  if (Status s = CheckOptions(options); !s) return s.error();
  std::error_code ec;
  if (!fs::exists(list, ec))
    return MakeError(ErrorCode::kNotFound, list.string() + ": no such image list");
  std::vector<std::string> names;
  try {
    cv::FileStorage fsr(list.string(), cv::FileStorage::READ);
    if (!fsr.isOpened()) {
      return MakeError(ErrorCode::kCorrupt,
                       list.string() + ": cannot be parsed as an OpenCV XML/YAML list");
    }
    cv::FileNode n = fsr.getFirstTopLevelNode();
    if (n.type() != cv::FileNode::SEQ) {
      return MakeError(ErrorCode::kCorrupt,
                       list.string() + ": first node is not a sequence of file names");
    }
    for (cv::FileNodeIterator it = n.begin(); it != n.end(); ++it)
      names.push_back(static_cast<std::string>(*it));
  } catch (const cv::Exception&) {
    return MakeError(ErrorCode::kCorrupt,
                     list.string() + ": cannot be parsed as an OpenCV XML/YAML list");
  }
  if (names.size() < 2)
    return MakeError(ErrorCode::kInvalidArgument, list.string() + ": lists fewer than 2 images");
  if (names.size() % 2 != 0) {
    spdlog::warn("{}: lists an odd number of images; the last one is ignored", list.string());
  }
  std::vector<fs::path> l, r;
  for (size_t i = 0; i + 1 < names.size(); i += 2) {
    for (int k = 0; k < 2; ++k) {
      fs::path p = names[i + k];
      // Relative names are resolved against the list's folder, then the working directory.
      if (p.is_relative() && fs::exists(list.parent_path() / p, ec)) p = list.parent_path() / p;
      if (!fs::exists(p, ec)) {
        return MakeError(ErrorCode::kNotFound,
                         list.string() + ": lists '" + names[i + k] + "', which does not exist");
      }
      (k == 0 ? l : r).push_back(p);
    }
  }
  auto cams = ProbeImages(l[0], r[0], list.string(), list.string(), options.fps);
  if (!cams) return cams.error();
  std::unique_ptr<FrameSource> src = std::make_unique<ReplaySource>(
      ReplayFolder(), ItemsFromPairs(l, r, options.fps), *cams, "synthetic",
      "image list " + list.string(), options, std::nullopt);
  return src;
}

}  // namespace stereodist
