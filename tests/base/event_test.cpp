#include "stereodist/base/event.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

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

}  // namespace
}  // namespace stereodist
