#include "stereodist/service/metrics.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "stereodist/capture/live_source.h"
#include "stereodist/service/http_server.h"

namespace stereodist::service {
namespace {

constexpr const char* kStageNames[5] = {"rectify", "detect", "disparity", "other", "total"};

std::vector<double> StageBounds() {
  return {0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0};
}

// Prometheus wants Go-style floats: "+Inf", "NaN", and enough digits to round-trip.
std::string Num(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  return fmt::format("{}", v);
}

void Family(std::string* out, const char* name, const char* type, const char* help) {
  *out += fmt::format("# HELP {} {}\n# TYPE {} {}\n", name, help, name, type);
}

void Sample(std::string* out, const std::string& name, const std::string& labels, double v) {
  if (labels.empty()) {
    *out += fmt::format("{} {}\n", name, Num(v));
  } else {
    *out += fmt::format("{}{{{}}} {}\n", name, labels, Num(v));
  }
}

void Sample(std::string* out, const std::string& name, const std::string& labels, uint64_t v) {
  if (labels.empty()) {
    *out += fmt::format("{} {}\n", name, v);
  } else {
    *out += fmt::format("{}{{{}}} {}\n", name, labels, v);
  }
}

// The per-camera families: live counters, or for a replay what its source counts.
void RenderCameraFamilies(std::string* out_ptr, const SourceStats& st,
                          const std::optional<LiveStats>& live, bool has_source) {
  std::string& out = *out_ptr;
  Family(&out, "stereodist_frames_total", "counter",
         "Frames received per camera (a replay counts delivered pairs for both).");
  for (int c = 0; c < 2; ++c) {
    const uint64_t n = live ? live->cameras[c].frames : st.pairs_delivered;
    Sample(&out, "stereodist_frames_total", c == 0 ? "camera=\"left\"" : "camera=\"right\"", n);
  }
  Family(&out, "stereodist_frames_dropped_total", "counter",
         "Frames dropped per camera: driver sequence gaps, no partner in time, camera lost.");
  for (int c = 0; c < 2; ++c) {
    uint64_t n = 0;
    if (live) {
      n = live->cameras[c].sequence_gaps + live->cameras[c].unpartnered +
          live->cameras[c].discarded;
    }
    Sample(&out, "stereodist_frames_dropped_total", c == 0 ? "camera=\"left\"" : "camera=\"right\"",
           n);
  }
  Family(&out, "stereodist_decode_failures_total", "counter",
         "Frames that could not be decoded (skipped).");
  for (int c = 0; c < 2; ++c) {
    const uint64_t n = live ? live->cameras[c].decode_failures : (c == 0 ? st.decode_failures : 0);
    Sample(&out, "stereodist_decode_failures_total",
           c == 0 ? "camera=\"left\"" : "camera=\"right\"", n);
  }
  Family(&out, "stereodist_camera_reopens_total", "counter",
         "Successful camera restarts after an unplug, error or stall.");
  for (int c = 0; c < 2; ++c) {
    Sample(&out, "stereodist_camera_reopens_total", c == 0 ? "camera=\"left\"" : "camera=\"right\"",
           live ? live->cameras[c].reopens : uint64_t{0});
  }
  Family(&out, "stereodist_camera_streaming", "gauge", "1 while the camera delivers frames.");
  for (int c = 0; c < 2; ++c) {
    const uint64_t on = live ? live->cameras[c].streaming : (has_source ? 1 : 0);
    Sample(&out, "stereodist_camera_streaming", c == 0 ? "camera=\"left\"" : "camera=\"right\"",
           on);
  }
}

// The HTTP servers' connection and request counters, one sample per server.
void RenderHttpFamilies(
    std::string* out_ptr,
    const std::vector<std::pair<std::string, std::shared_ptr<const HttpStats>>>& http) {
  std::string& out = *out_ptr;
  struct HttpFamily {
    const char* name;
    const char* type;
    const char* help;
    const std::atomic<uint64_t> HttpStats::*field;
  };
  static constexpr HttpFamily kHttp[] = {
      {"stereodist_http_connections_open", "gauge", "HTTP connections open now.", &HttpStats::open},
      {"stereodist_http_connections_accepted_total", "counter", "HTTP connections accepted.",
       &HttpStats::accepted},
      {"stereodist_http_connections_refused_total", "counter",
       "HTTP connections refused at once: a connection cap was reached and none was idle.",
       &HttpStats::refused},
      {"stereodist_http_connections_dropped_idle_total", "counter",
       "Idle HTTP connections closed to make room for a new one (a connection cap).",
       &HttpStats::dropped_idle},
      {"stereodist_http_connections_timed_out_total", "counter",
       "HTTP connections closed because their request did not arrive within "
       "http.header_timeout_ms.",
       &HttpStats::timed_out},
      {"stereodist_http_requests_total", "counter", "HTTP requests handed to a handler thread.",
       &HttpStats::requests},
  };
  if (!http.empty()) {
    for (const HttpFamily& f : kHttp) {
      Family(&out, f.name, f.type, f.help);
      for (const auto& [server, stats] : http) {
        Sample(&out, f.name, fmt::format("server=\"{}\"", server), ((*stats).*f.field).load());
      }
    }
  }
}

}  // namespace

Histogram::Histogram(std::vector<double> upper_bounds)
    : bounds_(std::move(upper_bounds)), counts_(bounds_.size() + 1, 0) {}

void Histogram::Observe(double value) {
  size_t i = 0;
  while (i < bounds_.size() && value > bounds_[i]) ++i;
  ++counts_[i];
  ++count_;
  sum_ += value;
}

void Histogram::Render(const std::string& name, const std::string& labels, std::string* out) const {
  const std::string sep = labels.empty() ? "" : labels + ",";
  uint64_t cumulative = 0;
  for (size_t i = 0; i <= bounds_.size(); ++i) {
    cumulative += counts_[i];
    const std::string le = i < bounds_.size() ? Num(bounds_[i]) : "+Inf";
    *out += fmt::format("{}_bucket{{{}le=\"{}\"}} {}\n", name, sep, le, cumulative);
  }
  Sample(out, name + "_sum", labels, sum_);
  Sample(out, name + "_count", labels, count_);
}

ServiceMetrics::ServiceMetrics()
    : skew_({0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1}),
      stages_{Histogram(StageBounds()), Histogram(StageBounds()), Histogram(StageBounds()),
              Histogram(StageBounds()), Histogram(StageBounds())} {}

void ServiceMetrics::set_source(const FrameSource* source) {
  std::lock_guard lock(mutex_);
  source_ = source;
}

void ServiceMetrics::set_external(ExternalCounters external) {
  std::lock_guard lock(mutex_);
  external_ = std::move(external);
}

void ServiceMetrics::Record(const FrameResult& r) {
  std::lock_guard lock(mutex_);
  ++pairs_;
  faces_ += r.faces.size();
  pairs_with_face_ += !r.faces.empty();
  cpu_s_ += r.times.total_cpu_ns * 1e-9;
  skew_.Observe(std::abs(r.skew_ms) * 1e-3);
  const int64_t ns[5] = {r.times.rectify_ns, r.times.detect_ns, r.times.disparity_ns,
                         r.times.other_ns, r.times.total_ns};
  for (int i = 0; i < 5; ++i) stages_[i].Observe(ns[i] * 1e-9);
  last_faces_ = static_cast<int>(r.faces.size());
  if (!r.faces.empty()) {
    const FaceMeasurement* nearest = &r.faces.front();
    for (const FaceMeasurement& f : r.faces) {
      if (f.depth_m < nearest->depth_m) nearest = &f;
    }
    last_depth_m_ = nearest->depth_m;
    last_sigma_m_ = nearest->sigma_m;
  }
}

void ServiceMetrics::add_http(std::string server, std::shared_ptr<const HttpStats> stats) {
  std::lock_guard lock(mutex_);
  http_.emplace_back(std::move(server), std::move(stats));
}

std::string ServiceMetrics::Render() const {
  std::lock_guard lock(mutex_);
  std::string out;
  out.reserve(8192);

  SourceStats st;
  std::optional<LiveStats> live;
  if (source_) {
    st = source_->Stats();
    live = source_->LiveDetails();
  }
  RenderCameraFamilies(&out, st, live, source_ != nullptr);
  Family(&out, "stereodist_pairs_dropped_total", "counter",
         "Pairs dropped before processing: by the source and by the pipeline queue.");
  const uint64_t queue_dropped = external_.queue_dropped ? external_.queue_dropped() : 0;
  Sample(&out, "stereodist_pairs_dropped_total", "", st.frames_dropped + queue_dropped);
  Family(&out, "stereodist_pairs_processed_total", "counter", "Frame pairs processed.");
  Sample(&out, "stereodist_pairs_processed_total", "", pairs_);
  Family(&out, "stereodist_pairs_with_face_total", "counter",
         "Frame pairs in which at least one face was measured.");
  Sample(&out, "stereodist_pairs_with_face_total", "", pairs_with_face_);
  Family(&out, "stereodist_faces_total", "counter", "Face measurements reported.");
  Sample(&out, "stereodist_faces_total", "", faces_);
  Family(&out, "stereodist_pipeline_cpu_seconds_total", "counter",
         "CPU time of the pipeline thread spent processing pairs.");
  Sample(&out, "stereodist_pipeline_cpu_seconds_total", "", cpu_s_);
  Family(&out, "stereodist_queue_depth", "gauge", "Pairs waiting for the pipeline.");
  Sample(&out, "stereodist_queue_depth", "",
         external_.queue_depth ? external_.queue_depth() : uint64_t{0});
  Family(&out, "stereodist_faces", "gauge", "Faces in the last processed pair.");
  Sample(&out, "stereodist_faces", "", static_cast<uint64_t>(last_faces_));
  Family(&out, "stereodist_last_face_distance_meters", "gauge",
         "Depth of the nearest face in the last pair that had one (NaN before the first).");
  Sample(&out, "stereodist_last_face_distance_meters", "",
         last_depth_m_ < 0 ? std::numeric_limits<double>::quiet_NaN() : last_depth_m_);
  Family(&out, "stereodist_last_face_sigma_meters", "gauge",
         "Standard uncertainty of that depth (NaN before the first face).");
  Sample(&out, "stereodist_last_face_sigma_meters", "",
         last_sigma_m_ < 0 ? std::numeric_limits<double>::quiet_NaN() : last_sigma_m_);
  Family(&out, "stereodist_pair_skew_seconds", "histogram",
         "Absolute timestamp difference between the left and right frame of a pair.");
  skew_.Render("stereodist_pair_skew_seconds", "", &out);
  Family(&out, "stereodist_stage_seconds", "histogram",
         "Wall time per processed pair, per pipeline stage (total: the whole pair).");
  for (int i = 0; i < 5; ++i) {
    stages_[i].Render("stereodist_stage_seconds", fmt::format("stage=\"{}\"", kStageNames[i]),
                      &out);
  }
  Family(&out, "stereodist_mqtt_messages_sent_total", "counter",
         "MQTT messages handed to the broker connection.");
  Sample(&out, "stereodist_mqtt_messages_sent_total", "",
         external_.mqtt_sent ? external_.mqtt_sent() : uint64_t{0});
  Family(&out, "stereodist_mqtt_messages_dropped_total", "counter",
         "MQTT messages dropped by the bounded queue (broker slow or away).");
  Sample(&out, "stereodist_mqtt_messages_dropped_total", "",
         external_.mqtt_dropped ? external_.mqtt_dropped() : uint64_t{0});
  Family(&out, "stereodist_mqtt_connected", "gauge", "1 while connected to the MQTT broker.");
  Sample(&out, "stereodist_mqtt_connected", "",
         static_cast<uint64_t>(external_.mqtt_connected && external_.mqtt_connected()));
  RenderHttpFamilies(&out, http_);
  return out;
}

void ServeMetrics(HttpServer* http, const ServiceMetrics* metrics) {
  http->server().Get("/metrics", [metrics](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics->Render(), "text/plain; version=0.0.4; charset=utf-8");
  });
}

}  // namespace stereodist::service
