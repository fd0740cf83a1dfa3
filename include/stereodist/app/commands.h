// The subcommands of the stereodist binary. Each Register*Command adds one CLI11 subcommand
// whose callback runs it and stores the process exit code in *exit_code: 0 success, 1 a
// runtime failure, 2 bad input (a one-line message on stderr names what is wrong).
#pragma once

#include <CLI/CLI.hpp>

namespace stereodist {

void RegisterRunCommand(CLI::App& app, int* exit_code);
void RegisterRecordCommand(CLI::App& app, int* exit_code);
void RegisterCalibrateCommand(CLI::App& app, int* exit_code);
void RegisterCheckCalibCommand(CLI::App& app, int* exit_code);
void RegisterDevicesCommand(CLI::App& app, int* exit_code);
void RegisterCalcCommand(CLI::App& app, int* exit_code);
void RegisterDepthmapCommand(CLI::App& app, int* exit_code);

}  // namespace stereodist
