// stereodist calibrate: chessboard views from a session or image files -> calibration file
// and a report a person can judge (text or JSON on stdout, optional report picture).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/app/output_checks.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/calib/board.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/report.h"
#include "stereodist/calib/stereo_calibrator.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/image_codec.h"
#include "stereodist/io/session.h"

namespace stereodist {

namespace {

namespace fs = std::filesystem;

struct CalibrateFlags {
  SourceOptions source;
  std::string session;     // positional or --session: same as --replay
  std::string board = "";  // --board COLSxROWS or charuco:COLSxROWS (default: the manifest)
  double square_mm = std::numeric_limits<double>::quiet_NaN();  // --square-mm (or manifest)
  double marker_mm = std::numeric_limits<double>::quiet_NaN();  // --marker-mm (or manifest)
  std::string dictionary;                                       // --aruco-dict (or manifest)
  std::string out;                                              // --out FILE
  bool force = false;
  std::string format = "text";
  bool reject_outliers = false;  // the default; kept so that older command lines still work
  bool keep_outliers = false;
  std::string report_png;  // --report FILE.png
};

// Reports `e` as one line; the exit code is ExitCodeFor's, as in every command.
void Fail(int* exit_code, const Error& e) {
  std::fprintf(stderr, "stereodist calibrate: error: %s\n", e.message.c_str());
  *exit_code = ExitCodeFor(e);
}

// Bad input: a flag, a file, a recording that cannot give a calibration.
Error Bad(const std::string& message) { return MakeError(ErrorCode::kInvalidArgument, message); }

// A ChArUco board's marker size and dictionary from a manifest object, where not given.
void CharucoFromJson(const nlohmann::json& o, double* marker_mm, std::string* dictionary) {
  if (std::isnan(*marker_mm) && o.contains("marker_mm") && o["marker_mm"].is_number()) {
    *marker_mm = o["marker_mm"].get<double>();
  }
  if (dictionary->empty() && o.contains("aruco_dictionary") && o["aruco_dictionary"].is_string()) {
    *dictionary = o["aruco_dictionary"].get<std::string>();
  }
}

// Board and square size recorded in a calibration session's manifest (by `record
// --calibration` or the generator), used when the flags are not given.
void BoardFromManifest(const Manifest& m, std::string* board, double* square_mm, double* marker_mm,
                       std::string* dictionary) {
  const nlohmann::json& e = m.extra;
  if (!e.is_object()) return;
  CharucoFromJson(e, marker_mm, dictionary);
  if (e.contains("board") && e["board"].is_object()) {
    CharucoFromJson(e["board"], marker_mm, dictionary);
  }
  if (board->empty() && e.contains("board")) {
    const auto& b = e["board"];
    if (b.is_string()) {
      *board = b.get<std::string>();
    } else if (b.is_object() && b.contains("name") && b["name"].is_string()) {
      *board = b["name"].get<std::string>();
    } else if (b.is_object() && b.contains("cols") && b.contains("rows") &&
               b["cols"].is_number_integer() && b["rows"].is_number_integer()) {
      *board = std::to_string(b["cols"].get<int>()) + "x" + std::to_string(b["rows"].get<int>());
    }
    if (std::isnan(*square_mm) && b.is_object()) {
      if (b.contains("square_mm") && b["square_mm"].is_number()) {
        *square_mm = b["square_mm"].get<double>();
      } else if (b.contains("square_m") && b["square_m"].is_number()) {
        *square_mm = b["square_m"].get<double>() * 1e3;
      }
    }
  }
  if (board->empty() && e.contains("cols") && e.contains("rows") && e["cols"].is_number_integer() &&
      e["rows"].is_number_integer()) {
    *board = std::to_string(e["cols"].get<int>()) + "x" + std::to_string(e["rows"].get<int>());
  }
  if (std::isnan(*square_mm)) {
    if (e.contains("square_mm") && e["square_mm"].is_number()) {
      *square_mm = e["square_mm"].get<double>();
    } else if (e.contains("square_m") && e["square_m"].is_number()) {
      *square_mm = e["square_m"].get<double>() * 1e3;
    }
  }
}

// A calibration needs every pair complete: a missing or unreadable frame on one side is bad
// input, not something to skip silently. Also yields labels (file names) per pair id.
Status CheckComplete(const SourceOptions& s, std::vector<std::string>* labels) {
  const std::string sel = s.Selected();
  if (sel == "replay") {
    auto session = ReadSession(s.replay_dir);
    if (!session) return session.error();
    uint64_t missing[2] = {0, 0};
    std::string first;
    for (const IndexEntry& e : session->entries) {
      for (int i = 0; i < 2; ++i) {
        std::error_code ec;
        if (!fs::exists(session->dir / e.cams[i].file, ec)) {
          ++missing[i];
          if (first.empty()) first = (session->dir / e.cams[i].file).string();
        }
      }
      if (labels->size() <= e.pair_id) labels->resize(e.pair_id + 1);
      (*labels)[e.pair_id] = "pair " + std::to_string(e.pair_id);
    }
    if (missing[0] + missing[1] > 0) {
      return MakeError(ErrorCode::kInvalidArgument,
                       s.replay_dir + ": " + std::to_string(missing[0]) + " left and " +
                           std::to_string(missing[1]) + " right frame(s) missing (first: " + first +
                           "); a calibration needs both views of every pair");
    }
  } else if (sel == "images" && !s.left_images.empty() && !s.right_images.empty()) {
    auto l = ExpandGlob(s.left_images);
    if (!l) return MakeError(ErrorCode::kInvalidArgument, "--left-images " + l.error().message);
    auto r = ExpandGlob(s.right_images);
    if (!r) return MakeError(ErrorCode::kInvalidArgument, "--right-images " + r.error().message);
    if (l->size() != r->size()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "--left-images matches " + std::to_string(l->size()) +
                           " files but --right-images " + std::to_string(r->size()) +
                           "; one camera is missing frames");
    }
    for (size_t i = 0; i < l->size(); ++i) {
      labels->push_back(fs::path((*l)[i]).filename().string() + "+" +
                        fs::path((*r)[i]).filename().string());
    }
  } else if (sel == "list") {
    try {
      cv::FileStorage f(s.image_list, cv::FileStorage::READ);
      cv::FileNode n = f.getFirstTopLevelNode();
      if (n.isSeq()) {
        if (n.size() % 2 != 0) {
          return MakeError(ErrorCode::kInvalidArgument,
                           s.image_list + ": lists " + std::to_string(n.size()) +
                               " images, an odd number; it must alternate left and right");
        }
        for (size_t i = 0; i + 1 < n.size(); i += 2) {
          labels->push_back(static_cast<std::string>(n[static_cast<int>(i)]) + "+" +
                            static_cast<std::string>(n[static_cast<int>(i + 1)]));
        }
      }
    } catch (const cv::Exception&) {
      // The replay factory reports an unreadable list with a proper message.
    }
  }
  return OkStatus();
}

// The input and the board the flags (or the session's manifest) name. Nothing is read but the
// session's manifest, nothing written; one-line errors (exit 2).
Result<BoardSpec> CheckFlags(CalibrateFlags* a) {
  if (!a->session.empty()) {
    if (!a->source.replay_dir.empty() && a->source.replay_dir != a->session) {
      return Bad("give the session once (positional, --session or --replay)");
    }
    a->source.replay_dir = a->session;
  }
  const std::string sel = a->source.Selected();
  if (sel.empty() || sel == "live") {
    return Bad(
        "no input: give a session (DIR, --session or --replay), --left-images and "
        "--right-images, or --image-list (record one with `stereodist record --calibration`)");
  }
  if (sel == "replay") {
    // A missing or broken session is the first thing to say, before any missing flag.
    auto session = ReadSession(a->source.replay_dir);
    if (!session) return session.error();
    BoardFromManifest(session->manifest, &a->board, &a->square_mm, &a->marker_mm, &a->dictionary);
  }
  if (a->board.empty()) {
    return Bad(
        "--board COLSxROWS (inner corners, e.g. 9x6) or charuco:COLSxROWS (squares) is "
        "required");
  }
  if (a->reject_outliers && a->keep_outliers) {
    return Bad("--reject-outliers and --keep-outliers contradict each other");
  }
  auto board = ParseBoardSize(a->board);
  if (!board) return board.error();
  if (board->IsCharuco()) {
    if (std::isnan(a->marker_mm)) {
      return Bad("--marker-mm is required for a ChArUco board (side of one marker in millimetres)");
    }
    board->marker_mm = a->marker_mm;
    if (!a->dictionary.empty()) board->dictionary = a->dictionary;
  } else if (!std::isnan(a->marker_mm) || !a->dictionary.empty()) {
    return Bad("--marker-mm and --aruco-dict need a ChArUco --board (charuco:COLSxROWS)");
  }
  if (std::isnan(a->square_mm)) {
    return Bad("--square-mm is required (side of one square in millimetres)");
  }
  // A real board's squares are millimetres to decimetres; outside that the unit is wrong and
  // so would be every length of the calibration.
  if (!(a->square_mm >= 1.0 && a->square_mm <= 500.0)) {
    return Bad("--square-mm " + std::to_string(a->square_mm) +
               ": must be the side of one square in millimetres, 1..500");
  }
  board->square_mm = a->square_mm;
  std::string why;
  if (!board->IsValid(&why, true)) return Bad(why);
  return *board;
}

// --out and --report: new (or --force), in an existing folder, different, and apart from the
// input.
Status CheckOutputFiles(const CalibrateFlags& a) {
  std::error_code ec;
  for (const std::string* path : {&a.out, &a.report_png}) {
    if (path->empty()) continue;
    fs::path p(*path);
    if (fs::exists(p, ec) && !a.force) return Bad(*path + ": exists; pass --force to replace it");
    if (fs::is_directory(p, ec)) return Bad(*path + ": is a directory");
    fs::path parent = p.has_parent_path() ? p.parent_path() : fs::path(".");
    if (!fs::is_directory(parent, ec)) {
      return Bad(*path + ": folder " + parent.string() + " does not exist");
    }
  }
  if (!a.out.empty() && a.out == a.report_png) {
    return Bad("--out and --report must be different files");
  }
  for (auto [path, flag] :
       {std::pair<const std::string*, const char*>{&a.out, "--out"}, {&a.report_png, "--report"}}) {
    if (path->empty()) continue;
    if (Status s = CheckOutputApartFromSource(a.source, *path, flag); !s) return s;
  }
  return OkStatus();
}

// The board views of a recording, and what its source said about its cameras.
struct Recorded {
  CollectedViews got;
  std::array<CameraInfo, 2> cameras;
  std::string described;
};

// Reads the whole recording and finds the board in it. A pair with an unreadable frame, no
// frames or no view of the board in both cameras is an error naming the recording.
Result<Recorded> CollectRecording(SourceOptions source_options, const BoardSpec& board,
                                  const std::vector<std::string>& labels) {
  source_options.pace = "fast";
  source_options.loop = false;
  source_options.keep_stored = false;
  auto source = OpenSource(source_options);
  if (!source) return source.error();
  if ((*source)->IsLive()) {
    return Bad(
        "calibrate reads recordings; record one with `stereodist record --calibration --board "
        "...` first");
  }
  if (Status s = (*source)->Start(); !s) return s.error();
  static StopEvent stop;  // outlives the signal handler that points at it
  StopOnSignals(&stop);
  auto collected =
      CollectViews(source->get(), board, OfflineDetectorOptions(), labels, &stop, true);
  const SourceStats stats = (*source)->Stats();
  Recorded rec;
  rec.cameras = (*source)->Cameras();
  rec.described = (*source)->Describe();
  (*source)->Stop();
  if (!collected) return collected.error();
  if (stop.IsSignalled()) return MakeError(ErrorCode::kCancelled, "interrupted; nothing written");
  const std::string& described = rec.described;
  if (stats.decode_failures > 0) {
    return Bad(described + ": " + std::to_string(stats.decode_failures) +
               " pair(s) with an unreadable frame; a calibration needs both views of every pair");
  }
  CollectedViews& got = *collected;
  if (got.pairs_seen == 0) return Bad(described + ": no frames");
  if (got.views.empty()) {
    std::string detail;
    if (got.left_found + got.right_found == 0) {
      detail = "no " + board.Name() + " board (inner corners) found in any of " +
               std::to_string(got.pairs_seen) + " pairs; check --board";
    } else {
      detail = "the " + board.Name() + " board is never seen by both cameras at once (left " +
               std::to_string(got.left_found) + ", right " + std::to_string(got.right_found) +
               " of " + std::to_string(got.pairs_seen) + " pairs; check --board)";
    }
    return Bad(described + ": " + detail);
  }
  for (const std::string& s : got.skipped) spdlog::debug("skipped {}", s);
  rec.got = std::move(got);
  return rec;
}

// The calibration of the recorded views, its report's warnings and the file's metadata.
Result<CalibrationOutput> Calibrate(const CalibrateFlags& a, const Recorded& rec,
                                    const BoardSpec& board) {
  const CollectedViews& got = rec.got;
  CalibratorOptions copt;
  copt.reject_outliers = !a.keep_outliers;
  auto result = CalibrateStereo(got.views, board, got.image_size, copt);
  if (!result) return result.error();
  CalibrationReport& rep = result->report;
  if (!got.skipped.empty()) {
    rep.warnings.insert(
        rep.warnings.begin(),
        std::to_string(got.skipped.size()) + " of " + std::to_string(got.pairs_seen) +
            " pairs skipped (board not found in both views), e.g. " + got.skipped.front());
  }
  StereoCalibration& calib = result->calibration;
  // `run` refuses such a file; say why now, and write nothing.
  if (Status s = CheckRigGeometry(calib, rec.described,
                                  "; check --square-mm (the side of one square in millimetres)");
      !s) {
    return s.error();
  }
  FillCalibrationMetadata(rep, &calib);
  calib.metadata["source"] = rec.described;
  for (int i = 0; i < 2; ++i) {
    const std::string side = i == 0 ? "left" : "right";
    calib.metadata["camera_" + side + "_name"] = rec.cameras[i].name;
    calib.metadata["camera_" + side + "_device"] = rec.cameras[i].device;
    if (!rec.cameras[i].bus.empty()) {
      calib.metadata["camera_" + side + "_bus"] = rec.cameras[i].bus;
    }
  }
  return result;
}

// The --report picture: the views the calibration kept, and the first pair rectified.
Status WriteReportPicture(const CalibrateFlags& a, const CalibrationOutput& result,
                          const CollectedViews& got, const BoardSpec& board) {
  std::vector<CalibrationView> used;
  for (const CalibrationView& v : got.views) {
    bool dropped = false;
    for (const ViewError& e : result.report.views) dropped |= e.dropped && e.pair_id == v.pair_id;
    if (!dropped) used.push_back(v);
  }
  cv::Mat pic =
      RenderCalibrationPicture(result.calibration, used, board, got.first_left, got.first_right);
  std::vector<uint8_t> png;
  if (!EncodePng(pic, &png, 3)) {
    return MakeError(ErrorCode::kInternal, "cannot encode the report");
  }
  return WriteFileAtomic(a.report_png,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()),
                         a.force);
}

void RunCalibrate(CalibrateFlags a, int* exit_code) {
  // Input checks first: nothing is read or written on bad input.
  auto board = CheckFlags(&a);
  if (!board) return Fail(exit_code, board.error());
  if (Status s = CheckOutputFiles(a); !s) return Fail(exit_code, s.error());
  std::vector<std::string> labels;
  if (Status s = CheckComplete(a.source, &labels); !s) return Fail(exit_code, s.error());
  auto rec = CollectRecording(a.source, *board, labels);
  if (!rec) return Fail(exit_code, rec.error());
  auto result = Calibrate(a, *rec, *board);
  if (!result) return Fail(exit_code, result.error());
  if (!a.report_png.empty()) {
    if (Status s = WriteReportPicture(a, *result, rec->got, *board); !s) {
      return Fail(exit_code, s.error());
    }
  }
  if (Status s = SaveCalibration(a.out, result->calibration, a.force); !s) {
    return Fail(exit_code, s.error());
  }
  std::string out;
  if (a.format == "json") {
    nlohmann::json j = CalibrationReportToJson(result->report);
    j["calibration_file"] = a.out;
    if (!a.report_png.empty()) j["report_png"] = a.report_png;
    j["skipped"] = rec->got.skipped;
    out = j.dump() + "\n";
  } else {
    out = FormatCalibrationReport(result->report) + "wrote " + a.out +
          (a.report_png.empty() ? "" : " and " + a.report_png) + "\n";
  }
  // A closed pipe or a full disk is reported, not lost.
  if (Status s = WriteStdout(out); !s) return Fail(exit_code, s.error());
  *exit_code = 0;
}

}  // namespace

void RegisterCalibrateCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<CalibrateFlags>();
  auto* sub = app.add_subcommand(
      "calibrate", "Calibrate the camera pair from chessboard views (a session or images)");
  AddSourceFlags(sub, &args->source);
  sub->add_option("session", args->session, "Calibration session directory (same as --replay)");
  sub->add_option("--session", args->session, "Calibration session directory");
  sub->add_option("--board", args->board,
                  "Inner corners COLSxROWS of a chessboard (e.g. 9x6, 9x7), or "
                  "charuco:COLSxROWS squares of a ChArUco board (e.g. charuco:12x9); default: "
                  "from the session");
  sub->add_option("--square-mm", args->square_mm,
                  "Side of one square in millimetres; default: from the session");
  sub->add_option("--marker-mm", args->marker_mm,
                  "ChArUco: side of one marker in millimetres; default: from the session");
  sub->add_option("--aruco-dict", args->dictionary,
                  "ChArUco: OpenCV's marker dictionary (default DICT_5X5_100, or the "
                  "session's)");
  sub->add_option("--out", args->out, "Calibration file to write (YAML)")->required();
  sub->add_flag("--force", args->force, "Replace existing --out / --report files");
  sub->add_option("--format", args->format, "Report format on stdout")
      ->check(CLI::IsMember({"text", "json"}));
  sub->add_flag("--reject-outliers", args->reject_outliers,
                "Drop views with large reprojection errors and calibrate again (the default)");
  sub->add_flag("--keep-outliers", args->keep_outliers,
                "Keep views with large reprojection errors (only flag them in the report)");
  sub->add_option("--report", args->report_png,
                  "Report picture (PNG): corner coverage and the first pair rectified");
  sub->callback([args, exit_code] { RunCalibrate(*args, exit_code); });
}

}  // namespace stereodist
