// The service side of `stereodist run` (systemd, MQTT, /metrics) built from the configuration.
#pragma once

#include <memory>
#include <string>

#include "stereodist/app/config.h"
#include "stereodist/base/result.h"
#include "stereodist/service/service.h"

namespace stereodist {

// The service options of `config` (after flags were applied).
service::ServiceOptions ServiceOptionsFrom(const AppConfig& config);

// Validates and binds (--metrics), checks MQTT settings. One-line errors, exit 2.
Result<std::unique_ptr<service::Service>> CreateRunService(const AppConfig& config);

// On SIGHUP re-reads `config_path` (empty: logs that there is nothing to re-read), applies what
// can change while running and logs every other changed key as needing a restart. `loaded` is
// the file's content at start-up (before flags), to tell what changed.
void EnableConfigReload(service::Service* service, const std::string& config_path,
                        const AppConfig& loaded);

}  // namespace stereodist
