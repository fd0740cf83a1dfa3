// `stereodist run --mqtt` with brokers that misbehave, end to end with the real binary: one
// that accepts the TCP connection and never answers CONNACK, one that answers and then reads
// slowly (both fake broker sockets, since mosquitto does neither on purpose), and Debian's
// mosquitto away for a long time (several reconnect periods; tools/mqtt_outage.sh runs the
// full 10 minutes). In each: the pipeline never waits (every pair is printed, in about the
// time a run without MQTT takes), the queue stays bounded (mqtt.queue_size; the rest is
// counted), and the summary's counts cover what was published.
#include <gtest/gtest.h>
#include <poll.h>

#include <regex>

#include "service/mqtt_subscriber.h"
#include "service/service_test_util.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist::testing {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::seconds;

// A TCP listener on loopback that plays a broker badly. kSilent reads and never answers;
// kSlowReader answers CONNACK, then reads `read_bytes_per_s` (with a small receive buffer, so
// the daemon's socket fills within a second).
class FakeBroker {
 public:
  enum class Mode { kSilent, kSlowReader };
  explicit FakeBroker(Mode mode, int read_bytes_per_s = 2000)
      : mode_(mode), rate_(read_bytes_per_s) {
    listen_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const int rcvbuf = 4096;
    ::setsockopt(listen_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(listen_, reinterpret_cast<sockaddr*>(&a), sizeof(a));
    ::listen(listen_, 8);
    socklen_t len = sizeof(a);
    ::getsockname(listen_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    thread_ = std::thread([this] { Run(); });
  }
  ~FakeBroker() {
    quit_ = true;
    thread_.join();
    for (int fd : clients_) ::close(fd);
    ::close(listen_);
  }
  std::string url() const { return "mqtt://127.0.0.1:" + std::to_string(port_); }
  int connections() const { return connections_.load(); }
  uint64_t bytes_read() const { return bytes_.load(); }

 private:
  void Run() {
    while (!quit_) {
      std::vector<pollfd> fds{{listen_, POLLIN, 0}};
      for (int fd : clients_) fds.push_back({fd, POLLIN, 0});
      ::poll(fds.data(), fds.size(), 100);
      if (fds[0].revents) {
        const int fd = ::accept4(listen_, nullptr, nullptr, SOCK_CLOEXEC);
        if (fd >= 0) {
          ++connections_;
          clients_.push_back(fd);
          answered_.push_back(false);
        }
      }
      for (size_t i = 0; i < clients_.size(); ++i) {
        if (!(fds.size() > i + 1 && fds[i + 1].revents)) continue;
        // The slow reader takes a tenth of its rate per 100 ms round.
        char buf[65536];
        const size_t want =
            mode_ == Mode::kSlowReader ? static_cast<size_t>(rate_ / 10) : sizeof(buf);
        const ssize_t n = ::recv(clients_[i], buf, std::min(want, sizeof(buf)), MSG_DONTWAIT);
        if (n > 0) bytes_ += static_cast<uint64_t>(n);
        if (n > 0 && mode_ == Mode::kSlowReader && !answered_[i]) {
          static const char kConnack[] = {0x20, 0x02, 0x00, 0x00};  // accepted
          ::send(clients_[i], kConnack, sizeof(kConnack), MSG_NOSIGNAL);
          answered_[i] = true;
        }
        if (n == 0) {  // the daemon gave up on this connection
          ::close(clients_[i]);
          clients_.erase(clients_.begin() + static_cast<ptrdiff_t>(i));
          answered_.erase(answered_.begin() + static_cast<ptrdiff_t>(i));
          break;
        }
      }
      if (mode_ == Mode::kSlowReader) std::this_thread::sleep_for(milliseconds(100));
    }
  }

  Mode mode_;
  int rate_;
  int listen_ = -1;
  int port_ = 0;
  std::vector<int> clients_;
  std::vector<bool> answered_;
  std::atomic<bool> quit_{false};
  std::atomic<int> connections_{0};
  std::atomic<uint64_t> bytes_{0};
  std::thread thread_;
};

struct Summary {
  int64_t sent = -1, dropped = -1;
};

Summary MqttSummary(const std::string& err) {
  std::smatch m;
  Summary s;
  if (std::regex_search(err, m, std::regex(R"(mqtt: (\d+) sent, (\d+) dropped)"))) {
    s.sent = std::stoll(m[1]);
    s.dropped = std::stoll(m[2]);
  }
  return s;
}

// The pairs' lines of a JSONL run, and how many had a face (one .../faces message each with
// max_rate_hz 0).
struct Printed {
  size_t pairs = 0, with_face = 0;
};

Printed Count(const std::string& out) {
  Printed p;
  for (const std::string& line : PairLines(out)) {
    ++p.pairs;
    p.with_face += line.find("\"faces\": []") == std::string::npos;
  }
  return p;
}

class MqttFaults : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir(std::string("mqtt_faults_") +
                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::vector<std::string> Args(const std::string& url, const std::string& mqtt_yaml,
                                std::vector<std::string> extra) {
    const fs::path config = dir_ / "run.yaml";
    std::ofstream(config) << "mqtt:\n  rig_name: faultrig\n  max_rate_hz: 0\n" << mqtt_yaml;
    std::vector<std::string> a = {"--config", config.string(), "--mqtt", url};
    a.insert(a.end(), extra.begin(), extra.end());
    return RunArgs(a);
  }
  // A fast-paced run of `pairs` pairs: wall seconds until it exited, or -1.
  double TimedRun(const std::vector<std::string>& args, Process** out) {
    const auto t0 = std::chrono::steady_clock::now();
    child_ = std::make_unique<Process>(args, dir_);
    *out = child_.get();
    if (child_->Wait(seconds(90)) != 0) return -1;
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  fs::path dir_;
  std::unique_ptr<Process> child_;
};

// The broker takes the connection and never says CONNACK: nothing is sent, the queue keeps
// the newest queue_size messages and counts the rest dropped, the pipeline does not wait, the
// daemon retries (libmosquitto gives up on a connection after keepalive_s without an answer),
// and the run ends promptly.
TEST_F(MqttFaults, NeverConnackNeitherBlocksNorGrows) {
  FakeBroker broker(FakeBroker::Mode::kSilent);
  Process* run = nullptr;
  // Fast pace: every pair is processed, so a pipeline that waited for the broker would hang.
  const double took = TimedRun(
      Args(broker.url(), "  queue_size: 10\n", {"--pace", "fast", "--loop", "--max-frames", "150"}),
      &run);
  ASSERT_GT(took, 0) << run->err();
  const Printed p = Count(run->out());
  EXPECT_EQ(p.pairs, 150u);
  const Summary s = MqttSummary(run->err());
  EXPECT_EQ(s.sent, 0) << run->err();
  // Every .../faces message (one per pair with a face) beyond the queue was dropped and
  // counted, and those still queued at the end too: none was silently lost.
  EXPECT_GE(s.dropped, static_cast<int64_t>(p.with_face)) << run->err();
  EXPECT_GE(broker.connections(), 1);
}

// The broker answers, then reads 2 kB/s: what it does not take waits in the socket buffers
// (the kernel's, bounded), in libmosquitto (at most 64 messages in flight) and in the queue
// (mqtt.queue_size, the oldest dropped). The pipeline keeps its pace and the run ends.
TEST_F(MqttFaults, SlowReaderNeitherBlocksNorGrows) {
  FakeBroker broker(FakeBroker::Mode::kSlowReader, 2000);
  Process* run = nullptr;
  const double took = TimedRun(
      Args(broker.url(), "  queue_size: 10\n", {"--pace", "fast", "--loop", "--max-frames", "450"}),
      &run);
  ASSERT_GT(took, 0) << run->err();
  const Printed p = Count(run->out());
  EXPECT_EQ(p.pairs, 450u);
  const Summary s = MqttSummary(run->err());
  ASSERT_GE(s.sent, 0) << run->err();
  // Each pair with a face published .../faces at least; all of it is sent or counted dropped.
  EXPECT_GE(s.sent + s.dropped, static_cast<int64_t>(p.with_face)) << run->err();
  EXPECT_GT(broker.bytes_read(), 0u);
}

// Debian's mosquitto away for 8 s with reconnect_max_s 2 (four reconnect periods, as 10
// minutes are twenty of the default 30 s): the pipeline keeps its pace, the queue its bound,
// and publishing resumes within reconnect_max_s of the broker's return.
TEST_F(MqttFaults, BrokerDownForLongKeepsMeasuringAndResumes) {
  if (!Broker::Available()) GTEST_SKIP() << "Debian's mosquitto is not installed";
  Broker broker(dir_);
  ASSERT_TRUE(broker.Start());
  Subscriber sub(broker.port(), "stereodist/faultrig/faces");
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() > 0; }, seconds(5)));
  Process run(Args(broker.url(), "  queue_size: 10\n  reconnect_min_s: 1\n  reconnect_max_s: 2\n",
                   {"--pace", "realtime", "--loop", "--metrics", "127.0.0.1:0"}),
              dir_);
  ASSERT_TRUE(WaitUntil([&] { return sub.messages().size() >= 10; }, seconds(30))) << run.err();
  auto lines = [&] { return Count(run.out()).pairs; };
  const size_t a = lines();
  std::this_thread::sleep_for(seconds(2));
  const size_t up = lines() - a;
  broker.Kill();
  const size_t b = lines();
  std::this_thread::sleep_for(seconds(8));
  const size_t down = lines() - b;
  // Realtime on a shared host: within half, as the rates of two stretches vary that much.
  EXPECT_GE(down * 10, up * 4 * 5)
      << down << " pairs in 8 s without the broker, " << up << " in 2 s with it";
  ASSERT_TRUE(broker.Start());
  const auto back = std::chrono::steady_clock::now();
  ASSERT_TRUE(WaitUntil([&] { return sub.subscribed() >= 2; }, seconds(10)));
  const size_t heard = sub.messages().size();
  ASSERT_TRUE(WaitUntil([&] { return sub.messages().size() > heard; }, seconds(10))) << run.err();
  // reconnect_max_s (2 s) plus the subscriber's own reconnect (1 s) and slack for a loaded host.
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - back).count(), 6.0);
  run.Signal(SIGTERM);
  ASSERT_EQ(run.Wait(seconds(10)), 0) << run.err();
  const Summary s = MqttSummary(run.err());
  // 8 s at up to 30 pairs/s cannot fit a queue of 10: the rest is counted.
  EXPECT_GT(s.dropped, static_cast<int64_t>(down) / 4) << run.err();
}

}  // namespace
}  // namespace stereodist::testing
