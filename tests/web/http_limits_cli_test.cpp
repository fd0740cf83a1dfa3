// The page's server under hostile clients, end to end: `stereodist run --replay config/demo
// --loop --http 127.0.0.1:0` with hundreds of connections that send half a request and go
// silent, or open the event stream and never read. Meanwhile /api/status and /metrics must
// answer within 0.5 s, and the pipeline must process as many pairs, at the same CPU time per
// pair, as with no client. CPU per pair is the pipeline thread's own CPU time (the metric
// stereodist_pipeline_cpu_seconds_total), which a loaded machine changes far less than wall
// time; the noise it has here is measured by two windows without clients, before and after.
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <regex>

#include "http_get.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist::testing {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const std::string kDemo = std::string(STEREODIST_SOURCE_DIR) + "/config/demo";
constexpr double kAnswerWithinS = 0.5;
// The widest relative difference in pairs/s and CPU/pair accepted between a window with
// clients and the mean of the two without: twice the difference those two show, and never
// less than this floor (two quiet windows can agree by chance).
constexpr double kNoiseFloor = 0.25;

// One loopback connection held open by the test.
class Socket {
 public:
  explicit Socket(int port, int rcvbuf = 0) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    if (rcvbuf > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(static_cast<uint16_t>(port));
    ok_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
  }
  ~Socket() { ::close(fd_); }
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;
  bool Send(const std::string& s) {
    return ok_ && ::send(fd_, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
  }

 private:
  int fd_;
  bool ok_ = false;
};

// Holds `n` connections that each sent the first half of a request.
std::vector<std::unique_ptr<Socket>> HalfRequests(int port, int n) {
  std::vector<std::unique_ptr<Socket>> out;
  for (int i = 0; i < n; ++i) {
    out.push_back(std::make_unique<Socket>(port));
    out.back()->Send("GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ");
  }
  return out;
}

// Holds `n` connections that asked for the event stream and never read (a small receive
// buffer, so the server's writes back up as early as they can).
std::vector<std::unique_ptr<Socket>> SilentEventClients(int port, int n) {
  std::vector<std::unique_ptr<Socket>> out;
  for (int i = 0; i < n; ++i) {
    out.push_back(std::make_unique<Socket>(port, 4096));
    out.back()->Send("GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  }
  return out;
}

double MetricValue(const std::string& text, const std::string& name) {
  std::smatch m;
  const std::regex re("\n" + name + " ([0-9.eE+-]+)\n");
  return std::regex_search(text, m, re) ? std::stod(m[1]) : NAN;
}

// The pipeline over a stretch of time, from two scrapes of /metrics.
struct Window {
  double pairs_per_s = 0;
  double cpu_ms_per_pair = 0;
  double worst_status_s = 0;   // slowest /api/status answer during the window
  double worst_metrics_s = 0;  // slowest /metrics answer
};

// Measures `seconds` of the run, asking /api/status and /metrics every 100 ms meanwhile.
Window Measure(int port, double seconds) {
  std::string first, last;
  Window w;
  w.worst_metrics_s = TimeGet(port, "/metrics", &first);
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < std::chrono::duration<double>(seconds)) {
    w.worst_status_s = std::max(w.worst_status_s, TimeGet(port, "/api/status"));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  w.worst_metrics_s = std::max(w.worst_metrics_s, TimeGet(port, "/metrics", &last));
  const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
  const double pairs = MetricValue(last, "stereodist_pairs_processed_total") -
                       MetricValue(first, "stereodist_pairs_processed_total");
  const double cpu = MetricValue(last, "stereodist_pipeline_cpu_seconds_total") -
                     MetricValue(first, "stereodist_pipeline_cpu_seconds_total");
  w.pairs_per_s = pairs / dt;
  w.cpu_ms_per_pair = pairs > 0 ? 1000 * cpu / pairs : NAN;
  return w;
}

// Polls /metrics until the server holds `n` connections (5 s at most).
bool WaitForOpen(int port, double n, std::string* metrics) {
  const auto end = Clock::now() + std::chrono::seconds(5);
  while (Clock::now() < end) {
    if (TimeGet(port, "/metrics", metrics) < INFINITY &&
        MetricValue(*metrics, R"(stereodist_http_connections_open\{server="http"\})") >= n) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// With no client at all, an answer that already takes 0.5 s means this host is too loaded for
// the bound to say anything about the server.
void SkipIfTooLoadedToTell(const Window& quiet) {
  if (quiet.worst_status_s >= kAnswerWithinS || quiet.worst_metrics_s >= kAnswerWithinS) {
    GTEST_SKIP() << "with no client /api/status took up to " << quiet.worst_status_s
                 << " s and /metrics " << quiet.worst_metrics_s
                 << " s: this host is too loaded to tell";
  }
}

double RelativeDiff(double a, double b) { return std::abs(a - b) / std::max(1e-9, (a + b) / 2); }

class HttpLimitsCli : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = TempDir("http_limits"); }
  void TearDown() override { RemoveTree(dir_); }

  // Starts the replay with the page; returns its port (0 on failure).
  int StartRun(const std::string& http_yaml = "") {
    const fs::path config = dir_ / "run.yaml";
    std::ofstream(config) << "http:\n  listen: \"127.0.0.1:0\"\n" << http_yaml;
    run_ = std::make_unique<Process>(
        ShellArgv(StereodistBinary() + " run --replay " + kDemo +
                  " --loop --pace realtime --format jsonl " + "--config " + config.string()),
        dir_ / "run.out", dir_ / "run.err");
    auto url = run_->WaitForStderr(R"(web page at http://127\.0\.0\.1:([0-9]+))", 60000);
    return url ? std::stoi(*url) : 0;
  }

  // Two windows without clients bracket the loaded ones; each loaded window is compared with
  // their mean.
  void ExpectPipelineUnaffected(const Window& before, const Window& after,
                                const std::vector<std::pair<std::string, Window>>& loaded) {
    const double pairs_ref = (before.pairs_per_s + after.pairs_per_s) / 2;
    const double cpu_ref = (before.cpu_ms_per_pair + after.cpu_ms_per_pair) / 2;
    const double pairs_tol =
        std::max(kNoiseFloor, 2 * RelativeDiff(before.pairs_per_s, after.pairs_per_s));
    const double cpu_tol =
        std::max(kNoiseFloor, 2 * RelativeDiff(before.cpu_ms_per_pair, after.cpu_ms_per_pair));
    std::string table = FormatTable(before, after, loaded);
    ASSERT_GT(pairs_ref, 0) << table;
    // A sanitizer build (tools/test.sh --sanitize) says nothing about the product's CPU per
    // pair: there this test takes the memory errors and the answer times, the normal run
    // (tools/test.sh) compares the pipeline.
    if (std::getenv("STEREODIST_SANITIZER_TIME_SCALE") != nullptr) {
      std::cout << table << "  (instrumented build: the pipeline is not compared here)\n";
      return;
    }
    for (const auto& [name, w] : loaded) {
      EXPECT_LE(RelativeDiff(w.pairs_per_s, pairs_ref), pairs_tol) << name << "\n" << table;
      EXPECT_LE(RelativeDiff(w.cpu_ms_per_pair, cpu_ref), cpu_tol) << name << "\n" << table;
    }
    std::cout << table;
  }

  static std::string FormatTable(const Window& before, const Window& after,
                                 const std::vector<std::pair<std::string, Window>>& loaded) {
    std::ostringstream s;
    auto row = [&s](const std::string& name, const Window& w) {
      s << "  " << name << ": " << w.pairs_per_s << " pairs/s, " << w.cpu_ms_per_pair
        << " ms CPU/pair, /api/status worst " << w.worst_status_s << " s, /metrics worst "
        << w.worst_metrics_s << " s\n";
    };
    row("no client (before)", before);
    for (const auto& [name, w] : loaded) row(name, w);
    row("no client (after)", after);
    s << "  noise (before vs after): pairs/s "
      << 100 * RelativeDiff(before.pairs_per_s, after.pairs_per_s) << " %, CPU/pair "
      << 100 * RelativeDiff(before.cpu_ms_per_pair, after.cpu_ms_per_pair) << " %\n";
    return s.str();
  }

  fs::path dir_;
  std::unique_ptr<Process> run_;
};

// The default caps: 200 half requests from one address exceed the per-client cap, so the
// oldest idle ones are closed to make room and every new request (from that same address)
// is answered; the rest time out after http.header_timeout_ms. 100 event-stream clients that
// never read: four hold the event budget, the others get 503 at once.
TEST_F(HttpLimitsCli, HalfRequestsAndSilentEventClientsStarveNothing) {
  const int port = StartRun();
  ASSERT_GT(port, 0) << run_->err();
  Measure(port, 1.0);  // past the start (the first pairs are the slowest)
  const Window before = Measure(port, 2.0);
  SkipIfTooLoadedToTell(before);
  if (IsSkipped()) return;

  Window half;
  {
    auto held = HalfRequests(port, 200);
    half = Measure(port, 2.5);  // longer than header_timeout_ms: some time out
  }
  EXPECT_LT(half.worst_status_s, kAnswerWithinS);
  EXPECT_LT(half.worst_metrics_s, kAnswerWithinS);

  Window events;
  {
    auto held = SilentEventClients(port, 100);
    events = Measure(port, 2.0);
  }
  EXPECT_LT(events.worst_status_s, kAnswerWithinS);
  EXPECT_LT(events.worst_metrics_s, kAnswerWithinS);
  const Window after = Measure(port, 2.0);
  ExpectPipelineUnaffected(before, after,
                           {{"200 half requests", half},
                            {"100 silent event "
                             "clients",
                             events}});

  std::string metrics;
  ASSERT_LT(TimeGet(port, "/metrics", &metrics), INFINITY);
  EXPECT_GT(
      MetricValue(metrics, R"(stereodist_http_connections_dropped_idle_total\{server="http"\})"), 0)
      << metrics;
  EXPECT_GT(MetricValue(metrics, R"(stereodist_http_connections_timed_out_total\{server="http"\})"),
            0)
      << metrics;
  run_->Signal(SIGTERM);
  ASSERT_TRUE(run_->Exited(10000));
  EXPECT_EQ(run_->exit_code(), 0) << run_->err();
  // Each limit says so once, naming its key, however often it bit.
  const std::string err = run_->err();
  for (const char* key : {"(http.max_connections_per_client = 64)", "http.header_timeout_ms"}) {
    size_t n = 0;
    for (size_t at = err.find(key); at != std::string::npos; at = err.find(key, at + 1)) ++n;
    EXPECT_EQ(n, 1u) << key << "\n" << err;
  }
}

// Caps above 200: all 200 half requests are held open at once (nothing is closed early), and
// the request threads still answer at once, since a waiting connection costs none.
TEST_F(HttpLimitsCli, TwoHundredHeldHalfRequestsStarveNothing) {
  rlimit rl{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &rl), 0);
  if (rl.rlim_max < 512)
    GTEST_SKIP() << "the descriptor limit (" << rl.rlim_max << ") is below 512";
  // This process holds the 200 connections: its own soft limit may need raising too.
  if (rl.rlim_cur < 512) {
    rl.rlim_cur = std::min<rlim_t>(rl.rlim_max, 4096);
    ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &rl), 0);
  }
  const int port = StartRun(
      "  max_connections: 400\n  max_connections_per_client: 400\n  header_timeout_ms: 10000\n");
  ASSERT_GT(port, 0) << run_->err();
  SkipIfTooLoadedToTell(Measure(port, 1.0));
  if (IsSkipped()) return;
  auto held = HalfRequests(port, 200);
  std::string metrics;
  ASSERT_TRUE(WaitForOpen(port, 200, &metrics)) << metrics;
  const Window w = Measure(port, 2.0);
  EXPECT_LT(w.worst_status_s, kAnswerWithinS);
  EXPECT_LT(w.worst_metrics_s, kAnswerWithinS);
  ASSERT_LT(TimeGet(port, "/metrics", &metrics), INFINITY);
  EXPECT_GE(MetricValue(metrics, R"(stereodist_http_connections_open\{server="http"\})"), 200)
      << metrics;
  EXPECT_EQ(
      MetricValue(metrics, R"(stereodist_http_connections_dropped_idle_total\{server="http"\})"),
      0);
  EXPECT_EQ(MetricValue(metrics, R"(stereodist_http_connections_refused_total\{server="http"\})"),
            0);
}

}  // namespace
}  // namespace stereodist::testing
