// `stereodist run` as a service, end to end with the real binary: systemd's notify protocol
// on a real datagram socket, MQTT against Debian's mosquitto, /metrics scraped over HTTP.
#include <gtest/gtest.h>
#include <httplib.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>

#include "service/mqtt_subscriber.h"
#include "service/service_test_util.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist::testing {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::seconds;

void WriteConfig(const fs::path& path, const std::string& yaml) { std::ofstream(path) << yaml; }

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// --- systemd ---------------------------------------------------------------------------

TEST(ServiceNotify, ReadyStatusWatchdogReloadStopping) {
  const fs::path dir = TempDir("notify_cli");
  NotifySocket sock(dir / "notify.sock");
  ASSERT_TRUE(sock.ok());
  const fs::path config = dir / "stereodist.yaml";
  WriteConfig(config, "service:\n  status_interval_s: 0.3\nsource:\n  pace: realtime\n");
  Process run(RunArgs({"--config", config.string(), "--loop"}), dir,
              {.env = {{"NOTIFY_SOCKET", sock.path()}, {"WATCHDOG_USEC", "400000"}}});
  ASSERT_TRUE(WaitUntil([&] { return !sock.With("READY=1").empty(); }, seconds(20))) << run.err();
  std::this_thread::sleep_for(milliseconds(2000));

  const auto ready = sock.With("READY=1").front().at;
  const auto status = sock.With("STATUS=");
  ASSERT_GE(status.size(), 4u) << "STATUS= every 0.3 s";
  EXPECT_NE(status.back().text.find(" fps, "), std::string::npos) << status.back().text;
  EXPECT_NE(status.back().text.find("skew "), std::string::npos) << status.back().text;
  EXPECT_NE(status.back().text.find(" dropped"), std::string::npos) << status.back().text;

  // WATCHDOG=1 at the configured rate: at most one per half WatchdogSec (0.2 s), and steadily.
  std::vector<std::chrono::steady_clock::time_point> pings;
  for (const auto& m : sock.With("WATCHDOG=1")) {
    if (m.at >= ready) pings.push_back(m.at);
  }
  ASSERT_GE(pings.size(), 6u) << "2 s of pairs with WatchdogSec 0.4 s";
  std::vector<double> gaps;
  for (size_t i = 1; i < pings.size(); ++i) {
    gaps.push_back(Seconds(pings[i] - pings[i - 1]));
    EXPECT_GE(gaps.back(), 0.16) << "ping " << i << ": faster than half WatchdogSec (0.2 s)";
  }
  std::sort(gaps.begin(), gaps.end());
  EXPECT_LE(gaps[gaps.size() / 2], 0.30) << "median gap: about half WatchdogSec";

  // SIGHUP: RELOADING=1, the file re-read (one key applied, one needing a restart), READY=1.
  WriteConfig(config,
              "service:\n  status_interval_s: 0.5\nsource:\n  pace: realtime\nfilter:\n"
              "  enabled: true\n");
  const size_t ready_before = sock.With("READY=1").size();
  run.Signal(SIGHUP);
  ASSERT_TRUE(WaitUntil([&] { return sock.With("READY=1").size() > ready_before; }, seconds(5)));
  ASSERT_EQ(sock.With("RELOADING=1").size(), 1u);
  EXPECT_NE(sock.With("RELOADING=1").front().text.find("MONOTONIC_USEC="), std::string::npos);
  EXPECT_TRUE(WaitUntil(
      [&] {
        return run.err().find("reload: service.status_interval_s 0.3 -> 0.5 (applied)") !=
               std::string::npos;
      },
      seconds(2)))
      << run.err();
  EXPECT_NE(run.err().find("reload: filter.enabled changed (false -> true); takes effect after a "
                           "restart"),
            std::string::npos)
      << run.err();
  // The flags are not the file: --format jsonl over the file's default is no change of it.
  EXPECT_EQ(run.err().find("run.format changed"), std::string::npos) << run.err();
  EXPECT_TRUE(run.running()) << "SIGHUP must not end the run";

  run.Signal(SIGTERM);
  EXPECT_EQ(run.Wait(seconds(10)), 0) << run.err();
  EXPECT_EQ(sock.With("STOPPING=1").size(), 1u);
}

TEST(ServiceNotify, NothingWithoutNotifySocket) {
  const fs::path dir = TempDir("notify_none");
  Process run(RunArgs({"--pace", "fast", "--max-frames", "5"}), dir);
  EXPECT_EQ(run.Wait(seconds(60)), 0) << run.err();
  EXPECT_EQ(PairLines(run.out()).size(), 5u);
}

// --- Prometheus ------------------------------------------------------------------------

// Checks the exposition text against promtool's rules that matter here: every sample's family
// has # HELP and # TYPE before it, names are valid, values parse, histogram buckets are
// cumulative and end in +Inf equal to _count. Returns sample name{labels} -> value.
std::map<std::string, double> ParseExposition(const std::string& text) {
  std::map<std::string, std::string> type;
  std::set<std::string> help;
  std::map<std::string, double> samples;
  const std::regex sample_re(R"(^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})? (\S+)$)");
  for (const std::string& line : PairLines(text)) {
    if (line.rfind("# HELP ", 0) == 0) {
      help.insert(line.substr(7, line.find(' ', 7) - 7));
      continue;
    }
    if (line.rfind("# TYPE ", 0) == 0) {
      const std::string rest = line.substr(7);
      const std::string name = rest.substr(0, rest.find(' '));
      const std::string t = rest.substr(rest.find(' ') + 1);
      EXPECT_TRUE(t == "counter" || t == "gauge" || t == "histogram") << line;
      EXPECT_EQ(type.count(name), 0u) << "TYPE twice: " << line;
      type[name] = t;
      continue;
    }
    std::smatch m;
    EXPECT_TRUE(std::regex_match(line, m, sample_re)) << "bad sample line: " << line;
    if (m.empty()) continue;
    std::string family = m[1];
    for (const char* suffix : {"_bucket", "_sum", "_count"}) {
      const std::string s = suffix;
      if (!type.count(family) && family.size() > s.size() &&
          family.compare(family.size() - s.size(), s.size(), s) == 0) {
        family = family.substr(0, family.size() - s.size());
      }
    }
    EXPECT_TRUE(type.count(family)) << "no # TYPE before " << line;
    EXPECT_TRUE(help.count(family)) << "no # HELP before " << line;
    if (type[family] == "counter") {
      EXPECT_EQ(family.substr(family.size() - 6), "_total") << line;
    }
    const std::string v = m[3];
    double value = 0;
    if (v == "NaN") {
      value = std::nan("");
    } else if (v == "+Inf") {
      value = INFINITY;
    } else {
      size_t used = 0;
      value = std::stod(v, &used);
      EXPECT_EQ(used, v.size()) << line;
    }
    samples[std::string(m[1]) + std::string(m[2])] = value;
  }
  // Histograms: cumulative buckets, +Inf == _count.
  for (const auto& [name, t] : type) {
    if (t != "histogram") continue;
    std::map<std::string, std::vector<double>> by_labels;  // other labels -> bucket counts
    for (const auto& [key, value] : samples) {
      if (key.rfind(name + "_bucket{", 0) != 0) continue;
      std::string labels = key.substr(name.size() + 8);
      labels = std::regex_replace(labels, std::regex(R"(,?le="[^"]*")"), "");
      by_labels[labels].push_back(value);
      if (key.find("le=\"+Inf\"") != std::string::npos) {
        std::string other = labels.substr(0, labels.size() - 1);
        const std::string count_key = name + "_count" + (other.empty() ? "" : "{" + other + "}");
        EXPECT_EQ(samples.count(count_key), 1u) << count_key;
        EXPECT_EQ(samples[count_key], value) << count_key;
      }
    }
    EXPECT_FALSE(by_labels.empty()) << name;
  }
  return samples;
}

TEST(ServiceMetrics, ScrapedDuringAReplayParsesAndCountersAreMonotonic) {
  const fs::path dir = TempDir("metrics_cli");
  const int port = FreeLoopbackPort();
  Process run(
      RunArgs({"--pace", "realtime", "--loop", "--metrics", "127.0.0.1:" + std::to_string(port)}),
      dir);
  httplib::Client client("127.0.0.1", port);
  client.set_connection_timeout(1, 0);
  client.set_read_timeout(2, 0);
  std::map<std::string, double> first, second;
  ASSERT_TRUE(WaitUntil(
      [&] {
        auto res = client.Get("/metrics");
        if (!res || res->status != 200) return false;
        first = ParseExposition(res->body);
        return first["stereodist_pairs_processed_total"] >= 5;
      },
      seconds(20)))
      << run.err();
  std::this_thread::sleep_for(milliseconds(1000));
  auto res = client.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  second = ParseExposition(res->body);
  // Counters never go down; a second of realtime replay adds pairs.
  for (const auto& [key, value] : first) {
    if (key.find("_total") != std::string::npos || key.find("_bucket") != std::string::npos ||
        key.find("_count") != std::string::npos) {
      EXPECT_GE(second[key], value) << key;
    }
  }
  EXPECT_GT(second["stereodist_pairs_processed_total"], first["stereodist_pairs_processed_total"]);
  EXPECT_GT(second["stereodist_faces_total"], 0);
  EXPECT_GT(second["stereodist_pipeline_cpu_seconds_total"], 0);
  EXPECT_EQ(second["stereodist_stage_seconds_count{stage=\"detect\"}"],
            second["stereodist_stage_seconds_count{stage=\"total\"}"]);
  EXPECT_GT(second["stereodist_last_face_distance_meters"], 0.3);
  EXPECT_LT(second["stereodist_last_face_distance_meters"], 3.0);
  EXPECT_EQ(second.count("stereodist_frames_total{camera=\"left\"}"), 1u);
  EXPECT_EQ(second.count("stereodist_mqtt_messages_dropped_total"), 1u);
  // Only /metrics is served.
  auto other = client.Get("/");
  ASSERT_TRUE(other);
  EXPECT_EQ(other->status, 404);
  run.Signal(SIGINT);
  EXPECT_EQ(run.Wait(seconds(10)), 0) << run.err();
}

TEST(ServiceMetrics, PortInUseIsOneLineNamingTheFlagExit2) {
  const fs::path dir = TempDir("metrics_busy");
  httplib::Server blocker;
  const int port = blocker.bind_to_any_port("127.0.0.1");
  ASSERT_GT(port, 0);
  const std::string addr = "127.0.0.1:" + std::to_string(port);
  Process run(RunArgs({"--pace", "fast", "--max-frames", "3", "--metrics", addr}), dir);
  EXPECT_EQ(run.Wait(seconds(30)), 2);
  EXPECT_EQ(run.err(), "stereodist run: error: --metrics " + addr + ": address in use\n");
  EXPECT_EQ(run.out(), "");
}

TEST(ServiceMetrics, BadAddressIsOneLineExit2) {
  const fs::path dir = TempDir("metrics_bad");
  Process run(RunArgs({"--pace", "fast", "--max-frames", "3", "--metrics", "9480"}), dir);
  EXPECT_EQ(run.Wait(seconds(30)), 2);
  EXPECT_EQ(run.err(),
            "stereodist run: error: --metrics 9480: expected ADDR:PORT, e.g. 127.0.0.1:9480\n");
}

// --- MQTT --------------------------------------------------------------------------------

class ServiceMqtt : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!Broker::Available()) GTEST_SKIP() << "Debian's mosquitto is not installed";
    dir_ = TempDir(std::string("mqtt_") +
                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
    broker_ = std::make_unique<Broker>(dir_);
    ASSERT_TRUE(broker_->Start()) << "mosquitto did not start on port " << broker_->port();
  }
  fs::path Config(const std::string& extra) {
    const fs::path p = dir_ / "stereodist.yaml";
    WriteConfig(p, "mqtt:\n  rig_name: testrig\n  max_rate_hz: 0\n" + extra +
                       "service:\n  status_interval_s: 0.5\n");
    return p;
  }
  fs::path dir_;
  std::unique_ptr<Broker> broker_;
};

TEST_F(ServiceMqtt, MessagesArriveAndParse) {
  Subscriber sub(broker_->port(), "#");
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() > 0; }, seconds(5)));
  // Fast pace: every pair is processed (realtime on a loaded machine would supersede some).
  Process run(
      RunArgs({"--pace", "fast", "--max-frames", "60", "--config",
               Config("  homeassistant_discovery: true\n").string(), "--mqtt", broker_->url()}),
      dir_);
  ASSERT_EQ(run.Wait(seconds(30)), 0) << run.err();
  std::this_thread::sleep_for(milliseconds(300));

  const auto out = PairLines(run.out());
  ASSERT_EQ(out.size(), 60u);
  std::set<std::string> printed(out.begin(), out.end());
  const auto faces = sub.On("stereodist/testrig/faces");
  size_t with_face = 0;
  for (const std::string& l : out) with_face += l.find("\"faces\": []") == std::string::npos;
  ASSERT_GT(with_face, 30u);
  EXPECT_EQ(faces.size(), with_face) << "max_rate_hz 0: one message per pair with faces";
  for (const auto& m : faces) {
    EXPECT_TRUE(printed.count(m.payload)) << "not the JSONL object printed: " << m.payload;
    auto j = nlohmann::json::parse(m.payload);
    EXPECT_FALSE(j["faces"].empty());
    EXPECT_FALSE(m.retain);
  }
  const auto nearest = sub.On("stereodist/testrig/nearest");
  ASSERT_FALSE(nearest.empty());
  for (const auto& m : nearest) {
    auto j = nlohmann::json::parse(m.payload);
    if (!j["depth_m"].is_null()) {
      EXPECT_GT(j["depth_m"].get<double>(), 0.3);
      EXPECT_GT(j["sigma_m"].get<double>(), 0.0);
    }
  }
  const auto status = sub.On("stereodist/testrig/status");
  ASSERT_FALSE(status.empty()) << "status every 0.5 s over 2 s";
  // The last status (sent at the clean stop) holds the final counts.
  auto st = nlohmann::json::parse(status.back().payload);
  EXPECT_EQ(st["pairs"].get<int>(), 60) << status.back().payload;
  EXPECT_TRUE(st.contains("fps") && st.contains("skew_ms") && st.contains("dropped") &&
              st.contains("cpu_ms_per_pair") && st["cameras"].size() == 2);
  const auto avail = sub.On("stereodist/testrig/availability");
  ASSERT_GE(avail.size(), 2u);
  EXPECT_EQ(avail.front().payload, "online");
  EXPECT_EQ(avail.back().payload, "offline") << "a clean stop says offline";
  const auto ha = sub.On("homeassistant/sensor/stereodist_testrig/nearest_distance/config");
  ASSERT_EQ(ha.size(), 1u);
  auto cfg = nlohmann::json::parse(ha.front().payload);
  EXPECT_EQ(cfg["state_topic"], "stereodist/testrig/nearest");
  EXPECT_EQ(sub.On("homeassistant/binary_sensor/stereodist_testrig/face_present/config").size(),
            1u);
  // The summary counts what went out.
  EXPECT_NE(run.err().find("mqtt: "), std::string::npos) << run.err();
  EXPECT_NE(run.err().find(" 0 dropped"), std::string::npos) << run.err();

  // Retained: a late subscriber gets availability and nearest at once.
  Subscriber late(broker_->port(), "stereodist/testrig/#");
  ASSERT_TRUE(
      WaitUntil([&] { return late.On("stereodist/testrig/nearest").size() == 1; }, seconds(5)));
  ASSERT_TRUE(
      WaitUntil([&] { return !late.On("stereodist/testrig/availability").empty(); }, seconds(5)));
  EXPECT_EQ(late.On("stereodist/testrig/availability").front().payload, "offline");
}

TEST_F(ServiceMqtt, RateLimitedFaces) {
  Subscriber sub(broker_->port(), "stereodist/testrig/faces");
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() > 0; }, seconds(5)));
  const fs::path config = dir_ / "rate.yaml";
  WriteConfig(config, "mqtt:\n  rig_name: testrig\n  max_rate_hz: 5\n");
  Process run(RunArgs({"--pace", "realtime", "--max-frames", "60", "--config", config.string(),
                       "--mqtt", broker_->url()}),
              dir_);
  ASSERT_EQ(run.Wait(seconds(30)), 0) << run.err();
  std::this_thread::sleep_for(milliseconds(300));
  const auto faces = sub.messages();
  // 60 pairs at 30 fps (2 s or more on a loaded machine) at 5 Hz: about 10, not one per pair.
  ASSERT_GE(faces.size(), 5u);
  const double span = Seconds(faces.back().at - faces.front().at);
  EXPECT_LE(static_cast<double>(faces.size() - 1), 5.0 * (span + 0.2)) << span << " s";
  EXPECT_LE(faces.size(), 30u);
}

TEST_F(ServiceMqtt, SigkillLeavesOfflineByLastWill) {
  Subscriber sub(broker_->port(), "stereodist/testrig/availability");
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() > 0; }, seconds(5)));
  Process run(RunArgs({"--pace", "realtime", "--loop", "--config", Config("").string(), "--mqtt",
                       broker_->url()}),
              dir_);
  ASSERT_TRUE(WaitUntil(
      [&] {
        auto a = sub.messages();
        return !a.empty() && a.back().payload == "online";
      },
      seconds(20)))
      << run.err();
  run.Signal(SIGKILL);
  run.Wait(seconds(5));
  ASSERT_TRUE(WaitUntil(
      [&] {
        auto a = sub.messages();
        return a.back().payload == "offline";
      },
      seconds(5)))
      << "the broker publishes the last will";
}

TEST_F(ServiceMqtt, BrokerKilledAndRestartedLosesOnlyWhatTheQueueDropped) {
  Subscriber sub(broker_->port(), "stereodist/testrig/faces");
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() > 0; }, seconds(5)));
  // A small queue so that seconds without a broker overflow it; the daemon retries every 4 s
  // so the test's subscriber (every 1 s) is back first and hears the flushed queue.
  Process run(
      RunArgs({"--pace", "realtime", "--loop", "--config",
               Config("  queue_size: 10\n  reconnect_min_s: 4\n  reconnect_max_s: 4\n").string(),
               "--mqtt", broker_->url()}),
      dir_);
  ASSERT_TRUE(WaitUntil([&] { return sub.messages().size() >= 10; }, seconds(20))) << run.err();
  const size_t lines_start = PairLines(run.out()).size();
  std::this_thread::sleep_for(milliseconds(2000));
  const size_t lines_before = PairLines(run.out()).size();
  broker_->Kill();
  const auto killed = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(milliseconds(2000));
  // The pipeline never waited for the broker: the 2 s without it printed about as many lines as
  // the 2 s before (realtime replay; compared, not absolute, so a loaded machine passes).
  const size_t lines_during = PairLines(run.out()).size() - lines_before;
  EXPECT_GE(lines_during * 10, (lines_before - lines_start) * 7)
      << lines_during << " lines without the broker, " << lines_before - lines_start << " before";
  ASSERT_TRUE(broker_->Start());
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() >= 2; }, seconds(10)));
  ASSERT_TRUE(WaitUntil(
      [&] {
        auto m = sub.messages();
        return !m.empty() && m.back().at > killed + milliseconds(2500);
      },
      seconds(10)))
      << "publishing resumes after the restart\n"
      << run.err();
  std::this_thread::sleep_for(milliseconds(1000));
  run.Signal(SIGTERM);
  ASSERT_EQ(run.Wait(seconds(10)), 0) << run.err();
  EXPECT_NE(run.err().find("connection lost; reconnecting"), std::string::npos) << run.err();

  // Every pair with faces printed from the first message the subscriber heard on must have
  // arrived, except what the daemon says it dropped, plus a few in flight at the kill (written
  // into the dying broker's socket).
  const auto messages = sub.messages();
  const auto out = PairLines(run.out());
  size_t from = 0;
  while (from < out.size() && out[from] != messages.front().payload) ++from;
  ASSERT_LT(from, out.size()) << "the first message is not a printed line";
  int64_t expected = 0;
  for (size_t i = from; i < out.size(); ++i) {
    expected += out[i].find("\"faces\": []") == std::string::npos;
  }
  const int64_t got = static_cast<int64_t>(messages.size());
  const int64_t missing = expected - got;
  const std::string err = run.err();
  std::smatch m;
  ASSERT_TRUE(std::regex_search(err, m, std::regex(R"(mqtt: (\d+) sent, (\d+) dropped)"))) << err;
  const int64_t dropped = std::stoll(m[2]);
  EXPECT_GT(dropped, 0) << "2 s at 30 fps cannot fit a queue of 10";
  EXPECT_LE(missing, dropped + 5) << "expected " << expected << ", got " << got;
}

TEST_F(ServiceMqtt, UnreachableBrokerWarnsAndKeepsMeasuring) {
  const int port = FreeLoopbackPort();  // nobody listens here
  Process run(RunArgs({"--pace", "fast", "--max-frames", "20", "--mqtt",
                       "mqtt://127.0.0.1:" + std::to_string(port)}),
              dir_);
  EXPECT_EQ(run.Wait(seconds(60)), 0) << run.err();
  EXPECT_EQ(PairLines(run.out()).size(), 20u);
  EXPECT_NE(run.err().find("broker unreachable"), std::string::npos) << run.err();
}

TEST_F(ServiceMqtt, JournalPrioritiesWhenStderrIsTheJournal) {
  const std::string url = "mqtt://127.0.0.1:" + std::to_string(FreeLoopbackPort());
  Process journal(RunArgs({"--pace", "fast", "--max-frames", "2", "--mqtt", url}), dir_,
                  {.env = {{"JOURNAL_STREAM", "@stderr"}}});
  EXPECT_EQ(journal.Wait(seconds(60)), 0) << journal.err();
  EXPECT_NE(journal.err().find("\n<4>warning: --mqtt " + url + ": broker unreachable"),
            std::string::npos)
      << journal.err();
  EXPECT_NE(journal.err().find("<6>info: "), std::string::npos) << journal.err();
  EXPECT_NE(journal.err().find("\n<6>summary: 2 frames"), std::string::npos) << journal.err();
  // The run's own error line (not spdlog's) carries the error priority too.
  Process failing(
      RunArgs({"--pace", "fast", "--max-frames", "2", "--calib", (dir_ / "missing.yaml").string()}),
      dir_, {.env = {{"JOURNAL_STREAM", "@stderr"}}});
  EXPECT_EQ(failing.Wait(seconds(60)), 2) << failing.err();
  EXPECT_NE(failing.err().find("<3>stereodist run: error: "), std::string::npos) << failing.err();
  // A terminal or a file that is not the journal: unchanged.
  Process plain(RunArgs({"--pace", "fast", "--max-frames", "2", "--mqtt", url}), dir_,
                {.env = {{"JOURNAL_STREAM", "1:1"}}});
  EXPECT_EQ(plain.Wait(seconds(60)), 0) << plain.err();
  EXPECT_NE(plain.err().find("warning: --mqtt " + url), std::string::npos);
  EXPECT_EQ(plain.err().find("<4>"), std::string::npos) << plain.err();
  EXPECT_EQ(plain.err().find("<6>"), std::string::npos) << plain.err();
}

TEST(ServiceMqttBadInput, OneLineNamingTheFlagExit2) {
  const fs::path dir = TempDir("mqtt_bad");
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const fs::path config = dir / "tls.yaml";
  WriteConfig(config, "mqtt:\n  ca_file: /nonexistent/ca.pem\n");
  const fs::path config2 = dir / "creds.yaml";
  WriteConfig(config2, "mqtt:\n  credentials_file: /nonexistent/creds\n");
  const std::vector<Case> cases = {
      {{"--mqtt", "http://127.0.0.1"},
       "--mqtt http://127.0.0.1: expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]"},
      {{"--mqtt", "mqtt://user:secret@127.0.0.1"},
       "--mqtt mqtt://user:secret@127.0.0.1: no user name or password in the URL: put "
       "USER:PASSWORD in mqtt.credentials_file"},
      {{"--mqtt", "mqtt://127.0.0.1:0"}, "--mqtt mqtt://127.0.0.1:0: port must be 1..65535"},
      {{"--mqtt", "mqtts://127.0.0.1"},
       "--mqtt mqtts://127.0.0.1: mqtts needs mqtt.ca_file (the broker's CA certificate)"},
      {{"--config", config.string(), "--mqtt", "mqtts://127.0.0.1"},
       "mqtt.ca_file /nonexistent/ca.pem: no such file"},
      {{"--config", config2.string(), "--mqtt", "mqtt://127.0.0.1"},
       "mqtt.credentials_file /nonexistent/creds: cannot read it"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> extra = {"--pace", "fast", "--max-frames", "2"};
    extra.insert(extra.end(), c.args.begin(), c.args.end());
    Process run(RunArgs(extra), dir);
    EXPECT_EQ(run.Wait(seconds(30)), 2) << c.message;
    EXPECT_EQ(run.err(), "stereodist run: error: " + c.message + "\n");
  }
}

}  // namespace
}  // namespace stereodist::testing
