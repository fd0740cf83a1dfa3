// The daemon's service side, wired around one run: systemd notification and watchdog,
// periodic status, MQTT publishing, the Prometheus endpoint and SIGHUP reloads.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "stereodist/base/result.h"
#include "stereodist/base/unique_fd.h"
#include "stereodist/capture/frame_source.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/result_consumer.h"
#include "stereodist/service/http_limits.h"
#include "stereodist/service/http_server.h"
#include "stereodist/service/metrics.h"
#include "stereodist/service/mqtt.h"
#include "stereodist/service/notify.h"

namespace stereodist::service {

struct ServiceOptions {
  MqttOptions mqtt;                        // mqtt.url empty: no MQTT
  std::string metrics_listen;              // ADDR:PORT for /metrics; empty: no endpoint
  std::string metrics_flag = "--metrics";  // names metrics_listen in messages
  HttpLimits metrics_limits;               // connections and timeouts of the metrics server
  double status_interval_s = 5.0;          // s; systemd STATUS= and MQTT .../status period

  bool IsValid(std::string* error) const;
};

// Re-reads the configuration (on the status thread, after SIGHUP).
using ReloadFunction = std::function<void()>;

// Threads: Create/Start/Stop from the main thread. OnResult/OnPair/OnIdle from the pipeline
// thread only (they are what the systemd watchdog vouches for). A status thread of its own
// sends STATUS=, MQTT .../status and runs reloads; HTTP handlers run on the server's workers.
class Service : public ResultConsumer {
 public:
  // Validates, binds the metrics address and checks the MQTT settings. Errors are one line
  // naming the flag or key (kInvalidArgument, exit 2). Connects nothing yet.
  static Result<std::unique_ptr<Service>> Create(const ServiceOptions& options);
  ~Service();

  // Starts the status thread, MQTT (in the background) and the metrics server. `source` is
  // read for its counters from other threads; it must outlive Stop(). `stop_fd` (optional): the
  // run's stop event (StopEvent::fd()); STOPPING=1 is sent as soon as it becomes readable.
  void Start(const FrameSource* source, int stop_fd = -1);

  // READY=1: the source is open and streaming (call once the first pair arrived, or the replay
  // is open).
  void Ready();

  // One processed pair, its JSONL object: metrics, MQTT, WATCHDOG=1.
  void OnPair(const FrameResult& result, const std::string& jsonl);
  // As one of the run's consumers: Ready() on the first pair (both cameras stream, or the
  // replay is open), then OnPair() with the pair's JSONL object if MQTT publishes it.
  Status OnResult(const FrameResult& result) override;
  // The pipeline thread waited for a pair and none came (a camera unplugged, a stopped
  // replay): it is alive, so the watchdog is fed; a stalled pipeline calls neither.
  void OnIdle();
  // Test only: after SIGUSR2 (handler installed by Start()) the next OnPair/OnIdle blocks the
  // pipeline thread until the run's stop event, as a deadlock would: WATCHDOG=1 stops, so the
  // systemd watchdog must restart the service (tools/package.sh --check --boot checks it).

  // SIGHUP: from now on SIGHUP sends RELOADING=1, calls `reload` on the status thread, then
  // READY=1. `reload` re-reads the config and calls ApplyReload() with what changed.
  void EnableReload(ReloadFunction reload);
  // Applies what can change at run time (MQTT rate and threshold, status interval).
  void ApplyReload(const ServiceOptions& next);

  // STOPPING=1, MQTT "offline", stops threads and the server. Safe to call twice.
  void Stop();

  // "mqtt: 120 sent, 0 dropped, 35 rate-limited" or "" without MQTT.
  std::string Summary() const;

  ServiceMetrics& metrics() { return metrics_; }
  SystemdNotifier& notifier() { return notifier_; }
  MqttPublisher* mqtt() { return mqtt_.get(); }
  HttpServer* metrics_server() { return http_.get(); }
  // For the runner's queue counters (RunOptions::progress), read by /metrics.
  std::atomic<uint64_t> queue_depth{0};
  std::atomic<uint64_t> queue_dropped{0};

 private:
  explicit Service(ServiceOptions options);
  void StatusLoop();
  void SendStatus();
  void StallForTest();

  ServiceOptions options_;
  SystemdNotifier notifier_;
  ServiceMetrics metrics_;
  std::unique_ptr<MqttPublisher> mqtt_;
  std::unique_ptr<HttpServer> http_;
  const FrameSource* source_ = nullptr;
  ReloadFunction reload_;
  UniqueFd reload_fd_;    // eventfd written by the SIGHUP handler
  UniqueFd stop_fd_;      // eventfd that ends the status thread
  int run_stop_fd_ = -1;  // the run's StopEvent, not owned
  std::atomic<bool> stopping_sent_{false};
  std::thread status_;
  bool started_ = false;
  bool stopped_ = false;
  bool ready_ = false;  // READY=1 sent by OnResult (pipeline thread only)
  std::atomic<double> status_interval_s_;

  // Interval statistics for STATUS= (pipeline thread writes, status thread reads).
  mutable std::mutex mutex_;
  uint64_t pairs_ = 0;
  uint64_t faces_ = 0;
  int last_faces_ = 0;
  double nearest_m_ = -1.0;
  double skew_abs_sum_ms_ = 0.0;
  double cpu_sum_ms_ = 0.0;
  uint64_t last_status_pairs_ = 0;
  double last_status_skew_sum_ms_ = 0.0;
  double last_status_cpu_sum_ms_ = 0.0;
  std::chrono::steady_clock::time_point last_status_time_{};
};

}  // namespace stereodist::service
