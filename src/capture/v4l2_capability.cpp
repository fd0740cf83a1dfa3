#include "stereodist/capture/v4l2_capability.h"

#include <cstring>

namespace stereodist {
namespace {
std::string FromFixed(const uint8_t* s, size_t n) {
  const char* c = reinterpret_cast<const char*>(s);
  return std::string(c, strnlen(c, n));
}
}  // namespace

std::string V4l2Capability::Driver() const { return FromFixed(raw.driver, sizeof(raw.driver)); }
std::string V4l2Capability::Card() const { return FromFixed(raw.card, sizeof(raw.card)); }
std::string V4l2Capability::BusInfo() const {
  return FromFixed(raw.bus_info, sizeof(raw.bus_info));
}
uint32_t V4l2Capability::Caps() const {
  return (raw.capabilities & V4L2_CAP_DEVICE_CAPS) ? raw.device_caps : raw.capabilities;
}

}  // namespace stereodist
