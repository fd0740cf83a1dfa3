#include "stereodist/base/bounded_queue.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace stereodist {
namespace {

using namespace std::chrono_literals;

TEST(BoundedQueue, DropOldestKeepsNewest) {
  BoundedQueue<int> q(2, QueueFullPolicy::kDropOldest);
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(q.Push(i));
  EXPECT_EQ(q.dropped(), 3u);
  EXPECT_EQ(*q.Pop(0ms), 3);
  EXPECT_EQ(*q.Pop(0ms), 4);
  EXPECT_FALSE(q.Pop(1ms).has_value());
}

TEST(BoundedQueue, BlockWaitsForRoom) {
  BoundedQueue<int> q(1, QueueFullPolicy::kBlock);
  ASSERT_TRUE(q.Push(1));
  std::thread consumer([&] {
    std::this_thread::sleep_for(20ms);
    EXPECT_EQ(*q.Pop(1s), 1);
  });
  EXPECT_TRUE(q.Push(2));  // blocks until the consumer took 1
  consumer.join();
  EXPECT_EQ(*q.Pop(0ms), 2);
  EXPECT_EQ(q.dropped(), 0u);
}

TEST(BoundedQueue, StopWakesEveryWaiter) {
  BoundedQueue<int> empty(1, QueueFullPolicy::kBlock);
  BoundedQueue<int> full(1, QueueFullPolicy::kBlock);
  ASSERT_TRUE(full.Push(7));
  std::thread popper([&] { EXPECT_FALSE(empty.Pop(10s).has_value()); });
  std::thread pusher([&] { EXPECT_FALSE(full.Push(8)); });  // full: blocks until Stop()
  std::this_thread::sleep_for(20ms);
  const auto t0 = std::chrono::steady_clock::now();
  empty.Stop();
  full.Stop();
  pusher.join();
  popper.join();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1s);
  EXPECT_FALSE(full.Push(9));
  EXPECT_EQ(*full.Pop(0ms), 7);  // items queued before Stop() can still be drained
}

}  // namespace
}  // namespace stereodist
