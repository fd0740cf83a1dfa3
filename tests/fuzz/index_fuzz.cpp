// Fuzzes the index.csv reader (ReadSession; ParseIndexLine per line) with a valid manifest.
// Input: index.csv, then optionally a NUL byte and ground_truth.csv.
#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz_util.h"
#include "stereodist/io/session.h"

namespace {

namespace fs = std::filesystem;
using stereodist::fuzz::ScratchDir;
using stereodist::fuzz::WriteBytes;

const fs::path& SessionDir() {
  static const fs::path dir = [] {
    fs::path d = ScratchDir() / "session";
    fs::create_directories(d);
    stereodist::Manifest m;
    for (auto& c : m.cameras) {
      c.name = "fuzz";
      c.device = "fuzz";
      c.pixel_format = "MJPG";
      c.width = 640;
      c.height = 480;
      c.fps = 30.0;
    }
    m.created_utc = "2000-01-01T00:00:00Z";
    m.timestamp_source = "synthetic";
    WriteBytes(d / stereodist::kManifestFile, stereodist::ToJson(m).dump(2));
    // The files the seeds' lines name, so a last line is not dropped as torn.
    for (const char* f :
         {"left_000000.jpg", "right_000000.jpg", "left_000001.jpg", "right_000001.jpg"}) {
      WriteBytes(d / f, std::string("\xff\xd8\xff\xd9", 4));
    }
    return d;
  }();
  return dir;
}

bool SameEntry(const stereodist::IndexEntry& a, const stereodist::IndexEntry& b) {
  if (a.pair_id != b.pair_id) return false;
  for (int i = 0; i < 2; ++i) {
    if (a.cams[i].sequence != b.cams[i].sequence ||
        a.cams[i].timestamp_ns != b.cams[i].timestamp_ns || a.cams[i].file != b.cams[i].file) {
      return false;
    }
  }
  return true;
}

// A parsed entry prints back to a line that parses to the same entry.
void CheckRoundTrip(const stereodist::IndexEntry& e) {
  std::string line = stereodist::FormatIndexLine(e);
  STEREODIST_FUZZ_CHECK(!line.empty() && line.back() == '\n', "FormatIndexLine ends with \\n");
  line.pop_back();
  auto again = stereodist::ParseIndexLine(line, "roundtrip");
  STEREODIST_FUZZ_CHECK(again.has_value(), line.c_str());
  STEREODIST_FUZZ_CHECK(SameEntry(e, *again), line.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path& dir = SessionDir();
  const uint8_t* nul = static_cast<const uint8_t*>(std::memchr(data, 0, size));
  const size_t index_size = nul ? static_cast<size_t>(nul - data) : size;
  WriteBytes(dir / stereodist::kIndexFile, data, index_size);
  std::error_code ec;
  if (nul) {
    WriteBytes(dir / stereodist::kGroundTruthFile, nul + 1, size - index_size - 1);
  } else {
    fs::remove(dir / stereodist::kGroundTruthFile, ec);
  }

  auto session = stereodist::ReadSession(dir);
  if (session) {
    for (size_t i = 0; i < session->entries.size(); ++i) {
      CheckRoundTrip(session->entries[i]);
      if (i > 0) {
        STEREODIST_FUZZ_CHECK(session->entries[i].pair_id > session->entries[i - 1].pair_id,
                              "pair ids increase");
      }
    }
  } else {
    STEREODIST_FUZZ_CHECK(!session.error().message.empty(), "an error has a message");
  }

  // Each line on its own, in memory.
  std::string text(reinterpret_cast<const char*>(data), index_size);
  size_t start = 0;
  while (start <= text.size()) {
    size_t nl = text.find('\n', start);
    std::string line = text.substr(start, nl == std::string::npos ? std::string::npos : nl - start);
    if (auto e = stereodist::ParseIndexLine(line, "fuzz:1")) CheckRoundTrip(*e);
    if (nl == std::string::npos) break;
    start = nl + 1;
  }
  return 0;
}
