// The configuration file (config/stereodist.yaml): every option of the pipeline, the live
// capture and the fallback source, one-to-one with the options structs. Loaded and validated
// once at start-up; command-line flags override it.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/service/mqtt.h"
#include "stereodist/web/web_options.h"

namespace stereodist {

// The source used when no source flag is given and no camera is present.
struct SourceConfig {
  std::string replay = "config/demo";  // session replayed instead (relative: to the config file)
  std::string pace = "realtime";       // realtime|fast
  double fps = 30.0;                   // frames per second for image sequences

  bool IsValid(std::string* error) const;
};

// Settings of `stereodist run` itself.
struct RunConfig {
  std::string calibration;      // calibration file when --calib is not given (empty: the
                                // replayed session's calibration.yaml)
  std::string format = "text";  // text|jsonl
  int opencv_threads = 1;       // threads OpenCV may use (cv::setNumThreads); 0 = OpenCV's default

  bool IsValid(std::string* error) const;
};

// Section metrics: the Prometheus endpoint (--metrics).
struct MetricsConfig {
  std::string listen;  // ADDR:PORT serving /metrics, e.g. 127.0.0.1:9480; "" = off
};

// Section service: running under systemd.
struct ServiceConfig {
  double status_interval_s = 5.0;  // s; systemd STATUS= and MQTT .../status period
};

struct AppConfig {
  AppConfig();
  PipelineOptions pipeline;   // sections depth, detect, disparity, tracker, filter
  LiveOptions capture;        // section capture (and capture.controls)
  SourceConfig source;        // section source
  RunConfig run;              // section run
  service::MqttOptions mqtt;  // section mqtt (--mqtt)
  MetricsConfig metrics;      // section metrics (--metrics)
  ServiceConfig service;      // section service
  web::WebOptions http;       // section http (--http, --http-token-file)
};

// Every key the file may hold, dotted ("detect.min_neighbors"), in file order.
std::vector<std::string> ConfigKeys();

// Every key's value as YAML text (for tests and --print-config).
std::map<std::string, std::string> ConfigValues(const AppConfig& config);

// Reads and validates a config file over the defaults. Errors are one line and name the
// file and the key: an unknown key, a value of the wrong type, a value out of range.
Result<AppConfig> LoadConfig(const std::filesystem::path& path);

// The same from YAML text; `where` names it in errors. Relative paths are resolved against
// `base_dir` (empty: left as they are).
Result<AppConfig> ParseConfig(const std::string& yaml, const std::string& where,
                              const std::filesystem::path& base_dir = {});

// Checks every section of `config`; the error names the key.
Status ValidateConfig(const AppConfig& config);

// A command-line flag that sets a config key (`--mqtt URL` sets mqtt.url): the value is read
// as the file's would be.
struct KeyOverride {
  std::string key;    // dotted, one of ConfigKeys()
  std::string flag;   // the flag that gave it, for messages: "--mqtt"
  std::string value;  // YAML scalar text: "mqtt://broker", "on", "12.5" (see YamlNumber)
};

// `config` with `overrides` applied in order, then validated once (ValidateConfig). Errors are
// one line (kInvalidArgument): a value the key cannot take names the flag, and so does a bad
// address or URL of a key a flag set ("--mqtt URL: ..."); other checks name the key.
Result<AppConfig> ApplyOverrides(AppConfig config, const std::vector<KeyOverride>& overrides);

// A number as YAML text that reads back exactly (.inf and .nan as YAML spells them).
std::string YamlNumber(double value);

}  // namespace stereodist
