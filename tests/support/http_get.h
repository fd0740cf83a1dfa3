// One GET timed, for the tests and benchmarks that load the daemon's HTTP server.
#pragma once

#include <httplib.h>

#include <chrono>
#include <cmath>
#include <string>

namespace stereodist::testing {

// Seconds for one GET on a new connection to 127.0.0.1:`port`; +inf when it failed, was not
// 200 or took over 5 s. `body`: the answer, if given.
inline double TimeGet(int port, const std::string& path, std::string* body = nullptr) {
  httplib::Client client("127.0.0.1", port);
  client.set_connection_timeout(5);
  client.set_read_timeout(5);
  const auto t0 = std::chrono::steady_clock::now();
  auto res = client.Get(path);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!res || res->status != 200) return INFINITY;
  if (body) *body = res->body;
  return s;
}

}  // namespace stereodist::testing
