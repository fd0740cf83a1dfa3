#include "stereodist/web/event_hub.h"

#include <algorithm>
#include <chrono>

namespace stereodist::web {

bool EventHub::Subscription::Wait(int timeout_ms, std::vector<std::string>* out) {
  out->clear();
  std::unique_lock lock(mutex_);
  ready_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                  [&] { return stopped_ || !lines_.empty(); });
  if (stopped_) return false;
  if (lines_.empty()) return false;
  while (!lines_.empty()) {
    out->push_back(std::move(lines_.front()));
    lines_.pop_front();
  }
  return true;
}

uint64_t EventHub::Subscription::dropped() const {
  std::lock_guard lock(mutex_);
  return dropped_;
}

std::shared_ptr<EventHub::Subscription> EventHub::Subscribe(int max_clients) {
  std::lock_guard lock(mutex_);
  if (stopped_ || static_cast<int>(subs_.size()) >= max_clients) return nullptr;
  auto s = std::make_shared<Subscription>();
  subs_.push_back(s);
  count_.store(static_cast<int>(subs_.size()));
  return s;
}

void EventHub::Unsubscribe(const std::shared_ptr<Subscription>& s) {
  std::lock_guard lock(mutex_);
  subs_.erase(std::remove(subs_.begin(), subs_.end(), s), subs_.end());
  count_.store(static_cast<int>(subs_.size()));
}

void EventHub::Publish(const std::string& line) {
  std::lock_guard lock(mutex_);
  for (const auto& s : subs_) {
    {
      std::lock_guard sl(s->mutex_);
      while (s->lines_.size() >= queue_lines_) {
        s->lines_.pop_front();
        ++s->dropped_;
      }
      s->lines_.push_back(line);
    }
    s->ready_.notify_one();
  }
}

void EventHub::Stop() {
  std::lock_guard lock(mutex_);
  stopped_ = true;
  for (const auto& s : subs_) {
    {
      std::lock_guard sl(s->mutex_);
      s->stopped_ = true;
    }
    s->ready_.notify_all();
  }
}

}  // namespace stereodist::web
