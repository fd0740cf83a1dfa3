#include "stereodist/app/config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kConfigFile = fs::path(STEREODIST_SOURCE_DIR) / "config" / "stereodist.yaml";

TEST(Config, DefaultsAreValid) { EXPECT_TRUE(ValidateConfig(AppConfig{}).has_value()); }

// config/stereodist.yaml holds every option, each at its default.
TEST(Config, TheShippedFileHoldsEveryKeyAtItsDefault) {
  std::ifstream in(kConfigFile);
  ASSERT_TRUE(in.good()) << kConfigFile;
  std::stringstream text;
  text << in.rdbuf();
  // Every key appears, as "name:" under its section.
  for (const std::string& key : ConfigKeys()) {
    const std::string leaf = key.substr(key.rfind('.') + 1);
    EXPECT_NE(text.str().find("  " + leaf + ":"), std::string::npos) << key << " is missing";
  }
  auto loaded = LoadConfig(kConfigFile);
  ASSERT_TRUE(loaded.has_value()) << loaded.error().message;
  const auto file = ConfigValues(*loaded), defaults = ConfigValues(AppConfig{});
  ASSERT_EQ(file.size(), defaults.size());
  for (const auto& [key, value] : defaults) {
    if (key == "source.replay") {
      // Relative to the file: config/demo either way.
      EXPECT_EQ(fs::weakly_canonical(file.at(key)),
                fs::weakly_canonical(fs::path(STEREODIST_SOURCE_DIR) / value));
      continue;
    }
    EXPECT_EQ(file.at(key), value) << key;
  }
}

TEST(Config, ValuesOverrideDefaults) {
  auto c = ParseConfig(
      "depth:\n  max_m: 2.0\nfilter:\n  enabled: true\ncapture:\n  controls:\n"
      "    gain: 12\nrun:\n  format: jsonl\n",
      "test.yaml");
  ASSERT_TRUE(c.has_value()) << c.error().message;
  EXPECT_EQ(c->pipeline.depth.max_m, 2.0);
  EXPECT_TRUE(c->pipeline.filter.enabled);
  EXPECT_EQ(c->capture.controls.gain, 12);
  EXPECT_EQ(c->run.format, "jsonl");
  EXPECT_EQ(c->pipeline.depth.min_m, AppConfig{}.pipeline.depth.min_m);
}

TEST(Config, UnknownKeyIsAnErrorNamingIt) {
  auto c = ParseConfig("detect:\n  min_neighbours: 3\n", "my.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_EQ(c.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(c.error().message, "my.yaml: key 'detect.min_neighbours': unknown key");
}

TEST(Config, WrongTypeIsAnErrorNamingTheKey) {
  auto c = ParseConfig("detect:\n  search_min_neighbors: lots\n", "my.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_EQ(c.error().message,
            "my.yaml: key 'detect.search_min_neighbors': expected an integer, got 'lots'");
  auto d = ParseConfig("filter:\n  enabled: maybe\n", "my.yaml");
  ASSERT_FALSE(d.has_value());
  EXPECT_NE(d.error().message.find("'filter.enabled'"), std::string::npos) << d.error().message;
}

TEST(Config, OutOfRangeValueIsAnErrorNamingTheKey) {
  auto c = ParseConfig("depth:\n  min_m: 2.0\n  max_m: 1.0\n", "my.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_NE(c.error().message.find("my.yaml: key 'depth.max_m'"), std::string::npos)
      << c.error().message;
  auto d = ParseConfig("capture:\n  width: -3\n", "my.yaml");
  ASSERT_FALSE(d.has_value());
  EXPECT_NE(d.error().message.find("'capture.width'"), std::string::npos) << d.error().message;
  auto e = ParseConfig("run:\n  format: xml\n", "my.yaml");
  ASSERT_FALSE(e.has_value());
  EXPECT_NE(e.error().message.find("'run.format'"), std::string::npos) << e.error().message;
}

TEST(Config, SyntaxErrorNamesTheLine) {
  auto c = ParseConfig("depth:\n  min_m: [1, 2\n", "my.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_NE(c.error().message.find("my.yaml: line"), std::string::npos) << c.error().message;
}

// Found by the config fuzzer: the file's own text quoted in an error (a key with a control
// character or a line break in it, a parser message that ends in the offending character, a
// value) broke the message over several lines.
TEST(Config, ErrorsQuotingTheFileStayOneLine) {
  for (const std::string& yaml :
       {std::string("depth:\n  \"mi\\n_m\": 1\n"), std::string("depth:\n  \"mi\\x08_m\": 1\n"),
        std::string("a: \"\\\n\"\n"), std::string("detect:\n  search_min_neighbors: \"3\\nx\"\n"),
        std::string("\"") + std::string(300, 'k') + "\": 1\n"}) {
    auto c = ParseConfig(yaml, "my.yaml");
    ASSERT_FALSE(c.has_value()) << yaml;
    EXPECT_EQ(c.error().message.find('\n'), std::string::npos) << c.error().message;
    EXPECT_EQ(c.error().message.rfind("my.yaml: ", 0), 0u) << c.error().message;
    EXPECT_LT(c.error().message.size(), 300u) << c.error().message;
  }
  auto c = ParseConfig("depth:\n  \"mi\\n_m\": 1\n", "my.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_EQ(c.error().message, "my.yaml: key 'depth.mi\\n_m': unknown key");
}

TEST(Config, RelativePathsAreRelativeToTheFile) {
  auto c = ParseConfig("source:\n  replay: seq\nrun:\n  calibration: /abs/calib.yaml\n", "x.yaml",
                       "/etc/stereodist");
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(c->source.replay, "/etc/stereodist/seq");
  EXPECT_EQ(c->run.calibration, "/abs/calib.yaml");
}

TEST(Config, MissingFileIsAnError) {
  auto c = LoadConfig("/nonexistent/stereodist.yaml");
  ASSERT_FALSE(c.has_value());
  EXPECT_NE(c.error().message.find("/nonexistent/stereodist.yaml"), std::string::npos);
}

}  // namespace
}  // namespace stereodist
