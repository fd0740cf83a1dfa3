#include "stereodist/web/frame_slot.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "stereodist/web/event_hub.h"

namespace stereodist::web {
namespace {

class Numbered : public WebFrame {
 public:
  explicit Numbered(uint64_t id) : id_(id) {}
  uint64_t id() const override { return id_; }
  cv::Mat Render(ViewSide) const override { return cv::Mat(4, 4, CV_8UC3, cv::Scalar::all(1)); }

 private:
  uint64_t id_;
};

TEST(FrameSlot, KeepsOnlyTheNewestAndCountsUnreadOnesAsDropped) {
  FrameSlot slot;
  EXPECT_FALSE(slot.watched());
  for (uint64_t i = 1; i <= 5; ++i) slot.Put(std::make_shared<Numbered>(i));
  uint64_t seq = 0;
  auto f = slot.WaitNewer(0, 10, &seq);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->id(), 5u);
  EXPECT_EQ(seq, 5u);
  EXPECT_EQ(slot.dropped(), 4u);  // 1..4 were replaced before anyone took them
  // Nothing newer: times out.
  EXPECT_FALSE(slot.WaitNewer(seq, 20, &seq));
  slot.Put(std::make_shared<Numbered>(6));
  EXPECT_EQ(slot.dropped(), 4u);  // 5 had been taken
}

TEST(FrameSlot, WatchCountsClientsAndStopWakesWaiters) {
  FrameSlot slot;
  {
    FrameSlot::Watch a(&slot), b(&slot);
    EXPECT_TRUE(slot.watched());
    EXPECT_EQ(slot.watchers(), 2);
  }
  EXPECT_FALSE(slot.watched());
  std::atomic<bool> returned{false};
  std::thread waiter([&] {
    uint64_t seq = 0;
    EXPECT_FALSE(slot.WaitNewer(0, 5000, &seq));
    returned = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  slot.Stop();
  waiter.join();
  EXPECT_TRUE(returned);
}

TEST(FrameSlot, ProducerNeverWaitsForASlowConsumer) {
  FrameSlot slot;
  FrameSlot::Watch w(&slot);
  std::atomic<bool> done{false};
  uint64_t taken = 0;
  std::thread consumer([&] {
    uint64_t seq = 0;
    while (!done) {
      if (slot.WaitNewer(seq, 20, &seq)) {
        ++taken;
        std::this_thread::sleep_for(std::chrono::milliseconds(5));  // a slow client
      }
    }
  });
  for (uint64_t i = 1; i <= 20000; ++i) slot.Put(std::make_shared<Numbered>(i));
  done = true;
  consumer.join();
  EXPECT_EQ(slot.put_count(), 20000u);
  EXPECT_GT(slot.dropped(), 0u);
  EXPECT_LT(taken, 20000u);
}

TEST(EventHub, EveryClientGetsEveryLineInOrder) {
  EventHub hub(16);
  EXPECT_FALSE(hub.has_subscribers());
  auto a = hub.Subscribe(2), b = hub.Subscribe(2);
  ASSERT_TRUE(a && b);
  EXPECT_FALSE(hub.Subscribe(2)) << "the client cap is 2";
  for (int i = 0; i < 5; ++i) hub.Publish("line " + std::to_string(i));
  for (auto* s : {&a, &b}) {
    std::vector<std::string> got;
    ASSERT_TRUE((*s)->Wait(10, &got));
    ASSERT_EQ(got.size(), 5u);
    for (int i = 0; i < 5; ++i) EXPECT_EQ(got[i], "line " + std::to_string(i));
  }
  hub.Unsubscribe(a);
  EXPECT_EQ(hub.subscribers(), 1);
}

TEST(EventHub, SlowClientLosesOldestLinesNotThePublisher) {
  EventHub hub(4);
  auto s = hub.Subscribe(1);
  for (int i = 0; i < 10; ++i) hub.Publish(std::to_string(i));
  std::vector<std::string> got;
  ASSERT_TRUE(s->Wait(10, &got));
  EXPECT_EQ(got, (std::vector<std::string>{"6", "7", "8", "9"}));
  EXPECT_EQ(s->dropped(), 6u);
  hub.Stop();
  EXPECT_FALSE(s->Wait(1000, &got));
  EXPECT_FALSE(hub.Subscribe(1));
}

}  // namespace
}  // namespace stereodist::web
