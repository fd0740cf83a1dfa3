#include "stereodist/app/config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <functional>
#include <map>
#include <set>

#include "stereodist/base/files.h"
#include "stereodist/service/http_server.h"

namespace stereodist {

namespace {

// One config key: how to read it into an AppConfig. Returns an error message or "".
using Setter = std::function<std::string(const YAML::Node&, AppConfig*)>;

struct Key {
  std::string name;
  Setter set;
  std::function<std::string(AppConfig*)> get;
  bool is_path = false;
};

template <typename T>
const char* TypeName();
template <>
const char* TypeName<int>() {
  return "an integer";
}
template <>
const char* TypeName<double>() {
  return "a number";
}
template <>
const char* TypeName<bool>() {
  return "true or false";
}
template <>
const char* TypeName<std::string>() {
  return "a string";
}

template <typename T>
Key Bind(const std::string& name, T* (*field)(AppConfig*), bool is_path = false) {
  Key k;
  k.name = name;
  k.is_path = is_path;
  k.set = [field](const YAML::Node& n, AppConfig* c) -> std::string {
    if (!n.IsScalar()) return std::string("expected ") + TypeName<T>();
    try {
      *field(c) = n.as<T>();
    } catch (const YAML::Exception&) {
      return std::string("expected ") + TypeName<T>() + ", got '" + n.Scalar() + "'";
    }
    return "";
  };
  k.get = [field](AppConfig* c) {
    YAML::Node n;
    n = *field(c);
    return YAML::Dump(n);
  };
  return k;
}

#define SD_KEY(name, expr) \
  Bind(                    \
      name, +[](AppConfig* c) { return &(c->expr); })
#define SD_PATH(name, expr) \
  Bind(                     \
      name, +[](AppConfig* c) { return &(c->expr); }, true)

// sync.mode: off, extrapolate or interpolate.
Key SyncModeKey() {
  Key k;
  k.name = "sync.mode";
  k.set = [](const YAML::Node& n, AppConfig* c) -> std::string {
    if (!n.IsScalar()) return "expected off, extrapolate or interpolate";
    auto mode = ParseSyncMode(n.Scalar());
    if (!mode) return "expected off, extrapolate or interpolate, got '" + n.Scalar() + "'";
    c->pipeline.sync.mode = *mode;
    return "";
  };
  k.get = [](AppConfig* c) { return std::string(SyncModeName(c->pipeline.sync.mode)); };
  return k;
}

// sync.time_offset_ms: "auto" (estimated online) or a fixed number of ms.
Key TimeOffsetKey() {
  Key k;
  k.name = "sync.time_offset_ms";
  k.set = [](const YAML::Node& n, AppConfig* c) -> std::string {
    if (!n.IsScalar()) return "expected auto or a number of ms";
    if (n.Scalar() == "auto") {
      c->pipeline.sync.time_offset_ms.reset();
      return "";
    }
    try {
      const double v = n.as<double>();
      if (!std::isfinite(v) || std::abs(v) > 100) return "expected auto or a number in [-100, 100]";
      c->pipeline.sync.time_offset_ms = v;
    } catch (const YAML::Exception&) {
      return "expected auto or a number of ms, got '" + n.Scalar() + "'";
    }
    return "";
  };
  k.get = [](AppConfig* c) {
    const auto& v = c->pipeline.sync.time_offset_ms;
    if (!v) return std::string("auto");
    YAML::Node n;
    n = *v;
    return YAML::Dump(n);
  };
  return k;
}

const std::vector<Key>& Keys() {
  static const std::vector<Key> keys = {
      SD_KEY("depth.min_m", pipeline.depth.min_m),
      SD_KEY("depth.max_m", pipeline.depth.max_m),
      SD_KEY("depth.min_face_width_m", pipeline.depth.min_face_width_m),
      SD_KEY("depth.max_face_width_m", pipeline.depth.max_face_width_m),
      SD_PATH("detect.cascade_path", pipeline.detect.cascade_path),
      SD_KEY("detect.min_face_px", pipeline.detect.min_face_px),
      SD_KEY("detect.max_face_px", pipeline.detect.max_face_px),
      SD_KEY("detect.search_scale_factor", pipeline.detect.search_scale_factor),
      SD_KEY("detect.search_min_neighbors", pipeline.detect.search_min_neighbors),
      SD_KEY("detect.search_frames_tracking", pipeline.detect.search_frames_tracking),
      SD_KEY("detect.search_frames_idle", pipeline.detect.search_frames_idle),
      SD_KEY("detect.search_downscale", pipeline.detect.search_downscale),
      SD_KEY("detect.search_skip_unchanged", pipeline.detect.search_skip_unchanged),
      SD_KEY("detect.unchanged_threshold_grey", pipeline.detect.unchanged_threshold_grey),
      SD_KEY("detect.track_margin", pipeline.detect.track_margin),
      SD_KEY("detect.track_min_margin_px", pipeline.detect.track_min_margin_px),
      SD_KEY("detect.track_window_px", pipeline.detect.track_window_px),
      SD_KEY("detect.track_scale_factor", pipeline.detect.track_scale_factor),
      SD_KEY("detect.track_min_neighbors", pipeline.detect.track_min_neighbors),
      SD_KEY("detect.track_min_scale", pipeline.detect.track_min_scale),
      SD_KEY("detect.track_max_scale", pipeline.detect.track_max_scale),
      SD_KEY("detect.motion_search", pipeline.detect.motion_search),
      SD_KEY("detect.motion_threshold_grey", pipeline.detect.motion_threshold_grey),
      SD_KEY("detect.motion_max_area_frac", pipeline.detect.motion_max_area_frac),
      SD_KEY("detect.scene_change_frac", pipeline.detect.scene_change_frac),
      SD_KEY("disparity.inner_width_frac", pipeline.disparity.inner_width_frac),
      SD_KEY("disparity.inner_height_frac", pipeline.disparity.inner_height_frac),
      SD_KEY("disparity.inner_center_y_frac", pipeline.disparity.inner_center_y_frac),
      SD_KEY("disparity.center_y_frac", pipeline.disparity.center_y_frac),
      SD_KEY("disparity.max_inner_width_px", pipeline.disparity.max_inner_width_px),
      SD_KEY("disparity.window_radius_px", pipeline.disparity.window_radius_px),
      SD_KEY("disparity.min_coarse_zncc", pipeline.disparity.min_coarse_zncc),
      SD_KEY("disparity.min_zncc", pipeline.disparity.min_zncc),
      SD_KEY("disparity.min_texture_grey", pipeline.disparity.min_texture_grey),
      SD_KEY("disparity.lr_tolerance_px", pipeline.disparity.lr_tolerance_px),
      SD_KEY("disparity.relief_frac", pipeline.disparity.relief_frac),
      SD_KEY("disparity.min_relief_px", pipeline.disparity.min_relief_px),
      SD_KEY("disparity.presmooth_sigma_px", pipeline.disparity.presmooth_sigma_px),
      SD_KEY("disparity.refine_iterations", pipeline.disparity.refine_iterations),
      SD_KEY("disparity.min_valid_fraction", pipeline.disparity.min_valid_fraction),
      SD_KEY("disparity.sigma_floor_px", pipeline.disparity.sigma_floor_px),
      SD_KEY("disparity.center_sigma_frac", pipeline.disparity.center_sigma_frac),
      SD_KEY("tracker.max_coast_frames", pipeline.tracker.max_coast_frames),
      SD_KEY("tracker.max_lost_frames", pipeline.tracker.max_lost_frames),
      SD_KEY("tracker.velocity_gain", pipeline.tracker.velocity_gain),
      SD_KEY("tracker.box_smoothing", pipeline.tracker.box_smoothing),
      SD_KEY("tracker.follow_frames", pipeline.tracker.follow_frames),
      SD_KEY("tracker.follow_min_zncc", pipeline.tracker.follow_min_zncc),
      SD_KEY("tracker.follow_inner_width_px", pipeline.tracker.follow_inner_width_px),
      SD_KEY("tracker.follow_max_shift_frac", pipeline.tracker.follow_max_shift_frac),
      SD_KEY("tracker.coast_confidence", pipeline.coast_confidence),
      SD_KEY("filter.enabled", pipeline.filter.enabled),
      SD_KEY("filter.accel_sigma_mps2", pipeline.filter.accel_sigma_mps2),
      SD_KEY("filter.reset_innovation_sigma", pipeline.filter.reset_innovation_sigma),
      SyncModeKey(),
      TimeOffsetKey(),
      SD_KEY("sync.estimate_time_offset", pipeline.sync.estimate_time_offset),
      SD_KEY("sync.vertical_every_pairs", pipeline.sync.vertical_every_pairs),
      SD_KEY("sync.offset_prior_in_sigma", pipeline.sync.offset_prior_in_sigma),
      SD_KEY("capture.left_device", capture.left_device),
      SD_KEY("capture.right_device", capture.right_device),
      SD_KEY("capture.pixel_format", capture.pixel_format),
      SD_KEY("capture.width", capture.width),
      SD_KEY("capture.height", capture.height),
      SD_KEY("capture.fps", capture.fps),
      SD_KEY("capture.buffer_count", capture.buffer_count),
      SD_KEY("capture.pair_tolerance_ms", capture.pair_tolerance_ms),
      SD_KEY("capture.frame_timeout_ms", capture.frame_timeout_ms),
      SD_KEY("capture.reopen_backoff_min_ms", capture.reopen_backoff_min_ms),
      SD_KEY("capture.reopen_backoff_max_ms", capture.reopen_backoff_max_ms),
      SD_KEY("capture.controls.exposure", capture.controls.exposure),
      SD_KEY("capture.controls.exposure_time_100us", capture.controls.exposure_time_100us),
      SD_KEY("capture.controls.gain", capture.controls.gain),
      SD_KEY("capture.controls.white_balance", capture.controls.white_balance),
      SD_KEY("capture.controls.white_balance_temperature_k",
             capture.controls.white_balance_temperature_k),
      SD_KEY("capture.controls.power_line_frequency_hz", capture.controls.power_line_frequency_hz),
      SD_PATH("source.replay", source.replay),
      SD_KEY("source.pace", source.pace),
      SD_KEY("source.fps", source.fps),
      SD_PATH("run.calibration", run.calibration),
      SD_KEY("run.format", run.format),
      SD_KEY("run.opencv_threads", run.opencv_threads),
      SD_KEY("mqtt.url", mqtt.url),
      SD_KEY("mqtt.rig_name", mqtt.rig_name),
      SD_PATH("mqtt.ca_file", mqtt.ca_file),
      SD_PATH("mqtt.credentials_file", mqtt.credentials_file),
      SD_KEY("mqtt.max_rate_hz", mqtt.max_rate_hz),
      SD_KEY("mqtt.nearest_threshold_m", mqtt.nearest_threshold_m),
      SD_KEY("mqtt.queue_size", mqtt.queue_size),
      SD_KEY("mqtt.keepalive_s", mqtt.keepalive_s),
      SD_KEY("mqtt.reconnect_min_s", mqtt.reconnect_min_s),
      SD_KEY("mqtt.reconnect_max_s", mqtt.reconnect_max_s),
      SD_KEY("mqtt.homeassistant_discovery", mqtt.homeassistant_discovery),
      SD_KEY("mqtt.homeassistant_prefix", mqtt.homeassistant_prefix),
      SD_KEY("metrics.listen", metrics.listen),
      SD_KEY("service.status_interval_s", service.status_interval_s),
      SD_KEY("http.listen", http.listen),
      SD_PATH("http.token_file", http.token_file),
      SD_KEY("http.stream_fps", http.stream_fps),
      SD_KEY("http.stream_width", http.stream_width),
      SD_KEY("http.jpeg_quality", http.jpeg_quality),
      SD_KEY("http.max_stream_clients", http.max_stream_clients),
      SD_KEY("http.max_event_clients", http.max_event_clients),
      SD_KEY("http.max_connections", http.limits.max_connections),
      SD_KEY("http.max_connections_per_client", http.limits.max_connections_per_client),
      SD_KEY("http.header_timeout_ms", http.limits.header_timeout_ms),
      SD_KEY("http.keep_alive_timeout_s", http.limits.keep_alive_timeout_s),
      SD_KEY("http.write_timeout_s", http.limits.write_timeout_s),
      SD_KEY("http.request_threads", http.limits.request_threads),
  };
  return keys;
}

#undef SD_KEY
#undef SD_PATH

Error Bad(const std::string& where, const std::string& key, const std::string& what) {
  // Both may hold the file's own text (a mistyped key, a value): kept to one line.
  return MakeError(ErrorCode::kInvalidArgument,
                   where + ": key '" + MessageText(key) + "': " + MessageText(what, 160));
}

// Walks a YAML map, calling `leaf` with the dotted key of every non-map value.
Status Walk(const YAML::Node& node, const std::string& prefix, const std::string& where,
            const std::function<Status(const std::string&, const YAML::Node&)>& leaf) {
  for (auto it = node.begin(); it != node.end(); ++it) {
    const std::string name =
        prefix.empty() ? it->first.Scalar() : prefix + "." + it->first.Scalar();
    if (it->second.IsMap()) {
      if (Status s = Walk(it->second, name, where, leaf); !s) return s;
    } else if (Status s = leaf(name, it->second); !s) {
      return s;
    }
  }
  return OkStatus();
}

}  // namespace

AppConfig::AppConfig() {
  // Face sizes follow from the depth range unless set (see FacePipeline::Create).
  pipeline.detect.min_face_px = 0;
  pipeline.detect.max_face_px = 0;
}

bool SourceConfig::IsValid(std::string* error) const {
  if (pace != "realtime" && pace != "fast") {
    if (error) *error = "pace must be realtime or fast";
    return false;
  }
  if (!(fps > 0 && fps <= 1000)) {
    if (error) *error = "fps must be in (0, 1000]";
    return false;
  }
  return true;
}

bool RunConfig::IsValid(std::string* error) const {
  if (format != "text" && format != "jsonl") {
    if (error) *error = "format must be text or jsonl";
    return false;
  }
  if (opencv_threads < 0 || opencv_threads > 64) {
    if (error) *error = "opencv_threads must be in [0, 64]";
    return false;
  }
  return true;
}

std::vector<std::string> ConfigKeys() {
  std::vector<std::string> out;
  for (const Key& k : Keys()) out.push_back(k.name);
  return out;
}

std::map<std::string, std::string> ConfigValues(const AppConfig& config) {
  AppConfig copy = config;
  std::map<std::string, std::string> out;
  for (const Key& k : Keys()) out[k.name] = k.get(&copy);
  return out;
}

namespace {

// ValidateConfig where `name(key)` says how a message names a key (the flag that set it).
Status Validate(const AppConfig& c, const std::function<std::string(const char*)>& name) {
  std::string e;
  // Derived face sizes (0) are checked with a stand-in value; the pipeline checks them again
  // once the calibration is known.
  PipelineOptions p = c.pipeline;
  if (p.detect.min_face_px == 0) p.detect.min_face_px = 32;
  if (p.detect.max_face_px == 0) p.detect.max_face_px = std::max(p.detect.min_face_px, 320);
  if (!p.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, e);
  if (!c.source.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, "source." + e);
  if (!c.run.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, "run." + e);
  if (!c.mqtt.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, e);
  if (!c.mqtt.url.empty()) {
    if (auto u = service::ParseMqttUrl(c.mqtt.url, name("mqtt.url")); !u) return u.error();
  }
  if (!c.metrics.listen.empty()) {
    auto a = service::ParseListenAddress(c.metrics.listen, name("metrics.listen"));
    if (!a) return a.error();
  }
  if (!c.http.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, e);
  if (!c.http.listen.empty()) {
    auto a = service::ParseListenAddress(c.http.listen, name("http.listen"));
    if (!a) return a.error();
  }
  if (!(c.service.status_interval_s >= 0.2 && c.service.status_interval_s <= 3600)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "service.status_interval_s must be in [0.2, 3600]");
  }
  // Live options are checked by the capture module when cameras are opened; here only what
  // does not depend on the devices.
  LiveOptions live = c.capture;
  if (live.left_device.empty()) live.left_device = "(left unset)";
  if (live.right_device.empty()) live.right_device = "(right unset)";
  // LiveOptions' messages already name the key (capture.width ...).
  if (!live.IsValid(&e)) return MakeError(ErrorCode::kInvalidArgument, e);
  return OkStatus();
}

}  // namespace

Status ValidateConfig(const AppConfig& c) {
  return Validate(c, [](const char* key) { return std::string(key); });
}

Result<AppConfig> ApplyOverrides(AppConfig config, const std::vector<KeyOverride>& overrides) {
  std::map<std::string, const Key*> by_name;
  for (const Key& k : Keys()) by_name[k.name] = &k;
  std::map<std::string, std::string> flag_of;
  for (const KeyOverride& o : overrides) {
    auto it = by_name.find(o.key);
    if (it == by_name.end()) {
      return MakeError(ErrorCode::kInvalidArgument, o.flag + ": unknown config key " + o.key);
    }
    if (std::string why = it->second->set(YAML::Node(o.value), &config); !why.empty()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       o.flag + " " + MessageText(o.value) + ": " + MessageText(why, 160));
    }
    flag_of[o.key] = o.flag;
  }
  if (Status s = Validate(config,
                          [&flag_of](const char* key) {
                            auto it = flag_of.find(key);
                            return it == flag_of.end() ? std::string(key) : it->second;
                          });
      !s) {
    return s.error();
  }
  return config;
}

std::string YamlNumber(double value) {
  YAML::Node n;
  n = value;
  return YAML::Dump(n);
}

Result<AppConfig> ParseConfig(const std::string& yaml, const std::string& where,
                              const std::filesystem::path& base_dir) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        where + ": line " + std::to_string(e.mark.line + 1) + ": " + MessageText(e.msg, 160));
  }
  AppConfig config;
  if (root.IsNull()) return config;
  if (!root.IsMap())
    return MakeError(ErrorCode::kInvalidArgument, where + ": expected a map of sections");
  std::map<std::string, const Key*> by_name;
  for (const Key& k : Keys()) by_name[k.name] = &k;
  Status s = Walk(root, "", where, [&](const std::string& name, const YAML::Node& value) -> Status {
    auto it = by_name.find(name);
    if (it == by_name.end()) return Bad(where, name, "unknown key");
    if (value.IsNull()) return Bad(where, name, "has no value");
    if (std::string why = it->second->set(value, &config); !why.empty()) {
      return Bad(where, name, why);
    }
    return OkStatus();
  });
  if (!s) return s.error();
  // Relative paths in a file are relative to the file.
  if (!base_dir.empty()) {
    for (std::string* p :
         {&config.pipeline.detect.cascade_path, &config.source.replay, &config.run.calibration,
          &config.mqtt.ca_file, &config.mqtt.credentials_file, &config.http.token_file}) {
      if (!p->empty() && std::filesystem::path(*p).is_relative()) *p = (base_dir / *p).string();
    }
  }
  if (Status v = ValidateConfig(config); !v) {
    // "detect.min_face_px must be >= 16" -> key 'detect.min_face_px'
    const std::string& m = v.error().message;
    const std::string key = m.substr(0, m.find(' '));
    return Bad(where, key, m.substr(m.find(' ') + 1));
  }
  return config;
}

Result<AppConfig> LoadConfig(const std::filesystem::path& path) {
  auto text = ReadFile(path);
  if (!text) {
    return MakeError(ErrorCode::kInvalidArgument, path.string() + ": cannot read the config file");
  }
  return ParseConfig(*text, path.string(), path.parent_path().empty() ? "." : path.parent_path());
}

}  // namespace stereodist
