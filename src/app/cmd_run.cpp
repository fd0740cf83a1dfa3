// `stereodist run`: the headless daemon. Measures each face's distance on every frame pair
// from a frame source and prints one line per pair on stdout.
#include <malloc.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/app/commands.h"
#include "stereodist/app/config.h"
#include "stereodist/app/run_service.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/pipeline/consumers.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/output.h"
#include "stereodist/pipeline/runner.h"
#include "stereodist/web/run_monitor.h"

namespace stereodist {

namespace {

namespace fs = std::filesystem;

struct RunFlags {
  SourceOptions source;
  std::string calib;
  std::string config;
  std::string format;  // --format (run.format)
  std::string annotate;
  std::string filter;           // --filter on|off (filter.enabled)
  std::string mqtt;             // --mqtt URL (mqtt.url)
  std::string metrics;          // --metrics ADDR:PORT (metrics.listen)
  std::string http;             // --http ADDR:PORT (http.listen)
  std::string http_token_file;  // --http-token-file FILE (http.token_file)
  bool force = false;
  CLI::Option* pace_opt = nullptr;  // --pace (source.pace), when given
  CLI::Option* fps_opt = nullptr;   // --fps (source.fps), when given
};

// What `run` does, resolved from the defaults, the config file and the flags, and validated
// once, before anything is opened.
struct RunPlan {
  AppConfig config;       // the defaults, then the file, then the flags
  AppConfig file_config;  // the file alone: what a SIGHUP reload compares the file with
  SourceOptions source;   // the source flags, completed from the config
  OutputFormat format = OutputFormat::kText;
  // Image sequences and lists are still photographs (they carry no timestamps): every pair is
  // measured (fast, unless --pace says otherwise), gets the complete face search and is
  // measured on its own.
  bool stills = false;
};

// What is opened for a run, in the order that refuses bad input (a port in use, a missing
// calibration) before any camera streams.
struct RunParts {
  std::unique_ptr<service::Service> service;  // systemd, MQTT, /metrics
  std::unique_ptr<web::RunPage> page;         // --http
  std::unique_ptr<FrameSource> source;
  fs::path calib_path;
  StereoCalibration calib;
  std::unique_ptr<FacePipeline> pipeline;
  std::unique_ptr<Annotator> annotator;  // --annotate
};

int Fail(const Error& e) {
  std::fprintf(stderr, "%sstereodist run: error: %s\n", JournalPrefix(spdlog::level::err),
               e.message.c_str());
  return ExitCodeFor(e);
}

// The flags of `run` that set a config key, applied in this order over the file.
std::vector<KeyOverride> FlagOverrides(const RunFlags& f) {
  std::vector<KeyOverride> out;
  auto add = [&out](const char* key, const char* flag, const std::string& value) {
    if (!value.empty()) out.push_back({key, flag, value});
  };
  add("run.format", "--format", f.format);
  add("filter.enabled", "--filter", f.filter);
  add("mqtt.url", "--mqtt", f.mqtt);
  add("metrics.listen", "--metrics", f.metrics);
  add("http.listen", "--http", f.http);
  add("http.token_file", "--http-token-file", f.http_token_file);
  if (f.pace_opt->count() > 0) add("source.pace", "--pace", f.source.pace);
  if (f.fps_opt->count() > 0) add("source.fps", "--fps", YamlNumber(f.source.fps));
  return out;
}

Result<RunPlan> ResolveRun(const RunFlags& f) {
  RunPlan plan;
  if (!f.config.empty()) {
    auto loaded = LoadConfig(f.config);
    if (!loaded) return loaded.error();
    plan.file_config = std::move(*loaded);
  }
  const std::string selected = f.source.Selected();
  plan.stills = selected == "images" || selected == "list";
  AppConfig base = plan.file_config;
  if (plan.stills) base.source.pace = "fast";  // unless --pace
  auto config = ApplyOverrides(std::move(base), FlagOverrides(f));
  if (!config) return config.error();
  plan.config = std::move(*config);
  auto format = ParseOutputFormat(plan.config.run.format);
  if (!format) return format.error();
  plan.format = *format;
  plan.source = f.source;
  plan.source.pace = plan.config.source.pace;
  plan.source.fps = plan.config.source.fps;
  plan.source.live = plan.config.capture;
  plan.source.fallback_replay = plan.config.source.replay;
  return plan;
}

// The pipeline's options: the config's, the calibration's time offset unless the config fixes
// one (sync.time_offset_ms: a number), and the complete search on every still.
PipelineOptions PipelineOptionsFor(const RunPlan& plan, const StereoCalibration& calib) {
  PipelineOptions o = plan.config.pipeline;
  if (!o.sync.time_offset_ms && calib.time_offset_ms) o.sync.time_offset_ms = calib.time_offset_ms;
  if (plan.stills) o.detect.search_every_frame = true;
  return o;
}

// The service, the web page, the source, the calibration, the pipeline and the annotation
// folder; each failure is one line (exit 2 for bad input).
Result<RunParts> OpenRunParts(const RunPlan& plan, const RunFlags& f) {
  RunParts parts;
  // systemd, MQTT and /metrics; binds the metrics port now (in use: exit 2 before any camera).
  auto service = CreateRunService(plan.config);
  if (!service) return service.error();
  parts.service = std::move(*service);
  // The web page (--http): binds now too; serves once the run is attached.
  if (!plan.config.http.listen.empty()) {
    service::Service* svc = parts.service.get();
    auto page = web::RunPage::Create(plan.config.http, [svc] { return svc->metrics().Render(); });
    if (!page) return page.error();
    parts.page = std::move(*page);
    svc->metrics().add_http("http", parts.page->server().http_stats());
  }
  auto source = OpenSource(plan.source);
  if (!source) return source.error();
  parts.source = std::move(*source);
  auto calib_path =
      ResolveCalibration(f.calib, plan.config.run.calibration, parts.source->ReplayedSession());
  if (!calib_path) return calib_path.error();
  parts.calib_path = *calib_path;
  auto calib = LoadCalibration(parts.calib_path);
  if (!calib) return calib.error();
  parts.calib = std::move(*calib);
  if (plan.config.run.opencv_threads > 0) cv::setNumThreads(plan.config.run.opencv_threads);
  auto pipeline = FacePipeline::Create(parts.calib, PipelineOptionsFor(plan, parts.calib));
  if (!pipeline) return pipeline.error();
  parts.pipeline = std::move(*pipeline);
  if (!f.annotate.empty()) {
    auto annotator = Annotator::Create(f.annotate, f.force);
    if (!annotator) return annotator.error();
    parts.annotator = std::move(*annotator);
    parts.pipeline->set_keep_rectified(true);
  }
  return parts;
}

// The closing lines on stderr: the summary, the time offset found, the calibration's share of
// sigma and the service's counts.
void PrintRunReport(const RunSummary& summary, const RunParts& parts) {
  const char* info = JournalPrefix(spdlog::level::info);
  std::fprintf(stderr, "%s%s\n", info, FormatSummary(summary).c_str());
  const PipelineOptions& po = parts.pipeline->options();
  if (po.sync.mode != SyncMode::kOff) {
    const TimeOffsetEstimate& o = parts.pipeline->time_offset();
    std::fprintf(stderr, "%ssync: mode %s, time_offset_ms %.3f +- %.3f (%s, %d face samples)\n",
                 info, SyncModeName(po.sync.mode), o.offset_ms, o.sigma_ms, TimeOffsetStateName(o),
                 o.samples);
  }
  // The calibration's share of sigma is systematic: every pair of this run has the same error
  // from it, which no averaging over pairs removes.
  const StereoCalibration& calib = parts.calib;
  const CalibrationUncertainty& cu = calib.uncertainty;
  std::fprintf(stderr,
               "%scalibration: %s (%s): +- %.1f mm at 1 m, +- %.1f mm at 2 m (1 sigma, the same "
               "for every pair; in sigma_m, and alone in sigma_calib_m)\n",
               info, cu.SourceName(), cu.method.empty() ? "no estimate needed" : cu.method.c_str(),
               1e3 * cu.DepthSigmaM(1.0, calib.FocalPx() * calib.BaselineM()),
               1e3 * cu.DepthSigmaM(2.0, calib.FocalPx() * calib.BaselineM()));
  if (const std::string s = parts.service->Summary(); !s.empty()) {
    std::fprintf(stderr, "%s%s\n", info, s.c_str());
  }
}

// Wires the parts together, runs the pipeline until the source ends or a signal, and reports.
int RunWired(const RunPlan& plan, const RunFlags& f, RunParts& parts) {
  const FacePipeline& pipeline = *parts.pipeline;
  const PipelineOptions& po = pipeline.options();
  spdlog::info(
      "run: {}; calibration {}; depth {:.2f}..{:.2f} m (disparity {:.1f}..{:.1f} px), "
      "faces {}..{} px, filter {}",
      parts.source->Describe(), parts.calib_path.string(), po.depth.min_m, po.depth.max_m,
      pipeline.min_disparity_px(), pipeline.max_disparity_px(), po.detect.min_face_px,
      po.detect.max_face_px, po.filter.enabled ? "on" : "off");
  // Each pair reaches its consumers in this order: its line (and time offset event) on stdout
  // first, then the service (READY=1 on the first), the warning, the page, the annotation.
  OutputLines lines(plan.format);
  TimeOffsetEvents offsets;
  HealthWarning health(po.depth.min_m, po.depth.max_m, pipeline.min_disparity_px(),
                       pipeline.max_disparity_px());
  std::vector<ResultConsumer*> consumers = {&lines};
  if (plan.format == OutputFormat::kJsonl) consumers.push_back(&offsets);
  consumers.push_back(parts.service.get());
  consumers.push_back(&health);
  if (parts.page) consumers.push_back(parts.page.get());
  if (parts.annotator) consumers.push_back(parts.annotator.get());

  StopEvent stop;
  StopOnSignals(&stop);
  service::Service& service = *parts.service;
  RunOptions ro;
  ro.newest_only = parts.source->IsLive() || plan.source.pace == "realtime";
  ro.max_frames = plan.source.max_frames;
  ro.on_idle = [&service] { service.OnIdle(); };
  ro.queue_depth = &service.queue_depth;
  ro.queue_dropped = &service.queue_dropped;
  EnableConfigReload(&service, f.config, plan.file_config);
  service.Start(parts.source.get(), stop.fd());
  FrameSource* run_source = parts.source.get();
  if (parts.page) run_source = parts.page->Attach(run_source, parts.calib, pipeline.rectifier());
  // To save CPU the pipeline decodes only the rows of the right frames it reads, and the left
  // frames into its own reused buffer (where the source can leave them: a replay). The web
  // page's frame tap does not pass this on: with --http its live view gets whole frames.
  run_source->DeferRightDecoding();
  run_source->DeferLeftDecoding();
  auto summary = RunPipeline(run_source, parts.pipeline.get(), ro, consumers, &stop);
  if (parts.page) parts.page->Stop();
  service.Stop();
  if (!summary) return Fail(summary.error());
  PrintRunReport(*summary, parts);
  if (summary->error) return Fail(*summary->error);
  return 0;
}

int Run(const RunFlags& f) {
  // Blocks of 256 kB and more (frame-sized images, the disparity and matching workspaces, the
  // rectification maps) get mappings of their own, given back to the kernel when freed. By
  // default glibc raises that threshold to the largest such block freed so far (the
  // rectification's float maps at start-up, 3.7 MB each at 1280x720), and then serves them
  // from the arenas, where the holes they leave as buffers grow are never given back: the
  // 720p daemon's peak RSS was 10 MB higher. Per pair almost nothing is that large (the
  // workspaces keep their buffers), so this costs no page faults in steady state.
  mallopt(M_MMAP_THRESHOLD, 256 * 1024);
  auto plan = ResolveRun(f);
  if (!plan) return Fail(plan.error());
  auto parts = OpenRunParts(*plan, f);
  if (!parts) return Fail(parts.error());
  return RunWired(*plan, f, *parts);
}

}  // namespace

void RegisterRunCommand(CLI::App& app, int* exit_code) {
  auto flags = std::make_shared<RunFlags>();
  auto* sub = app.add_subcommand(
      "run", "Measure the distance of every face, per frame pair, from cameras or a replay");
  AddSourceFlags(sub, &flags->source);
  flags->pace_opt = sub->get_option("--pace");
  flags->fps_opt = sub->get_option("--fps");
  sub->add_option("--calib", flags->calib,
                  "Calibration file (default: run.calibration, or the replayed session's "
                  "calibration.yaml)");
  sub->add_option("--config", flags->config, "Config file (see config/stereodist.yaml)");
  sub->add_option("--format", flags->format, "Output: text (default) or jsonl")
      ->check(CLI::IsMember({"text", "jsonl"}));
  sub->add_option("--annotate", flags->annotate,
                  "Write the rectified left frames with faces and distances drawn to DIR");
  sub->add_option("--filter", flags->filter,
                  "Temporal depth filter: on or off (config filter.enabled)")
      ->check(CLI::IsMember({"on", "off"}));
  sub->add_flag("--force", flags->force, "Overwrite files in the --annotate folder");
  sub->add_option("--mqtt", flags->mqtt,
                  "Publish to an MQTT broker: mqtt://HOST[:PORT] or mqtts://HOST[:PORT] "
                  "(config mqtt.*; credentials only from mqtt.credentials_file)");
  sub->add_option("--metrics", flags->metrics,
                  "Serve Prometheus /metrics on ADDR:PORT, e.g. 127.0.0.1:9480 (config "
                  "metrics.listen)");
  sub->add_option("--http", flags->http,
                  "Serve the web page (live view, distances) on ADDR:PORT, e.g. "
                  "127.0.0.1:8480 (config http.listen; off loopback needs --http-token-file)");
  sub->add_option("--http-token-file", flags->http_token_file,
                  "File holding the web page's access token (config http.token_file)");
  sub->callback([flags, exit_code] { *exit_code = Run(*flags); });
}

}  // namespace stereodist
