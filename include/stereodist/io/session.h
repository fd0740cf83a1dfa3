// Recording format v1: a session directory with a manifest, an append-only frame index,
// the frames as the cameras delivered them, and optional ground truth. See docs/FORMAT.md.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/base/unique_fd.h"

namespace stereodist {

inline constexpr int kSessionFormatVersion = 1;
inline constexpr const char* kManifestFile = "manifest.json";
inline constexpr const char* kIndexFile = "index.csv";
inline constexpr const char* kGroundTruthFile = "ground_truth.csv";
// Files a session may also hold: the rig's calibration, and a synthetic scene's depth truth.
inline constexpr const char* kSessionCalibrationFile = "calibration.yaml";
inline constexpr const char* kSessionDepthTruthFile = "depth_truth.pfm";
// Largest frame width or height a manifest may declare, px.
inline constexpr int kMaxSessionImageSidePx = 8192;
// Index timestamps further apart than this (same camera, consecutive lines) get a warning.
inline constexpr int64_t kTimestampJumpWarnNs = 10'000'000'000;

// One camera as the driver reported it.
struct CameraInfo {
  std::string name;          // V4L2 card name or "synthetic"
  std::string device;        // stable path (/dev/v4l/by-id/...) or /dev/videoN or file pattern
  std::string bus;           // V4L2 bus_info, empty for files
  std::string pixel_format;  // fourcc as stored: "MJPG", "YUYV", "GREY", ...
  int width = 0;             // px
  int height = 0;            // px
  double fps = 0.0;          // frames per second the driver gave
};

// The session's manifest.json.
struct Manifest {
  int format_version = kSessionFormatVersion;
  std::string kind = "sequence";      // "sequence" or "calibration"
  std::array<CameraInfo, 2> cameras;  // [0] left, [1] right
  std::string calibration;            // calibration file this session refers to, may be empty
  std::string created_utc;            // ISO 8601
  std::string timestamp_source;       // "start-of-exposure", "end-of-frame" or "synthetic"
  nlohmann::json extra = nlohmann::json::object();  // free-form (generator settings, board, ...)
};

nlohmann::json ToJson(const Manifest& m);
Result<Manifest> ManifestFromJson(const nlohmann::json& j, const std::string& where);

// One camera's part of an index line.
struct IndexCamera {
  uint64_t sequence = 0;     // sequence number rebased at stream start
  int64_t timestamp_ns = 0;  // kernel buffer timestamp, CLOCK_MONOTONIC, ns
  std::string file;          // frame file name relative to the session directory
};

// One line of index.csv: a frame pair.
struct IndexEntry {
  uint64_t pair_id = 0;
  std::array<IndexCamera, 2> cams;
};

// The header line of index.csv and the formatting of one line (with '\n').
std::string IndexHeader();
std::string FormatIndexLine(const IndexEntry& e);
// Parses one line (without '\n'); an error message names `where` (file:line).
Result<IndexEntry> ParseIndexLine(const std::string& line, const std::string& where);

// Ground truth of one face in one pair (synthetic sessions), in the rectified left camera
// frame of the session's exact calibration.
struct GroundTruthFace {
  uint64_t pair_id = 0;
  int face = 0;                    // 0-based, in the generator's order
  double depth_m = 0.0;            // Z of the face centre point on the card
  std::array<double, 3> xyz_m{};   // face centre point
  std::array<double, 4> box_px{};  // x, y, w, h of the face in the rectified left image
};

// True for a name a session folder consists of: manifest.json, index.csv, ground_truth.csv,
// calibration.yaml, depth_truth.pfm, left_/right_NNNNNN.{jpg,png}, and the temporary
// ".NAME.tmpXXXXXX" a writer killed mid-write leaves of any of them.
bool IsSessionFileName(const std::string& name);

// Whether a new session may be written to `dir`: it does not exist, is empty, or (with
// `force`) is a format-v1 session (its manifest parses) holding nothing but session files.
// The error (kInvalidArgument) names the file in the way.
Status CheckSessionDestination(const std::filesystem::path& dir, bool force);

// Appends frame pairs to a new session. Crash-safe: each frame file is written completely
// (temporary name, rename) before its index line, and each index line goes out in one
// write(2), so a SIGKILL leaves only complete entries and at most a torn last line.
// Thread-bound.
class SessionWriter {
 public:
  // Creates `dir` and writes the manifest. `dir` must pass CheckSessionDestination; with
  // `force` an existing session's files (and only those) are removed first.
  static Result<std::unique_ptr<SessionWriter>> Create(const std::filesystem::path& dir,
                                                       const Manifest& manifest, bool force);
  ~SessionWriter();
  // One writer per session: a copy would append interleaved lines to the same index.
  SessionWriter(const SessionWriter&) = delete;
  SessionWriter& operator=(const SessionWriter&) = delete;

  // Writes one pair. `left` and `right` are the stored bytes (MJPEG as delivered, or PNG);
  // `ext` the file extension without dot ("jpg", "png"). The file names are chosen here.
  Status Append(uint64_t pair_id, const IndexCamera& left_meta, const std::vector<uint8_t>& left,
                const std::string& left_ext, const IndexCamera& right_meta,
                const std::vector<uint8_t>& right, const std::string& right_ext);
  Status AppendGroundTruth(const GroundTruthFace& gt);
  // Rewrites the manifest atomically (e.g. to add what was learnt while recording).
  Status UpdateManifest(const Manifest& manifest);

  const std::filesystem::path& dir() const { return dir_; }
  uint64_t frames_written() const { return frames_written_; }
  uint64_t bytes_written() const { return bytes_written_; }

 private:
  SessionWriter() = default;
  std::filesystem::path dir_;
  UniqueFd index_fd_;  // index.csv, O_APPEND
  UniqueFd gt_fd_;     // ground_truth.csv, opened on the first AppendGroundTruth
  uint64_t frames_written_ = 0;
  uint64_t bytes_written_ = 0;
};

// A session read back. Incomplete trailing lines are skipped with a warning in `warnings`.
struct Session {
  std::filesystem::path dir;
  Manifest manifest;
  std::vector<IndexEntry> entries;
  // pair id -> faces; empty if the session has no ground truth.
  std::map<uint64_t, std::vector<GroundTruthFace>> ground_truth;
  std::vector<std::string> warnings;
};

// Reads a session directory. A corrupt line in the middle of the index is an error naming
// file and line; a torn last line (no newline, or too few fields) is only a warning, and so
// is a timestamp going back or jumping ahead (with the line). The manifest's keys are
// validated (types, kind, timestamp_source, pixel_format, fps > 0) and each camera's
// width/height and pixel format checked against its first frame's header.
Result<Session> ReadSession(const std::filesystem::path& dir);

// The calibration file to use, the first that is given: `explicit_path` (a command-line flag),
// `config_path` (a config key), or the session's own (`session` may be null): its
// calibration.yaml if present, else the file its manifest names (relative to the session).
// kInvalidArgument, one line saying to pass --calib, when none is.
Result<std::filesystem::path> ResolveCalibration(const std::string& explicit_path,
                                                 const std::string& config_path,
                                                 const Session* session);

}  // namespace stereodist
