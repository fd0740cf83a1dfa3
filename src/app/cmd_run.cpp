// `stereodist run`: the headless daemon. Measures each face's distance on every frame pair
// from a frame source and prints one line per pair on stdout.
#include <fmt/format.h>
#include <malloc.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "stereodist/app/commands.h"
#include "stereodist/app/config.h"
#include "stereodist/app/run_service.h"
#include "stereodist/app/source_options.h"
#include "stereodist/base/event.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/output.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/annotate.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/health.h"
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
  std::string format;
  std::string annotate;
  std::string filter;
  std::string mqtt;             // --mqtt URL (mqtt.url)
  std::string metrics;          // --metrics ADDR:PORT (metrics.listen)
  std::string http;             // --http ADDR:PORT (http.listen)
  std::string http_token_file;  // --http-token-file FILE (http.token_file)
  bool force = false;
  CLI::Option* pace_opt = nullptr;
  CLI::Option* fps_opt = nullptr;
};

int Fail(const Error& e) {
  std::fprintf(stderr, "%sstereodist run: error: %s\n", JournalPrefix(spdlog::level::err),
               e.message.c_str());
  return ExitCodeFor(e);
}

// The calibration to use: --calib, the config's run.calibration, or the replayed session's.
Result<fs::path> FindCalibration(const RunFlags& f, const AppConfig& config,
                                 const FrameSource& source) {
  if (!f.calib.empty()) return fs::path(f.calib);
  if (!config.run.calibration.empty()) return fs::path(config.run.calibration);
  if (const Session* s = source.ReplayedSession()) {
    std::error_code ec;
    if (fs::exists(s->dir / "calibration.yaml", ec)) return s->dir / "calibration.yaml";
    if (!s->manifest.calibration.empty()) {
      fs::path p(s->manifest.calibration);
      return p.is_relative() ? s->dir / p : p;
    }
    return MakeError(ErrorCode::kInvalidArgument, (s->dir / "calibration.yaml").string() +
                                                      ": the session has no calibration; pass "
                                                      "--calib FILE");
  }
  return MakeError(ErrorCode::kInvalidArgument, "no calibration: pass --calib FILE");
}

// The annotation folder must be new or empty unless --force.
Status PrepareAnnotateDir(const fs::path& dir, bool force) {
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) {
      return MakeError(ErrorCode::kInvalidArgument, dir.string() + ": --annotate needs a folder");
    }
    if (!force && !fs::is_empty(dir, ec)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       dir.string() + ": folder is not empty (pass --force to overwrite)");
    }
    return OkStatus();
  }
  fs::create_directories(dir, ec);
  if (ec) return MakeError(ErrorCode::kIo, dir.string() + ": cannot create: " + ec.message());
  return OkStatus();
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
  // Configuration: defaults, the file, then flags.
  AppConfig config;
  if (!f.config.empty()) {
    auto loaded = LoadConfig(f.config);
    if (!loaded) return Fail(loaded.error());
    config = std::move(*loaded);
  }
  // Before any flag: what a SIGHUP reload compares the file with (after --format, the unit's
  // `--format jsonl` read as a change of run.format at every reload).
  const AppConfig file_config = config;
  if (!f.format.empty()) config.run.format = f.format;
  if (!f.filter.empty()) config.pipeline.filter.enabled = f.filter == "on";
  if (!f.mqtt.empty()) {
    if (auto u = service::ParseMqttUrl(f.mqtt, "--mqtt"); !u) return Fail(u.error());
    config.mqtt.url = f.mqtt;
  }
  if (!f.metrics.empty()) {
    if (auto a = service::ParseListenAddress(f.metrics, "--metrics"); !a) return Fail(a.error());
    config.metrics.listen = f.metrics;
  }
  if (!f.http.empty()) {
    if (auto a = service::ParseListenAddress(f.http, "--http"); !a) return Fail(a.error());
    config.http.listen = f.http;
  }
  if (!f.http_token_file.empty()) config.http.token_file = f.http_token_file;
  SourceOptions src = f.source;
  // Image sequences and lists are still photographs (they carry no timestamps): every pair is
  // measured (fast, unless --pace says otherwise), gets the complete face search and is measured
  // on its own.
  const std::string selected = src.Selected();
  const bool stills = selected == "images" || selected == "list";
  if (f.pace_opt->count() == 0) src.pace = stills ? "fast" : config.source.pace;
  if (f.fps_opt->count() == 0) src.fps = config.source.fps;
  config.source.pace = src.pace;
  config.source.fps = src.fps;
  if (Status s = ValidateConfig(config); !s) return Fail(s.error());
  // systemd, MQTT and /metrics; binds the metrics port now (in use: exit 2 before any camera).
  auto service = CreateRunService(config);
  if (!service) return Fail(service.error());
  // The web page (--http): binds now too; serves once the run is attached below.
  std::unique_ptr<web::RunPage> page;
  if (!config.http.listen.empty()) {
    service::Service* svc = service->get();
    auto p = web::RunPage::Create(config.http, [svc] { return svc->metrics().Render(); });
    if (!p) return Fail(p.error());
    page = std::move(*p);
    svc->metrics().add_http("http", page->server().http_stats());
  }
  auto format = ParseOutputFormat(config.run.format);
  if (!format) return Fail(format.error());
  src.live = config.capture;
  src.fallback_replay = config.source.replay;

  auto source = OpenSource(src);
  if (!source) return Fail(source.error());
  auto calib_path = FindCalibration(f, config, **source);
  if (!calib_path) return Fail(calib_path.error());
  auto calib = LoadCalibration(*calib_path);
  if (!calib) return Fail(calib.error());
  if (config.run.opencv_threads > 0) cv::setNumThreads(config.run.opencv_threads);
  // The timestamps' offset stored with the calibration (time_offset_ms) is used unless the
  // config fixes one (sync.time_offset_ms: a number).
  PipelineOptions pipeline_options = config.pipeline;
  if (!pipeline_options.sync.time_offset_ms && calib->time_offset_ms) {
    pipeline_options.sync.time_offset_ms = calib->time_offset_ms;
  }
  if (stills) pipeline_options.detect.search_every_frame = true;
  auto pipeline = FacePipeline::Create(*calib, pipeline_options);
  if (!pipeline) return Fail(pipeline.error());
  if (!f.annotate.empty()) {
    if (Status s = PrepareAnnotateDir(f.annotate, f.force); !s) return Fail(s.error());
    (*pipeline)->set_keep_rectified(true);
  }
  const auto& po = (*pipeline)->options();
  spdlog::info(
      "run: {}; calibration {}; depth {:.2f}..{:.2f} m (disparity {:.1f}..{:.1f} px), "
      "faces {}..{} px, filter {}",
      (*source)->Describe(), calib_path->string(), po.depth.min_m, po.depth.max_m,
      (*pipeline)->min_disparity_px(), (*pipeline)->max_disparity_px(), po.detect.min_face_px,
      po.detect.max_face_px, po.filter.enabled ? "on" : "off");

  StopEvent stop;
  StopOnSignals(&stop);
  RunOptions ro;
  ro.newest_only = (*source)->IsLive() || src.pace == "realtime";
  ro.max_frames = src.max_frames;
  ro.on_idle = [&] { (*service)->OnIdle(); };
  ro.queue_depth = &(*service)->queue_depth;
  ro.queue_dropped = &(*service)->queue_dropped;
  const bool publish_jsonl = (*service)->mqtt() != nullptr;
  bool ready = false;
  bool annotate_failed = false;
  // JSONL with sync on: a time offset event first, at once when it is put to use (or fixed),
  // and every 2 s while it changes.
  std::string offset_printed, offset_state;
  int64_t offset_event_ns = 0;
  DisparityHealthWatch health;
  auto sink = [&](const FrameResult& r) -> Status {
    // A closed or full stdout (| head, > /dev/full) ends the run with "stdout: ..." and exit 1.
    const std::string line = FormatResult(r, *format);
    if (Status s = WriteStdoutLine(line); !s) return s;
    if (*format == OutputFormat::kJsonl && r.sync_mode != SyncMode::kOff) {
      const TimeOffsetEstimate& o = r.time_offset;
      const std::string now =
          fmt::format("{:.3f} {:.3f} {}", o.offset_ms, o.sigma_ms, TimeOffsetStateName(o));
      if (offset_printed.empty() || offset_state != TimeOffsetStateName(o) ||
          (now != offset_printed && r.t_ns - offset_event_ns >= 2'000'000'000)) {
        if (Status s = WriteStdoutLine(FormatTimeOffsetEvent(r)); !s) return s;
        offset_printed = now;
        offset_state = TimeOffsetStateName(o);
        offset_event_ns = r.t_ns;
      }
    }
    if (!ready) {
      (*service)->Ready();  // the first pair: both cameras stream, or the replay is open
      ready = true;
    }
    if (health.Observe(r)) {
      spdlog::warn("{}", NoDisparityWarning(health.pairs(), health.measured(), po.depth.min_m,
                                            po.depth.max_m, (*pipeline)->min_disparity_px(),
                                            (*pipeline)->max_disparity_px()));
    }
    (*service)->OnPair(r, publish_jsonl ? FormatJsonl(r) : std::string());
    if (page) page->OnResult(r, *format == OutputFormat::kJsonl ? &line : nullptr);
    if (!f.annotate.empty() && !annotate_failed) {
      if (Status s = WriteAnnotation(f.annotate, r, f.force); !s) {
        spdlog::error("--annotate: {} (no more annotations written)", s.error().message);
        annotate_failed = true;
      }
    }
    return OkStatus();
  };
  EnableConfigReload(service->get(), f.config, file_config);
  (*service)->Start(source->get(), stop.fd());
  FrameSource* run_source = source->get();
  if (page) run_source = page->Attach(source->get(), *calib, (*pipeline)->rectifier());
  // To save CPU the pipeline decodes only the rows of the right frames it reads, and the left
  // frames into its own reused buffer (where the source can leave them: a replay). The web
  // page's frame tap does not pass this on: with --http its live view gets whole frames.
  run_source->DeferRightDecoding();
  run_source->DeferLeftDecoding();
  auto summary = RunPipeline(run_source, pipeline->get(), ro, sink, &stop);
  if (page) page->Stop();
  (*service)->Stop();
  if (!summary) return Fail(summary.error());
  const char* info = JournalPrefix(spdlog::level::info);
  std::fprintf(stderr, "%s%s\n", info, FormatSummary(*summary).c_str());
  if (po.sync.mode != SyncMode::kOff) {
    const TimeOffsetEstimate& o = (*pipeline)->time_offset();
    std::fprintf(stderr, "%ssync: mode %s, time_offset_ms %.3f +- %.3f (%s, %d face samples)\n",
                 info, SyncModeName(po.sync.mode), o.offset_ms, o.sigma_ms, TimeOffsetStateName(o),
                 o.samples);
  }
  // The calibration's share of sigma is systematic: every pair of this run has the same error
  // from it, which no averaging over pairs removes.
  const CalibrationUncertainty& cu = calib->uncertainty;
  std::fprintf(stderr,
               "%scalibration: %s (%s): +- %.1f mm at 1 m, +- %.1f mm at 2 m (1 sigma, the same "
               "for every pair; in sigma_m, and alone in sigma_calib_m)\n",
               info, cu.SourceName(), cu.method.empty() ? "no estimate needed" : cu.method.c_str(),
               1e3 * cu.DepthSigmaM(1.0, calib->FocalPx() * calib->BaselineM()),
               1e3 * cu.DepthSigmaM(2.0, calib->FocalPx() * calib->BaselineM()));
  if (const std::string s = (*service)->Summary(); !s.empty())
    std::fprintf(stderr, "%s%s\n", info, s.c_str());
  if (summary->error) return Fail(*summary->error);
  return 0;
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
