// stereodist: face distance from two webcams. Parses, wires and runs a subcommand.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "stereodist/app/commands.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"

int main(int argc, char** argv) {
  stereodist::InitLogging("info");
  // A closed stdout (| head) must be a write error each command reports, not a silent kill.
  stereodist::IgnoreSigpipe();
  CLI::App app{"stereodist: how far a face is from a pair of USB webcams", "stereodist"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "stereodist 0.1.0");
  int exit_code = 0;
  stereodist::RegisterRunCommand(app, &exit_code);
  stereodist::RegisterRecordCommand(app, &exit_code);
  stereodist::RegisterCalibrateCommand(app, &exit_code);
  stereodist::RegisterCheckCalibCommand(app, &exit_code);
  stereodist::RegisterDevicesCommand(app, &exit_code);
  stereodist::RegisterCalcCommand(app, &exit_code);
  stereodist::RegisterDepthmapCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // One line naming the argument, exit code 2, as for every other bad input.
    std::fprintf(stderr, "stereodist: error: %s (see --help)\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "stereodist: error: %s\n", e.what());
    return 1;
  }
  return exit_code;
}
