#include "stereodist/base/files.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

TEST(NaturalLess, DigitRunsCompareByValue) {
  std::vector<std::string> v = {"left10.png", "left2.png", "left1.png", "left02.png", "a"};
  std::sort(v.begin(), v.end(), [](auto& a, auto& b) { return NaturalLess(a, b); });
  EXPECT_EQ(v,
            (std::vector<std::string>{"a", "left1.png", "left2.png", "left02.png", "left10.png"}));
  EXPECT_FALSE(NaturalLess("x1", "x1"));
}

TEST(WriteFileAtomic, RefusesToOverwriteWithoutForce) {
  fs::path d = TempDir("atomic");
  fs::path f = d / "calib.yaml";
  ASSERT_TRUE(WriteFileAtomic(f, "one", false));
  Status s = WriteFileAtomic(f, "two", false);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("--force"), std::string::npos);
  EXPECT_EQ(*ReadFile(f), "one");
  ASSERT_TRUE(WriteFileAtomic(f, "two", true));
  EXPECT_EQ(*ReadFile(f), "two");
  // No temporary files are left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}

TEST(ExpandGlob, SortsNaturallyAndRejectsEmpty) {
  fs::path d = TempDir("glob");
  for (int i : {10, 2, 1}) std::ofstream(d / ("left" + std::to_string(i) + ".png")) << "x";
  auto m = ExpandGlob((d / "left*.png").string());
  ASSERT_TRUE(m);
  ASSERT_EQ(m->size(), 3u);
  EXPECT_EQ(fs::path((*m)[2]).filename(), "left10.png");
  auto none = ExpandGlob((d / "right*.png").string());
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("matches no file"), std::string::npos);
}

TEST(ReadFile, NamesTheMissingFile) {
  auto r = ReadFile("/nonexistent/stereodist.yaml");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("/nonexistent/stereodist.yaml"), std::string::npos);
}

}  // namespace
}  // namespace stereodist
