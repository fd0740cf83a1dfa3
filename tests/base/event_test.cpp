#include "stereodist/base/event.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdlib>
#include <thread>

#include "stereodist/base/logging.h"
#include "test_process.h"

namespace stereodist {
namespace {

TEST(StopEvent, SignalWakesWaiterFromAnotherThread) {
  StopEvent e;
  EXPECT_FALSE(e.IsSignalled());
  std::thread t([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    e.Signal();
  });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(e.WaitFor(5000));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(2));
  t.join();
  EXPECT_TRUE(e.IsSignalled());  // level-triggered: stays signalled
  e.Signal();                    // idempotent
  EXPECT_TRUE(e.IsSignalled());
}

// When eventfd() failed (no descriptor left), Signal() wrote to fd -1 and
// WaitFor() polled fd -1 until its timeout: every stop became a timeout. The stop must still
// arrive, promptly.
TEST(StopEvent, WorksWithoutAnEventfd) {
#ifdef STEREODIST_UBSAN
  GTEST_SKIP() << "under UBSan: its vptr check probes memory through a pipe, and this test "
                  "leaves no descriptor free for one (a false report, not a defect)";
#endif
  GTEST_FLAG_SET(death_test_style, testing::ThreadsafeDeathTestStyle());
  EXPECT_EXIT(
      {
        // Descriptors 0-2 are open, so with a limit of 3 no new one can be made (EMFILE).
        InitLogging("info");  // the failure is logged on stderr
        rlimit lim;
        if (::getrlimit(RLIMIT_NOFILE, &lim) != 0) std::_Exit(5);
        lim.rlim_cur = 3;
        if (::setrlimit(RLIMIT_NOFILE, &lim) != 0) std::_Exit(5);
        StopEvent e;
        if (e.has_fd()) std::_Exit(6);
        if (e.IsSignalled() || e.WaitFor(20)) std::_Exit(7);
        std::thread t([&] {
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
          e.Signal();
        });
        const auto t0 = std::chrono::steady_clock::now();
        const bool woke = e.WaitFor(5000);
        const auto waited = std::chrono::steady_clock::now() - t0;
        t.join();
        std::_Exit(woke && waited < std::chrono::seconds(1) && e.IsSignalled() ? 0 : 3);
      },
      ::testing::ExitedWithCode(0), "eventfd: Too many open files");
}

TEST(UniqueFd, ClosesOnceWithItsCloserAndMoves) {
  static int closed_fd = -1;
  static int closes = 0;
  closes = 0;
  UniqueFd::Closer closer = [](int fd) {
    closed_fd = fd;
    ++closes;
    return 0;
  };
  {
    UniqueFd a(1000, closer);
    UniqueFd b = std::move(a);
    EXPECT_FALSE(a.valid());
    EXPECT_EQ(b.get(), 1000);
    UniqueFd c;
    c = std::move(b);
    EXPECT_EQ(closes, 0);
  }
  EXPECT_EQ(closes, 1);
  EXPECT_EQ(closed_fd, 1000);
  UniqueFd d(1001, closer);
  EXPECT_EQ(d.Release(), 1001);
  d.Reset();
  EXPECT_EQ(closes, 1);  // released: not closed
}

}  // namespace
}  // namespace stereodist
