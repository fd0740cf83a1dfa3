// Placeholder until its owner lands the real command.
#include <cstdio>

#include "stereodist/app/commands.h"

namespace stereodist {

void RegisterCheckCalibCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand("check-calib", "(not built yet)");
  sub->callback([exit_code] {
    std::fprintf(stderr, "stereodist check-calib: not built yet\n");
    *exit_code = 1;
  });
}

}  // namespace stereodist
