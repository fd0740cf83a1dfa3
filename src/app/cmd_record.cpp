// stereodist record --out DIR: records a session from any frame source. Plain mode stores
// every pair as delivered; --calibration keeps only pairs that are good chessboard views and
// shows how well they cover the space of board poses.
#include <fmt/printf.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/app/output_checks.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/calib/board.h"
#include "stereodist/calib/coverage.h"
#include "stereodist/calib/view_selector.h"
#include "stereodist/io/image_codec.h"
#include "stereodist/io/session.h"
#include "stereodist/web/calib_assistant.h"

namespace stereodist {

namespace {

namespace fs = std::filesystem;

struct RecordFlags {
  SourceOptions source;
  std::string out;
  bool force = false;
  std::string format = "text";  // text | jsonl
  // --calibration
  bool calibration = false;
  std::string board;
  double square_mm = 0.0;   // 0 = not given (stored in the manifest when given)
  double marker_mm = 0.0;   // ChArUco: marker side (needed to detect one)
  std::string dictionary;   // ChArUco: ArUco dictionary ("" = BoardSpec's default)
  int max_views = 0;        // 0 = until coverage is sufficient
  bool keep_going = false;  // do not stop when coverage is sufficient
  double max_motion_px = ViewSelectorOptions().max_motion_px;
  double max_blur_px = ViewSelectorOptions().max_blur_px;
  std::string http;             // --http ADDR:PORT: the calibration assistant's page
  std::string http_token_file;  // --http-token-file FILE
};

// Reports `e` as one line; the exit code is ExitCodeFor's, as in every command.
void Fail(int* exit_code, const Error& e) {
  std::fprintf(stderr, "stereodist record: error: %s\n", e.message.c_str());
  *exit_code = ExitCodeFor(e);
}

// A bad flag or flag combination.
Error Bad(const std::string& message) { return MakeError(ErrorCode::kInvalidArgument, message); }

// The bytes to store for a frame: as delivered, or lossless PNG of the gray image.
bool StoredBytes(const Frame& f, std::vector<uint8_t>* buf, const std::vector<uint8_t>** bytes,
                 std::string* ext) {
  if (!f.stored.empty()) {
    *bytes = &f.stored;
    *ext = f.stored_ext.empty() ? "jpg" : f.stored_ext;
    return true;
  }
  if (!EncodePng(f.gray, buf, 1)) return false;
  *bytes = buf;
  *ext = "png";
  return true;
}

nlohmann::json ProgressJson(const std::array<double, 4>& p) {
  return {{"x", p[0]}, {"y", p[1]}, {"size", p[2]}, {"skew", p[3]}};
}

// Redraws a block of lines in place on a terminal; prints them plainly otherwise.
class StatusBlock {
 public:
  StatusBlock() : tty_(::isatty(STDERR_FILENO) == 1) {}
  bool tty() const { return tty_; }
  void Show(const std::vector<std::string>& lines) {
    std::string s;
    if (tty_ && shown_ > 0) s += "\033[" + std::to_string(shown_) + "A";
    for (const auto& l : lines) s += (tty_ ? "\r\033[K" : "") + l + "\n";
    std::fputs(s.c_str(), stderr);
    std::fflush(stderr);
    shown_ = static_cast<int>(lines.size());
  }

 private:
  bool tty_;
  int shown_ = 0;
};

// How far a recording has come, for the progress lines.
struct Progress {
  uint64_t pairs = 0;           // pairs seen
  uint64_t frames_dropped = 0;  // by the source
  double skew_mean_ms = 0.0, skew_max_ms = 0.0;
  double rate_mb_s = 0.0;  // written lately
  double elapsed_s = 0.0;
};

// What the two modes of `record` differ in: which pairs are stored, what the progress says,
// when to stop. Thread-bound to the recording loop.
class RecordMode {
 public:
  virtual ~RecordMode() = default;
  // Whether to store `pair`; an error is a progress line that could not be written.
  virtual Result<bool> Keep(const StereoFrame& pair) = 0;
  // The progress block on stderr.
  virtual std::vector<std::string> StatusLines(const Progress& p) const = 0;
  // Whether the block is redrawn at every stored pair (not only once a second).
  virtual bool ShowEveryStored() const = 0;
  // Why to stop after the pair just seen, or "" to go on.
  virtual std::string StopReason() const = 0;
  // The mode's keys of the JSONL status and done events and of the manifest's extra.
  virtual void AddStatusKeys(nlohmann::json* status) const = 0;
  virtual void AddDoneKeys(nlohmann::json* done) const = 0;
  virtual void AddManifestKeys(nlohmann::json* extra) const = 0;
  // The text summary: what was recorded ("pairs") and advice after it.
  virtual std::string Noun() const = 0;
  virtual std::string Advice() const = 0;
  // After the recording, with the reason it stopped.
  virtual void Finish(const std::string& /*reason*/, const StopEvent& /*stop*/) {}
};

// Plain mode: every pair as delivered.
class SequenceMode : public RecordMode {
 public:
  Result<bool> Keep(const StereoFrame&) override { return true; }
  std::vector<std::string> StatusLines(const Progress& p) const override {
    return {std::to_string(p.pairs) + " pairs, " + std::to_string(p.frames_dropped) + " dropped" +
            fmt::sprintf(", skew mean %.2f ms max %.2f ms, %.2f MB/s", p.skew_mean_ms,
                         p.skew_max_ms, p.rate_mb_s)};
  }
  bool ShowEveryStored() const override { return false; }
  std::string StopReason() const override { return ""; }
  void AddStatusKeys(nlohmann::json*) const override {}
  void AddDoneKeys(nlohmann::json*) const override {}
  void AddManifestKeys(nlohmann::json*) const override {}
  std::string Noun() const override { return "pairs"; }
  std::string Advice() const override { return ""; }
};

// --calibration: only pairs that are good board views, until they cover the space of board
// poses; optionally with the calibration assistant's page.
class CalibrationMode : public RecordMode {
 public:
  CalibrationMode(const RecordFlags& a, const BoardSpec& board, const ViewSelectorOptions& vopt,
                  std::unique_ptr<web::CalibrationPage> page)
      : jsonl_(a.format == "jsonl"),
        max_views_(a.max_views),
        keep_going_(a.keep_going),
        selector_(board, vopt),
        page_(std::move(page)) {}

  web::CalibrationPage* page() { return page_.get(); }

  Result<bool> Keep(const StereoFrame& p) override {
    ViewVerdict v = selector_.Feed(p.left.gray, p.right.gray, p.skew_ms);
    if (page_) page_->OnPair(p, v, selector_);
    const bool kept = v.decision == ViewDecision::kKept;
    if (kept && jsonl_) {
      nlohmann::json j = {{"event", "view"},
                          {"pair_id", p.pair_id},
                          {"views", selector_.coverage().views()},
                          {"left", ProgressJson(v.left_params.AsArray())},
                          {"right", ProgressJson(v.right_params.AsArray())},
                          {"coverage", ProgressJson(selector_.coverage().MinProgress())},
                          {"sufficient", selector_.coverage().Sufficient()}};
      if (Status s = WriteStdoutLine(j.dump()); !s) return s.error();
    }
    return kept;
  }
  std::vector<std::string> StatusLines(const Progress& p) const override {
    std::vector<std::string> lines = FormatCoverageBars(selector_.coverage());
    const auto& c = selector_.counts();
    lines.push_back(
        std::to_string(selector_.coverage().views()) + " views kept of " + std::to_string(p.pairs) +
        " pairs" + fmt::sprintf(" (%.1f pairs/s)", p.pairs / std::max(p.elapsed_s, 1e-3)) +
        "; rejected: " + std::to_string(c[1]) + " no board, " + std::to_string(c[2] + c[3]) +
        " one view only, " + std::to_string(c[5]) + " moving, " + std::to_string(c[6]) +
        " blurred, " + std::to_string(c[7]) + " similar" +
        (selector_.coverage().Sufficient() ? "; COVERAGE SUFFICIENT" : ""));
    return lines;
  }
  bool ShowEveryStored() const override { return true; }
  std::string StopReason() const override {
    if (max_views_ > 0 && selector_.coverage().views() >= max_views_) return "max views reached";
    if (!keep_going_ && selector_.coverage().Sufficient()) return "coverage sufficient";
    return "";
  }
  void AddStatusKeys(nlohmann::json* j) const override {
    nlohmann::json rejected = nlohmann::json::object();
    for (int k = 1; k < kViewDecisionCount; ++k) {
      rejected[ViewDecisionName(static_cast<ViewDecision>(k))] = selector_.counts()[k];
    }
    (*j)["views"] = selector_.coverage().views();
    (*j)["coverage"] = ProgressJson(selector_.coverage().MinProgress());
    (*j)["rejected"] = rejected;
  }
  void AddDoneKeys(nlohmann::json* j) const override {
    (*j)["views"] = selector_.coverage().views();
    (*j)["coverage"] = ProgressJson(selector_.coverage().MinProgress());
    (*j)["sufficient"] = selector_.coverage().Sufficient();
  }
  void AddManifestKeys(nlohmann::json* extra) const override {
    (*extra)["views"] = selector_.coverage().views();
    (*extra)["coverage"] = ProgressJson(selector_.coverage().MinProgress());
    (*extra)["coverage_sufficient"] = selector_.coverage().Sufficient();
  }
  std::string Noun() const override { return "calibration views"; }
  std::string Advice() const override {
    if (selector_.coverage().Sufficient()) return "";
    return "coverage not yet sufficient: move the board to the image edges, nearer and farther, "
           "and tilt it\n";
  }
  // The page stays up so the views can be calibrated and saved there.
  void Finish(const std::string& reason, const StopEvent& stop) override {
    if (!page_) return;
    page_->Finished(reason);
    if (reason != "interrupted") {
      std::fprintf(stderr, "calibration assistant: %s/ (Calibrate and Save there; Ctrl-C ends)\n",
                   page_->BaseUrl().c_str());
      while (!stop.IsSignalled()) stop.WaitFor(200);
    }
    page_->Stop();
  }

 private:
  bool jsonl_;
  int max_views_;
  bool keep_going_;
  ViewSelector selector_;
  std::unique_ptr<web::CalibrationPage> page_;
};

// The board of --calibration and its selector's options, or the refusal of a flag that needs
// it; then where the session goes. Nothing is opened or written.
Result<std::optional<BoardSpec>> CheckFlags(const RecordFlags& a, ViewSelectorOptions* vopt) {
  std::optional<BoardSpec> board;
  if (a.calibration) {
    if (a.board.empty()) return Bad("--calibration needs --board COLSxROWS");
    auto b = ParseBoardSize(a.board);
    if (!b) return b.error();
    b->square_mm = a.square_mm;
    if (b->IsCharuco()) {
      // Its markers are found from the ratio of marker to square.
      b->marker_mm = a.marker_mm;
      if (!a.dictionary.empty()) b->dictionary = a.dictionary;
    } else if (a.marker_mm != 0.0 || !a.dictionary.empty()) {
      return Bad("--marker-mm and --aruco-dict need a ChArUco --board (charuco:COLSxROWS)");
    }
    std::string why;
    if (!b->IsValid(&why, b->IsCharuco())) return Bad(why);
    board = *b;
  } else {
    if (!a.board.empty()) return Bad("--board needs --calibration");
    if (a.max_views != 0) return Bad("--max-views needs --calibration");
  }
  if (a.max_views < 0) return Bad("--max-views must be >= 0");
  // 0: not given. A real board's squares are millimetres to decimetres; outside that the unit
  // is wrong (metres or micrometres given as mm) and every calibrated length would be too.
  if (a.square_mm != 0.0 && !(a.square_mm >= 1.0 && a.square_mm <= 500.0)) {
    return Bad("--square-mm must be the side of one square in millimetres, 1..500");
  }
  vopt->max_motion_px = a.max_motion_px;
  vopt->max_blur_px = a.max_blur_px;
  if (std::string why; !vopt->IsValid(&why)) return Bad(why);
  if (Status s = CheckOutputApartFromSource(a.source, a.out, "--out"); !s) return s.error();
  if (Status s = CheckSessionDestination(a.out, a.force); !s) return s.error();
  return board;
}

// The calibration assistant's page of --http: bound before any camera is opened (a bad address:
// exit 2). Null without --http.
Result<std::unique_ptr<web::CalibrationPage>> OpenPage(const RecordFlags& a) {
  if (a.http.empty()) {
    if (!a.http_token_file.empty()) return Bad("--http-token-file needs --http");
    return std::unique_ptr<web::CalibrationPage>();
  }
  if (!a.calibration) {
    return Bad("--http needs --calibration (the page of a measuring run is `run --http`)");
  }
  web::WebOptions wo;
  wo.listen = a.http;
  wo.token_file = a.http_token_file;
  return web::CalibrationPage::Create(wo);
}

// The session's manifest before the first pair: the cameras, the source and the board.
Manifest NewManifest(const FrameSource& source, const std::optional<BoardSpec>& board) {
  Manifest manifest;
  manifest.kind = board ? "calibration" : "sequence";
  manifest.cameras = source.Cameras();
  manifest.timestamp_source = source.TimestampSource();
  manifest.created_utc = UtcNowIso8601();
  manifest.extra = {{"recorded_by", "stereodist record"}, {"source", source.Describe()}};
  if (board) {
    manifest.extra["board"] = {{"cols", board->cols}, {"rows", board->rows}};
    if (board->square_mm > 0) manifest.extra["board"]["square_mm"] = board->square_mm;
    if (board->IsCharuco()) {
      manifest.extra["board"]["name"] = board->Name();
      manifest.extra["board"]["marker_mm"] = board->marker_mm;
      manifest.extra["board"]["aruco_dictionary"] = board->dictionary;
    }
  }
  return manifest;
}

// Wakes a Next() blocked in the source as soon as `stop` (SIGINT) is signalled; joined when
// destroyed.
class StopWatcher {
 public:
  StopWatcher(FrameSource* source, const StopEvent* stop)
      : thread_([this, source, stop] {
          while (!done_.load()) {
            if (stop->WaitFor(100)) {
              source->Stop();
              return;
            }
          }
        }) {}
  ~StopWatcher() {
    done_.store(true);
    if (thread_.joinable()) thread_.join();
  }

 private:
  std::atomic<bool> done_{false};
  std::thread thread_;
};

// The loop both modes share: pairs from the started source into the session, with progress on
// stderr (and JSONL on stdout), until the input ends, a signal, a failure or the mode stops.
class Recorder {
 public:
  Recorder(const RecordFlags& a, FrameSource* source, SessionWriter* writer, Manifest* manifest,
           RecordMode* mode)
      : a_(a),
        jsonl_(a.format == "jsonl"),
        source_(source),
        writer_(writer),
        manifest_(manifest),
        mode_(mode) {}

  // Records; false if the run must end at once (a frame that cannot be encoded: *exit_code
  // set, the manifest left as it was).
  bool Loop(const StopEvent& stop, int* exit_code);
  // Completes the manifest, shows the last progress and prints the summary.
  void Finish(int* exit_code);
  const std::string& reason() const { return reason_; }

 private:
  enum class Stored { kYes, kWriteFailed, kCannotEncode };
  // Stores `p` in the session. A failed write sets reason_ and *exit_code.
  Stored Store(const StereoFrame& p, int* exit_code);
  // The progress block and the JSONL status event, when due; false if stdout failed.
  bool ShowProgress(bool stored);
  Progress ProgressNow(double rate_mb_s) const;
  double ElapsedS() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  }

  const RecordFlags& a_;
  const bool jsonl_;
  FrameSource* source_;
  SessionWriter* writer_;
  Manifest* manifest_;
  RecordMode* mode_;
  StatusBlock status_;
  const std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_status_ = t0_, last_json_ = t0_;
  uint64_t last_bytes_ = 0;
  double skew_sum_ = 0, skew_max_ = 0;
  uint64_t pairs_ = 0;
  bool first_ = true;
  std::string reason_ = "end of input";
  std::optional<Error> stdout_error_;  // a progress line could not be written
};

Progress Recorder::ProgressNow(double rate_mb_s) const {
  Progress p;
  p.pairs = pairs_;
  p.frames_dropped = source_->Stats().frames_dropped;
  p.skew_mean_ms = pairs_ ? skew_sum_ / pairs_ : 0.0;
  p.skew_max_ms = skew_max_;
  p.rate_mb_s = rate_mb_s;
  p.elapsed_s = ElapsedS();
  return p;
}

Recorder::Stored Recorder::Store(const StereoFrame& p, int* exit_code) {
  std::vector<uint8_t> buf[2];
  const std::vector<uint8_t>* bytes[2];
  std::string ext[2];
  const Frame* f[2] = {&p.left, &p.right};
  for (int i = 0; i < 2; ++i) {
    if (!StoredBytes(*f[i], &buf[i], &bytes[i], &ext[i])) return Stored::kCannotEncode;
  }
  if (first_) {
    // What is stored, as stored: PNG-encoded frames are gray.
    for (int i = 0; i < 2; ++i) {
      if (f[i]->stored.empty()) manifest_->cameras[i].pixel_format = "GREY";
      manifest_->cameras[i].width = f[i]->gray.cols;
      manifest_->cameras[i].height = f[i]->gray.rows;
    }
    first_ = false;
  }
  IndexCamera lm{p.left.sequence, p.left.timestamp_ns, ""};
  IndexCamera rm{p.right.sequence, p.right.timestamp_ns, ""};
  if (Status s = writer_->Append(p.pair_id, lm, *bytes[0], ext[0], rm, *bytes[1], ext[1]); !s) {
    spdlog::error("{}", s.error().message);
    reason_ = "write failed: " + s.error().message;
    *exit_code = ExitCodeFor(s.error());
    return Stored::kWriteFailed;
  }
  return Stored::kYes;
}

bool Recorder::ShowProgress(bool stored) {
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_status_).count();
  if (since >= (status_.tty() ? 0.2 : 1.0) || (mode_->ShowEveryStored() && stored)) {
    const double rate = (writer_->bytes_written() - last_bytes_) / 1e6 / std::max(since, 1e-3);
    if (since >= 0.2) {
      last_bytes_ = writer_->bytes_written();
      last_status_ = now;
    }
    if (!jsonl_ || status_.tty()) status_.Show(mode_->StatusLines(ProgressNow(rate)));
  }
  if (!jsonl_ || std::chrono::duration<double>(now - last_json_).count() < 1.0) return true;
  last_json_ = now;
  const SourceStats st = source_->Stats();
  const double secs = std::chrono::duration<double>(now - t0_).count();
  nlohmann::json j = {{"event", "status"},
                      {"pairs", pairs_},
                      {"recorded", writer_->frames_written()},
                      {"dropped", st.frames_dropped},
                      {"skew_ms_mean", pairs_ ? skew_sum_ / pairs_ : 0.0},
                      {"skew_ms_max", skew_max_},
                      {"mb_per_s", writer_->bytes_written() / 1e6 / std::max(secs, 1e-3)}};
  mode_->AddStatusKeys(&j);
  if (Status s = WriteStdoutLine(j.dump()); !s) {
    stdout_error_ = s.error();
    return false;
  }
  return true;
}

bool Recorder::Loop(const StopEvent& stop, int* exit_code) {
  for (;;) {
    if (stop.IsSignalled()) {
      reason_ = "interrupted";
      break;
    }
    auto next = source_->Next(200);
    if (!next) {
      const ErrorCode c = next.error().code;
      if (c == ErrorCode::kTimeout) continue;
      if (c == ErrorCode::kEndOfStream) break;
      if (c == ErrorCode::kCancelled) {
        reason_ = "interrupted";
        break;
      }
      spdlog::error("{}: {}", source_->Describe(), next.error().message);
      reason_ = "source failed: " + next.error().message;
      // The same code `run` exits with for this error (a camera unplugged: 1).
      *exit_code = ExitCodeFor(next.error());
      break;
    }
    const StereoFrame& p = *next;
    ++pairs_;
    skew_sum_ += std::abs(p.skew_ms);
    skew_max_ = std::max(skew_max_, std::abs(p.skew_ms));
    Result<bool> keep = mode_->Keep(p);
    if (!keep) {
      stdout_error_ = keep.error();
      break;
    }
    if (*keep) {
      const Stored stored = Store(p, exit_code);
      if (stored == Stored::kCannotEncode) {
        Fail(exit_code, MakeError(ErrorCode::kInternal, "cannot encode a frame as PNG"));
        return false;
      }
      if (stored == Stored::kWriteFailed) break;
    }
    if (!ShowProgress(*keep)) break;
    if (std::string why = mode_->StopReason(); !why.empty()) {
      reason_ = why;
      break;
    }
  }
  source_->Stop();
  return true;
}

void Recorder::Finish(int* exit_code) {
  if (stdout_error_) {
    // Whoever read the progress is gone: what was recorded stays, the manifest says why it
    // stopped, and the exit code is a failure.
    reason_ = "stdout failed: " + stdout_error_->message;
    Fail(exit_code, *stdout_error_);
  }
  const SourceStats st = source_->Stats();
  const double secs = ElapsedS();
  manifest_->extra["pairs_seen"] = pairs_;
  manifest_->extra["pairs_recorded"] = writer_->frames_written();
  manifest_->extra["frames_dropped"] = st.frames_dropped;
  manifest_->extra["stopped"] = reason_;
  manifest_->extra["duration_s"] = std::round(secs * 1000) / 1000;
  mode_->AddManifestKeys(&manifest_->extra);
  if (Status s = writer_->UpdateManifest(*manifest_); !s) {
    spdlog::error("{}", s.error().message);
    *exit_code = ExitCodeFor(s.error());
  }
  if (!jsonl_ || status_.tty()) {
    status_.Show(
        mode_->StatusLines(ProgressNow(writer_->bytes_written() / 1e6 / std::max(secs, 1e-3))));
  }
  std::string summary;
  if (jsonl_) {
    nlohmann::json j = {{"event", "done"},
                        {"out", a_.out},
                        {"reason", reason_},
                        {"pairs_seen", pairs_},
                        {"pairs_recorded", writer_->frames_written()},
                        {"dropped", st.frames_dropped},
                        {"seconds", std::round(secs * 1000) / 1000}};
    mode_->AddDoneKeys(&j);
    summary = j.dump() + "\n";
  } else {
    summary = fmt::sprintf("recorded %.0f ", static_cast<double>(writer_->frames_written())) +
              mode_->Noun() + " to " + a_.out + " (" + reason_ + fmt::sprintf(", %.1f s)\n", secs) +
              mode_->Advice();
  }
  if (!stdout_error_) {
    if (Status s = WriteStdout(summary); !s) Fail(exit_code, s.error());
  }
}

void RunRecord(RecordFlags a, int* exit_code) {
  // Input checks before any camera is opened or any file touched.
  ViewSelectorOptions vopt;
  auto board = CheckFlags(a, &vopt);
  if (!board) return Fail(exit_code, board.error());
  auto page = OpenPage(a);
  if (!page) return Fail(exit_code, page.error());

  a.source.keep_stored = true;
  auto opened = OpenSource(a.source);
  if (!opened) return Fail(exit_code, opened.error());
  std::unique_ptr<FrameSource> source = std::move(*opened);
  if (Status s = source->Start(); !s) return Fail(exit_code, s.error());
  static StopEvent stop;  // outlives the signal handler that points at it
  StopOnSignals(&stop);
  StopWatcher watcher(source.get(), &stop);

  Manifest manifest = NewManifest(*source, *board);
  auto writer = SessionWriter::Create(a.out, manifest, a.force);
  if (!writer) return Fail(exit_code, writer.error());
  std::unique_ptr<RecordMode> mode;
  if (*board) {
    auto calibration = std::make_unique<CalibrationMode>(a, **board, vopt, std::move(*page));
    if (web::CalibrationPage* p = calibration->page()) {
      p->Attach(**board, vopt, fs::path(a.out) / "calibration.yaml", manifest.cameras,
                source->Describe());
    }
    mode = std::move(calibration);
  } else {
    mode = std::make_unique<SequenceMode>();
  }
  Recorder recorder(a, source.get(), writer->get(), &manifest, mode.get());
  if (!recorder.Loop(stop, exit_code)) return;
  recorder.Finish(exit_code);
  mode->Finish(recorder.reason(), stop);
}

}  // namespace

void RegisterRecordCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<RecordFlags>();
  auto* sub = app.add_subcommand(
      "record", "Record a session (all pairs, or chessboard views with --calibration)");
  AddSourceFlags(sub, &args->source);
  sub->add_option("--out", args->out, "Session directory to create")->required();
  sub->add_flag("--force", args->force, "Replace an existing session");
  sub->add_option("--format", args->format, "Progress on stdout: text, or JSON lines")
      ->check(CLI::IsMember({"text", "jsonl"}));
  sub->add_flag("--calibration", args->calibration,
                "Keep only still, sharp, new chessboard views seen by both cameras");
  sub->add_option("--board", args->board,
                  "With --calibration: inner corners COLSxROWS of a chessboard (e.g. 9x6), or "
                  "charuco:COLSxROWS squares of a ChArUco board");
  sub->add_option("--square-mm", args->square_mm,
                  "Square side in millimetres, stored for `calibrate` (ChArUco: required)");
  sub->add_option("--marker-mm", args->marker_mm, "ChArUco: marker side in millimetres (required)");
  sub->add_option("--aruco-dict", args->dictionary,
                  "ChArUco: OpenCV's marker dictionary (default DICT_5X5_100)");
  sub->add_option("--max-views", args->max_views, "Stop after this many views (--calibration)");
  sub->add_flag("--keep-going", args->keep_going,
                "Do not stop when coverage is sufficient (stop with Ctrl-C or --max-views)");
  sub->add_option("--max-motion-px", args->max_motion_px,
                  "Largest mean corner motion since the previous pair for a still board");
  sub->add_option("--max-blur-px", args->max_blur_px, "Largest estimated edge blur (px)");
  sub->add_option("--http", args->http,
                  "With --calibration: serve the calibration assistant page on ADDR:PORT, e.g. "
                  "127.0.0.1:8480 (off loopback needs --http-token-file)");
  sub->add_option("--http-token-file", args->http_token_file,
                  "File holding the page's access token");
  sub->callback([args, exit_code] { RunRecord(*args, exit_code); });
}

}  // namespace stereodist
