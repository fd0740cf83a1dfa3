// The page end to end: the stereodist binary with --http, a real HTTP client, and Debian's
// headless Chromium loading the page (skipped with the reason where Chromium cannot start).
#include <gtest/gtest.h>
#include <httplib.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "session_builder.h"
#include "stereodist/base/files.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"
#include "web_test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::Chromium;
using testing::Process;
using testing::RunCommand;
using testing::ShellArgv;
using testing::StereodistBinary;

const std::string kDemo = std::string(STEREODIST_SOURCE_DIR) + "/config/demo";
// The demo's frames as image sequences (30 fps) with its calibration.
const std::string kDemoImages = " --left-images '" + kDemo + "/left_*.jpg' --right-images '" +
                                kDemo + "/right_*.jpg' --calib " + kDemo +
                                "/calibration.yaml --fps 30";
// The same at 10 fps, for paced runs with room to spare on a loaded host, named relative to
// the source folder (the run starts there): the page shows the source as given, and its
// picture in docs/ should not show the path of the machine it was taken on.
const std::string kInSourceDir = "env -C '" + std::string(STEREODIST_SOURCE_DIR) + "' ";
const std::string kDemoImages10 =
    " --left-images 'config/demo/left_*.jpg' --right-images 'config/demo/right_*.jpg'"
    " --calib config/demo/calibration.yaml --fps 10";
const std::string kUrlPattern = R"((http://127\.0\.0\.1:[0-9]+))";

// Leaves a screenshot in BUILD/tests/web/ (tools/web_screenshots.sh copies them to docs/).
void WriteShot(const std::string& name, const std::vector<uint8_t>& png) {
  const fs::path d = fs::path(STEREODIST_BINARY_DIR) / "tests" / "web";
  fs::create_directories(d);
  auto w = WriteFileAtomic(d / name, std::string(png.begin(), png.end()), true);
  EXPECT_TRUE(w) << w.error().message;
}

std::map<uint64_t, nlohmann::json> JsonlByFrame(const std::string& out) {
  std::map<uint64_t, nlohmann::json> m;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded() && j.contains("frame")) m[j["frame"].get<uint64_t>()] = j;
  }
  return m;
}

int Port(const std::string& url) { return std::stoi(url.substr(url.rfind(':') + 1)); }

class WebCli : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::TempDir("web_cli"); }
  void TearDown() override { EXPECT_TRUE(testing::RemoveTree(dir_)) << dir_; }
  // Bad input: exit 2 and one line on stderr naming `what`.
  void ExpectBadInput(const std::string& cmd, const std::string& what) {
    auto r = RunCommand(cmd);
    EXPECT_EQ(r.exit_code, 2) << cmd << "\n" << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  fs::path dir_;
};

TEST_F(WebCli, BadHttpFlagsAreOneLineExit2) {
  const std::string run = StereodistBinary() + " run --replay " + kDemo + " --max-frames 3";
  ExpectBadInput(run + " --http 0.0.0.0:0", "--http-token-file");
  ExpectBadInput(run + " --http nonsense", "--http");
  ExpectBadInput(run + " --http 127.0.0.1:70000", "--http");
  ExpectBadInput(run + " --http 127.0.0.1:0 --http-token-file " + (dir_ / "none").string(),
                 "--http-token-file");
  // A port in use.
  httplib::Server other;
  const int port = other.bind_to_any_port("127.0.0.1");
  ASSERT_GT(port, 0);
  ExpectBadInput(run + " --http 127.0.0.1:" + std::to_string(port), "in use");
  ExpectBadInput(StereodistBinary() + " record --replay " + kDemo + " --out " +
                     (dir_ / "rec").string() + " --http 127.0.0.1:0",
                 "--calibration");
  EXPECT_FALSE(fs::exists(dir_ / "rec"));
}

// Why this test once failed at random (3 of 5 runs, also alone): it replayed at 30 fps with
// --pace realtime, where a loaded host drops pairs (newest only); the tracker then gave the
// face a new id after a gap, so the chart held several short lines, and the test looked at the
// first (often < 20 points); between its waits and its reads the page kept changing. Now the
// replay runs at 10 fps (the pipeline has 100 ms per pair, about 10x its time on this host
// under load; a drop changes nothing checked below), --loop (the page never sees the end),
// every value checked comes from one evaluation of the page, the points are counted over all
// lines, and the waits have one generous deadline (they end as soon as the page is there).
TEST_F(WebCli, RunPageShowsTheDistancesAChartAndTheAnnotatedVideo) {
  Chromium chrome;
  std::string why;
  if (!chrome.Start(dir_, &why)) GTEST_SKIP() << "chromium cannot start here: " << why;
  Process run(ShellArgv(kInSourceDir + StereodistBinary() + " run" + kDemoImages10 +
                        " --pace realtime --loop --format jsonl --http 127.0.0.1:0"),
              dir_ / "run.out", dir_ / "run.err");
  auto url = run.WaitForStderr("web page at " + kUrlPattern, 60000);
  ASSERT_TRUE(url) << run.err();
  const std::string s = chrome.OpenPage(*url + "/");
  ASSERT_FALSE(s.empty()) << chrome.last_error();

  // One state of the page, once it shows a face, >= 20 chart points, a video frame and the rig.
  std::string last;
  auto state = chrome.PollValue(s, R"JS((() => {
      const td = document.querySelector('#faces td.depth');
      let points = 0;
      for (const l of document.querySelectorAll('#chart polyline.line'))
        points += l.getAttribute('points').trim().split(/\s+/).length;
      const v = document.getElementById('view');
      const rig = document.querySelector('#rig td');
      const now = {face: !!td, points: points, video: v.naturalWidth, rig: !!rig,
                   text: document.body.innerText.slice(0, 300)};
      if (!td || points < 20 || !(v.naturalWidth > 0) || !rig) return {waiting: now};
      return {frame: Number(td.dataset.frame), text: td.textContent, depth: td.dataset.depth,
              points: points};
    })())JS",
                                120000, &last);
  ASSERT_TRUE(state) << last << "\n" << run.err();
  // tools/web_screenshots.sh lets the chart fill for the README's picture (nothing checked
  // depends on it).
  if (const char* wait = std::getenv("STEREODIST_WEB_SHOT_WAIT_S")) {
    std::this_thread::sleep_for(std::chrono::seconds(std::atoi(wait)));
  }
  // The video region where the page puts it, then the screenshot.
  auto rect = chrome.Eval(s,
                          "(() => { const r = document.getElementById('view')"
                          ".getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })()");
  const std::vector<uint8_t> png = chrome.Screenshot(s);
  run.Signal(SIGINT);
  ASSERT_TRUE(run.Exited(30000));
  EXPECT_EQ(run.exit_code(), 0) << run.err();

  // The distance on the page is the JSONL line of the same frame: shown within 1 %, and the
  // number behind it is the printed one.
  const uint64_t frame = (*state)["frame"].get<uint64_t>();
  const std::string text = (*state)["text"];
  const auto lines = JsonlByFrame(run.out());
  ASSERT_TRUE(lines.count(frame)) << "frame " << frame << " not in the JSONL output";
  const auto& faces = lines.at(frame)["faces"];
  ASSERT_FALSE(faces.empty()) << lines.at(frame).dump();
  const double printed = faces[0]["depth_m"].get<double>();
  EXPECT_NEAR(std::stod(text), printed, 0.01 * printed) << text << " vs " << printed;
  EXPECT_DOUBLE_EQ(std::stod((*state)["depth"].get<std::string>()), printed);
  EXPECT_GE((*state)["points"].get<int>(), 20);

  // The screenshot shows the annotated video where the page puts it: not blank, a box drawn.
  ASSERT_FALSE(png.empty()) << chrome.last_error();
  WriteShot("web_run.png", png);
  cv::Mat shot = cv::imdecode(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(shot.empty());
  ASSERT_TRUE(rect && rect->size() == 4);
  cv::Rect r(static_cast<int>((*rect)[0].get<double>()), static_cast<int>((*rect)[1].get<double>()),
             static_cast<int>((*rect)[2].get<double>()),
             static_cast<int>((*rect)[3].get<double>()));
  r &= cv::Rect(0, 0, shot.cols, shot.rows);
  ASSERT_GT(r.area(), 100 * 100) << r;
  cv::Scalar mean, stddev;
  cv::meanStdDev(shot(r), mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 30.0) << "the video region is blank";
  // The overlay's face box: green (0, 220, 0) when detected, orange (0, 200, 255) when only
  // tracked on that frame; the demo's picture is grey, so neither colour is there without it.
  cv::Mat green, orange;
  cv::inRange(shot(r), cv::Scalar(0, 170, 0), cv::Scalar(90, 255, 90), green);
  cv::inRange(shot(r), cv::Scalar(0, 150, 200), cv::Scalar(90, 240, 255), orange);
  EXPECT_GT(cv::countNonZero(green) + cv::countNonZero(orange), 200) << "no face box drawn";
}

// A calibration recording as a person holds the board: each of OpenCV's sample pairs three
// times (still), then an empty frame (moving on).
fs::path HeldOpenCvSession(const fs::path& dir) {
  Manifest m = testing::TwoCameraManifest("MJPG", 640, 480, "opencv sample");
  m.kind = "sequence";
  m.timestamp_source = "synthetic";
  testing::SessionBuilder session(dir, m, 33'333'333);
  EXPECT_TRUE(session.ok()) << session.error();
  std::vector<uint8_t> blank;
  cv::imencode(".jpg", cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)), blank);
  auto add = [&](const std::vector<uint8_t>& l, const std::vector<uint8_t>& r) {
    EXPECT_TRUE(session.Add(l, r)) << session.error();
  };
  for (const char* i :
       {"01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"}) {
    const auto l = testing::OpenCvSample("left", i), r = testing::OpenCvSample("right", i);
    for (int k = 0; k < 3; ++k) add(l, r);
    add(blank, blank);
  }
  // Last, the first board once more (refused: seen before): the pair the page shows at the
  // end, with its corners drawn, after an empty one.
  add(testing::OpenCvSample("left", "01"), testing::OpenCvSample("right", "01"));
  return dir;
}

TEST_F(WebCli, CalibrationAssistantCountsCalibratesAndNeverOverwritesUnasked) {
  Chromium chrome;
  std::string why;
  if (!chrome.Start(dir_, &why)) GTEST_SKIP() << "chromium cannot start here: " << why;
  const fs::path held = HeldOpenCvSession(dir_ / "held"), out = dir_ / "calib_session";
  Process rec(ShellArgv(StereodistBinary() + " record --calibration --board 9x6 --square-mm 25 " +
                        "--replay " + held.string() + " --pace fast --keep-going --out " +
                        out.string() + " --http 127.0.0.1:0"),
              dir_ / "rec.out", dir_ / "rec.err");
  auto url = rec.WaitForStderr("calibration assistant at " + kUrlPattern, 30000);
  ASSERT_TRUE(url) << rec.err();
  const std::string s = chrome.OpenPage(*url + "/");
  ASSERT_FALSE(s.empty()) << chrome.last_error();
  // The recording ends (the page stays): its session holds the kept views.
  ASSERT_TRUE(rec.WaitForStderr("calibration assistant: http", 60000)) << rec.err();
  auto session = ReadSession(out);
  ASSERT_TRUE(session) << session.error().message;
  const size_t kept = session->entries.size();
  ASSERT_GE(kept, 5u) << rec.err();
  ASSERT_TRUE(chrome.WaitFor(
      s, "document.getElementById('views').textContent === '" + std::to_string(kept) + "'", 20000))
      << chrome.Eval(s, "document.body.innerText").value_or("?").dump();
  // The live view shows the recording's last pair (a board, its corners drawn in colour),
  // not the empty grey pair before it.
  std::string last;
  auto shown = chrome.PollValue(s, R"JS((() => {
      const v = document.getElementById('view');
      if (!(v.naturalWidth > 0)) return {waiting: 'no picture'};
      const c = document.createElement('canvas');
      c.width = v.naturalWidth; c.height = v.naturalHeight;
      const g = c.getContext('2d');
      g.drawImage(v, 0, 0);
      const d = g.getImageData(0, c.height >> 3, c.width, c.height - (c.height >> 3)).data;
      let n = 0, coloured = 0;
      for (let i = 0; i < d.length; i += 4 * 7) {
        ++n;
        const hi = Math.max(d[i], d[i + 1], d[i + 2]), lo = Math.min(d[i], d[i + 1], d[i + 2]);
        if (hi - lo > 80) ++coloured;
      }
      return coloured > 0.002 * n ? {coloured: coloured / n} : {waiting: {coloured: coloured / n}};
    })())JS",
                                20000, &last);
  EXPECT_TRUE(shown) << "the view does not show the last pair: " << last;
  // Coverage bars filled (X and Y spread at least a little).
  auto progress = chrome.Eval(
      s,
      "Array.from(document.querySelectorAll('#bars .fill')).map(e => Number(e.dataset.progress))");
  ASSERT_TRUE(progress && progress->size() == 4) << (progress ? progress->dump() : "none");
  EXPECT_GT((*progress)[0].get<double>(), 0.2);
  EXPECT_GT((*progress)[1].get<double>(), 0.2);
  auto outlines = chrome.Eval(s, "document.querySelectorAll('#covmap polygon.l').length");
  EXPECT_EQ(outlines->get<size_t>(), kept);

  // Calibrate in the page: the same RMS as `stereodist calibrate` on the recorded views.
  ASSERT_TRUE(chrome.Eval(s, "document.getElementById('calibrate').click(), true"));
  ASSERT_TRUE(chrome.WaitFor(s, "document.getElementById('rms').dataset.rms", 120000))
      << chrome.Eval(s, "document.getElementById('actionmsg').textContent").value_or("?").dump();
  const double page_rms =
      std::stod(chrome.Eval(s, "document.getElementById('rms').dataset.rms")->get<std::string>());
  auto cli = RunCommand(StereodistBinary() + " calibrate " + out.string() +
                        " --format json --out " + (dir_ / "cli.yaml").string());
  ASSERT_EQ(cli.exit_code, 0) << cli.err;
  const double cli_rms = nlohmann::json::parse(cli.out)["stereo_rms_px"].get<double>();
  EXPECT_NEAR(page_rms, cli_rms, 1e-9 + 1e-6 * cli_rms);
  ASSERT_TRUE(chrome.WaitFor(s, "document.getElementById('reportpic').naturalWidth > 0", 10000));

  // Save writes the session's calibration.yaml, which check-calib accepts.
  const fs::path saved = out / "calibration.yaml";
  ASSERT_TRUE(chrome.Eval(s, "document.getElementById('save').click(), true"));
  ASSERT_TRUE(chrome.WaitFor(s, "document.getElementById('actionmsg').dataset.saved", 20000));
  EXPECT_EQ(
      chrome.Eval(s, "document.getElementById('actionmsg').dataset.saved")->get<std::string>(),
      "wrote");
  ASSERT_TRUE(fs::exists(saved));
  const std::string first = testing::ReadText(saved);
  auto check = RunCommand(StereodistBinary() + " check-calib " + out.string() + " --calib " +
                          saved.string() + " --board 9x6 --format json");
  EXPECT_EQ(check.exit_code, 0) << check.err << check.out;
  auto cj = nlohmann::json::parse(check.out, nullptr, false);
  ASSERT_FALSE(cj.is_discarded()) << check.out;
  EXPECT_NE(cj["verdict"], "RECALIBRATE") << check.out;

  // A second Save asks; declined, the file stays as it was.
  const auto mtime = fs::last_write_time(saved);
  ASSERT_TRUE(chrome.Eval(s,
                          "document.getElementById('actionmsg').dataset.saved = '', "
                          "document.getElementById('save').click(), true"));
  ASSERT_TRUE(chrome.WaitFor(s, "document.getElementById('actionmsg').dataset.saved", 20000));
  EXPECT_EQ(
      chrome.Eval(s, "document.getElementById('actionmsg').dataset.saved")->get<std::string>(),
      "declined");
  EXPECT_EQ(chrome.dialogs(), 1);
  EXPECT_EQ(testing::ReadText(saved), first);
  EXPECT_EQ(fs::last_write_time(saved), mtime);
  // And a client that does not confirm is refused (409), not obeyed.
  httplib::Client c("127.0.0.1", Port(*url));
  auto r = c.Post("/api/save", {{"X-Stereodist-Request", "1"}}, "{}", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(fs::last_write_time(saved), mtime);

  const std::vector<uint8_t> png = chrome.Screenshot(s);
  ASSERT_FALSE(png.empty()) << chrome.last_error();
  WriteShot("web_calibration.png", png);
  rec.Signal(SIGINT);
  ASSERT_TRUE(rec.Exited(15000));
  EXPECT_EQ(rec.exit_code(), 0) << rec.err();
}

// A number from the summary line: the one after `key` ("superseded 3", "p95 20.37").
double SummaryValue(const std::string& err, const std::string& key) {
  const std::regex re(key + " ([0-9.]+)");
  std::smatch m;
  return std::regex_search(err, m, re) ? std::stod(m[1].str()) : -1.0;
}

// A live-view client: reads /stream.mjpg and notes each part's X-Frame-Id. After `keep` parts
// it stops reading (a stalled client: the server's thread for it blocks once the socket
// buffers fill) until `release`.
struct StreamClient {
  std::vector<uint64_t> ids;
  std::mutex mutex;
  void Run(int port, const std::string& path, int keep, const std::atomic<bool>* release) {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(60, 0);
    std::string tail;
    c.Get(path, [&](const char* d, size_t n) {
      tail.append(d, n);
      for (size_t p; (p = tail.find("X-Frame-Id: ")) != std::string::npos;) {
        const size_t e = tail.find("\r\n", p);
        if (e == std::string::npos) break;
        std::lock_guard lock(mutex);
        ids.push_back(std::stoull(tail.substr(p + 12, e - p - 12)));
        tail.erase(0, e);
      }
      if (tail.size() > 256) tail.erase(0, tail.size() - 256);
      int got;
      {
        std::lock_guard lock(mutex);
        got = static_cast<int>(ids.size());
      }
      if (keep > 0 && got >= keep) {
        while (!release->load()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
        return false;
      }
      return !release->load();
    });
  }
  // The id of the k-th part received (0 = first).
  std::optional<uint64_t> Part(size_t k) {
    std::lock_guard lock(mutex);
    if (ids.size() <= k) return std::nullopt;
    return ids[k];
  }
  size_t Count() {
    std::lock_guard lock(mutex);
    return ids.size();
  }
};

// With two clients on the stream (one reading every part it is sent, one that stops reading
// after its first), the pipeline drops no pair: every frame from the moment both clients
// have a picture to the end of the run is in the JSONL output.
//
// Paced like a camera (--pace realtime: newest pair only), at 5 fps: the pipeline has 200 ms
// per pair, where it needs ~10 ms (~55 ms on this 2-core host under a parallel build). The
// page's work for a pair on the pipeline thread (OnResult) is a copy of the face list and
// two hand-overs that never wait for a client (WebServerTest.StalledClientsNeverHoldUpThe-
// Producer shows that without any timing); the pictures are drawn and encoded on the server's
// threads. So a pair lost here means the page held the pipeline thread up, unless the host
// itself was too slow: the test skips only when pairs were lost AND the pipeline's own
// processing time per pair (the summary's p95, which excludes the result sink where the page
// runs) exceeded half the 200 ms, i.e. the host, not the page, explains the loss.
TEST_F(WebCli, TwoLiveViewClientsCostThePipelineNoPairs) {
  constexpr double kIntervalMs = 200.0;  // --fps 5
  Process run(ShellArgv(StereodistBinary() + " run --left-images '" + kDemo + "/left_*.jpg' " +
                        "--right-images '" + kDemo + "/right_*.jpg' --calib " + kDemo +
                        "/calibration.yaml --fps 5 --pace realtime --max-frames 40 --format jsonl "
                        "--http 127.0.0.1:0"),
              dir_ / "run.out", dir_ / "run.err");
  auto url = run.WaitForStderr("web page at " + kUrlPattern, 60000);
  ASSERT_TRUE(url) << run.err();
  std::atomic<bool> release{false};
  StreamClient reading, stalled;
  std::thread a([&] { reading.Run(Port(*url), "/stream.mjpg", 0, &release); });
  std::thread b([&] { stalled.Run(Port(*url), "/stream.mjpg?side=both&width=1280", 1, &release); });
  // The stalled client is let go once the last pair is printed (else the run's shutdown would
  // wait for the server's write timeout on it, 5 s).
  for (int i = 0; i < 1200 && !run.Exited(0) && run.err().find("summary:") == std::string::npos;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  release = true;
  const bool ended = run.Exited(60000);
  a.join();
  b.join();
  ASSERT_TRUE(ended) << run.err();
  EXPECT_EQ(run.exit_code(), 0) << run.err();

  const auto lines = JsonlByFrame(run.out());
  // --max-frames counts the pairs read, so a pair superseded at the start (the first pair's
  // processing is the slowest) leaves fewer than 40 lines.
  ASSERT_GE(lines.size(), 30u) << run.err();
  // Counted from the reading client's second picture on, once the stalled one has its first:
  // both are on the stream and the pipeline is past its first pair (the slowest, the detector
  // starting up; the pair after it can be superseded on a loaded host before anyone watches).
  const auto second_a = reading.Part(1), first_b = stalled.Part(0);
  ASSERT_TRUE(second_a && first_b) << "a client got no picture: " << run.err();
  EXPECT_EQ(stalled.Count(), 1u);
  const uint64_t from = std::max(*second_a, *first_b), to = lines.rbegin()->first;
  // Both clients must have watched most of the run for the claim to mean something.
  ASSERT_LE(from, 20u) << "the clients connected late (frame " << from << ")";
  std::vector<uint64_t> lost;
  for (uint64_t f = from; f <= to; ++f) {
    if (!lines.count(f)) lost.push_back(f);
  }
  EXPECT_GE(reading.Count(), 5u) << "the reading client stopped getting pictures";
  if (!lost.empty()) {
    const double p95 = SummaryValue(run.err(), "p95");
    if (p95 > kIntervalMs / 2) {
      GTEST_SKIP() << lost.size() << " pairs lost, but the pipeline itself took p95 " << p95
                   << " ms per pair of the " << kIntervalMs
                   << " ms: this host is too loaded to tell: " << run.err();
    }
    ADD_FAILURE() << "pairs lost while two clients watched: " << ::testing::PrintToString(lost)
                  << " (frames " << from << ".." << to << ")\n"
                  << run.err();
  }
}

// The contracts of `run --http` from outside, set up by the config file alone (http.*): the
// event stream carries exactly the lines `run --format jsonl` prints; /metrics is the
// service's text from the same server; the page has its policy; anything else is 404; the
// caps on clients and the live-view rate hold (checked as upper bounds, so a slow host
// cannot fail them).
TEST_F(WebCli, RunServesTheContractsWithTheConfigsCaps) {
  const fs::path config = dir_ / "web.yaml";
  std::ofstream(config) << "http:\n  listen: \"127.0.0.1:0\"\n  stream_fps: 2.0\n"
                        << "  max_stream_clients: 1\n  max_event_clients: 1\n";
  Process run(ShellArgv(kInSourceDir + StereodistBinary() + " run --config " + config.string() +
                        kDemoImages10 + " --pace realtime --max-frames 40 --format jsonl"),
              dir_ / "run.out", dir_ / "run.err");
  auto url = run.WaitForStderr("web page at " + kUrlPattern, 60000);
  ASSERT_TRUE(url) << run.err();
  const int port = Port(*url);
  std::string events;
  std::atomic<bool> events_on{false}, stream_on{false};
  std::vector<std::chrono::steady_clock::time_point> parts;
  std::mutex mutex;
  std::thread ev([&] {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(60, 0);
    c.Get("/api/events", [&](const char* d, size_t n) {
      events_on = true;
      std::lock_guard lock(mutex);
      events.append(d, n);
      return true;
    });
  });
  std::thread st([&] {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(60, 0);
    std::string tail;
    c.Get("/stream.mjpg", [&](const char* d, size_t n) {
      stream_on = true;
      tail.append(d, n);
      for (size_t p; (p = tail.find("X-Frame-Id: ")) != std::string::npos;) {
        std::lock_guard lock(mutex);
        parts.push_back(std::chrono::steady_clock::now());
        tail.erase(0, p + 12);
      }
      if (tail.size() > 64) tail.erase(0, tail.size() - 64);
      return true;
    });
  });
  for (int i = 0; i < 300 && !(events_on && stream_on); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(events_on && stream_on) << run.err();
  httplib::Client c("127.0.0.1", port);
  // One of each at once (http.max_*_clients: 1).
  auto second_stream = c.Get("/stream.mjpg");
  ASSERT_TRUE(second_stream);
  EXPECT_EQ(second_stream->status, 503);
  auto second_events = c.Get("/api/events");
  ASSERT_TRUE(second_events);
  EXPECT_EQ(second_events->status, 503);
  auto page = c.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("default-src 'none'"),
            std::string::npos);
  auto metrics = c.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_EQ(metrics->status, 200);
  EXPECT_NE(metrics->body.find("stereodist_frames_total"), std::string::npos) << metrics->body;
  auto status = c.Get("/api/status");
  ASSERT_TRUE(status);
  auto sj = nlohmann::json::parse(status->body, nullptr, false);
  ASSERT_FALSE(sj.is_discarded()) << status->body;
  EXPECT_EQ(sj["server"]["stream_fps"], 2.0);
  EXPECT_EQ(sj["cameras"].size(), 2u);
  EXPECT_TRUE(sj["pipeline"].contains("cpu_ms_per_pair"));
  // The assistant's actions do not exist on a measuring run; nor does anything else.
  for (const char* path : {"/api/calibrate", "/api/save", "/api/nope", "/../etc/passwd"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404) << path;
  }
  auto post = c.Post("/api/save", {{"X-Stereodist-Request", "1"}}, "{}", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 404);

  ASSERT_TRUE(run.Exited(60000)) << run.err();
  ev.join();
  st.join();
  EXPECT_EQ(run.exit_code(), 0) << run.err();

  // Every event is a stdout line, byte for byte (the pairs' lines: sync's status lines, with
  // an "event" key, are not pairs).
  std::map<uint64_t, std::string> printed;
  {
    std::istringstream in(run.out());
    for (std::string line; std::getline(in, line);) {
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (!j.is_discarded() && !j.contains("event")) printed[j["frame"].get<uint64_t>()] = line;
    }
  }
  int matched = 0;
  std::istringstream in(events);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("data: ", 0) != 0) continue;
    const std::string data = line.substr(6);
    auto j = nlohmann::json::parse(data, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << data;
    const uint64_t frame = j["frame"].get<uint64_t>();
    ASSERT_TRUE(printed.count(frame)) << data;
    EXPECT_EQ(data, printed[frame]);
    ++matched;
  }
  EXPECT_GE(matched, 10) << events.substr(0, 300);
  // http.stream_fps: 2 -- at most 2 parts a second (plus the one at the start).
  std::lock_guard lock(mutex);
  ASSERT_GE(parts.size(), 2u);
  const double span_s = std::chrono::duration<double>(parts.back() - parts.front()).count();
  EXPECT_LE(static_cast<double>(parts.size() - 1), 2.0 * span_s + 1.0)
      << parts.size() << " parts in " << span_s << " s";
}

}  // namespace
}  // namespace stereodist
