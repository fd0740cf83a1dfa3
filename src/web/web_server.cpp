#include "stereodist/web/web_server.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <deque>
#include <fstream>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <tuple>
#include <vector>

#include "stereodist/base/logging.h"
#include "stereodist/io/image_codec.h"
#include "stereodist/service/http_server.h"
#include "stereodist_web_assets.h"  // generated from src/web/assets at build time

namespace stereodist::web {

namespace {

using httplib::Request;
using httplib::Response;

// The page loads only its own script and style, from this server; images (the MJPEG stream
// and the calibration report picture, a data: URL) likewise. No frames, no forms, no plugins.
constexpr const char* kPagePolicy =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

constexpr int kWaitMs = 250;  // ms; every wait in a streaming handler, so Stop() is prompt
// A live-view client with no new frame for this long gets the last one again (see below).
constexpr std::chrono::milliseconds kRepeatAfter{1000};

void CommonHeaders(Response& res) {
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Referrer-Policy", "no-referrer");
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Frame-Options", "DENY");
}

void JsonReply(Response& res, int status, const nlohmann::json& body) {
  res.status = status;
  res.set_content(body.dump() + "\n", "application/json");
}

// The host part of a Host header ("127.0.0.1:9481", "[::1]:9481", "localhost").
std::string HostPart(const std::string& host_header) {
  if (!host_header.empty() && host_header.front() == '[') {
    const size_t close = host_header.find(']');
    return close == std::string::npos ? host_header : host_header.substr(1, close - 1);
  }
  return host_header.substr(0, host_header.find(':'));
}

ViewSide ParseSide(const std::string& s) {
  if (s == "right") return ViewSide::kRight;
  if (s == "both") return ViewSide::kBoth;
  return ViewSide::kLeft;
}

}  // namespace

bool WebOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (!(stream_fps > 0 && stream_fps <= 60)) return fail("http.stream_fps must be in (0, 60]");
  if (stream_width < 160 || stream_width > 1920)
    return fail("http.stream_width must be in [160, 1920]");
  if (jpeg_quality < 1 || jpeg_quality > 100) return fail("http.jpeg_quality must be in [1, 100]");
  if (max_stream_clients < 1 || max_stream_clients > 16)
    return fail("http.max_stream_clients must be in [1, 16]");
  if (max_event_clients < 1 || max_event_clients > 16)
    return fail("http.max_event_clients must be in [1, 16]");
  return limits.IsValid(error);
}

Result<std::string> LoadTokenFile(const std::string& path, const std::string& flag) {
  std::ifstream in(path);
  if (!in) {
    return MakeError(ErrorCode::kInvalidArgument, flag + " " + path + ": cannot read the file");
  }
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.front()))) {
    token.erase(0, 1);
  }
  if (token.size() < 16) {
    return MakeError(ErrorCode::kInvalidArgument,
                     flag + " " + path + ": the token must be at least 16 characters " +
                         "(e.g. `openssl rand -hex 16 > " + path + "`)");
  }
  for (char c : token) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '~' ||
          c == '-')) {
      return MakeError(ErrorCode::kInvalidArgument,
                       flag + " " + path + ": the token may hold only A-Z a-z 0-9 . _ ~ -");
    }
  }
  return token;
}

// Encoded JPEGs of the last few frames, so several clients watching the same view encode
// each frame once. Encoding happens on the server thread that asks first.
struct WebServer::JpegCache {
  using Key = std::tuple<uint64_t, int, int>;  // frame sequence, side, width
  std::mutex mutex;
  std::deque<std::pair<Key, std::shared_ptr<const std::vector<uchar>>>> entries;

  std::shared_ptr<const std::vector<uchar>> Get(const WebFrame& frame, uint64_t seq, ViewSide side,
                                                int width, int quality) {
    const Key key{seq, static_cast<int>(side), width};
    std::lock_guard lock(mutex);
    for (const auto& [k, v] : entries) {
      if (k == key) return v;
    }
    cv::Mat img = frame.Render(side);
    if (img.empty()) return nullptr;
    const int w = std::min(width, side == ViewSide::kBoth ? img.cols : img.cols);
    if (w < img.cols) {
      cv::Mat small;
      cv::resize(img, small, cv::Size(w, std::max(1, img.rows * w / img.cols)), 0, 0,
                 cv::INTER_AREA);
      img = small;
    }
    auto jpeg = std::make_shared<std::vector<uchar>>();
    if (!EncodeJpeg(img, quality, jpeg.get())) return nullptr;
    entries.emplace_back(key, jpeg);
    while (entries.size() > 6) entries.pop_front();
    return jpeg;
  }
};

Result<std::unique_ptr<WebServer>> WebServer::Create(const WebOptions& options,
                                                     WebHandlers handlers) {
  std::string why;
  if (!options.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, why);
  auto address = service::ParseListenAddress(options.listen, "--http");
  if (!address) return address.error();
  std::string token;
  if (!options.token_file.empty()) {
    auto t = LoadTokenFile(options.token_file, "--http-token-file");
    if (!t) return t.error();
    token = *t;
  }
  if (!service::IsLoopbackHost(address->host) && token.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "--http " + options.listen +
                         ": serving off loopback needs --http-token-file FILE (or bind "
                         "127.0.0.1 and use an SSH tunnel)");
  }
  service::HttpServerOptions ho;
  ho.listen = options.listen;
  ho.flag = "--http";
  ho.token = token;
  ho.limits = options.limits;
  // Every stream and event client holds a thread of its own; the server answers the ones
  // over these budgets (503) before they reach a handler.
  ho.stream_paths = {{"/api/events", options.max_event_clients},
                     {"/stream.mjpg", options.max_stream_clients}};
  auto http = service::HttpServer::Create(ho);
  if (!http) return http.error();
  std::unique_ptr<WebServer> w(new WebServer());
  w->options_ = options;
  w->handlers_ = std::move(handlers);
  w->http_ = std::move(*http);
  w->cache_ = std::make_unique<JpegCache>();
  w->RegisterRoutes();
  return w;
}

WebServer::~WebServer() { Stop(); }

void WebServer::Start() { http_->Start(); }

void WebServer::Stop() {
  if (!http_) return;
  frames_.Stop();
  events_.Stop();
  http_->Stop();
}

int WebServer::port() const { return http_->port(); }
std::string WebServer::BaseUrl() const { return http_->BaseUrl(); }
bool WebServer::HasToken() const { return http_->HasToken(); }
std::shared_ptr<const service::HttpStats> WebServer::http_stats() const { return http_->stats(); }

namespace {

// Every request: the Host check on loopback binds, then the token. Runs before routing, so
// a missing token gets 401 even on paths that do not exist. Errors get a plain-text body.
void RegisterGuards(httplib::Server& s, service::HttpServer* http) {
  const bool loopback = http->IsLoopback();
  s.set_pre_routing_handler([http, loopback](const Request& req, Response& res) {
    CommonHeaders(res);
    if (loopback && !service::IsLoopbackHost(HostPart(req.get_header_value("Host")))) {
      JsonReply(res, 403, {{"error", "this server answers only to a loopback Host"}});
      return httplib::Server::HandlerResponse::Handled;
    }
    if (!http->CheckToken(req)) {
      JsonReply(res, 401, {{"error", "token required (?token=... or X-Stereodist-Token)"}});
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  s.set_error_handler([](const Request&, Response& res) {
    CommonHeaders(res);
    if (res.body.empty()) {
      res.set_content(res.status == 404 ? "not found\n" : "error\n", "text/plain");
    }
  });
}

// The page and the two files it loads.
void RegisterAssets(httplib::Server& s) {
  auto asset = [](std::string_view body, const char* type) {
    return [body, type](const Request&, Response& res) {
      res.set_header("Content-Security-Policy", kPagePolicy);
      res.set_content(body.data(), body.size(), type);
    };
  };
  s.Get("/", asset(assets::kIndexHtml, "text/html; charset=utf-8"));
  s.Get("/app.js", asset(assets::kAppJs, "text/javascript; charset=utf-8"));
  s.Get("/style.css", asset(assets::kStyleCss, "text/css; charset=utf-8"));
}

// An event client's next chunk: the lines published since the last one, or after 2 s without
// any a comment that finds clients that went away. False ends the stream.
bool WriteEvents(const service::HttpServer& http, EventHub::Subscription& sub,
                 std::chrono::steady_clock::time_point* last_write, httplib::DataSink& sink) {
  if (http.stopping()) return false;
  std::vector<std::string> lines;
  if (sub.Wait(kWaitMs, &lines)) {
    std::string out;
    for (const std::string& l : lines) out += "data: " + l + "\n\n";
    *last_write = std::chrono::steady_clock::now();
    return sink.write(out.data(), out.size());
  }
  if (http.stopping()) return false;
  if (std::chrono::steady_clock::now() - *last_write > std::chrono::seconds(2)) {
    *last_write = std::chrono::steady_clock::now();
    static const std::string ping = ": ping\n\n";
    return sink.write(ping.data(), ping.size());
  }
  return true;
}

// The assistant's actions: POST runs the handler (when there is one), GET is 405.
void RegisterActions(httplib::Server& s, const WebHandlers& handlers) {
  auto action = [](const std::function<ActionReply(const nlohmann::json&)>* fn) {
    return [fn](const Request& req, Response& res) {
      // A cross-site page can make a browser POST here, but not with a custom header (that
      // needs a CORS preflight, which this server never grants).
      if (req.get_header_value("X-Stereodist-Request") != "1") {
        JsonReply(res, 403, {{"error", "missing header X-Stereodist-Request: 1"}});
        return;
      }
      nlohmann::json body = nlohmann::json::object();
      if (!req.body.empty()) {
        body = nlohmann::json::parse(req.body, nullptr, false);
        if (body.is_discarded() || !body.is_object()) {
          JsonReply(res, 400, {{"error", "the body must be a JSON object"}});
          return;
        }
      }
      ActionReply r = (*fn)(body);
      JsonReply(res, r.status, r.body);
    };
  };
  auto post_only = [](const Request&, Response& res) {
    res.set_header("Allow", "POST");
    JsonReply(res, 405, {{"error", "POST only"}});
  };
  if (handlers.calibrate) {
    s.Post("/api/calibrate", action(&handlers.calibrate));
    s.Get("/api/calibrate", post_only);
  }
  if (handlers.save) {
    s.Post("/api/save", action(&handlers.save));
    s.Get("/api/save", post_only);
  }
}

}  // namespace

// One live-view client: the frames it has seen, its rate cap and the last part it was sent.
struct WebServer::StreamClient {
  StreamClient(WebServer* server, ViewSide side, int width)
      : server(server),
        side(side),
        width(width),
        period(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
            std::chrono::duration<double>(1.0 / server->options_.stream_fps))),
        watch(&server->frames_) {}

  // Writes the client's next part (or waits a little for one). False ends the stream.
  bool WritePart(httplib::DataSink& sink);

  WebServer* const server;
  const ViewSide side;
  const int width;                                   // px of the parts
  const std::chrono::steady_clock::duration period;  // between parts: at most stream_fps a second
  FrameSlot::Watch watch;
  uint64_t seq = 0;
  std::chrono::steady_clock::time_point next{}, sent{};
  bool opened = false;                             // the first boundary is out
  std::shared_ptr<const std::vector<uchar>> jpeg;  // the last part sent, and its frame
  uint64_t frame_id = 0;
};

bool WebServer::StreamClient::WritePart(httplib::DataSink& sink) {
  const service::HttpServer* http = server->http_.get();
  if (http->stopping()) return false;
  if (!opened) {
    opened = true;
    static const std::string open = "--stereodistframe\r\n";
    if (!sink.write(open.data(), open.size())) return false;
  }
  // Rate cap: a client gets at most stream_fps frames; the pipeline is never waited on.
  const auto now = std::chrono::steady_clock::now();
  if (now < next) {
    std::this_thread::sleep_for(std::min<std::chrono::steady_clock::duration>(
        next - now, std::chrono::milliseconds(kWaitMs)));
    return true;
  }
  uint64_t newer = 0;
  auto frame = server->frames_.WaitNewer(seq, kWaitMs, &newer);
  if (http->stopping()) return false;
  if (frame) {
    auto part = server->cache_->Get(*frame, newer, side, width, server->options_.jpeg_quality);
    seq = newer;
    if (!part) return true;
    jpeg = std::move(part);
    frame_id = frame->id();
  } else if (!jpeg || std::chrono::steady_clock::now() - sent < kRepeatAfter) {
    return true;
  }
  // Chromium draws a part only when the next part's headers arrive, so with no new
  // frame (a finished recording, a paused source) the last one is sent again: the
  // page then shows it, not the one before.
  next = std::chrono::steady_clock::now() + period;
  sent = std::chrono::steady_clock::now();
  const std::string head =
      fmt::format("Content-Type: image/jpeg\r\nContent-Length: {}\r\nX-Frame-Id: {}\r\n\r\n",
                  jpeg->size(), frame_id);
  if (!sink.write(head.data(), head.size())) return false;
  if (!sink.write(reinterpret_cast<const char*>(jpeg->data()), jpeg->size())) return false;
  server->parts_sent_.fetch_add(1);
  static const std::string close = "\r\n--stereodistframe\r\n";
  return sink.write(close.data(), close.size());
}

void WebServer::RegisterRoutes() {
  httplib::Server& s = http_->server();
  RegisterGuards(s, http_.get());
  RegisterAssets(s);
  s.Get("/api/status", [this](const Request&, Response& res) { JsonReply(res, 200, Status()); });
  s.Get("/api/events", [this](const Request&, Response& res) { ServeEvents(res); });
  s.Get("/stream.mjpg", [this](const Request& req, Response& res) { ServeStream(req, res); });
  if (handlers_.metrics) {
    s.Get("/metrics", [this](const Request&, Response& res) {
      res.set_content(handlers_.metrics(), "text/plain; version=0.0.4; charset=utf-8");
    });
  }
  RegisterActions(s, handlers_);
}

nlohmann::json WebServer::Status() const {
  nlohmann::json j = handlers_.status ? handlers_.status() : nlohmann::json::object();
  j["server"] = {{"mode", handlers_.mode},
                 {"stream_clients", stream_clients_.load()},
                 {"event_clients", events_.subscribers()},
                 {"view_frames", frames_.put_count()},
                 {"view_frames_dropped", frames_.dropped()},
                 {"jpeg_parts_sent", parts_sent_.load()},
                 {"token_required", http_->HasToken()},
                 {"stream_fps", options_.stream_fps},
                 {"stream_width", options_.stream_width}};
  return j;
}

void WebServer::ServeEvents(Response& res) {
  auto sub = events_.Subscribe(options_.max_event_clients);
  if (!sub) {
    JsonReply(res, 503, {{"error", "too many event clients"}});
    return;
  }
  res.set_header("X-Accel-Buffering", "no");
  auto last_write =
      std::make_shared<std::chrono::steady_clock::time_point>(std::chrono::steady_clock::now());
  const service::HttpServer* http = http_.get();
  res.set_chunked_content_provider(
      "text/event-stream",
      [http, sub, last_write](size_t, httplib::DataSink& sink) {
        return WriteEvents(*http, *sub, last_write.get(), sink);
      },
      [this, sub](bool) { events_.Unsubscribe(sub); });
}

void WebServer::ServeStream(const Request& req, Response& res) {
  const ViewSide side = ParseSide(req.get_param_value("side"));
  int width = options_.stream_width;
  if (req.has_param("width")) {
    try {
      width = std::stoi(req.get_param_value("width"));
    } catch (const std::exception&) {
      JsonReply(res, 400, {{"error", "width must be a number of pixels"}});
      return;
    }
    width = std::clamp(width, 160, 1920);
  }
  if (stream_clients_.fetch_add(1) >= options_.max_stream_clients) {
    stream_clients_.fetch_sub(1);
    JsonReply(res, 503, {{"error", "too many live-view clients"}});
    return;
  }
  auto client = std::make_shared<StreamClient>(this, side, width);
  res.set_chunked_content_provider(
      "multipart/x-mixed-replace; boundary=stereodistframe",
      [client](size_t, httplib::DataSink& sink) { return client->WritePart(sink); },
      [this](bool) { stream_clients_.fetch_sub(1); });
}

}  // namespace stereodist::web
