#include "stereodist/app/config.h"

#include <gtest/gtest.h>

#include <cmath>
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

// Flags set keys through the same table as the file, over what the file said.
TEST(ConfigOverrides, SetKeysAsTheFileWould) {
  auto base = ParseConfig("run:\n  format: text\nsource:\n  fps: 15\n", "x.yaml");
  ASSERT_TRUE(base.has_value());
  auto c = ApplyOverrides(*base, {{"run.format", "--format", "jsonl"},
                                  {"filter.enabled", "--filter", "on"},
                                  {"source.fps", "--fps", YamlNumber(12.5)},
                                  {"mqtt.url", "--mqtt", "mqtt://broker:1884"},
                                  {"http.listen", "--http", "127.0.0.1:8480"}});
  ASSERT_TRUE(c.has_value()) << c.error().message;
  EXPECT_EQ(c->run.format, "jsonl");
  EXPECT_TRUE(c->pipeline.filter.enabled);
  EXPECT_EQ(c->source.fps, 12.5);
  EXPECT_EQ(c->mqtt.url, "mqtt://broker:1884");
  EXPECT_EQ(c->http.listen, "127.0.0.1:8480");
  // Keys no flag named keep the file's value.
  EXPECT_EQ(c->source.pace, base->source.pace);
  // Applied in order: the last one wins.
  auto twice = ApplyOverrides(
      AppConfig{}, {{"filter.enabled", "--filter", "on"}, {"filter.enabled", "--filter", "off"}});
  ASSERT_TRUE(twice.has_value());
  EXPECT_FALSE(twice->pipeline.filter.enabled);
}

// A bad address or URL given by a flag names the flag; given by the file, the key.
TEST(ConfigOverrides, ErrorsNameTheFlagThatGaveTheValue) {
  auto mqtt = ApplyOverrides(AppConfig{}, {{"mqtt.url", "--mqtt", "http://x"}});
  ASSERT_FALSE(mqtt.has_value());
  EXPECT_EQ(mqtt.error().message,
            "--mqtt http://x: expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]");
  auto metrics = ApplyOverrides(AppConfig{}, {{"metrics.listen", "--metrics", "nope"}});
  ASSERT_FALSE(metrics.has_value());
  EXPECT_EQ(metrics.error().message, "--metrics nope: expected ADDR:PORT, e.g. 127.0.0.1:9480");
  AppConfig from_file;
  from_file.http.listen = "1.2.3.4:99999";
  auto http = ApplyOverrides(from_file, {});
  ASSERT_FALSE(http.has_value());
  EXPECT_EQ(http.error().message, "http.listen 1.2.3.4:99999: port must be 0..65535");
  // Range checks name the key, as for the file.
  auto fps = ApplyOverrides(AppConfig{}, {{"source.fps", "--fps", YamlNumber(0.0)}});
  ASSERT_FALSE(fps.has_value());
  EXPECT_EQ(fps.error().message, "source.fps must be in (0, 1000]");
  // A value the key cannot take names the flag and the value.
  auto bool_value = ApplyOverrides(AppConfig{}, {{"filter.enabled", "--filter", "maybe"}});
  ASSERT_FALSE(bool_value.has_value());
  EXPECT_EQ(bool_value.error().message, "--filter maybe: expected true or false, got 'maybe'");
  auto unknown = ApplyOverrides(AppConfig{}, {{"no.such_key", "--x", "1"}});
  ASSERT_FALSE(unknown.has_value());
  EXPECT_EQ(unknown.error().message, "--x: unknown config key no.such_key");
}

TEST(ConfigOverrides, YamlNumberReadsBackExactly) {
  for (double v : {30.0, 12.5, 0.1, 1e-7, 2.0 / 3.0, 999.999999999}) {
    auto c = ApplyOverrides(AppConfig{}, {{"source.fps", "--fps", YamlNumber(v)}});
    ASSERT_TRUE(c.has_value()) << c.error().message;
    EXPECT_EQ(c->source.fps, v) << YamlNumber(v);
  }
  // Not a number: the range check refuses it (as a NaN given any other way).
  auto nan = ApplyOverrides(AppConfig{}, {{"source.fps", "--fps", YamlNumber(std::nan(""))}});
  ASSERT_FALSE(nan.has_value());
  EXPECT_EQ(nan.error().message, "source.fps must be in (0, 1000]");
}

}  // namespace
}  // namespace stereodist
