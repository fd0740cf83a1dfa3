// The stereodist binary's command-line contract: bad input is one line on stderr and exit 2.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

using testing::CountLines;
using testing::ProgramCommand;
using testing::RunCommand;

// The program as the start of a command line (behind a cross build's emulator).
std::string Stereodist() { return ProgramCommand(testing::StereodistBinary()); }

TEST(Cli, NoSubcommandIsBadInput) {
  auto r = RunCommand(Stereodist());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST(Cli, UnknownFlagIsOneLineNamingIt) {
  auto r = RunCommand(Stereodist() + " calc --no-such-flag 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--no-such-flag"), std::string::npos) << r.err;
}

TEST(Cli, HelpListsEverySubcommand) {
  auto r = RunCommand(Stereodist() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub :
       {"run", "record", "calibrate", "check-calib", "devices", "calc", "depthmap"}) {
    EXPECT_NE(r.out.find(std::string("  ") + sub), std::string::npos) << sub;
  }
}

// A write error on stdout (a full disk, a closed stdout) ends every command
// that prints results with a message naming stdout and a non-zero exit code, instead of the
// results being lost silently with exit 0.
TEST(Cli, StdoutWriteErrorsFailEveryCommand) {
  namespace fs = std::filesystem;
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full here";
  const fs::path dir = testing::TempDir("cli_stdout");
  const std::string b = Stereodist();
  const std::string synth = ProgramCommand(testing::SynthBinary());
  const std::string demo = std::string(STEREODIST_SOURCE_DIR) + "/config/demo";
  const std::string calib_data = std::string(STEREODIST_TEST_DATA_DIR) + "/opencv-stereo-calib";
  const std::vector<std::string> commands = {
      b + " calc --focal-px 700 --baseline-mm 60 --distance-m 1",
      b + " calc --focal-px 700 --baseline-mm 60 --distance-m 1 --format json",
      b + " devices --format json",
      b + " devices",
      b + " record --replay " + demo + " --max-frames 2 --out " + (dir / "rec").string(),
      b + " record --replay " + demo + " --max-frames 2 --format jsonl --out " +
          (dir / "rec_jsonl").string(),
      b + " calibrate --image-list " + calib_data +
          "/stereo_calib.xml --board 9x6 --square-mm 25 " + "--out " +
          (dir / "calib.yaml").string(),
      b + " check-calib --calib " + demo + "/calibration.yaml " + demo + " --pairs 2",
      b + " depthmap --replay " + demo + " --out " + (dir / "depth").string(),
      synth + " planes --width 160 --height 120 --out " + (dir / "planes").string(),
  };
  for (const std::string& c : commands) {
    auto r = RunCommand(c + " >/dev/full");
    EXPECT_NE(r.exit_code, 0) << c << "\n" << r.err;
    EXPECT_LT(r.exit_code, 128) << c << "\n" << r.err;  // exited, not killed by a signal
    EXPECT_NE(r.err.find("stdout: "), std::string::npos) << c << "\n" << r.err;
  }
  // A closed stdout (EBADF) the same way.
  auto closed = RunCommand(commands[0] + " >&-");
  EXPECT_EQ(closed.exit_code, 1) << closed.err;
  EXPECT_NE(closed.err.find("stdout: "), std::string::npos) << closed.err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace stereodist
