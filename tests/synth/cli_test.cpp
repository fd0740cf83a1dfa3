// The stereodist-synth command line: bad arguments are one-line errors with exit code 2.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::RunCommand;
using testing::TempDir;

std::string Synth() { return testing::ProgramCommand(testing::SynthBinary()); }

using testing::CountLines;

TEST(SynthCli, BadArgumentsExitTwoWithOneLine) {
  const fs::path root = TempDir("synth_cli");
  const std::string out = (root / "o").string();
  fs::create_directories(root / "taken");
  std::ofstream(root / "taken" / "file") << "x";
  const std::vector<std::string> cases = {
      "",
      "nonsense",
      "faces",
      "faces --out " + out + " --frames 0",
      "faces --out " + out + " --frames abc",
      "faces --out " + out + " --faces 3",
      "faces --out " + out + " --jpeg-quality 0",
      "faces --out " + out + " --min-depth-m 2 --max-depth-m 1",
      "faces --out " + out + " --width 4",
      "faces --out " + out + " --baseline-mm 0",
      "faces --out " + out + " --noise -1",
      "faces --out " + out + " --bogus",
      "faces --out " + out + " --face " + (root / "nope.jpg").string(),
      "faces --out " + (root / "taken").string() + " --frames 1",
      "chessboard --out " + out + " --board 9by6",
      "chessboard --out " + out + " --board 6x6",
      "chessboard --out " + out + " --square-mm 0",
      "chessboard --out " + out + " --views 0",
      "planes --out " + out + " --focal-px 1",
      "faces --out " + out + " --drop-rate 0.7",
      "faces --out " + out + " --drop-burst 0",
      "faces --out " + out + " --timestamp-offset-steps 3",
      "faces --out " + out + " --timestamp-offset-steps 3:40",
      "faces --out " + out + " --right-gamma-end 9",
      "faces --out " + out + " --stamps true",
      "faces --out " + out + " --scenario walk",
      "faces --out " + out + " --scenario random --stamps maybe",
      "faces --out " + out + " --scenario random --skew-ms 4",
  };
  for (const std::string& args : cases) {
    auto r = RunCommand(Synth() + " " + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << args;
  }
  EXPECT_FALSE(fs::exists(root / "o"));
  fs::remove_all(root);
}

TEST(SynthCli, HelpExitsZero) {
  auto r = RunCommand(Synth() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("faces"), std::string::npos);
  EXPECT_NE(r.out.find("chessboard"), std::string::npos);
}

TEST(SynthCli, WritesAReadableSessionAndRefusesToOverwrite) {
  const fs::path root = TempDir("synth_cli_ok");
  const std::string out = (root / "s").string();
  auto r = RunCommand(Synth() + " faces --out " + out + " --frames 3 --seed 5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("ms per camera frame"), std::string::npos);
  auto s = ReadSession(out);
  ASSERT_TRUE(s.has_value()) << s.error().message;
  EXPECT_EQ(s->entries.size(), 3u);
  EXPECT_EQ(s->ground_truth.size(), 3u);
  EXPECT_EQ(s->manifest.extra["rig"].value("seed", 0), 5);
  auto again = RunCommand(Synth() + " faces --out " + out + " --frames 3");
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  auto forced = RunCommand(Synth() + " faces --out " + out + " --frames 2 --png --force");
  EXPECT_EQ(forced.exit_code, 0) << forced.err;
  auto s2 = ReadSession(out);
  ASSERT_TRUE(s2.has_value());
  EXPECT_EQ(s2->entries.size(), 2u);
  EXPECT_EQ(s2->manifest.cameras[0].pixel_format, "BGR3");
  fs::remove_all(root);
}

}  // namespace
}  // namespace stereodist
