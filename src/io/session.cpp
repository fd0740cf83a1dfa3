#include "stereodist/io/session.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string_view>
#include <utility>

#include "stereodist/base/files.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

nlohmann::json CameraToJson(const CameraInfo& c) {
  nlohmann::json j = {{"name", c.name},   {"device", c.device},
                      {"bus", c.bus},     {"pixel_format", c.pixel_format},
                      {"width", c.width}, {"height", c.height}};
  // 0 means "not known" (an image sequence, a test fixture); the key is then left out, since a
  // manifest's fps must be positive when present.
  if (c.fps > 0) j["fps"] = c.fps;
  return j;
}

const char* JsonTypeName(const nlohmann::json& j) {
  if (j.is_string()) return "a string";
  if (j.is_boolean()) return "a boolean";
  if (j.is_number()) return "a number";
  if (j.is_object()) return "an object";
  if (j.is_array()) return "an array";
  if (j.is_null()) return "null";
  return "another type";
}

Error KeyError(const std::string& file, const std::string& key, const std::string& what) {
  return MakeError(ErrorCode::kCorrupt, file + ": key '" + key + "' " + what);
}

// Optional string key: absent leaves *out unchanged.
Status GetString(const nlohmann::json& j, const char* key, const std::string& file,
                 const std::string& prefix, std::string* out) {
  if (!j.contains(key)) return OkStatus();
  const nlohmann::json& v = j[key];
  if (!v.is_string())
    return KeyError(file, prefix + key, std::string("must be a string, found ") + JsonTypeName(v));
  *out = v.get<std::string>();
  return OkStatus();
}

// Required integer key in [lo, hi].
Status GetInt(const nlohmann::json& j, const char* key, const std::string& file,
              const std::string& prefix, int lo, int hi, int* out) {
  if (!j.contains(key)) return KeyError(file, prefix + key, "is missing");
  const nlohmann::json& v = j[key];
  if (!v.is_number_integer()) {
    return KeyError(file, prefix + key,
                    std::string("must be an integer, found ") + JsonTypeName(v));
  }
  const int64_t n =
      v.is_number_unsigned() && v.get<uint64_t>() > INT64_MAX ? INT64_MAX : v.get<int64_t>();
  if (n < lo || n > hi) {
    return KeyError(file, prefix + key,
                    "is " + std::to_string(n) + ", must be in " + std::to_string(lo) + ".." +
                        std::to_string(hi));
  }
  *out = static_cast<int>(n);
  return OkStatus();
}

// The fourccs a session's frames can be stored as: MJPG as delivered (.jpg); the rest as PNG.
bool KnownPixelFormat(const std::string& f) {
  return f.empty() || f == "MJPG" || f == "GREY" || f == "YUYV" || f == "BGR3" || f == "RGB3";
}

Result<CameraInfo> CameraFromJson(const nlohmann::json& j, const std::string& file,
                                  const std::string& key) {
  if (!j.is_object()) {
    return KeyError(file, key, std::string("must be an object, found ") + JsonTypeName(j));
  }
  const std::string prefix = key + ".";
  CameraInfo c;
  for (auto [k, out] : {std::pair<const char*, std::string*>{"name", &c.name},
                        {"device", &c.device},
                        {"bus", &c.bus},
                        {"pixel_format", &c.pixel_format}}) {
    if (Status s = GetString(j, k, file, prefix, out); !s) return s.error();
  }
  if (!KnownPixelFormat(c.pixel_format)) {
    return KeyError(file, prefix + "pixel_format",
                    "is '" + c.pixel_format + "', expected MJPG, GREY, YUYV, BGR3 or RGB3");
  }
  if (Status s = GetInt(j, "width", file, prefix, 1, kMaxSessionImageSidePx, &c.width); !s)
    return s.error();
  if (Status s = GetInt(j, "height", file, prefix, 1, kMaxSessionImageSidePx, &c.height); !s)
    return s.error();
  if (j.contains("fps")) {
    const nlohmann::json& v = j["fps"];
    if (!v.is_number()) {
      return KeyError(file, prefix + "fps",
                      std::string("must be a number, found ") + JsonTypeName(v));
    }
    c.fps = v.get<double>();
    if (!(c.fps > 0.0 && c.fps <= 1000.0)) {
      return KeyError(file, prefix + "fps", "must be a frame rate in (0, 1000]");
    }
  }
  return c;
}

// Writes all of `s` to fd in one write(2) call when possible (an index line is far below
// PIPE_BUF, and a regular-file write of that size is not split by the kernel).
Status WriteAll(int fd, const std::string& s, const std::string& what) {
  size_t off = 0;
  while (off < s.size()) {
    ssize_t n = ::write(fd, s.data() + off, s.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return MakeError(ErrorCode::kIo, what + ": write failed: " + std::strerror(errno));
    off += static_cast<size_t>(n);
  }
  return OkStatus();
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  out.push_back(cur);
  return out;
}

template <typename T>
bool ParseNumber(const std::string& s, T* out) {
  if (s.empty()) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && p == s.data() + s.size();
}

bool ParseDouble(const std::string& s, double* out) {
  if (s.empty()) return false;
  char* end = nullptr;
  *out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

bool ValidFileName(const std::string& f) {
  return !f.empty() && f.find('/') == std::string::npos && f != "." && f != "..";
}

}  // namespace

nlohmann::json ToJson(const Manifest& m) {
  return {
      {"format_version", m.format_version},
      {"kind", m.kind},
      {"cameras", {{"left", CameraToJson(m.cameras[0])}, {"right", CameraToJson(m.cameras[1])}}},
      {"calibration", m.calibration},
      {"created_utc", m.created_utc},
      {"timestamp_source", m.timestamp_source},
      {"extra", m.extra}};
}

Result<Manifest> ManifestFromJson(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) {
    return MakeError(ErrorCode::kCorrupt,
                     where + ": must be a JSON object, found " + JsonTypeName(j));
  }
  Manifest m;
  if (!j.contains("format_version") || !j["format_version"].is_number_integer()) {
    return MakeError(ErrorCode::kCorrupt,
                     where + ": key 'format_version' missing or not an integer");
  }
  const nlohmann::json& fv = j["format_version"];
  const int64_t version =
      fv.is_number_unsigned() && fv.get<uint64_t>() > INT64_MAX ? -1 : fv.get<int64_t>();
  if (version != kSessionFormatVersion) {
    return MakeError(ErrorCode::kUnsupported, where + ": format_version " +
                                                  j["format_version"].dump() +
                                                  " is not supported (this build reads version 1)");
  }
  m.format_version = kSessionFormatVersion;
  if (!j.contains("cameras") || !j["cameras"].is_object()) {
    return MakeError(ErrorCode::kCorrupt, where + ": key 'cameras' missing or not an object");
  }
  for (int i = 0; i < 2; ++i) {
    const char* side = i == 0 ? "left" : "right";
    if (!j["cameras"].contains(side)) {
      return MakeError(ErrorCode::kCorrupt, where + ": key 'cameras." + side + "' missing");
    }
    auto c = CameraFromJson(j["cameras"][side], where, std::string("cameras.") + side);
    if (!c) return c.error();
    m.cameras[i] = *c;
  }
  for (auto [k, out] : {std::pair<const char*, std::string*>{"kind", &m.kind},
                        {"calibration", &m.calibration},
                        {"created_utc", &m.created_utc},
                        {"timestamp_source", &m.timestamp_source}}) {
    if (Status s = GetString(j, k, where, "", out); !s) return s.error();
  }
  if (m.kind != "sequence" && m.kind != "calibration") {
    return KeyError(where, "kind", "is '" + m.kind + "', expected sequence or calibration");
  }
  if (!m.timestamp_source.empty() && m.timestamp_source != "start-of-exposure" &&
      m.timestamp_source != "end-of-frame" && m.timestamp_source != "synthetic") {
    return KeyError(
        where, "timestamp_source",
        "is '" + m.timestamp_source + "', expected start-of-exposure, end-of-frame or synthetic");
  }
  if (j.contains("extra")) m.extra = j["extra"];
  return m;
}

std::string IndexHeader() {
  return "pair_id,left_sequence,left_timestamp_ns,left_file,right_sequence,right_timestamp_ns,"
         "right_file\n";
}

std::string FormatIndexLine(const IndexEntry& e) {
  std::ostringstream ss;
  ss << e.pair_id;
  for (const IndexCamera& c : e.cams)
    ss << ',' << c.sequence << ',' << c.timestamp_ns << ',' << c.file;
  ss << '\n';
  return ss.str();
}

Result<IndexEntry> ParseIndexLine(const std::string& line, const std::string& where) {
  std::vector<std::string> f = SplitCsv(line);
  if (f.size() != 7) {
    return MakeError(ErrorCode::kCorrupt, where + ": expected 7 comma-separated fields, found " +
                                              std::to_string(f.size()));
  }
  IndexEntry e;
  if (!ParseNumber(f[0], &e.pair_id)) {
    return MakeError(ErrorCode::kCorrupt, where + ": pair_id '" + f[0] + "' is not a number");
  }
  for (int i = 0; i < 2; ++i) {
    const char* side = i == 0 ? "left" : "right";
    IndexCamera& c = e.cams[i];
    if (!ParseNumber(f[1 + 3 * i], &c.sequence)) {
      return MakeError(ErrorCode::kCorrupt,
                       where + ": " + side + "_sequence '" + f[1 + 3 * i] + "' is not a number");
    }
    if (!ParseNumber(f[2 + 3 * i], &c.timestamp_ns)) {
      return MakeError(ErrorCode::kCorrupt, where + ": " + side + "_timestamp_ns '" + f[2 + 3 * i] +
                                                "' is not a number");
    }
    c.file = f[3 + 3 * i];
    if (!ValidFileName(c.file)) {
      return MakeError(ErrorCode::kCorrupt,
                       where + ": " + side + "_file '" + c.file + "' is not a plain file name");
    }
  }
  return e;
}

namespace {

bool AllDigits(std::string_view s) {
  if (s.empty()) return false;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
  }
  return true;
}

// left_NNNNNN.jpg and the like, as SessionWriter::Append names them.
bool IsFrameFileName(std::string_view n) {
  for (std::string_view side : {"left_", "right_"}) {
    if (n.substr(0, side.size()) != side) continue;
    std::string_view rest = n.substr(side.size());
    const size_t dot = rest.find('.');
    if (dot == std::string_view::npos || dot < 6) return false;
    std::string_view ext = rest.substr(dot + 1);
    return AllDigits(rest.substr(0, dot)) && (ext == "jpg" || ext == "png");
  }
  return false;
}

bool IsSessionMemberName(std::string_view n) {
  for (const char* f : {kManifestFile, kIndexFile, kGroundTruthFile, kSessionCalibrationFile,
                        kSessionDepthTruthFile}) {
    if (n == f) return true;
  }
  return IsFrameFileName(n);
}

}  // namespace

bool IsSessionFileName(const std::string& name) {
  std::string_view n = name;
  // WriteFileAtomic's temporary ".NAME.tmpXXXXXX", left behind by a writer killed mid-write.
  if (n.size() > 11 && n[0] == '.' && n.substr(n.size() - 10, 4) == ".tmp") {
    return IsSessionMemberName(n.substr(1, n.size() - 11));
  }
  return IsSessionMemberName(n);
}

Status CheckSessionDestination(const fs::path& dir, bool force) {
  std::error_code ec;
  const fs::file_status st = fs::status(dir, ec);
  if (!fs::exists(st)) return OkStatus();
  if (!fs::is_directory(st)) {
    return MakeError(ErrorCode::kInvalidArgument, dir.string() + ": exists and is not a directory");
  }
  fs::directory_iterator it(dir, ec);
  if (ec) {
    return MakeError(ErrorCode::kIo, dir.string() + ": cannot list the folder: " + ec.message());
  }
  if (it == fs::directory_iterator()) return OkStatus();
  if (!force) {
    return MakeError(ErrorCode::kInvalidArgument,
                     dir.string() + ": exists and is not empty; pass --force to replace it");
  }
  // Only ever replace something that is a session, and only the files it consists of.
  const fs::path manifest = dir / kManifestFile;
  auto text = ReadFile(manifest);
  if (!text) {
    return MakeError(ErrorCode::kInvalidArgument,
                     dir.string() +
                         ": is not a stereodist session (no readable manifest.json); refusing "
                         "to replace it even with --force");
  }
  nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     manifest.string() +
                         ": not valid JSON, so the folder is not a stereodist session; refusing "
                         "to replace it even with --force");
  }
  if (auto m = ManifestFromJson(j, manifest.string()); !m) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        m.error().message + "; not a format v1 session, refusing to replace it even with --force");
  }
  for (; it != fs::directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const fs::file_status s = it->symlink_status(ec);
    if (!IsSessionFileName(name) || fs::is_directory(s)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       it->path().string() +
                           ": is not part of a stereodist session; move it away before "
                           "replacing the session with --force");
    }
  }
  if (ec) {
    return MakeError(ErrorCode::kIo, dir.string() + ": cannot list the folder: " + ec.message());
  }
  return OkStatus();
}

Result<std::unique_ptr<SessionWriter>> SessionWriter::Create(const fs::path& dir,
                                                             const Manifest& manifest, bool force) {
  if (Status s = CheckSessionDestination(dir, force); !s) return s.error();
  std::error_code ec;
  if (fs::is_directory(dir, ec)) {
    // Checked above: everything here is a session file. The manifest goes last, so a removal
    // cut short still leaves a folder recognisable as a session.
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (e.path().filename() != kManifestFile) files.push_back(e.path());
    }
    files.push_back(dir / kManifestFile);
    for (const fs::path& f : files) {
      if (!fs::remove(f, ec) && ec) {
        return MakeError(ErrorCode::kIo, f.string() + ": cannot remove: " + ec.message());
      }
    }
  }
  fs::create_directories(dir, ec);
  if (ec) return MakeError(ErrorCode::kIo, dir.string() + ": cannot create: " + ec.message());
  std::unique_ptr<SessionWriter> w(new SessionWriter());
  w->dir_ = dir;
  Manifest m = manifest;
  if (m.created_utc.empty()) m.created_utc = UtcNowIso8601();
  if (Status s = w->UpdateManifest(m); !s) return s.error();
  fs::path index = dir / kIndexFile;
  w->index_fd_.Reset(
      ::open(index.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_APPEND | O_CLOEXEC, 0644));
  if (!w->index_fd_.valid()) {
    return MakeError(ErrorCode::kIo, index.string() + ": cannot create: " + std::strerror(errno));
  }
  if (Status s = WriteAll(w->index_fd_.get(), IndexHeader(), index.string()); !s) return s.error();
  return w;
}

SessionWriter::~SessionWriter() = default;  // the UniqueFds close the files

Status SessionWriter::UpdateManifest(const Manifest& manifest) {
  return WriteFileAtomic(dir_ / kManifestFile, ToJson(manifest).dump(2) + "\n", true);
}

Status SessionWriter::Append(uint64_t pair_id, const IndexCamera& left_meta,
                             const std::vector<uint8_t>& left, const std::string& left_ext,
                             const IndexCamera& right_meta, const std::vector<uint8_t>& right,
                             const std::string& right_ext) {
  IndexEntry e;
  e.pair_id = pair_id;
  e.cams = {left_meta, right_meta};
  const std::vector<uint8_t>* data[2] = {&left, &right};
  const std::string* ext[2] = {&left_ext, &right_ext};
  for (int i = 0; i < 2; ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "%s_%06llu.%s", i == 0 ? "left" : "right",
                  static_cast<unsigned long long>(pair_id), ext[i]->c_str());
    e.cams[i].file = name;
    std::string_view bytes(reinterpret_cast<const char*>(data[i]->data()), data[i]->size());
    if (Status s = WriteFileAtomic(dir_ / name, bytes, false); !s) return s;
    bytes_written_ += bytes.size();
  }
  if (Status s = WriteAll(index_fd_.get(), FormatIndexLine(e), (dir_ / kIndexFile).string()); !s)
    return s;
  ++frames_written_;
  return OkStatus();
}

Status SessionWriter::AppendGroundTruth(const GroundTruthFace& gt) {
  fs::path path = dir_ / kGroundTruthFile;
  if (!gt_fd_.valid()) {
    gt_fd_.Reset(::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_APPEND | O_CLOEXEC, 0644));
    if (!gt_fd_.valid()) {
      return MakeError(ErrorCode::kIo, path.string() + ": cannot create: " + std::strerror(errno));
    }
    if (Status s =
            WriteAll(gt_fd_.get(), "pair_id,face,depth_m,x_m,y_m,z_m,box_x,box_y,box_w,box_h\n",
                     path.string());
        !s) {
      return s;
    }
  }
  char line[512];
  std::snprintf(line, sizeof(line), "%llu,%d,%.9g,%.9g,%.9g,%.9g,%.3f,%.3f,%.3f,%.3f\n",
                static_cast<unsigned long long>(gt.pair_id), gt.face, gt.depth_m, gt.xyz_m[0],
                gt.xyz_m[1], gt.xyz_m[2], gt.box_px[0], gt.box_px[1], gt.box_px[2], gt.box_px[3]);
  return WriteAll(gt_fd_.get(), line, path.string());
}

namespace {

// Splits text into lines; `complete` tells whether the last one ended with '\n'.
std::vector<std::string> SplitLines(const std::string& text, bool* last_complete) {
  std::vector<std::string> lines;
  size_t start = 0;
  while (start < text.size()) {
    size_t nl = text.find('\n', start);
    if (nl == std::string::npos) {
      lines.push_back(text.substr(start));
      *last_complete = false;
      return lines;
    }
    std::string l = text.substr(start, nl - start);
    if (!l.empty() && l.back() == '\r') l.pop_back();
    lines.push_back(l);
    start = nl + 1;
  }
  *last_complete = true;
  return lines;
}

Status ReadGroundTruth(const fs::path& path, Session* session) {
  auto text = ReadFile(path);
  if (!text) return text.error();
  bool complete = true;
  std::vector<std::string> lines = SplitLines(*text, &complete);
  for (size_t i = 1; i < lines.size(); ++i) {
    std::string where = path.string() + ":" + std::to_string(i + 1);
    bool last = i + 1 == lines.size();
    std::vector<std::string> f = SplitCsv(lines[i]);
    GroundTruthFace g;
    bool ok = f.size() == 10 && ParseNumber(f[0], &g.pair_id) && ParseNumber(f[1], &g.face) &&
              ParseDouble(f[2], &g.depth_m) && ParseDouble(f[3], &g.xyz_m[0]) &&
              ParseDouble(f[4], &g.xyz_m[1]) && ParseDouble(f[5], &g.xyz_m[2]);
    for (int k = 0; ok && k < 4; ++k) ok = ParseDouble(f[6 + k], &g.box_px[k]);
    if (!ok || (last && !complete)) {
      if (last) {
        session->warnings.push_back(where + ": torn last line ignored");
        break;
      }
      return MakeError(ErrorCode::kCorrupt, where + ": malformed ground-truth line");
    }
    session->ground_truth[g.pair_id].push_back(g);
  }
  return OkStatus();
}

uint32_t Be16(const uint8_t* p) { return (uint32_t{p[0]} << 8) | p[1]; }
uint32_t Be32(const uint8_t* p) { return (Be16(p) << 16) | Be16(p + 2); }

// The size written in a PNG or JPEG header, without decoding. *is_jpeg tells which.
bool ImageHeaderSize(const std::vector<uint8_t>& b, int* w, int* h, bool* is_jpeg) {
  static const uint8_t kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() >= 24 && std::memcmp(b.data(), kPng, 8) == 0 &&
      std::memcmp(b.data() + 12, "IHDR", 4) == 0) {
    *is_jpeg = false;
    const uint32_t pw = Be32(&b[16]), ph = Be32(&b[20]);
    if (pw > INT32_MAX || ph > INT32_MAX) return false;
    *w = static_cast<int>(pw);
    *h = static_cast<int>(ph);
    return true;
  }
  if (b.size() < 4 || b[0] != 0xFF || b[1] != 0xD8) return false;
  *is_jpeg = true;
  size_t i = 2;
  while (i + 4 <= b.size()) {
    if (b[i] != 0xFF) return false;
    const uint8_t m = b[i + 1];
    if (m == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {  // markers without a length
      i += 2;
      continue;
    }
    const size_t len = Be16(&b[i + 2]);
    const bool sof = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
    if (sof) {
      if (i + 9 > b.size()) return false;
      *h = static_cast<int>(Be16(&b[i + 5]));
      *w = static_cast<int>(Be16(&b[i + 7]));
      return true;
    }
    if (m == 0xDA || len < 2) return false;  // scan data before a frame header
    i += 2 + len;
  }
  return false;
}

// Each camera's declared size and pixel format against its first frame's header. A frame
// whose header cannot be read is left to the decoder (a decode failure, counted there).
Status CheckFramesAgainstManifest(const Session& s, const std::string& manifest_file) {
  if (s.entries.empty()) return OkStatus();
  for (int i = 0; i < 2; ++i) {
    const CameraInfo& c = s.manifest.cameras[i];
    const std::string key = std::string("cameras.") + (i == 0 ? "left" : "right");
    const fs::path frame = s.dir / s.entries.front().cams[i].file;
    auto bytes = ReadFileBytes(frame);
    int w = 0, h = 0;
    bool jpeg = false;
    if (!bytes || !ImageHeaderSize(*bytes, &w, &h, &jpeg)) continue;
    if (w != c.width || h != c.height) {
      return MakeError(ErrorCode::kCorrupt,
                       manifest_file + ": key '" + key + ".width'/'" + key + ".height' say " +
                           std::to_string(c.width) + "x" + std::to_string(c.height) + " but " +
                           frame.string() + " is " + std::to_string(w) + "x" + std::to_string(h));
    }
    if (!c.pixel_format.empty() && jpeg != (c.pixel_format == "MJPG")) {
      return MakeError(ErrorCode::kCorrupt,
                       manifest_file + ": key '" + key + ".pixel_format' is '" + c.pixel_format +
                           "' but " + frame.string() + " is " + (jpeg ? "a JPEG (MJPG)" : "a PNG"));
    }
  }
  return OkStatus();
}

// Timestamps go forward per camera; a step back, or (in a sequence: a calibration session
// keeps only some views) a jump of more than kTimestampJumpWarnNs, is a warning with the line.
class TimestampChecker {
 public:
  TimestampChecker(std::string file, bool check_jumps)
      : file_(std::move(file)), check_jumps_(check_jumps) {}
  void Feed(const IndexEntry& e, size_t line, std::vector<std::string>* warnings) {
    for (int i = 0; i < 2; ++i) {
      const int64_t t = e.cams[i].timestamp_ns;
      if (seen_) {
        const int64_t prev = prev_[i];
        std::string what;
        if (t < prev) {
          what = "goes back " + Ms(prev - t) + " from the line before";
        } else if (check_jumps_ && t - prev > kTimestampJumpWarnNs) {
          what = "jumps " + Ms(t - prev) + " ahead of the line before";
        }
        if (!what.empty() && ++count_ <= kMaxListed) {
          warnings->push_back(file_ + ":" + std::to_string(line) + ": " +
                              (i == 0 ? "left" : "right") + "_timestamp_ns " + what);
        }
      }
      prev_[i] = t;
    }
    seen_ = true;
  }
  void Finish(std::vector<std::string>* warnings) const {
    if (count_ > kMaxListed) {
      warnings->push_back(file_ + ": " + std::to_string(count_ - kMaxListed) +
                          " more timestamp step(s) back or jump(s) not listed");
    }
  }

 private:
  static constexpr int kMaxListed = 5;
  static std::string Ms(int64_t ns) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.3f ms", static_cast<double>(ns) / 1e6);
    return buf;
  }
  std::string file_;
  bool check_jumps_;
  bool seen_ = false;
  int64_t prev_[2] = {0, 0};
  int count_ = 0;
};

}  // namespace

Result<Session> ReadSession(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec))
    return MakeError(ErrorCode::kNotFound, dir.string() + ": no such session directory");
  if (!fs::is_directory(dir, ec)) {
    return MakeError(ErrorCode::kInvalidArgument, dir.string() + ": is not a directory");
  }
  Session session;
  session.dir = dir;
  fs::path mpath = dir / kManifestFile;
  auto mtext = ReadFile(mpath);
  if (!mtext) {
    return MakeError(mtext.error().code, mpath.string() + ": missing or unreadable (is " +
                                             dir.string() + " a stereodist session?)");
  }
  nlohmann::json mj = nlohmann::json::parse(*mtext, nullptr, false);
  if (mj.is_discarded()) return MakeError(ErrorCode::kCorrupt, mpath.string() + ": not valid JSON");
  auto manifest = ManifestFromJson(mj, mpath.string());
  if (!manifest) return manifest.error();
  session.manifest = *manifest;

  fs::path ipath = dir / kIndexFile;
  auto itext = ReadFile(ipath);
  if (!itext) return itext.error();
  bool complete = true;
  std::vector<std::string> lines = SplitLines(*itext, &complete);
  if (lines.empty() || lines[0] + "\n" != IndexHeader()) {
    if (lines.empty() || !complete) {
      // A recorder killed before its header reached the disk left no frames.
      session.warnings.push_back(ipath.string() + ": empty or torn header; no frames");
      return session;
    }
    return MakeError(ErrorCode::kCorrupt,
                     ipath.string() + ":1: unexpected header '" + lines[0] + "'");
  }
  TimestampChecker timestamps(ipath.string(), session.manifest.kind == "sequence");
  for (size_t i = 1; i < lines.size(); ++i) {
    std::string where = ipath.string() + ":" + std::to_string(i + 1);
    bool last = i + 1 == lines.size();
    if (last && lines[i].empty()) break;
    auto e = ParseIndexLine(lines[i], where);
    // Only the last line can be torn by a cut-off recorder; a missing file elsewhere is the
    // replay's to skip and count. So only its files are looked for (not 2 stats per pair: a
    // 1800-pair session's start-up made 3600).
    if (last && (!complete || !e || !fs::exists(dir / e->cams[0].file, ec) ||
                 !fs::exists(dir / e->cams[1].file, ec))) {
      session.warnings.push_back(where + ": torn last line ignored (recording was cut off)");
      break;
    }
    if (!e) return e.error();
    if (!session.entries.empty() && e->pair_id <= session.entries.back().pair_id) {
      return MakeError(ErrorCode::kCorrupt,
                       where + ": pair_id " + std::to_string(e->pair_id) + " does not increase");
    }
    timestamps.Feed(*e, i + 1, &session.warnings);
    session.entries.push_back(*e);
  }
  timestamps.Finish(&session.warnings);
  if (Status s = CheckFramesAgainstManifest(session, mpath.string()); !s) return s.error();
  fs::path gpath = dir / kGroundTruthFile;
  if (fs::exists(gpath, ec)) {
    if (Status s = ReadGroundTruth(gpath, &session); !s) return s.error();
  }
  return session;
}

Result<fs::path> ResolveCalibration(const std::string& explicit_path,
                                    const std::string& config_path, const Session* session) {
  if (!explicit_path.empty()) return fs::path(explicit_path);
  if (!config_path.empty()) return fs::path(config_path);
  if (session == nullptr) {
    return MakeError(ErrorCode::kInvalidArgument, "no calibration: pass --calib FILE");
  }
  const fs::path own = session->dir / kSessionCalibrationFile;
  std::error_code ec;
  if (fs::exists(own, ec)) return own;
  if (!session->manifest.calibration.empty()) {
    const fs::path named(session->manifest.calibration);
    return named.is_relative() ? session->dir / named : named;
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   own.string() + ": the session has no calibration; pass --calib FILE");
}

}  // namespace stereodist
