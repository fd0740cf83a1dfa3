// The web server's contracts and security through a real HTTP client on loopback.
#include "stereodist/web/web_server.h"

#include <gtest/gtest.h>
#include <httplib.h>

#include <atomic>
#include <fstream>
#include <thread>

#include "test_util.h"
#include "web_test_util.h"

namespace stereodist::web {
namespace {

namespace fs = std::filesystem;

class Grey : public WebFrame {
 public:
  explicit Grey(uint64_t id, cv::Scalar bgr = cv::Scalar(40, 90, 200)) : id_(id), bgr_(bgr) {}
  uint64_t id() const override { return id_; }
  cv::Mat Render(ViewSide side) const override {
    return cv::Mat(120, side == ViewSide::kBoth ? 320 : 160, CV_8UC3, bgr_);
  }

 private:
  uint64_t id_;
  cv::Scalar bgr_;
};

// A large noisy frame (1920x1080: a JPEG of about a megabyte), so that a client that stops
// reading fills the socket buffers after a few parts.
class Noise : public WebFrame {
 public:
  explicit Noise(uint64_t id) : id_(id) {}
  uint64_t id() const override { return id_; }
  cv::Mat Render(ViewSide) const override {
    static const cv::Mat noise = [] {
      cv::Mat m(1080, 1920, CV_8UC3);
      cv::randu(m, cv::Scalar::all(0), cv::Scalar::all(255));
      return m;
    }();
    return noise;
  }

 private:
  uint64_t id_;
};

constexpr const char* kToken = "0123456789abcdef0123";

class WebServerTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::TempDir("web_server"); }
  void TearDown() override { EXPECT_TRUE(testing::RemoveTree(dir_)) << dir_; }

  std::unique_ptr<WebServer> Make(const std::string& token = "") {
    WebOptions o;
    o.listen = "127.0.0.1:0";
    o.max_stream_clients = 2;
    o.max_event_clients = 1;
    o.stream_fps = 50;
    if (!token.empty()) {
      o.token_file = (dir_ / "token").string();
      std::ofstream(o.token_file) << token << "\n";
    }
    WebHandlers h;
    h.status = [] { return nlohmann::json{{"answer", 42}}; };
    h.metrics = [] { return std::string("# TYPE x counter\nx_total 1\n"); };
    h.calibrate = [this](const nlohmann::json& b) {
      ++calibrations_;
      return ActionReply{200, {{"echo", b}}};
    };
    h.save = [](const nlohmann::json&) { return ActionReply{409, {{"exists", true}}}; };
    auto w = WebServer::Create(o, h);
    EXPECT_TRUE(w) << w.error().message;
    if (!w) return nullptr;
    (*w)->Start();
    return std::move(*w);
  }

  fs::path dir_;
  std::atomic<int> calibrations_{0};
};

TEST(WebOptions, DefaultsAreValidAndBadValuesNameTheKey) {
  std::string why;
  EXPECT_TRUE(WebOptions().IsValid(&why)) << why;
  WebOptions o;
  o.stream_fps = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why.rfind("http.stream_fps", 0), 0u) << why;
  o = WebOptions();
  o.max_stream_clients = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why.rfind("http.max_stream_clients", 0), 0u) << why;
}

TEST_F(WebServerTest, ServesThePageWithAContentSecurityPolicy) {
  auto w = Make();
  ASSERT_TRUE(w);
  httplib::Client c("127.0.0.1", w->port());
  auto r = c.Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(r->body.find("<title>stereodist</title>"), std::string::npos);
  const std::string csp = r->get_header_value("Content-Security-Policy");
  EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << csp;
  EXPECT_NE(csp.find("script-src 'self'"), std::string::npos) << csp;
  EXPECT_EQ(r->get_header_value("X-Content-Type-Options"), "nosniff");
  for (const char* asset : {"/app.js", "/style.css"}) {
    auto a = c.Get(asset);
    ASSERT_TRUE(a);
    EXPECT_EQ(a->status, 200) << asset;
    EXPECT_GT(a->body.size(), 500u) << asset;
  }
  auto s = c.Get("/api/status");
  ASSERT_TRUE(s);
  auto j = nlohmann::json::parse(s->body);
  EXPECT_EQ(j["answer"], 42);
  EXPECT_EQ(j["server"]["mode"], "run");
  auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_EQ(m->body, "# TYPE x counter\nx_total 1\n");
  EXPECT_NE(m->get_header_value("Content-Type").find("text/plain"), std::string::npos);
}

TEST_F(WebServerTest, EverythingElseIs404IncludingTraversal) {
  auto w = Make();
  ASSERT_TRUE(w);
  httplib::Client c("127.0.0.1", w->port());
  for (const char* path :
       {"/nope", "/../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/assets/../CMakeLists.txt",
        "/app.js/../../../etc/passwd", "/index.html", "/src/web/assets/app.js", "//etc/passwd",
        "/api/", "/api/status/../../etc/passwd", "/stream.mjpg/..%2f..%2fetc%2fpasswd"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404) << path;
    EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
  }
  auto p = c.Post("/api/status", "{}", "application/json");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->status, 404);
}

TEST_F(WebServerTest, ActionsArePostOnlyWithTheRequestHeader) {
  auto w = Make();
  ASSERT_TRUE(w);
  httplib::Client c("127.0.0.1", w->port());
  for (const char* path : {"/api/calibrate", "/api/save"}) {
    auto g = c.Get(path);
    ASSERT_TRUE(g);
    EXPECT_EQ(g->status, 405) << path;
    EXPECT_EQ(g->get_header_value("Allow"), "POST");
  }
  EXPECT_EQ(calibrations_, 0);
  // A cross-site form post has no custom header.
  auto bare = c.Post("/api/calibrate", "{}", "application/json");
  ASSERT_TRUE(bare);
  EXPECT_EQ(bare->status, 403);
  EXPECT_EQ(calibrations_, 0);
  httplib::Headers h = {{"X-Stereodist-Request", "1"}};
  auto bad = c.Post("/api/calibrate", h, "not json", "application/json");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  auto ok = c.Post("/api/calibrate", h, R"({"a": 1})", "application/json");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(nlohmann::json::parse(ok->body)["echo"]["a"], 1);
  EXPECT_EQ(calibrations_, 1);
}

TEST_F(WebServerTest, WithATokenEveryRouteNeedsIt) {
  auto w = Make(kToken);
  ASSERT_TRUE(w);
  EXPECT_TRUE(w->HasToken());
  httplib::Client c("127.0.0.1", w->port());
  for (const char* path :
       {"/", "/api/status", "/api/events", "/stream.mjpg", "/metrics", "/nope"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 401) << path;
  }
  auto wrong = c.Get(std::string("/api/status?token=") + "0123456789abcdef0124");
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 401);
  httplib::Headers h = {{"X-Stereodist-Request", "1"}};
  auto post = c.Post("/api/calibrate", h, "{}", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 401);
  EXPECT_EQ(calibrations_, 0);

  auto q = c.Get(std::string("/api/status?token=") + kToken);
  ASSERT_TRUE(q);
  EXPECT_EQ(q->status, 200);
  auto page = c.Get(std::string("/?token=") + kToken);
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  httplib::Headers th = {{"X-Stereodist-Request", "1"}, {"X-Stereodist-Token", kToken}};
  auto ok = c.Post("/api/calibrate", th, "{}", "application/json");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(calibrations_, 1);
}

TEST_F(WebServerTest, LoopbackBindAnswersOnlyToALoopbackHost) {
  auto w = Make();
  ASSERT_TRUE(w);
  httplib::Client c("127.0.0.1", w->port());
  // A page on evil.example that resolves its name to 127.0.0.1 (DNS rebinding).
  auto r = c.Get("/api/status", {{"Host", "evil.example:" + std::to_string(w->port())}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  auto ok = c.Get("/api/status", {{"Host", "localhost:" + std::to_string(w->port())}});
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
}

TEST_F(WebServerTest, RefusesBadBindsAndTokenFilesWithOneLine) {
  WebOptions o;
  o.listen = "0.0.0.0:0";
  auto open = WebServer::Create(o, {});
  ASSERT_FALSE(open);
  EXPECT_EQ(open.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(open.error().message.find("--http-token-file"), std::string::npos)
      << open.error().message;
  o.listen = "127.0.0.1:99999";
  auto port = WebServer::Create(o, {});
  ASSERT_FALSE(port);
  EXPECT_NE(port.error().message.find("--http"), std::string::npos);
  o.listen = "127.0.0.1:0";
  o.token_file = (dir_ / "missing").string();
  auto missing = WebServer::Create(o, {});
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("--http-token-file"), std::string::npos);
  std::ofstream(dir_ / "short") << "abc\n";
  o.token_file = (dir_ / "short").string();
  auto shortt = WebServer::Create(o, {});
  ASSERT_FALSE(shortt);
  EXPECT_NE(shortt.error().message.find("16 characters"), std::string::npos);
  for (const auto& e : {open.error(), port.error(), missing.error(), shortt.error()}) {
    EXPECT_EQ(e.message.find('\n'), std::string::npos) << e.message;
  }
  // A port in use.
  auto first = Make();
  ASSERT_TRUE(first);
  o.token_file.clear();
  o.listen = "127.0.0.1:" + std::to_string(first->port());
  auto busy = WebServer::Create(o, {});
  ASSERT_FALSE(busy);
  EXPECT_NE(busy.error().message.find("in use"), std::string::npos) << busy.error().message;
}

// Reads a multipart stream for `ms` and counts its JPEG parts.
int CountParts(int port, const std::string& path, int ms, std::string* first_part = nullptr) {
  httplib::Client c("127.0.0.1", port);
  std::string data;
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  c.Get(path, [&](const char* d, size_t n) {
    data.append(d, n);
    return std::chrono::steady_clock::now() < end;
  });
  int parts = 0;
  for (size_t p = data.find("Content-Type: image/jpeg"); p != std::string::npos;
       p = data.find("Content-Type: image/jpeg", p + 1)) {
    ++parts;
  }
  if (first_part) *first_part = data.substr(0, 200);
  return parts;
}

TEST_F(WebServerTest, StreamsJpegPartsAtMostAtTheConfiguredRateAndCapsClients) {
  auto w = Make();
  ASSERT_TRUE(w);
  std::atomic<bool> stop{false};
  std::thread producer([&] {
    for (uint64_t i = 1; !stop; ++i) {
      if (w->frames().watched()) w->frames().Put(std::make_shared<Grey>(i));
      std::this_thread::sleep_for(std::chrono::milliseconds(2));  // 500 frames/s offered
    }
  });
  std::string head;
  std::atomic<int> a{0}, b{0}, third_status{0};
  std::thread ca([&] { a = CountParts(w->port(), "/stream.mjpg", 1000, &head); });
  std::thread cb([&] { b = CountParts(w->port(), "/stream.mjpg?side=both&width=200", 1000); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  {
    httplib::Client c("127.0.0.1", w->port());
    auto r = c.Get("/stream.mjpg");
    third_status = r ? r->status : -1;
  }
  ca.join();
  cb.join();
  stop = true;
  producer.join();
  EXPECT_EQ(third_status, 503) << "max_stream_clients is 2";
  // 50 frames/s cap for one second (with scheduling slack), never the 500 offered.
  EXPECT_GE(a, 10);
  EXPECT_LE(a, 60);
  EXPECT_GE(b, 10);
  EXPECT_LE(b, 60);
  EXPECT_EQ(head.rfind("--stereodistframe\r\nContent-Type: image/jpeg\r\n", 0), 0u) << head;
  EXPECT_GT(w->frames().dropped(), 0u);
}

// Slow clients get fewer frames, never a stall: with both live-view clients and the event
// client connected and not reading (their server threads blocked in a socket write), the
// producer (the pipeline thread's calls) hands over 300 frames and 300 lines without waiting.
// Nothing here depends on timing: a producer that waited for a client would never finish.
TEST_F(WebServerTest, StalledClientsNeverHoldUpTheProducer) {
  auto w = Make();
  ASSERT_TRUE(w);
  std::atomic<bool> release{false};
  std::atomic<int> reading{0};
  // Each client takes its first bytes, then reads nothing until released.
  auto stalled = [&](const std::string& path) {
    httplib::Client c("127.0.0.1", w->port());
    c.set_read_timeout(60, 0);
    bool first = true;
    c.Get(path, [&](const char*, size_t) {
      if (first) ++reading;
      first = false;
      while (!release) std::this_thread::sleep_for(std::chrono::milliseconds(10));
      return false;
    });
  };
  std::vector<std::thread> clients;
  clients.emplace_back(stalled, "/stream.mjpg?width=1920");
  clients.emplace_back(stalled, "/stream.mjpg?side=both&width=1920");
  clients.emplace_back(stalled, "/api/events");
  auto cleanup = [&] {
    release = true;
    w->Stop();
    for (auto& t : clients) t.join();
  };
  const std::string line = "{\"pad\": \"" + std::string(2000, 'x') + "\"}";
  // Offer frames until both live-view threads are stuck: a frame left untaken for a second
  // (an idle stream thread takes a new frame within 1/stream_fps = 20 ms).
  uint64_t id = 0;
  bool stuck = false;
  for (int i = 0; i < 60 && !stuck; ++i) {
    const uint64_t dropped = w->frames().dropped();
    w->frames().Put(std::make_shared<Noise>(++id));
    w->events().Publish(line);
    std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    w->frames().Put(std::make_shared<Noise>(++id));
    stuck = reading == 3 && w->frames().watchers() == 2 && w->frames().dropped() > dropped;
  }
  if (!stuck) {
    cleanup();
    FAIL() << "the live-view clients never stalled (" << reading << " reading, "
           << w->jpeg_parts_sent() << " parts sent)";
  }
  const uint64_t dropped_before = w->frames().dropped();
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (int i = 0; i < 300; ++i) {
      if (w->frames().watched()) w->frames().Put(std::make_shared<Noise>(++id));
      if (w->events().has_subscribers()) w->events().Publish(line);
    }
    done = true;
  });
  for (int i = 0; i < 3000 && !done; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(done) << "the producer waited for a stalled client";
  // The stalled threads took (almost) none of them: replaced in the slot, i.e. dropped for
  // the view, not for the pipeline.
  EXPECT_GE(w->frames().dropped() - dropped_before, 290u);
  EXPECT_EQ(w->frames().watchers(), 2);
  EXPECT_EQ(w->events().subscribers(), 1);
  cleanup();
  producer.join();
}

// Each part is closed by the boundary as soon as it is sent (a client that reads parts by
// boundaries has the frame at once, not when the next one comes).
TEST_F(WebServerTest, EachJpegPartIsClosedByTheBoundaryAtOnce) {
  auto w = Make();
  ASSERT_TRUE(w);
  std::string data;
  std::atomic<bool> closed{false};
  std::thread client([&] {
    httplib::Client c("127.0.0.1", w->port());
    c.Get("/stream.mjpg", [&](const char* d, size_t n) {
      data.append(d, n);
      const size_t h = data.find("\r\n\r\n");
      const size_t len = data.find("Content-Length: ");
      if (h == std::string::npos || len == std::string::npos) return true;
      const size_t body = h + 4 + std::stoul(data.substr(len + 16));
      closed = data.size() >= body + 21;
      return !closed;
    });
  });
  for (int i = 0; i < 500 && !w->frames().watched(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(w->frames().watched());
  w->frames().Put(std::make_shared<Grey>(7));  // one frame, then nothing
  client.join();
  ASSERT_TRUE(closed) << data.substr(0, 200);
  EXPECT_EQ(data.substr(data.size() - 21), "\r\n--stereodistframe\r\n");
  EXPECT_NE(data.find("X-Frame-Id: 7\r\n"), std::string::npos);
}

// The page shows the newest frame, also when no other follows it (a finished recording's
// last pair): Chromium draws a part only once the next part's headers arrive, so the server
// sends the last frame again after a second without a new one.
TEST_F(WebServerTest, TheBrowserShowsTheLastFrameSent) {
  testing::Chromium chrome;
  std::string why;
  if (!chrome.Start(dir_, &why)) GTEST_SKIP() << "chromium cannot start here: " << why;
  auto w = Make();
  ASSERT_TRUE(w);
  const std::string s = chrome.OpenPage(w->BaseUrl() + "/");
  ASSERT_FALSE(s.empty()) << chrome.last_error();
  for (int i = 0; i < 3000 && !w->frames().watched(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(w->frames().watched()) << "the page never opened the live view";
  // The view's centre pixel, as the page draws it (BGR of the frame: 40, 90, 200 -> RGB).
  const std::string pixel = R"JS((() => {
      const v = document.getElementById('view');
      if (!(v.naturalWidth > 0)) return {waiting: 'no picture'};
      const c = document.createElement('canvas');
      c.width = v.naturalWidth; c.height = v.naturalHeight;
      const g = c.getContext('2d');
      g.drawImage(v, 0, 0);
      const d = g.getImageData(c.width >> 1, c.height >> 1, 1, 1).data;
      return {rgb: [d[0], d[1], d[2]]};
    })())JS";
  w->frames().Put(std::make_shared<Grey>(1));
  std::string last;
  auto first = chrome.PollValue(s, pixel, 30000, &last);
  ASSERT_TRUE(first) << last;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  w->frames().Put(std::make_shared<Grey>(2, cv::Scalar(200, 60, 20)));  // then nothing
  auto second = chrome.PollValue(
      s,
      "(() => { const p = " + pixel + "; return p.rgb && p.rgb[2] > 150 ? p : {waiting: p}; })()",
      10000, &last);
  EXPECT_TRUE(second) << "the page still shows the frame before the last: " << last;
}

TEST_F(WebServerTest, EventsCarryEachPublishedLine) {
  auto w = Make();
  ASSERT_TRUE(w);
  std::string data;
  std::thread client([&] {
    httplib::Client c("127.0.0.1", w->port());
    c.Get("/api/events", [&](const char* d, size_t n) {
      data.append(d, n);
      return data.find("{\"n\": 3}") == std::string::npos;
    });
  });
  for (int i = 0; i < 200 && !w->events().has_subscribers(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(w->events().has_subscribers());
  // A second client is over the cap of 1.
  {
    httplib::Client c("127.0.0.1", w->port());
    auto r = c.Get("/api/events");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 503);
  }
  for (int i = 1; i <= 3; ++i) w->events().Publish("{\"n\": " + std::to_string(i) + "}");
  client.join();
  EXPECT_NE(data.find("data: {\"n\": 1}\n\ndata: {\"n\": 2}\n\ndata: {\"n\": 3}\n\n"),
            std::string::npos)
      << data;
}

TEST_F(WebServerTest, StopEndsOpenStreamsPromptly) {
  auto w = Make();
  ASSERT_TRUE(w);
  std::thread client([&] { CountParts(w->port(), "/stream.mjpg", 20000); });
  std::thread events([&] {
    httplib::Client c("127.0.0.1", w->port());
    c.Get("/api/events", [](const char*, size_t) { return true; });
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = std::chrono::steady_clock::now();
  w->Stop();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  client.join();
  events.join();
  EXPECT_LT(s, 3.0);
}

}  // namespace
}  // namespace stereodist::web
