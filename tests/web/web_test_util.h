// Helpers for the web tests: a headless Chromium driven over the DevTools protocol
// (--remote-debugging-pipe), base64.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "test_util.h"

namespace stereodist::testing {

inline std::vector<uint8_t> Base64Decode(const std::string& in) {
  std::vector<uint8_t> out;
  uint32_t buf = 0;
  int bits = 0;
  for (char c : in) {
    int v;
    if (c >= 'A' && c <= 'Z')
      v = c - 'A';
    else if (c >= 'a' && c <= 'z')
      v = c - 'a' + 26;
    else if (c >= '0' && c <= '9')
      v = c - '0' + 52;
    else if (c == '+')
      v = 62;
    else if (c == '/')
      v = 63;
    else
      continue;
    buf = (buf << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<uint8_t>((buf >> bits) & 0xff));
    }
  }
  return out;
}

// Debian's chromium, headless, driven through --remote-debugging-pipe (fd 3: commands to the
// browser, fd 4: replies and events; messages are JSON ended by a NUL byte).
class Chromium {
 public:
  ~Chromium() {
    if (pid_ > 0) {
      // Closing the pipe ends the browser; its helpers (renderer, zygote, crashpad) are in
      // its process group, which is ended as a whole so none writes to the profile later.
      ::close(to_);
      ::close(from_);
      ::kill(-pid_, SIGTERM);
      bool reaped = false;
      for (int i = 0; i < 250 && !reaped; ++i) {
        reaped = ::waitpid(pid_, nullptr, WNOHANG) == pid_;
        if (!reaped) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      ::kill(-pid_, SIGKILL);
      if (!reaped) ::waitpid(pid_, nullptr, 0);
    }
    if (!profile_.empty()) RemoveTree(profile_);
  }
  // Starts the browser; on failure returns false with the reason.
  bool Start(const std::filesystem::path& scratch, std::string* why) {
    const char* exe = "/usr/bin/chromium";
    if (::access(exe, X_OK) != 0) {
      *why = "no /usr/bin/chromium (Debian package chromium)";
      return false;
    }
    profile_ = scratch / "chromium-profile";
    std::filesystem::create_directories(profile_);
    int to[2], from[2];
    if (::pipe(to) != 0 || ::pipe(from) != 0) {
      *why = "pipe failed";
      return false;
    }
    const std::string log = (scratch / "chromium.log").string();
    const std::string user_dir = "--user-data-dir=" + profile_.string();
    pid_ = ::fork();
    if (pid_ == 0) {
      ::setpgid(0, 0);
      int n = ::open("/dev/null", O_RDONLY);
      int l = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      // fds 3 and 4 as the protocol wants them (moved out of the way first).
      int r = ::dup(to[0]), w = ::dup(from[1]);
      ::dup2(n, 0);
      ::dup2(l, 1);
      ::dup2(l, 2);
      ::dup2(r, 3);
      ::dup2(w, 4);
      for (int fd = 5; fd < 1024; ++fd) ::close(fd);
      ::execl(exe, exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
              "--no-first-run", "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
              user_dir.c_str(), "--remote-debugging-pipe", "--window-size=1280,1600", "about:blank",
              static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(to[0]);
    ::close(from[1]);
    to_ = to[1];
    from_ = from[0];
    // A cold start on a loaded 2-core host (ctest -j2 beside a build) has taken over 20 s.
    auto v = Call("Browser.getVersion", nlohmann::json::object(), "", 90000);
    if (!v) {
      *why = "chromium did not answer on --remote-debugging-pipe: " + ReadText(log).substr(0, 400);
      return false;
    }
    return true;
  }

  // Sends a command and waits for its reply's "result" (nullopt on error or timeout).
  std::optional<nlohmann::json> Call(const std::string& method, const nlohmann::json& params,
                                     const std::string& session = "", int timeout_ms = 10000) {
    const int id = ++next_id_;
    Send(id, method, params, session);
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < end) {
      auto msg = Read(50);
      if (!msg) continue;
      if (msg->contains("id") && (*msg)["id"] == id) {
        if (msg->contains("error")) {
          last_error_ = (*msg)["error"].dump();
          return std::nullopt;
        }
        return (*msg)["result"];
      }
    }
    last_error_ = "timeout waiting for " + method;
    return std::nullopt;
  }

  // Opens a page target and attaches to it; returns the session id ("" on failure).
  std::string OpenPage(const std::string& url) {
    auto t = Call("Target.createTarget", {{"url", "about:blank"}});
    if (!t) return "";
    auto a = Call("Target.attachToTarget", {{"targetId", (*t)["targetId"]}, {"flatten", true}});
    if (!a) return "";
    const std::string s = (*a)["sessionId"];
    Call("Page.enable", nlohmann::json::object(), s);
    Call("Emulation.setDeviceMetricsOverride",
         {{"width", 1280}, {"height", 1500}, {"deviceScaleFactor", 1}, {"mobile", false}}, s);
    Call("Page.navigate", {{"url", url}}, s);
    return s;
  }

  // Evaluates `expression` in the page; its JSON value (nullopt on an exception).
  std::optional<nlohmann::json> Eval(const std::string& session, const std::string& expression) {
    auto r =
        Call("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}}, session);
    if (!r) return std::nullopt;
    if (r->contains("exceptionDetails")) {
      last_error_ = (*r)["exceptionDetails"].dump().substr(0, 400);
      return std::nullopt;
    }
    const auto& v = (*r)["result"];
    return v.contains("value") ? v["value"] : nlohmann::json();
  }

  // Polls `expression` until it is true, up to `timeout_ms`.
  bool WaitFor(const std::string& session, const std::string& expression, int timeout_ms) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < end) {
      auto v = Eval(session, "!!(" + expression + ")");
      if (v && v->is_boolean() && v->get<bool>()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

  // Polls `expression` until it yields an object without the key "waiting" (it yields
  // {waiting: what it has seen} until what it waits for is there, then the values to check),
  // up to `timeout_ms`. All values come from one evaluation, so they describe one state of the
  // page (no change between a wait and a read). On timeout returns nullopt and leaves the
  // last answer (or error) in *last.
  std::optional<nlohmann::json> PollValue(const std::string& session, const std::string& expression,
                                          int timeout_ms, std::string* last) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < end) {
      auto v = Eval(session, expression);
      if (v && v->is_object() && !v->contains("waiting")) return v;
      if (last) *last = v ? v->dump() : "evaluation failed: " + last_error_;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    return std::nullopt;
  }

  std::vector<uint8_t> Screenshot(const std::string& session) {
    auto r = Call("Page.captureScreenshot", {{"format", "png"}}, session, 60000);
    if (!r) return {};
    return Base64Decode((*r)["data"].get<std::string>());
  }

  // How JavaScript dialogs (confirm) are answered, and how many were seen.
  void set_accept_dialogs(bool accept) { accept_dialogs_ = accept; }
  int dialogs() const { return dialogs_; }
  const std::string& last_error() const { return last_error_; }

 private:
  void Send(int id, const std::string& method, const nlohmann::json& params,
            const std::string& session) {
    nlohmann::json m = {{"id", id}, {"method", method}, {"params", params}};
    if (!session.empty()) m["sessionId"] = session;
    std::string s = m.dump();
    s.push_back('\0');
    size_t off = 0;
    while (off < s.size()) {
      ssize_t n = ::write(to_, s.data() + off, s.size() - off);
      if (n <= 0) return;
      off += static_cast<size_t>(n);
    }
  }

  std::optional<nlohmann::json> Read(int timeout_ms) {
    for (;;) {
      const size_t nul = buffer_.find('\0');
      if (nul != std::string::npos) {
        auto j = nlohmann::json::parse(buffer_.substr(0, nul), nullptr, false);
        buffer_.erase(0, nul + 1);
        if (j.is_discarded()) continue;
        if (j.contains("method") && j["method"] == "Page.javascriptDialogOpening") {
          ++dialogs_;
          Send(++next_id_, "Page.handleJavaScriptDialog", {{"accept", accept_dialogs_}},
               j.value("sessionId", ""));
        }
        return j;
      }
      pollfd p{from_, POLLIN, 0};
      if (::poll(&p, 1, timeout_ms) <= 0) return std::nullopt;
      char buf[65536];
      ssize_t n = ::read(from_, buf, sizeof(buf));
      if (n <= 0) return std::nullopt;
      buffer_.append(buf, static_cast<size_t>(n));
    }
  }

  pid_t pid_ = -1;
  int to_ = -1, from_ = -1;
  int next_id_ = 0;
  std::string buffer_;
  std::filesystem::path profile_;
  bool accept_dialogs_ = false;
  int dialogs_ = 0;
  std::string last_error_;
};

}  // namespace stereodist::testing
