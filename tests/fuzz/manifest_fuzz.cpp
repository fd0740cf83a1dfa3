// Fuzzes the manifest reader: ManifestFromJson on the parsed text, and ReadSession with the
// input as manifest.json (and an index holding only its header).
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "fuzz_util.h"
#include "stereodist/io/session.h"

namespace {

namespace fs = std::filesystem;

const fs::path& SessionDir() {
  static const fs::path dir = [] {
    fs::path d = stereodist::fuzz::ScratchDir() / "session";
    fs::create_directories(d);
    stereodist::fuzz::WriteBytes(d / stereodist::kIndexFile, stereodist::IndexHeader());
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_discarded()) {
    auto m = stereodist::ManifestFromJson(j, "fuzz.json");
    if (m) {
      // What was accepted is written back in a form that reads back the same.
      nlohmann::json written = stereodist::ToJson(*m);
      auto again = stereodist::ManifestFromJson(written, "roundtrip.json");
      STEREODIST_FUZZ_CHECK(again.has_value(), written.dump().c_str());
      STEREODIST_FUZZ_CHECK(stereodist::ToJson(*again) == written, written.dump().c_str());
    } else {
      STEREODIST_FUZZ_CHECK(!m.error().message.empty(), "an error has a message");
    }
  }
  const fs::path& dir = SessionDir();
  stereodist::fuzz::WriteBytes(dir / stereodist::kManifestFile, data, size);
  auto session = stereodist::ReadSession(dir);
  if (!session) {
    STEREODIST_FUZZ_CHECK(!session.error().message.empty(), "an error has a message");
  }
  return 0;
}
