#include "stereodist/service/service.h"

#include <fmt/format.h>
#include <poll.h>
#include <signal.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <nlohmann/json.hpp>

#include "stereodist/base/logging.h"
#include "stereodist/base/thread_name.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/pipeline/output.h"

namespace stereodist::service {
namespace {

std::atomic<int> g_reload_fd{-1};
std::atomic<bool> g_stall_requested{false};

void HandleSigusr2(int) { g_stall_requested.store(true); }

void HandleSighup(int) {
  const int fd = g_reload_fd.load();
  if (fd < 0) return;
  const uint64_t one = 1;
  [[maybe_unused]] ssize_t n = ::write(fd, &one, sizeof(one));  // async-signal-safe
}

void Poke(int fd) {
  const uint64_t one = 1;
  [[maybe_unused]] ssize_t n = ::write(fd, &one, sizeof(one));
}

void Drain(int fd) {
  uint64_t value = 0;
  [[maybe_unused]] ssize_t n = ::read(fd, &value, sizeof(value));
}

}  // namespace

bool ServiceOptions::IsValid(std::string* error) const {
  if (!(status_interval_s >= 0.2 && status_interval_s <= 3600)) {
    *error = "service.status_interval_s must be in [0.2, 3600]";
    return false;
  }
  if (!mqtt.url.empty() && !mqtt.IsValid(error)) return false;
  return true;
}

Result<std::unique_ptr<Service>> Service::Create(const ServiceOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);
  std::unique_ptr<Service> s(new Service(options));
  if (!options.mqtt.url.empty()) {
    auto mqtt = MqttPublisher::Create(options.mqtt);
    if (!mqtt) return mqtt.error();
    s->mqtt_ = std::move(*mqtt);
  }
  if (!options.metrics_listen.empty()) {
    HttpServerOptions ho;
    ho.listen = options.metrics_listen;
    ho.flag = options.metrics_flag;
    ho.limits = options.metrics_limits;
    auto http = HttpServer::Create(ho);
    if (!http) return http.error();
    s->http_ = std::move(*http);
    ServeMetrics(s->http_.get(), &s->metrics_);
    s->metrics_.add_http("metrics", s->http_->stats());
  }
  ExternalCounters ext;
  Service* self = s.get();
  ext.queue_depth = [self] { return self->queue_depth.load(); };
  ext.queue_dropped = [self] { return self->queue_dropped.load(); };
  if (MqttPublisher* m = s->mqtt_.get()) {
    ext.mqtt_sent = [m] { return m->counts().sent; };
    ext.mqtt_dropped = [m] { return m->counts().dropped; };
    ext.mqtt_connected = [m] { return m->connected(); };
  }
  s->metrics_.set_external(std::move(ext));
  return s;
}

Service::Service(ServiceOptions options)
    : options_(std::move(options)),
      reload_fd_(::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)),
      stop_fd_(::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)),
      status_interval_s_(options_.status_interval_s) {}

Service::~Service() { Stop(); }

void Service::Start(const FrameSource* source, int stop_fd) {
  if (started_) return;
  started_ = true;
  run_stop_fd_ = stop_fd;
  source_ = source;
  metrics_.set_source(source);
  last_status_time_ = std::chrono::steady_clock::now();
  struct sigaction sa {};
  sa.sa_handler = HandleSigusr2;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGUSR2, &sa, nullptr);
  if (mqtt_) mqtt_->Start();
  if (http_) {
    http_->Start();
    spdlog::info("metrics: serving {}/metrics", http_->BaseUrl());
  }
  status_ = std::thread([this] {
    SetThreadName("sd-status");
    StatusLoop();
  });
}

void Service::Ready() {
  notifier_.Ready();
  SendStatus();
}

Status Service::OnResult(const FrameResult& r) {
  if (!ready_) {
    Ready();
    ready_ = true;
  }
  OnPair(r, mqtt_ ? FormatJsonl(r) : std::string());
  return OkStatus();
}

void Service::OnPair(const FrameResult& r, const std::string& jsonl) {
  metrics_.Record(r);
  if (mqtt_) mqtt_->OnPair(r, jsonl);
  {
    std::lock_guard lock(mutex_);
    ++pairs_;
    faces_ += r.faces.size();
    last_faces_ = static_cast<int>(r.faces.size());
    nearest_m_ = -1.0;
    for (const FaceMeasurement& f : r.faces) {
      if (nearest_m_ < 0 || f.depth_m < nearest_m_) nearest_m_ = f.depth_m;
    }
    skew_abs_sum_ms_ += std::abs(r.skew_ms);
    cpu_sum_ms_ += r.times.total_cpu_ns * 1e-6;
  }
  if (g_stall_requested.load()) StallForTest();
  notifier_.Watchdog();
}

void Service::OnIdle() {
  if (g_stall_requested.load()) StallForTest();
  notifier_.Watchdog();
}

void Service::StallForTest() {
  spdlog::warn(
      "SIGUSR2 (test only): the pipeline thread stalls now, as if deadlocked; "
      "the systemd watchdog should restart the service");
  pollfd p{run_stop_fd_, POLLIN, 0};
  while (::poll(&p, 1, -1) < 0 && errno == EINTR) {
  }
  g_stall_requested.store(false);
}

void Service::EnableReload(ReloadFunction reload) {
  reload_ = std::move(reload);
  g_reload_fd.store(reload_fd_.get());
  struct sigaction sa {};
  sa.sa_handler = HandleSighup;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGHUP, &sa, nullptr);
}

void Service::ApplyReload(const ServiceOptions& next) {
  if (mqtt_) {
    if (next.mqtt.max_rate_hz != options_.mqtt.max_rate_hz ||
        next.mqtt.nearest_threshold_m != options_.mqtt.nearest_threshold_m) {
      mqtt_->SetRate(next.mqtt.max_rate_hz, next.mqtt.nearest_threshold_m);
      spdlog::info("reload: mqtt.max_rate_hz {} -> {}, mqtt.nearest_threshold_m {} -> {} (applied)",
                   options_.mqtt.max_rate_hz, next.mqtt.max_rate_hz,
                   options_.mqtt.nearest_threshold_m, next.mqtt.nearest_threshold_m);
    }
    options_.mqtt.max_rate_hz = next.mqtt.max_rate_hz;
    options_.mqtt.nearest_threshold_m = next.mqtt.nearest_threshold_m;
  }
  if (next.status_interval_s != options_.status_interval_s) {
    spdlog::info("reload: service.status_interval_s {} -> {} (applied)", options_.status_interval_s,
                 next.status_interval_s);
    options_.status_interval_s = next.status_interval_s;
    status_interval_s_ = next.status_interval_s;
  }
}

void Service::Stop() {
  if (stopped_) return;
  stopped_ = true;
  if (!stopping_sent_.exchange(true)) notifier_.Stopping();
  if (reload_) {
    g_reload_fd.store(-1);
    signal(SIGHUP, SIG_IGN);  // a late SIGHUP during shutdown must not kill the process
  }
  if (status_.joinable()) {
    Poke(stop_fd_.get());
    status_.join();
    // A last status with the final counts: a run shorter than one status interval would
    // otherwise only ever report the zeros of the READY status.
    if (source_) SendStatus();
  }
  if (http_) http_->Stop();
  if (mqtt_) mqtt_->Stop();
  metrics_.set_source(nullptr);
}

std::string Service::Summary() const {
  if (!mqtt_) return "";
  const MqttCounts c = mqtt_->counts();
  return fmt::format("mqtt: {} sent, {} dropped, {} rate-limited, {} connection(s)", c.sent,
                     c.dropped, c.rate_limited, c.connects);
}

void Service::StatusLoop() {
  auto next = std::chrono::steady_clock::now() +
              std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                  std::chrono::duration<double>(status_interval_s_.load()));
  for (;;) {
    const auto now = std::chrono::steady_clock::now();
    const int timeout_ms = static_cast<int>(std::max<int64_t>(
        0, std::chrono::duration_cast<std::chrono::milliseconds>(next - now).count()));
    // The run's stop event is level-triggered: watched only until STOPPING=1 went out.
    const bool watch_run_stop = run_stop_fd_ >= 0 && !stopping_sent_.load();
    pollfd fds[3] = {{stop_fd_.get(), POLLIN, 0},
                     {reload_fd_.get(), POLLIN, 0},
                     {watch_run_stop ? run_stop_fd_ : -1, POLLIN, 0}};
    const int r = ::poll(fds, 3, std::min(timeout_ms, 1000));
    if (r < 0 && errno != EINTR) break;
    if (fds[0].revents & POLLIN) break;
    if (watch_run_stop && (fds[2].revents & POLLIN) && !stopping_sent_.exchange(true)) {
      notifier_.Stopping();
    }
    if (fds[1].revents & POLLIN) {
      Drain(reload_fd_.get());
      if (reload_) {
        notifier_.Reloading();
        spdlog::info("reload: SIGHUP, re-reading the configuration");
        try {
          reload_();
        } catch (const std::exception& e) {
          spdlog::error("reload failed: {} (keeping the running configuration)", e.what());
        }
        notifier_.Ready();
      }
    }
    if (std::chrono::steady_clock::now() >= next) {
      SendStatus();
      next = std::chrono::steady_clock::now() +
             std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                 std::chrono::duration<double>(status_interval_s_.load()));
    }
  }
}

void Service::SendStatus() {
  const auto now = std::chrono::steady_clock::now();
  uint64_t pairs, faces, d_pairs;
  int last_faces;
  double nearest, skew_ms = 0, cpu_ms = 0, fps = 0;
  {
    std::lock_guard lock(mutex_);
    pairs = pairs_;
    faces = faces_;
    last_faces = last_faces_;
    nearest = nearest_m_;
    d_pairs = pairs_ - last_status_pairs_;
    const double dt = std::chrono::duration<double>(now - last_status_time_).count();
    if (d_pairs > 0) {
      skew_ms = (skew_abs_sum_ms_ - last_status_skew_sum_ms_) / static_cast<double>(d_pairs);
      cpu_ms = (cpu_sum_ms_ - last_status_cpu_sum_ms_) / static_cast<double>(d_pairs);
    }
    if (dt > 0) fps = static_cast<double>(d_pairs) / dt;
    last_status_pairs_ = pairs_;
    last_status_skew_sum_ms_ = skew_abs_sum_ms_;
    last_status_cpu_sum_ms_ = cpu_sum_ms_;
    last_status_time_ = now;
  }
  SourceStats st;
  std::optional<LiveStats> live;
  if (source_) {
    st = source_->Stats();
    live = source_->LiveDetails();
  }
  const uint64_t dropped = st.frames_dropped + queue_dropped.load();
  std::string face_text = last_faces == 0
                              ? "no face"
                              : fmt::format("{} face(s), nearest {:.3f} m", last_faces, nearest);
  std::string cameras;
  if (live) {
    cameras = fmt::format(", cameras {}/{}", live->cameras[0].streaming ? "up" : "DOWN",
                          live->cameras[1].streaming ? "up" : "DOWN");
  }
  notifier_.Status(fmt::format(
      "{:.1f} fps, {}, skew {:.2f} ms, {} dropped, {} decode failures, CPU {:.1f} ms/pair{}", fps,
      face_text, skew_ms, dropped, st.decode_failures, cpu_ms, cameras));
  if (mqtt_) {
    nlohmann::json j;
    j["pairs"] = pairs;
    j["faces"] = faces;
    j["fps"] = std::round(fps * 10) / 10;
    j["skew_ms"] = std::round(skew_ms * 100) / 100;
    j["dropped"] = dropped;
    j["decode_failures"] = st.decode_failures;
    j["cpu_ms_per_pair"] = std::round(cpu_ms * 100) / 100;
    j["nearest_m"] = nearest < 0 ? nlohmann::json(nullptr) : nlohmann::json(nearest);
    nlohmann::json cams = nlohmann::json::array();
    for (int c = 0; c < 2; ++c) {
      nlohmann::json cam;
      cam["name"] = c == 0 ? "left" : "right";
      if (live) {
        cam["streaming"] = live->cameras[c].streaming;
        cam["frames"] = live->cameras[c].frames;
        cam["faults"] = live->cameras[c].faults;
        cam["reopens"] = live->cameras[c].reopens;
      } else {
        cam["streaming"] = source_ != nullptr;
        cam["frames"] = st.pairs_delivered;
        cam["faults"] = 0;
        cam["reopens"] = 0;
      }
      cams.push_back(cam);
    }
    j["cameras"] = cams;
    const MqttCounts c = mqtt_->counts();
    j["mqtt"] = {{"sent", c.sent}, {"dropped", c.dropped}};
    mqtt_->Publish("status", j.dump());
  }
}

}  // namespace stereodist::service
