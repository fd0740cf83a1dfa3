#include "stereodist/base/logging.h"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace stereodist {

void InitLogging(const std::string& level) {
  auto logger = spdlog::get("stereodist");
  if (!logger) logger = spdlog::stderr_color_mt("stereodist");
  logger->set_pattern("%^%l%$: %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
  spdlog::flush_on(spdlog::level::info);
}

}  // namespace stereodist
