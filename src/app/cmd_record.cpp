// stereodist record --out DIR: records a session from any frame source. Plain mode stores
// every pair as delivered; --calibration keeps only pairs that are good chessboard views and
// shows how well they cover the space of board poses.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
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

struct RecordArgs {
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
void Usage(int* exit_code, const std::string& message) {
  Fail(exit_code, MakeError(ErrorCode::kInvalidArgument, message));
}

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

std::string Fmt(const char* f, double a, double b = 0, double c = 0, double d = 0) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), f, a, b, c, d);
  return buf;
}

void RunRecord(RecordArgs a, int* exit_code) {
  // Input checks before any camera is opened or any file touched.
  std::optional<BoardSpec> board;
  if (a.calibration) {
    if (a.board.empty()) return Usage(exit_code, "--calibration needs --board COLSxROWS");
    auto b = ParseBoardSize(a.board);
    if (!b) return Fail(exit_code, b.error());
    b->square_mm = a.square_mm;
    if (b->IsCharuco()) {
      // Its markers are found from the ratio of marker to square.
      b->marker_mm = a.marker_mm;
      if (!a.dictionary.empty()) b->dictionary = a.dictionary;
    } else if (a.marker_mm != 0.0 || !a.dictionary.empty()) {
      return Usage(exit_code,
                   "--marker-mm and --aruco-dict need a ChArUco --board (charuco:COLSxROWS)");
    }
    std::string why;
    if (!b->IsValid(&why, b->IsCharuco())) return Usage(exit_code, why);
    board = *b;
  } else {
    if (!a.board.empty()) return Usage(exit_code, "--board needs --calibration");
    if (a.max_views != 0) return Usage(exit_code, "--max-views needs --calibration");
  }
  if (a.max_views < 0) return Usage(exit_code, "--max-views must be >= 0");
  // 0: not given. A real board's squares are millimetres to decimetres; outside that the unit
  // is wrong (metres or micrometres given as mm) and every calibrated length would be too.
  if (a.square_mm != 0.0 && !(a.square_mm >= 1.0 && a.square_mm <= 500.0)) {
    return Usage(exit_code, "--square-mm must be the side of one square in millimetres, 1..500");
  }
  ViewSelectorOptions vopt;
  vopt.max_motion_px = a.max_motion_px;
  vopt.max_blur_px = a.max_blur_px;
  if (std::string why; !vopt.IsValid(&why)) return Usage(exit_code, why);
  const fs::path out(a.out);
  if (Status s = CheckOutputApartFromSource(a.source, out, "--out"); !s) {
    return Fail(exit_code, s.error());
  }
  if (Status s = CheckSessionDestination(out, a.force); !s) return Fail(exit_code, s.error());

  // The calibration assistant's page: bound before any camera is opened (bad address: exit 2).
  std::unique_ptr<web::CalibrationPage> page;
  if (!a.http.empty()) {
    if (!a.calibration) {
      return Usage(exit_code,
                   "--http needs --calibration (the page of a measuring run is `run --http`)");
    }
    web::WebOptions wo;
    wo.listen = a.http;
    wo.token_file = a.http_token_file;
    auto p = web::CalibrationPage::Create(wo);
    if (!p) return Fail(exit_code, p.error());
    page = std::move(*p);
  } else if (!a.http_token_file.empty()) {
    return Usage(exit_code, "--http-token-file needs --http");
  }

  a.source.keep_stored = true;
  auto opened = OpenSource(a.source);
  if (!opened) return Fail(exit_code, opened.error());
  std::unique_ptr<FrameSource> source = std::move(*opened);
  if (Status s = source->Start(); !s) return Fail(exit_code, s.error());

  static StopEvent stop;  // outlives the signal handler that points at it
  StopOnSignals(&stop);
  std::atomic<bool> done{false};
  // Wakes a Next() blocked in the source as soon as SIGINT arrives.
  std::thread watcher([&] {
    while (!done.load()) {
      if (stop.WaitFor(100)) {
        source->Stop();
        return;
      }
    }
  });
  struct JoinOnExit {
    std::atomic<bool>* done;
    std::thread* t;
    ~JoinOnExit() {
      done->store(true);
      if (t->joinable()) t->join();
    }
  } join_on_exit{&done, &watcher};

  Manifest manifest;
  manifest.kind = a.calibration ? "calibration" : "sequence";
  manifest.cameras = source->Cameras();
  manifest.timestamp_source = source->TimestampSource();
  manifest.created_utc = UtcNowIso8601();
  manifest.extra = {{"recorded_by", "stereodist record"}, {"source", source->Describe()}};
  if (board) {
    manifest.extra["board"] = {{"cols", board->cols}, {"rows", board->rows}};
    if (board->square_mm > 0) manifest.extra["board"]["square_mm"] = board->square_mm;
    if (board->IsCharuco()) {
      manifest.extra["board"]["name"] = board->Name();
      manifest.extra["board"]["marker_mm"] = board->marker_mm;
      manifest.extra["board"]["aruco_dictionary"] = board->dictionary;
    }
  }
  auto writer_r = SessionWriter::Create(out, manifest, a.force);
  if (!writer_r) return Fail(exit_code, writer_r.error());
  std::unique_ptr<SessionWriter> writer = std::move(*writer_r);
  if (page) {
    page->Attach(*board, vopt, out / "calibration.yaml", manifest.cameras, source->Describe());
  }

  const bool jsonl = a.format == "jsonl";
  std::optional<ViewSelector> selector;
  if (board) selector.emplace(*board, vopt);
  StatusBlock status;
  const auto t0 = std::chrono::steady_clock::now();
  auto last_status = t0, last_json = t0;
  uint64_t last_bytes = 0;
  double skew_sum = 0, skew_max = 0;
  uint64_t pairs = 0;
  bool first = true;
  std::string reason = "end of input";
  std::optional<Error> stdout_error;  // a progress line could not be written
  auto elapsed_s = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };

  auto status_lines = [&](double rate_mb_s) {
    std::vector<std::string> lines;
    const SourceStats st = source->Stats();
    if (selector) {
      lines = FormatCoverageBars(selector->coverage());
      const auto& c = selector->counts();
      lines.push_back(
          std::to_string(selector->coverage().views()) + " views kept of " + std::to_string(pairs) +
          " pairs" + Fmt(" (%.1f pairs/s)", pairs / std::max(elapsed_s(), 1e-3)) +
          "; rejected: " + std::to_string(c[1]) + " no board, " + std::to_string(c[2] + c[3]) +
          " one view only, " + std::to_string(c[5]) + " moving, " + std::to_string(c[6]) +
          " blurred, " + std::to_string(c[7]) + " similar" +
          (selector->coverage().Sufficient() ? "; COVERAGE SUFFICIENT" : ""));
    } else {
      lines.push_back(std::to_string(pairs) + " pairs, " + std::to_string(st.frames_dropped) +
                      " dropped" +
                      Fmt(", skew mean %.2f ms max %.2f ms, %.2f MB/s",
                          pairs ? skew_sum / pairs : 0.0, skew_max, rate_mb_s));
    }
    return lines;
  };

  for (;;) {
    if (stop.IsSignalled()) {
      reason = "interrupted";
      break;
    }
    auto next = source->Next(200);
    if (!next) {
      const ErrorCode c = next.error().code;
      if (c == ErrorCode::kTimeout) continue;
      if (c == ErrorCode::kEndOfStream) break;
      if (c == ErrorCode::kCancelled) {
        reason = "interrupted";
        break;
      }
      spdlog::error("{}: {}", source->Describe(), next.error().message);
      reason = "source failed: " + next.error().message;
      // The same code `run` exits with for this error (a camera unplugged: 1).
      *exit_code = ExitCodeFor(next.error());
      break;
    }
    StereoFrame& p = *next;
    ++pairs;
    skew_sum += std::abs(p.skew_ms);
    skew_max = std::max(skew_max, std::abs(p.skew_ms));
    bool store = true;
    if (selector) {
      ViewVerdict v = selector->Feed(p.left.gray, p.right.gray, p.skew_ms);
      if (page) page->OnPair(p, v, *selector);
      store = v.decision == ViewDecision::kKept;
      if (store && jsonl) {
        nlohmann::json j = {{"event", "view"},
                            {"pair_id", p.pair_id},
                            {"views", selector->coverage().views()},
                            {"left", ProgressJson(v.left_params.AsArray())},
                            {"right", ProgressJson(v.right_params.AsArray())},
                            {"coverage", ProgressJson(selector->coverage().MinProgress())},
                            {"sufficient", selector->coverage().Sufficient()}};
        if (Status s = WriteStdoutLine(j.dump()); !s) {
          stdout_error = s.error();
          break;
        }
      }
    }
    if (store) {
      std::vector<uint8_t> buf[2];
      const std::vector<uint8_t>* bytes[2];
      std::string ext[2];
      const Frame* f[2] = {&p.left, &p.right};
      for (int i = 0; i < 2; ++i) {
        if (!StoredBytes(*f[i], &buf[i], &bytes[i], &ext[i])) {
          Fail(exit_code, MakeError(ErrorCode::kInternal, "cannot encode a frame as PNG"));
          return;
        }
      }
      if (first) {
        // What is stored, as stored: PNG-encoded frames are gray.
        for (int i = 0; i < 2; ++i) {
          if (f[i]->stored.empty()) manifest.cameras[i].pixel_format = "GREY";
          manifest.cameras[i].width = f[i]->gray.cols;
          manifest.cameras[i].height = f[i]->gray.rows;
        }
        first = false;
      }
      IndexCamera lm{p.left.sequence, p.left.timestamp_ns, ""};
      IndexCamera rm{p.right.sequence, p.right.timestamp_ns, ""};
      if (Status s = writer->Append(p.pair_id, lm, *bytes[0], ext[0], rm, *bytes[1], ext[1]); !s) {
        spdlog::error("{}", s.error().message);
        reason = "write failed: " + s.error().message;
        *exit_code = ExitCodeFor(s.error());
        break;
      }
    }
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - last_status).count();
    if (since >= (status.tty() ? 0.2 : 1.0) || (selector && store)) {
      const double rate = (writer->bytes_written() - last_bytes) / 1e6 / std::max(since, 1e-3);
      if (since >= 0.2) {
        last_bytes = writer->bytes_written();
        last_status = now;
      }
      if (!jsonl || status.tty()) status.Show(status_lines(rate));
    }
    if (jsonl && std::chrono::duration<double>(now - last_json).count() >= 1.0) {
      last_json = now;
      const SourceStats st = source->Stats();
      const double secs = std::chrono::duration<double>(now - t0).count();
      nlohmann::json j = {{"event", "status"},
                          {"pairs", pairs},
                          {"recorded", writer->frames_written()},
                          {"dropped", st.frames_dropped},
                          {"skew_ms_mean", pairs ? skew_sum / pairs : 0.0},
                          {"skew_ms_max", skew_max},
                          {"mb_per_s", writer->bytes_written() / 1e6 / std::max(secs, 1e-3)}};
      if (selector) {
        nlohmann::json rejected = nlohmann::json::object();
        for (int k = 1; k < kViewDecisionCount; ++k) {
          rejected[ViewDecisionName(static_cast<ViewDecision>(k))] = selector->counts()[k];
        }
        j["views"] = selector->coverage().views();
        j["coverage"] = ProgressJson(selector->coverage().MinProgress());
        j["rejected"] = rejected;
      }
      if (Status s = WriteStdoutLine(j.dump()); !s) {
        stdout_error = s.error();
        break;
      }
    }
    if (selector) {
      if (a.max_views > 0 && selector->coverage().views() >= a.max_views) {
        reason = "max views reached";
        break;
      }
      if (!a.keep_going && selector->coverage().Sufficient()) {
        reason = "coverage sufficient";
        break;
      }
    }
  }
  source->Stop();
  if (stdout_error) {
    // Whoever read the progress is gone: what was recorded stays, the
    // manifest says why it stopped, and the exit code is a failure.
    reason = "stdout failed: " + stdout_error->message;
    Fail(exit_code, *stdout_error);
  }
  const SourceStats st = source->Stats();
  const double secs = elapsed_s();
  manifest.extra["pairs_seen"] = pairs;
  manifest.extra["pairs_recorded"] = writer->frames_written();
  manifest.extra["frames_dropped"] = st.frames_dropped;
  manifest.extra["stopped"] = reason;
  manifest.extra["duration_s"] = std::round(secs * 1000) / 1000;
  if (selector) {
    manifest.extra["views"] = selector->coverage().views();
    manifest.extra["coverage"] = ProgressJson(selector->coverage().MinProgress());
    manifest.extra["coverage_sufficient"] = selector->coverage().Sufficient();
  }
  if (Status s = writer->UpdateManifest(manifest); !s) {
    spdlog::error("{}", s.error().message);
    *exit_code = ExitCodeFor(s.error());
  }
  if (!jsonl || status.tty())
    status.Show(status_lines(writer->bytes_written() / 1e6 / std::max(secs, 1e-3)));
  std::string summary;
  if (jsonl) {
    nlohmann::json j = {{"event", "done"},
                        {"out", a.out},
                        {"reason", reason},
                        {"pairs_seen", pairs},
                        {"pairs_recorded", writer->frames_written()},
                        {"dropped", st.frames_dropped},
                        {"seconds", std::round(secs * 1000) / 1000}};
    if (selector) {
      j["views"] = selector->coverage().views();
      j["coverage"] = ProgressJson(selector->coverage().MinProgress());
      j["sufficient"] = selector->coverage().Sufficient();
    }
    summary = j.dump() + "\n";
  } else {
    summary = Fmt("recorded %.0f ", static_cast<double>(writer->frames_written())) +
              (selector ? "calibration views" : "pairs") + " to " + a.out + " (" + reason +
              Fmt(", %.1f s)\n", secs);
    if (selector && !selector->coverage().Sufficient()) {
      summary +=
          "coverage not yet sufficient: move the board to the image edges, nearer "
          "and farther, and tilt it\n";
    }
  }
  if (!stdout_error) {
    if (Status s = WriteStdout(summary); !s) Fail(exit_code, s.error());
  }
  if (page) {
    // The page stays up so the views can be calibrated and saved there.
    page->Finished(reason);
    if (reason != "interrupted") {
      std::fprintf(stderr, "calibration assistant: %s/ (Calibrate and Save there; Ctrl-C ends)\n",
                   page->BaseUrl().c_str());
      while (!stop.IsSignalled()) stop.WaitFor(200);
    }
    page->Stop();
  }
}

}  // namespace

void RegisterRecordCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<RecordArgs>();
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
