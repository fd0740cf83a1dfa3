// Fuzzes the PFM reader (DecodePfm). An image that decodes is CV_32FC1 or CV_32FC3 and
// encodes and decodes back bit for bit.
#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz_util.h"
#include "stereodist/io/pfm.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  auto image = stereodist::DecodePfm(bytes, "fuzz.pfm");
  if (!image) {
    STEREODIST_FUZZ_CHECK(!image.error().message.empty(), "an error has a message");
    return 0;
  }
  STEREODIST_FUZZ_CHECK(image->type() == CV_32FC1 || image->type() == CV_32FC3, "PFM type");
  STEREODIST_FUZZ_CHECK(!image->empty() && image->isContinuous(), "a continuous image");
  auto encoded = stereodist::EncodePfm(*image);
  STEREODIST_FUZZ_CHECK(encoded.has_value(), "a decoded image encodes");
  auto again = stereodist::DecodePfm(*encoded, "roundtrip.pfm");
  STEREODIST_FUZZ_CHECK(again.has_value(), "an encoded image decodes");
  STEREODIST_FUZZ_CHECK(
      again->size() == image->size() && again->type() == image->type() &&
          std::memcmp(again->data, image->data, image->total() * image->elemSize()) == 0,
      "same pixels, bit for bit");
  return 0;
}
