// The web page of the rig (`--http ADDR:PORT`): one static page, its live view (MJPEG), the
// results as server-sent events, a status document, and the calibration assistant's actions,
// served from the shared HTTP server of the service module.
//
// Routes (contracts):
//   GET  /              the page (plus /app.js, /style.css it loads)
//   GET  /api/status    JSON status (WebHandlers::status, plus a "server" section)
//   GET  /api/events    text/event-stream, one `data:` line per published line
//   GET  /stream.mjpg   multipart/x-mixed-replace JPEGs; ?side=left|right|both, ?width=PX;
//                       at most stream_fps parts/s, the last frame again after 1 s without
//                       a new one (a browser draws a part only when the next one starts)
//   GET  /metrics       Prometheus text (WebHandlers::metrics; 404 without it)
//   POST /api/calibrate, POST /api/save   the assistant's actions (404 without them; GET: 405)
// Everything else is 404. When the server has a token (required off loopback), every route
// needs it (?token=, "Authorization: Bearer", or "X-Stereodist-Token"). POSTs also need the
// header "X-Stereodist-Request: 1" (a cross-site form cannot send it). On a loopback bind the
// Host header must name a loopback host (DNS rebinding).
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/service/http_limits.h"
#include "stereodist/web/event_hub.h"
#include "stereodist/web/frame_slot.h"
#include "stereodist/web/web_options.h"

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace stereodist::service {
class HttpServer;
}

namespace stereodist::web {

// An action's answer: HTTP status and JSON body.
struct ActionReply {
  int status = 200;
  nlohmann::json body = nlohmann::json::object();
};

// What the page serves beyond frames and events. Each is called on a server thread, so it
// must be thread-safe; an empty function disables its route.
struct WebHandlers {
  std::string mode = "run";                // "run" or "calibration": which parts the page shows
  std::function<nlohmann::json()> status;  // GET /api/status
  std::function<std::string()> metrics;    // GET /metrics, Prometheus text format 0.0.4
  std::function<ActionReply(const nlohmann::json& body)> calibrate;  // POST /api/calibrate
  std::function<ActionReply(const nlohmann::json& body)> save;       // POST /api/save
};

// Reads a token file: the first line, trimmed; at least 16 characters of [A-Za-z0-9._~-].
// Errors name `flag` and the file (kInvalidArgument: exit 2).
Result<std::string> LoadTokenFile(const std::string& path, const std::string& flag);

// Created and controlled from one thread (Create, Start, Stop); frames() and events() are
// safe from any thread.
class WebServer {
 public:
  // Checks the options, reads the token file, refuses a bind off loopback without a token,
  // binds, and registers the routes. Errors are one line naming --http / --http-token-file
  // (kInvalidArgument: exit 2), also "address in use".
  static Result<std::unique_ptr<WebServer>> Create(const WebOptions& options, WebHandlers handlers);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  void Start();
  // Ends streams and joins the server; safe to call twice.
  void Stop();

  FrameSlot& frames() { return frames_; }
  EventHub& events() { return events_; }

  int port() const;
  std::string BaseUrl() const;  // "http://127.0.0.1:9481"
  bool HasToken() const;
  uint64_t jpeg_parts_sent() const { return parts_sent_.load(); }
  // The connection counters of the server (for /metrics).
  std::shared_ptr<const service::HttpStats> http_stats() const;

 private:
  WebServer() = default;
  void RegisterRoutes();
  nlohmann::json Status() const;                                          // GET /api/status
  void ServeEvents(httplib::Response& res);                               // GET /api/events
  void ServeStream(const httplib::Request& req, httplib::Response& res);  // GET /stream.mjpg
  struct StreamClient;

  WebOptions options_;
  WebHandlers handlers_;
  std::unique_ptr<service::HttpServer> http_;
  FrameSlot frames_;
  EventHub events_;
  std::atomic<int> stream_clients_{0};
  std::atomic<uint64_t> parts_sent_{0};
  struct JpegCache;
  std::unique_ptr<JpegCache> cache_;
};

}  // namespace stereodist::web
