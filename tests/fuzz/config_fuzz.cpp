// Fuzzes the config loader (ParseConfig, the in-memory form of LoadConfig). What parses is
// valid: the contract is one validation at start-up.
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "stereodist/app/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string yaml(reinterpret_cast<const char*>(data), size);
  auto config = stereodist::ParseConfig(yaml, "fuzz.yaml", "/nonexistent-base");
  if (!config) {
    STEREODIST_FUZZ_CHECK(!config.error().message.empty(), "an error has a message");
    STEREODIST_FUZZ_CHECK(config.error().message.find('\n') == std::string::npos,
                          "an error is one line");
    return 0;
  }
  auto valid = stereodist::ValidateConfig(*config);
  STEREODIST_FUZZ_CHECK(valid.has_value(),
                        valid ? "" : ("parsed config is valid: " + valid.error().message).c_str());
  STEREODIST_FUZZ_CHECK(stereodist::ConfigValues(*config).size() == stereodist::ConfigKeys().size(),
                        "every key has a value");
  return 0;
}
