// Fuzzes the PLY reader (DecodePly). A cloud that decodes encodes to binary PLY and decodes
// back to the same points.
#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz_util.h"
#include "stereodist/depthmap/outputs.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  auto cloud = stereodist::DecodePly(bytes, "fuzz.ply");
  if (!cloud) {
    STEREODIST_FUZZ_CHECK(!cloud.error().message.empty(), "an error has a message");
    return 0;
  }
  STEREODIST_FUZZ_CHECK(cloud->rgb.empty() || cloud->rgb.size() == cloud->xyz_m.size(),
                        "one colour per point or none");
  if (cloud->rgb.size() != cloud->xyz_m.size()) return 0;  // EncodePly needs the colours
  auto again = stereodist::DecodePly(stereodist::EncodePly(*cloud), "roundtrip.ply");
  STEREODIST_FUZZ_CHECK(again.has_value(), "an encoded cloud decodes");
  STEREODIST_FUZZ_CHECK(again->xyz_m.size() == cloud->xyz_m.size(), "same point count");
  STEREODIST_FUZZ_CHECK(
      cloud->xyz_m.empty() || std::memcmp(again->xyz_m.data(), cloud->xyz_m.data(),
                                          cloud->xyz_m.size() * sizeof(cv::Point3f)) == 0,
      "same points");
  return 0;
}
