// Placeholder until its owner lands the real command.
#include <cstdio>

#include "stereodist/app/commands.h"

namespace stereodist {

void RegisterRunCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand("run", "(not built yet)");
  sub->callback([exit_code] {
    std::fprintf(stderr, "stereodist run: not built yet\n");
    *exit_code = 1;
  });
}

}  // namespace stereodist
