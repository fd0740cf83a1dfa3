// stereodist check-calib: does a calibration still rectify this rig? Measures the vertical
// offset of matching points after rectification, now, on a session or images: board corners
// if --board is given and the board is in view, otherwise matched image features.
#include <fmt/printf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/calib/board.h"
#include "stereodist/calib/chessboard_detector.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/epipolar.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/output.h"

namespace stereodist {

namespace {

struct CheckCalibFlags {
  SourceOptions source;
  std::string session;
  std::string calib;
  std::string board;
  std::string format = "text";
  int pairs = 60;         // pairs measured at most
  double ok_px = -1.0;    // mean |dy| at or below: OK (default by method)
  double fail_px = -1.0;  // mean |dy| above: RECALIBRATE (default by method)
  bool ok_given = false, fail_given = false;
};

// Reports `e` as one line; the exit code is ExitCodeFor's, as in every command.
void Fail(int* exit_code, const Error& e) {
  std::fprintf(stderr, "stereodist check-calib: error: %s\n", e.message.c_str());
  *exit_code = ExitCodeFor(e);
}

// Bad input: a flag, a file, a recording that cannot be measured.
void Usage(int* exit_code, const std::string& message) {
  Fail(exit_code, MakeError(ErrorCode::kInvalidArgument, message));
}

// Drift or noise: the measured rows' mean offset against what the calibration's own
// uncertainty (its rows' sigma) and the measurement's spread explain. Beyond 3 sigma the rig
// has moved.
struct DriftCheck {
  double bias_px = 0.0;           // mean signed dy
  double calib_sigma_px = 0.0;    // the calibration's own sigma of it
  double measure_sigma_px = 0.0;  // the mean's sigma from the points' spread (per pair)
  double sigmas = 0.0;            // |bias| / hypot of both
  bool drifted = false;
};

DriftCheck CheckDrift(const std::vector<double>& dy, int pairs, const CalibrationUncertainty& u) {
  DriftCheck d;
  if (dy.empty()) return d;
  double mean = 0, ss = 0;
  for (double v : dy) mean += v / static_cast<double>(dy.size());
  for (double v : dy) ss += (v - mean) * (v - mean);
  d.bias_px = mean;
  d.calib_sigma_px = u.rect_dy_px;
  // The points of one pair share its errors: the mean is known to its spread over the pairs'
  // count, not the points'.
  d.measure_sigma_px = std::sqrt(ss / static_cast<double>(dy.size())) / std::sqrt(pairs);
  const double sigma = std::max(std::hypot(d.calib_sigma_px, d.measure_sigma_px), 0.005);
  d.sigmas = std::abs(mean) / sigma;
  d.drifted = d.sigmas > 3.0;
  return d;
}

// A given --ok-px / --fail-px: a mean |dy| in px, finite, above 0, at most 100.
bool ValidThreshold(double px) { return std::isfinite(px) && px > 0.0 && px <= 100.0; }

// The flags' values and combinations; a bad one is a one-line error (exit 2).
Status CheckFlags(CheckCalibFlags* a) {
  auto bad = [](const std::string& message) {
    return MakeError(ErrorCode::kInvalidArgument, message);
  };
  if (!a->session.empty()) {
    if (!a->source.replay_dir.empty() && a->source.replay_dir != a->session) {
      return bad("give the session once (positional, --session or --replay)");
    }
    a->source.replay_dir = a->session;
  }
  if (a->pairs < 1) return bad("--pairs must be at least 1");
  if (a->ok_given && !ValidThreshold(a->ok_px)) {
    return bad("--ok-px " + std::to_string(a->ok_px) +
               ": must be a mean |dy| in pixels, above 0 and at most 100");
  }
  if (a->fail_given && !ValidThreshold(a->fail_px)) {
    return bad("--fail-px " + std::to_string(a->fail_px) +
               ": must be a mean |dy| in pixels, above 0 and at most 100");
  }
  if (a->ok_given && a->fail_given && a->ok_px > a->fail_px) {
    return bad("--ok-px " + std::to_string(a->ok_px) + " is above --fail-px " +
               std::to_string(a->fail_px) + ": OK must not need a larger |dy|");
  }
  return OkStatus();
}

// The --board chessboard, if given (a ChArUco board is refused).
Result<std::optional<BoardSpec>> BoardFrom(const CheckCalibFlags& a) {
  if (a.board.empty()) return std::optional<BoardSpec>();
  auto b = ParseBoardSize(a.board);
  if (!b) return b.error();
  if (b->IsCharuco()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "--board " + a.board +
                         ": check-calib takes a chessboard (or no --board: features of the scene)");
  }
  return std::optional<BoardSpec>(*b);
}

// Identity check: a calibration made for other cameras is not a shifted rig, but it is worth
// saying.
std::vector<std::string> IdentityNotes(const StereoCalibration& calib,
                                       const std::array<CameraInfo, 2>& cams) {
  std::vector<std::string> notes;
  for (int i = 0; i < 2; ++i) {
    const std::string side = i == 0 ? "left" : "right";
    auto it = calib.metadata.find("camera_" + side + "_name");
    if (it != calib.metadata.end() && !cams[i].name.empty() && it->second != cams[i].name) {
      notes.push_back(side + " camera is '" + cams[i].name +
                      "' but the calibration was made with '" + it->second + "'");
    }
  }
  return notes;
}

// What the pairs gave: the rectified dy of every point, and the timestamps' offset when faces
// were seen.
struct DyMeasurement {
  std::vector<double> dy;
  int measured = 0;     // pairs that gave points
  int board_pairs = 0;  // of them, by board corners
  uint64_t seen = 0;    // pairs read
  std::optional<TimeOffsetEstimate> offset;
};

// Reads up to `pairs` measurable pairs from the started `source` (or until a signal): board
// corners with `board`, otherwise matched features, pooled and kept where consistent. The
// timestamps' offset (sync) comes from faces moving sideways: the face pipeline runs on every
// pair, and past `pairs` only while a face is in view and the offset is not yet estimated (at
// most kOffsetPairs pairs). Without a cascade there is no estimate, and no error.
Result<DyMeasurement> MeasureDy(FrameSource* source, const StereoCalibration& calib,
                                const std::optional<BoardSpec>& board, int pairs,
                                const std::string& calib_flag, const StopEvent& stop) {
  DyMeasurement m;
  std::vector<DyMatch> matches;  // feature method: all pairs together
  const DetectorOptions det = OfflineDetectorOptions();
  constexpr uint64_t kOffsetPairs = 600;
  PipelineOptions face_options;
  face_options.detect.min_face_px = 0;  // from the depth range, as `run` does
  face_options.detect.max_face_px = 0;
  face_options.sync.mode = SyncMode::kExtrapolate;
  auto face_pipeline = FacePipeline::Create(calib, face_options);
  uint64_t face_pairs = 0;
  auto want_offset = [&] {
    if (!face_pipeline || m.seen >= kOffsetPairs) return false;
    const TimeOffsetEstimate& o = (*face_pipeline)->time_offset();
    return face_pairs + 30 > m.seen && !o.determined && !o.stamps_confirmed;  // faces lately
  };
  while ((m.measured < pairs || want_offset()) && !stop.IsSignalled()) {
    auto next = source->Next(2000);
    if (!next) {
      ErrorCode c = next.error().code;
      if (c == ErrorCode::kTimeout) continue;
      if (c == ErrorCode::kEndOfStream || c == ErrorCode::kCancelled) break;
      return next.error();
    }
    ++m.seen;
    if (Status s = CheckImageSize(calib, next->left.gray.size(), source->Describe()); !s) {
      return MakeError(s.error().code, s.error().message + " (--calib " + calib_flag + ")");
    }
    if (face_pipeline) {
      auto fr = (*face_pipeline)->Process(*next);
      if (fr && !fr->faces.empty()) ++face_pairs;
    }
    if (m.measured >= pairs) continue;  // only the offset still wanted
    if (!board) {
      auto found = MatchRectifiedFeatures(calib, next->left.gray, next->right.gray);
      if (found.size() >= 10) {
        matches.insert(matches.end(), found.begin(), found.end());
        ++m.measured;
      }
      continue;
    }
    ChessboardDetection l = DetectChessboard(next->left.gray, *board, det);
    ChessboardDetection r =
        l.found ? DetectChessboard(next->right.gray, *board, det) : ChessboardDetection{};
    if (!l.found || !r.found || !PairDetections(*board, &l, &r, nullptr)) continue;
    std::vector<double> d = RectifiedDy(calib, l.corners, r.corners);
    ++m.board_pairs;
    if (d.empty()) continue;
    m.dy.insert(m.dy.end(), d.begin(), d.end());
    ++m.measured;
  }
  source->Stop();
  if (!board) {
    m.dy = ConsistentDy(matches);
    if (m.dy.empty()) m.measured = 0;
  }
  if (face_pipeline && face_pairs > 0) m.offset = (*face_pipeline)->time_offset();
  return m;
}

// The verdict on mean |dy| and its thresholds.
struct Verdict {
  double ok_px = 0.0, fail_px = 0.0;
  std::string verdict, advice;
};

Verdict Judge(const CheckCalibFlags& a, double mean_px, bool by_board) {
  Verdict v;
  // Board corners are located to ~0.05 px, matched features only to ~0.3 px, so their bands
  // differ.
  v.ok_px = a.ok_given ? a.ok_px : (by_board ? 0.3 : 0.5);
  v.fail_px = a.fail_given ? a.fail_px : (by_board ? 1.0 : 1.2);
  // One threshold given: the default of the other must not contradict it.
  if (a.ok_given && !a.fail_given) v.fail_px = std::max(v.fail_px, v.ok_px);
  if (a.fail_given && !a.ok_given) v.ok_px = std::min(v.ok_px, v.fail_px);
  if (mean_px <= v.ok_px) {
    v.verdict = "OK";
    v.advice = "rows line up; the calibration still fits this rig";
  } else if (mean_px <= v.fail_px) {
    v.verdict = "DEGRADED";
    v.advice = "rows are off a little; depth is still usable but recalibrate soon";
  } else {
    v.verdict = "RECALIBRATE";
    v.advice =
        "the rig has shifted since calibration (or this is a different rig); run "
        "`stereodist record --calibration` and `stereodist calibrate` again";
  }
  return v;
}

// Everything the report says, for both formats.
struct CheckReport {
  std::string calib, source;
  const DyMeasurement* m = nullptr;
  bool by_board = false;
  EpipolarStats st;
  Verdict v;
  DriftCheck drift;
  const char* uncertainty = "";  // CalibrationUncertainty::SourceName()
  std::vector<std::string> notes;
};

std::string FormatJson(const CheckReport& r) {
  nlohmann::json j = {{"calibration", r.calib},
                      {"source", r.source},
                      {"method", r.by_board ? "board" : "features"},
                      {"pairs_seen", r.m->seen},
                      {"pairs_measured", r.m->measured},
                      {"points", r.st.points},
                      {"dy_px",
                       {{"mean", r.st.mean_px},
                        {"median", r.st.median_px},
                        {"p95", r.st.p95_px},
                        {"max", r.st.max_px},
                        {"mean_signed", r.st.mean_signed_px}}},
                      {"ok_px", r.v.ok_px},
                      {"fail_px", r.v.fail_px},
                      {"verdict", r.v.verdict},
                      {"advice", r.v.advice},
                      {"notes", r.notes},
                      {"drift",
                       {{"dy_bias_px", r.drift.bias_px},
                        {"calibration_sigma_px", r.drift.calib_sigma_px},
                        {"calibration_uncertainty", r.uncertainty},
                        {"measurement_sigma_px", r.drift.measure_sigma_px},
                        {"sigmas", r.drift.sigmas},
                        {"state", r.drift.drifted ? "drift" : "noise"}}}};
  if (const auto& offset = r.m->offset) {
    j["time_offset_ms"] = {{"value", offset->offset_ms},
                           {"sigma", offset->sigma_ms},
                           {"state", TimeOffsetStateName(*offset)},
                           {"samples", offset->samples}};
  }
  return j.dump() + "\n";
}

std::string FormatText(const CheckReport& r) {
  const EpipolarStats& st = r.st;
  std::string out;
  out += fmt::sprintf("check-calib: %s against %s\n", r.calib.c_str(), r.source.c_str());
  out += fmt::sprintf("measured on %d of %llu pairs, %d %s\n", r.m->measured,
                      static_cast<unsigned long long>(r.m->seen), st.points,
                      r.by_board ? "board corners" : "matched features");
  out += fmt::sprintf("rectified |dy|   mean %.3f px, median %.3f px, 95%% %.3f px, max %.2f px\n",
                      st.mean_px, st.median_px, st.p95_px, st.max_px);
  out += fmt::sprintf("signed dy bias   %+.3f px (y_left - y_right)\n", st.mean_signed_px);
  out += fmt::sprintf("thresholds       OK <= %.2f px < DEGRADED <= %.2f px < RECALIBRATE\n",
                      r.v.ok_px, r.v.fail_px);
  const auto& offset = r.m->offset;
  if (offset && offset->determined) {
    out += fmt::sprintf(
        "time offset      %+.2f ms +- %.2f (right stamps' skew minus the true skew, from %d face "
        "measurements; store it as time_offset_ms in the calibration file)\n",
        offset->offset_ms, offset->sigma_ms, offset->samples);
  } else if (offset && offset->stamps_confirmed) {
    out += fmt::sprintf(
        "time offset      none: the stamps are right (%+.2f ms +- %.2f from %d face "
        "measurements)\n",
        offset->offset_ms, offset->sigma_ms, offset->samples);
  } else if (offset) {
    out += fmt::sprintf(
        "time offset      not determined (%d face measurements; needs a face moving sideways "
        "and nodding for about 3 s%s)\n",
        offset->samples,
        offset->sigma_ms > 0 ? fmt::sprintf("; they read %+.2f ms +- %.2f, not proven",
                                            offset->offset_ms, offset->sigma_ms)
                             : std::string());
  }
  out += fmt::sprintf(
      "drift or noise   %s: the dy bias is %.1f sigma of the calibration's own uncertainty "
      "(%.3f px, %s) and the measurement's (%.3f px)\n",
      r.drift.drifted ? "DRIFT, the rig has moved since calibration" : "noise", r.drift.sigmas,
      r.drift.calib_sigma_px, r.uncertainty, r.drift.measure_sigma_px);
  for (const auto& n : r.notes) out += fmt::sprintf("note: %s\n", n.c_str());
  out += fmt::sprintf("verdict: %s: %s\n", r.v.verdict.c_str(), r.v.advice.c_str());
  return out;
}

void RunCheck(CheckCalibFlags a, int* exit_code) {
  if (Status s = CheckFlags(&a); !s) return Fail(exit_code, s.error());
  auto board = BoardFrom(a);
  if (!board) return Fail(exit_code, board.error());
  auto calib = LoadCalibration(a.calib);
  if (!calib) {
    return Fail(exit_code, MakeError(calib.error().code, "--calib " + calib.error().message));
  }
  a.source.pace = "fast";
  a.source.keep_stored = false;
  auto source = OpenSource(a.source);
  if (!source) return Fail(exit_code, source.error());
  if (Status s = (*source)->Start(); !s) return Fail(exit_code, s.error());
  static StopEvent stop;  // outlives the signal handler that points at it
  StopOnSignals(&stop);
  CheckReport r;
  r.notes = IdentityNotes(*calib, (*source)->Cameras());
  auto m = MeasureDy(source->get(), *calib, *board, a.pairs, a.calib, stop);
  if (!m) return Fail(exit_code, m.error());
  r.source = (*source)->Describe();
  if (m->seen == 0) return Usage(exit_code, r.source + ": no frames");
  if (m->measured == 0) {
    return Usage(exit_code,
                 *board ? "no pair with the " + (*board)->Name() + " board whole in both views"
                        : "no pair with enough texture to match (try --board with a chessboard "
                          "in view)");
  }
  r.calib = a.calib;
  r.m = &*m;
  r.by_board = m->board_pairs > 0;
  r.st = ComputeEpipolarStats(m->dy);
  r.v = Judge(a, r.st.mean_px, r.by_board);
  r.drift = CheckDrift(m->dy, std::max(m->measured, 1), calib->uncertainty);
  r.uncertainty = calib->uncertainty.SourceName();
  const std::string out = a.format == "json" ? FormatJson(r) : FormatText(r);
  // A closed pipe or a full disk is reported, not lost.
  if (Status s = WriteStdout(out); !s) return Fail(exit_code, s.error());
  *exit_code = r.v.verdict == "RECALIBRATE" ? 1 : 0;
}

}  // namespace

void RegisterCheckCalibCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<CheckCalibFlags>();
  auto* sub = app.add_subcommand(
      "check-calib",
      "Check that a calibration still rectifies the rig (exit 1 if it must be redone)");
  AddSourceFlags(sub, &args->source);
  sub->add_option("session", args->session, "Session directory (same as --replay)");
  sub->add_option("--session", args->session, "Session directory");
  sub->add_option("--calib", args->calib, "Calibration file to check")->required();
  sub->add_option("--board", args->board,
                  "Use this chessboard's corners (COLSxROWS) instead of image features");
  sub->add_option("--format", args->format, "Output format on stdout")
      ->check(CLI::IsMember({"text", "json"}));
  sub->add_option("--pairs", args->pairs, "Measure at most this many pairs (default 60)");
  sub->add_option("--ok-px", args->ok_px,
                  "Mean |dy| at or below which the verdict is OK (default 0.3 board, 0.5 "
                  "features)");
  sub->add_option("--fail-px", args->fail_px,
                  "Mean |dy| above which the verdict is RECALIBRATE (default 1.0 board, 1.2 "
                  "features)");
  sub->callback([sub, args, exit_code] {
    args->ok_given = sub->count("--ok-px") > 0;
    args->fail_given = sub->count("--fail-px") > 0;
    RunCheck(*args, exit_code);
  });
}

}  // namespace stereodist
