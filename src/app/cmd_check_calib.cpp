// stereodist check-calib: does a calibration still rectify this rig? Measures the vertical
// offset of matching points after rectification, now, on a session or images: board corners
// if --board is given and the board is in view, otherwise matched image features.
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/logging.h"
#include "stereodist/calib/board.h"
#include "stereodist/calib/chessboard_detector.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/epipolar.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

namespace {

struct CheckArgs {
  SourceOptions source;
  std::string session;
  std::string calib;
  std::string board;
  std::string format = "text";
  int pairs = 60;         // pairs measured at most
  double ok_px = -1.0;    // mean |dy| at or below: OK (default by method)
  double fail_px = -1.0;  // mean |dy| above: RECALIBRATE (default by method)
};

void Fail(int* exit_code, int code, const std::string& message) {
  std::fprintf(stderr, "stereodist check-calib: error: %s\n", message.c_str());
  *exit_code = code;
}

void RunCheck(CheckArgs a, int* exit_code) {
  if (!a.session.empty()) {
    if (!a.source.replay_dir.empty() && a.source.replay_dir != a.session) {
      return Fail(exit_code, 2, "give the session once (positional, --session or --replay)");
    }
    a.source.replay_dir = a.session;
  }
  if (a.pairs < 1) return Fail(exit_code, 2, "--pairs must be at least 1");
  std::optional<BoardSpec> board;
  if (!a.board.empty()) {
    auto b = ParseBoardSize(a.board);
    if (!b) return Fail(exit_code, 2, b.error().message);
    board = *b;
  }
  auto calib = LoadCalibration(a.calib);
  if (!calib) return Fail(exit_code, 2, "--calib " + calib.error().message);
  a.source.pace = "fast";
  a.source.keep_stored = false;
  auto source = OpenSource(a.source);
  if (!source) return Fail(exit_code, 2, source.error().message);
  if (Status s = (*source)->Start(); !s) return Fail(exit_code, 2, s.error().message);
  static StopEvent stop;  // outlives the signal handler that points at it
  StopOnSignals(&stop);

  // Identity check: a calibration made for other cameras is not a shifted rig, but it is
  // worth saying.
  std::vector<std::string> notes;
  const auto cams = (*source)->Cameras();
  for (int i = 0; i < 2; ++i) {
    const std::string side = i == 0 ? "left" : "right";
    auto it = calib->metadata.find("camera_" + side + "_name");
    if (it != calib->metadata.end() && !cams[i].name.empty() && it->second != cams[i].name) {
      notes.push_back(side + " camera is '" + cams[i].name +
                      "' but the calibration was made with '" + it->second + "'");
    }
  }

  std::vector<double> dy;
  std::vector<DyMatch> matches;  // feature method: all pairs together
  int measured = 0, board_pairs = 0, feature_pairs = 0;
  uint64_t seen = 0;
  const DetectorOptions det = OfflineDetectorOptions();
  while (measured < a.pairs && !stop.IsSignalled()) {
    auto next = (*source)->Next(2000);
    if (!next) {
      ErrorCode c = next.error().code;
      if (c == ErrorCode::kTimeout) continue;
      if (c == ErrorCode::kEndOfStream || c == ErrorCode::kCancelled) break;
      return Fail(exit_code, 1, next.error().message);
    }
    ++seen;
    if (Status s = CheckImageSize(*calib, next->left.gray.size(), (*source)->Describe()); !s) {
      return Fail(exit_code, 2, s.error().message + " (--calib " + a.calib + ")");
    }
    std::vector<double> d;
    if (board) {
      ChessboardDetection l = DetectChessboard(next->left.gray, *board, det);
      ChessboardDetection r =
          l.found ? DetectChessboard(next->right.gray, *board, det) : ChessboardDetection{};
      if (l.found && r.found) {
        d = RectifiedDy(*calib, l.corners, r.corners);
        ++board_pairs;
      }
    }
    if (!board) {
      auto m = MatchRectifiedFeatures(*calib, next->left.gray, next->right.gray);
      if (m.size() >= 10) {
        matches.insert(matches.end(), m.begin(), m.end());
        ++feature_pairs;
        ++measured;
      }
      continue;
    }
    if (d.empty()) continue;
    dy.insert(dy.end(), d.begin(), d.end());
    ++measured;
  }
  (*source)->Stop();
  if (!board) {
    dy = ConsistentDy(matches);
    if (dy.empty()) measured = 0;
  }
  if (seen == 0) return Fail(exit_code, 2, (*source)->Describe() + ": no frames");
  if (measured == 0) {
    return Fail(exit_code, 2,
                board ? "no pair with the " + board->Name() + " board whole in both views"
                      : "no pair with enough texture to match (try --board with a chessboard "
                        "in view)");
  }
  const bool by_board = board_pairs > 0;
  // Thresholds on mean |dy|: board corners are located to ~0.05 px, matched features only to
  // ~0.3 px, so their bands differ.
  const double ok_px = a.ok_px > 0 ? a.ok_px : (by_board ? 0.3 : 0.5);
  const double fail_px = a.fail_px > 0 ? a.fail_px : (by_board ? 1.0 : 1.2);
  EpipolarStats st = ComputeEpipolarStats(dy);
  std::string verdict, advice;
  if (st.mean_px <= ok_px) {
    verdict = "OK";
    advice = "rows line up; the calibration still fits this rig";
  } else if (st.mean_px <= fail_px) {
    verdict = "DEGRADED";
    advice = "rows are off a little; depth is still usable but recalibrate soon";
  } else {
    verdict = "RECALIBRATE";
    advice =
        "the rig has shifted since calibration (or this is a different rig); run "
        "`stereodist record --calibration` and `stereodist calibrate` again";
  }
  const std::string method = by_board ? "board corners" : "matched features";
  if (a.format == "json") {
    nlohmann::json j = {{"calibration", a.calib},
                        {"source", (*source)->Describe()},
                        {"method", by_board ? "board" : "features"},
                        {"pairs_seen", seen},
                        {"pairs_measured", measured},
                        {"points", st.points},
                        {"dy_px",
                         {{"mean", st.mean_px},
                          {"median", st.median_px},
                          {"p95", st.p95_px},
                          {"max", st.max_px},
                          {"mean_signed", st.mean_signed_px}}},
                        {"ok_px", ok_px},
                        {"fail_px", fail_px},
                        {"verdict", verdict},
                        {"advice", advice},
                        {"notes", notes}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("check-calib: %s against %s\n", a.calib.c_str(), (*source)->Describe().c_str());
    std::printf("measured on %d of %llu pairs, %d %s\n", measured,
                static_cast<unsigned long long>(seen), st.points, method.c_str());
    std::printf("rectified |dy|   mean %.3f px, median %.3f px, 95%% %.3f px, max %.2f px\n",
                st.mean_px, st.median_px, st.p95_px, st.max_px);
    std::printf("signed dy bias   %+.3f px (y_left - y_right)\n", st.mean_signed_px);
    std::printf("thresholds       OK <= %.2f px < DEGRADED <= %.2f px < RECALIBRATE\n", ok_px,
                fail_px);
    for (const auto& n : notes) std::printf("note: %s\n", n.c_str());
    std::printf("verdict: %s: %s\n", verdict.c_str(), advice.c_str());
  }
  std::fflush(stdout);
  *exit_code = verdict == "RECALIBRATE" ? 1 : 0;
}

}  // namespace

void RegisterCheckCalibCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<CheckArgs>();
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
  sub->callback([args, exit_code] { RunCheck(*args, exit_code); });
}

}  // namespace stereodist
