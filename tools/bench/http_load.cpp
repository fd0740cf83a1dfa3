// Load and abuse for the page's server (tools/http_load.sh drives it against the real binary):
// N clients that keep sending half a request and go silent (reconnecting when dropped), M that
// open the event stream and never read, K that read the MJPEG live view as fast as it comes,
// and F threads flooding /api/status. Meanwhile it asks /api/status and /metrics on new
// connections every 50 ms and prints one markdown table row: their latency p50/p99, the
// pipeline's pairs/s and CPU ms per pair, and what the server's limits did. Loopback only.
#include <arpa/inet.h>
#include <fmt/format.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "http_get.h"
#include "stereodist/base/quantiles.h"

namespace {

using Clock = std::chrono::steady_clock;

int Connect(int port, int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<uint16_t>(port));
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool SendAll(int fd, const std::string& s) {
  return ::send(fd, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
}

// Keeps `n` half requests open: a connection the server closes is opened again.
void SlowHeaders(int port, int n, const std::atomic<bool>& stop) {
  const std::string half = "GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ";
  std::vector<pollfd> fds(static_cast<size_t>(n), pollfd{-1, POLLIN, 0});
  while (!stop) {
    for (pollfd& p : fds) {
      if (p.fd < 0 && (p.fd = Connect(port)) >= 0 && !SendAll(p.fd, half)) {
        ::close(p.fd);
        p.fd = -1;
      }
    }
    ::poll(fds.data(), fds.size(), 50);
    for (pollfd& p : fds) {
      if (p.fd >= 0 && p.revents) {  // an answer (408, 503) or a close: drop it, reconnect
        ::close(p.fd);
        p.fd = -1;
      }
    }
  }
  for (pollfd& p : fds) {
    if (p.fd >= 0) ::close(p.fd);
  }
}

// Reads the live view as fast as it comes, reconnecting when refused.
void MjpegReader(int port, const std::atomic<bool>& stop, std::atomic<uint64_t>* bytes) {
  std::vector<char> buf(1 << 16);
  while (!stop) {
    const int fd = Connect(port);
    if (fd < 0 || !SendAll(fd, "GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")) {
      if (fd >= 0) ::close(fd);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    while (!stop) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const ssize_t n = ::recv(fd, buf.data(), buf.size(), 0);
      if (n <= 0) break;
      *bytes += static_cast<uint64_t>(n);
    }
    ::close(fd);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

using stereodist::Quantile;
using stereodist::testing::TimeGet;

void Flood(int port, const std::atomic<bool>& stop, std::atomic<uint64_t>* answered) {
  while (!stop) {
    if (TimeGet(port, "/api/status") < INFINITY) ++*answered;
  }
}

double Metric(const std::string& text, const std::string& name) {
  std::smatch m;
  return std::regex_search(text, m, std::regex("\n" + name + " ([0-9.eE+-]+)\n")) ? std::stod(m[1])
                                                                                  : NAN;
}

std::string Ms(double s) { return std::isfinite(s) ? fmt::format("{:.1f}", 1000 * s) : "fail"; }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Load and abuse for stereodist's HTTP server (loopback)"};
  int port = 0, slow = 0, events = 0, mjpeg = 0, flood = 0;
  double seconds = 5;
  std::string label = "no client";
  app.add_option("--port", port, "Port of `stereodist run --http 127.0.0.1:PORT`")->required();
  app.add_option("--slow", slow, "Clients holding half a request")->check(CLI::Range(0, 2000));
  app.add_option("--events", events, "Event-stream clients that never read")
      ->check(CLI::Range(0, 2000));
  app.add_option("--mjpeg", mjpeg, "Live-view clients reading at full rate")
      ->check(CLI::Range(0, 64));
  app.add_option("--flood", flood, "Threads requesting /api/status back to back")
      ->check(CLI::Range(0, 64));
  app.add_option("--seconds", seconds, "Measured time")->check(CLI::Range(1.0, 120.0));
  app.add_option("--label", label, "First column of the row");
  CLI11_PARSE(app, argc, argv);

  rlimit rl{};
  if (::getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < rl.rlim_max) {
    rl.rlim_cur = rl.rlim_max;
    ::setrlimit(RLIMIT_NOFILE, &rl);
  }
  std::atomic<bool> stop{false};
  std::atomic<uint64_t> mjpeg_bytes{0}, flood_answered{0};
  std::vector<std::thread> threads;
  if (slow > 0) threads.emplace_back([&] { SlowHeaders(port, slow, stop); });
  std::vector<int> silent;
  for (int i = 0; i < events; ++i) {
    const int fd = Connect(port, 4096);
    if (fd >= 0 && SendAll(fd, "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")) {
      silent.push_back(fd);
    }
  }
  for (int i = 0; i < mjpeg; ++i)
    threads.emplace_back([&] { MjpegReader(port, stop, &mjpeg_bytes); });
  for (int i = 0; i < flood; ++i) threads.emplace_back([&] { Flood(port, stop, &flood_answered); });
  std::this_thread::sleep_for(std::chrono::seconds(1));  // the load is on

  std::string first, last;
  std::vector<double> status, metrics;
  metrics.push_back(TimeGet(port, "/metrics", &first));
  const uint64_t flood0 = flood_answered, mjpeg0 = mjpeg_bytes;
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < std::chrono::duration<double>(seconds)) {
    status.push_back(TimeGet(port, "/api/status"));
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    metrics.push_back(TimeGet(port, "/metrics"));
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  metrics.push_back(TimeGet(port, "/metrics", &last));
  const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
  const uint64_t flood_n = flood_answered - flood0, mjpeg_n = mjpeg_bytes - mjpeg0;
  stop = true;
  for (std::thread& t : threads) t.join();
  for (int fd : silent) ::close(fd);

  auto delta = [&](const std::string& name) { return Metric(last, name) - Metric(first, name); };
  const double pairs = delta("stereodist_pairs_processed_total");
  const double cpu = delta("stereodist_pipeline_cpu_seconds_total");
  const std::string h = R"(\{server="http"\})";
  // | load | /api/status p50 p99 ms | /metrics p50 p99 ms | pairs/s | CPU ms/pair | refused |
  // dropped idle | timed out | flood answers/s | MJPEG MB/s |
  fmt::print(
      "| {} | {} / {} | {} / {} | {:.1f} | {:.2f} | {:.0f} | {:.0f} | {:.0f} | {:.0f} | {:.1f} |\n",
      label, Ms(Quantile(status, 0.5)), Ms(Quantile(status, 0.99)), Ms(Quantile(metrics, 0.5)),
      Ms(Quantile(metrics, 0.99)), pairs / dt, pairs > 0 ? 1000 * cpu / pairs : NAN,
      delta("stereodist_http_connections_refused_total" + h),
      delta("stereodist_http_connections_dropped_idle_total" + h),
      delta("stereodist_http_connections_timed_out_total" + h), flood_n / dt, mjpeg_n / dt / 1e6);
  return !status.empty() && std::isfinite(Quantile(status, 0.99)) ? 0 : 1;
}
