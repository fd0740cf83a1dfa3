#include "stereodist/io/session.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "stereodist/base/files.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

nlohmann::json CameraToJson(const CameraInfo& c) {
  return {
      {"name", c.name},   {"device", c.device}, {"bus", c.bus}, {"pixel_format", c.pixel_format},
      {"width", c.width}, {"height", c.height}, {"fps", c.fps}};
}

Result<CameraInfo> CameraFromJson(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) return MakeError(ErrorCode::kCorrupt, where + ": not an object");
  CameraInfo c;
  try {
    c.name = j.value("name", "");
    c.device = j.value("device", "");
    c.bus = j.value("bus", "");
    c.pixel_format = j.value("pixel_format", "");
    c.width = j.at("width").get<int>();
    c.height = j.at("height").get<int>();
    c.fps = j.value("fps", 0.0);
  } catch (const nlohmann::json::exception& e) {
    return MakeError(ErrorCode::kCorrupt, where + ": " + e.what());
  }
  if (c.width <= 0 || c.height <= 0) {
    return MakeError(ErrorCode::kCorrupt, where + ": width and height must be positive");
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
  if (!j.is_object()) return MakeError(ErrorCode::kCorrupt, where + ": not a JSON object");
  Manifest m;
  if (!j.contains("format_version") || !j["format_version"].is_number_integer()) {
    return MakeError(ErrorCode::kCorrupt,
                     where + ": key 'format_version' missing or not an integer");
  }
  m.format_version = j["format_version"].get<int>();
  if (m.format_version != kSessionFormatVersion) {
    return MakeError(ErrorCode::kUnsupported, where + ": format_version " +
                                                  std::to_string(m.format_version) +
                                                  " is not supported (this build reads version 1)");
  }
  if (!j.contains("cameras") || !j["cameras"].is_object()) {
    return MakeError(ErrorCode::kCorrupt, where + ": key 'cameras' missing or not an object");
  }
  for (int i = 0; i < 2; ++i) {
    const char* side = i == 0 ? "left" : "right";
    if (!j["cameras"].contains(side)) {
      return MakeError(ErrorCode::kCorrupt, where + ": key 'cameras." + side + "' missing");
    }
    auto c = CameraFromJson(j["cameras"][side], where + ": cameras." + side);
    if (!c) return c.error();
    m.cameras[i] = *c;
  }
  try {
    m.kind = j.value("kind", "sequence");
    m.calibration = j.value("calibration", "");
    m.created_utc = j.value("created_utc", "");
    m.timestamp_source = j.value("timestamp_source", "");
    if (j.contains("extra")) m.extra = j["extra"];
  } catch (const nlohmann::json::exception& e) {
    return MakeError(ErrorCode::kCorrupt, where + ": " + e.what());
  }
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

Result<std::unique_ptr<SessionWriter>> SessionWriter::Create(const fs::path& dir,
                                                             const Manifest& manifest, bool force) {
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       dir.string() + ": exists and is not a directory");
    }
    bool empty = fs::is_empty(dir, ec);
    if (!empty && !force) {
      return MakeError(ErrorCode::kInvalidArgument,
                       dir.string() + ": exists and is not empty; pass --force to replace it");
    }
    if (!empty) {
      // Only ever remove something that is a session, never an arbitrary folder.
      if (!fs::exists(dir / kManifestFile, ec)) {
        return MakeError(ErrorCode::kInvalidArgument,
                         dir.string() +
                             ": is not a stereodist session (no manifest.json); "
                             "refusing to replace it even with --force");
      }
      fs::remove_all(dir, ec);
      if (ec) return MakeError(ErrorCode::kIo, dir.string() + ": cannot remove: " + ec.message());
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
    if (Status s = WriteAll(gt_fd_.get(), "pair_id,face,depth_m,x_m,y_m,z_m,box_x,box_y,box_w,box_h\n",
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
  for (size_t i = 1; i < lines.size(); ++i) {
    std::string where = ipath.string() + ":" + std::to_string(i + 1);
    bool last = i + 1 == lines.size();
    if (last && lines[i].empty()) break;
    auto e = ParseIndexLine(lines[i], where);
    bool files_ok =
        e && fs::exists(dir / e->cams[0].file, ec) && fs::exists(dir / e->cams[1].file, ec);
    if (last && (!complete || !e || !files_ok)) {
      session.warnings.push_back(where + ": torn last line ignored (recording was cut off)");
      break;
    }
    if (!e) return e.error();
    if (!session.entries.empty() && e->pair_id <= session.entries.back().pair_id) {
      return MakeError(ErrorCode::kCorrupt,
                       where + ": pair_id " + std::to_string(e->pair_id) + " does not increase");
    }
    session.entries.push_back(*e);
  }
  fs::path gpath = dir / kGroundTruthFile;
  if (fs::exists(gpath, ec)) {
    if (Status s = ReadGroundTruth(gpath, &session); !s) return s.error();
  }
  return session;
}

}  // namespace stereodist
