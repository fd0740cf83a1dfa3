// Logging goes to stderr through spdlog; stdout is reserved for results.
#pragma once

#include <spdlog/spdlog.h>

#include <string>

namespace stereodist {

// Sets up the stderr logger. `level` is one of trace, debug, info, warn, error, off.
void InitLogging(const std::string& level = "info");

}  // namespace stereodist
