// The stereodist binary's command-line contract: bad input is one line on stderr and exit 2.
#include <gtest/gtest.h>

#include "test_util.h"

namespace stereodist {
namespace {

using testing::RunCommand;
using testing::StereodistBinary;

int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

TEST(Cli, NoSubcommandIsBadInput) {
  auto r = RunCommand(StereodistBinary());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST(Cli, UnknownFlagIsOneLineNamingIt) {
  auto r = RunCommand(StereodistBinary() + " calc --no-such-flag 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--no-such-flag"), std::string::npos) << r.err;
}

TEST(Cli, HelpListsEverySubcommand) {
  auto r = RunCommand(StereodistBinary() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub :
       {"run", "record", "calibrate", "check-calib", "devices", "calc", "depthmap"}) {
    EXPECT_NE(r.out.find(std::string("  ") + sub), std::string::npos) << sub;
  }
}

}  // namespace
}  // namespace stereodist
