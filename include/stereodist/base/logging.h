// Logging goes to stderr through spdlog; stdout is reserved for results.
#pragma once

#include <spdlog/spdlog.h>

#include <string>

namespace stereodist {

// Sets up the stderr logger. `level` is one of trace, debug, info, warn, error, off.
void InitLogging(const std::string& level = "info");

// The sd-daemon(3) priority prefix ("<3>" for an error) for a line written to stderr without
// spdlog, when stderr is systemd's journal; "" on a terminal or a file. Decided once, at the
// first call.
const char* JournalPrefix(spdlog::level::level_enum level);

}  // namespace stereodist
