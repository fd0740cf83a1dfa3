#include "stereodist/service/http_server.h"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstring>

#include "stereodist/base/logging.h"
#include "stereodist/base/thread_name.h"

namespace stereodist::service {
namespace {

// cpp-httplib keeps the listening socket protected; this lets us close a server that was bound
// but never started (Create() succeeded, then start-up failed elsewhere).
class BoundServer : public httplib::Server {
 public:
  void CloseUnstartedSocket() {
    socket_t sock = svr_sock_.exchange(INVALID_SOCKET);
    if (sock != INVALID_SOCKET) {
      ::shutdown(sock, SHUT_RDWR);
      ::close(sock);
    }
  }
};

// The bind error a user can act on.
std::string BindErrorText(int err) {
  switch (err) {
    case EADDRINUSE:
      return "address in use";
    case EADDRNOTAVAIL:
      return "address not available on this machine";
    case EACCES:
      return "permission denied (ports below 1024 need privileges)";
    case 0:
      return "cannot resolve or bind this address";
    default:
      return fmt::format("cannot bind: {}", std::strerror(err));
  }
}

}  // namespace

Result<ListenAddress> ParseListenAddress(const std::string& text, const std::string& flag) {
  auto fail = [&](const std::string& why) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{} {}: {}", flag, text, why));
  };
  ListenAddress address;
  std::string port_text;
  if (!text.empty() && text.front() == '[') {
    const size_t close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      return fail("expected [IPV6]:PORT");
    }
    address.host = text.substr(1, close - 1);
    port_text = text.substr(close + 2);
  } else {
    const size_t colon = text.rfind(':');
    if (colon == std::string::npos) return fail("expected ADDR:PORT, e.g. 127.0.0.1:9480");
    address.host = text.substr(0, colon);
    port_text = text.substr(colon + 1);
    if (address.host.find(':') != std::string::npos) {
      return fail("an IPv6 address needs brackets: [::1]:9480");
    }
  }
  if (address.host.empty()) return fail("missing address (use 127.0.0.1 or 0.0.0.0)");
  for (char c : address.host) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == ':')) {
      return fail("address has an invalid character");
    }
  }
  if (port_text.empty()) return fail("missing port");
  int port = -1;
  const auto [end, ec] =
      std::from_chars(port_text.data(), port_text.data() + port_text.size(), port);
  if (ec != std::errc() || end != port_text.data() + port_text.size() || port < 0 || port > 65535) {
    return fail("port must be 0..65535");
  }
  address.port = port;
  return address;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  return false;
}

bool HttpServerOptions::IsValid(std::string* error) const {
  auto address = ParseListenAddress(listen, flag);
  if (!address) {
    *error = address.error().message;
    return false;
  }
  if (max_clients < 1 || max_clients > 64) {
    *error = fmt::format("max_clients must be 1..64 (is {})", max_clients);
    return false;
  }
  if (write_timeout_s < 1 || read_timeout_s < 1) {
    *error = "write_timeout_s and read_timeout_s must be >= 1";
    return false;
  }
  return true;
}

Result<std::unique_ptr<HttpServer>> HttpServer::Create(const HttpServerOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);
  auto address = ParseListenAddress(options.listen, options.flag);
  // A client that goes away mid-response must not kill the daemon: cpp-httplib sends without
  // MSG_NOSIGNAL, so a write to a closed socket would raise SIGPIPE (process-wide setting).
  ::signal(SIGPIPE, SIG_IGN);

  std::unique_ptr<HttpServer> http(new HttpServer(options, *address));
  httplib::Server& server = *http->server_;
  // Only SO_REUSEADDR (rebind over TIME_WAIT). cpp-httplib's default adds SO_REUSEPORT, which
  // would let a second daemon bind the same port silently instead of failing "address in use".
  server.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  const int workers = options.max_clients;
  server.new_task_queue = [workers] { return new httplib::ThreadPool(workers); };
  server.set_read_timeout(options.read_timeout_s, 0);
  server.set_write_timeout(options.write_timeout_s, 0);
  // Idle keep-alive connections hold a worker; a short timeout keeps Stop() prompt.
  server.set_keep_alive_timeout(1);
  server.set_exception_handler(
      [](const httplib::Request& request, httplib::Response& response, std::exception_ptr ep) {
        std::string what = "unknown exception";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        spdlog::warn("http: {} {}: handler failed: {}", request.method, request.path, what);
        response.status = 500;
        response.set_content("internal error\n", "text/plain");
      });

  errno = 0;
  int port = -1;
  if (address->port == 0) {
    port = server.bind_to_any_port(address->host);
  } else if (server.bind_to_port(address->host, address->port)) {
    port = address->port;
  }
  if (port < 0) {
    const int err = errno;
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{} {}: {}", options.flag, options.listen, BindErrorText(err)));
  }
  http->port_ = port;
  return http;
}

HttpServer::HttpServer(HttpServerOptions options, ListenAddress address)
    : options_(std::move(options)),
      address_(std::move(address)),
      server_(std::make_unique<BoundServer>()) {}

HttpServer::~HttpServer() { Stop(); }

void HttpServer::Start() {
  if (started_ || stopping_) return;
  started_ = true;
  thread_ = std::thread([this] {
    SetThreadName("sd-http");
    if (!server_->listen_after_bind() && !stopping_) {
      spdlog::error("{} {}: HTTP server stopped unexpectedly", options_.flag, options_.listen);
    }
  });
}

void HttpServer::Stop() {
  if (stopping_.exchange(true)) {
    if (thread_.joinable()) thread_.join();
    return;
  }
  if (!started_) {
    static_cast<BoundServer*>(server_.get())->CloseUnstartedSocket();
    return;
  }
  // listen_after_bind() sets is_running() only once its loop starts, and stop() does nothing
  // before that: wait for it (bounded) so a Stop() right after Start() is not lost.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (!server_->is_running() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  server_->stop();
  if (thread_.joinable()) thread_.join();
}

std::string HttpServer::BaseUrl() const {
  if (address_.host.find(':') != std::string::npos) {
    return fmt::format("http://[{}]:{}", address_.host, port_);
  }
  return fmt::format("http://{}:{}", address_.host, port_);
}

bool HttpServer::CheckToken(const httplib::Request& request) const {
  if (options_.token.empty()) return true;
  auto equal = [this](const std::string& given) {
    // Constant time over the token length, so timing does not reveal a prefix.
    if (given.size() != options_.token.size()) return false;
    unsigned char diff = 0;
    for (size_t i = 0; i < given.size(); ++i) {
      diff |= static_cast<unsigned char>(given[i] ^ options_.token[i]);
    }
    return diff == 0;
  };
  if (request.has_param("token") && equal(request.get_param_value("token"))) return true;
  if (request.has_header("X-Stereodist-Token") &&
      equal(request.get_header_value("X-Stereodist-Token"))) {
    return true;
  }
  const std::string auth = request.get_header_value("Authorization");
  constexpr std::string_view kBearer = "Bearer ";
  return auth.size() > kBearer.size() && auth.compare(0, kBearer.size(), kBearer) == 0 &&
         equal(auth.substr(kBearer.size()));
}

}  // namespace stereodist::service
