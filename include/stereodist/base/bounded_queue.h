// Bounded queue between threads with Stop() that wakes every waiter.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

namespace stereodist {

// What Push() does when the queue is full.
enum class QueueFullPolicy {
  kBlock,       // wait for room (replay at --pace fast: every frame is processed)
  kDropOldest,  // discard the oldest item (live capture: the consumer always gets the newest)
};

// Multi-producer multi-consumer queue. Safe to call from any thread.
template <typename T>
class BoundedQueue {
 public:
  BoundedQueue(size_t capacity, QueueFullPolicy policy)
      : capacity_(capacity ? capacity : 1), policy_(policy) {}

  // Adds an item. Returns false if the queue is stopped. With kDropOldest, never blocks.
  bool Push(T item) {
    {
      std::unique_lock lock(mutex_);
      if (policy_ == QueueFullPolicy::kBlock) {
        not_full_.wait(lock, [&] { return stopped_ || items_.size() < capacity_; });
      }
      if (stopped_) return false;
      while (items_.size() >= capacity_) {
        items_.pop_front();
        ++dropped_;
      }
      items_.push_back(std::move(item));
    }
    // Woken after the unlock, the consumer does not find the lock still held and sleep on it
    // again (a second futex wait and wake per item).
    not_empty_.notify_one();
    return true;
  }

  // Takes the oldest item, waiting up to `timeout`. Empty if timed out or stopped and drained.
  template <typename Rep, typename Period>
  std::optional<T> Pop(std::chrono::duration<Rep, Period> timeout) {
    std::unique_lock lock(mutex_);
    if (!not_empty_.wait_for(lock, timeout, [&] { return stopped_ || !items_.empty(); })) {
      return std::nullopt;
    }
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    lock.unlock();
    not_full_.notify_one();
    return item;
  }

  // Wakes every waiter; later pushes fail. Items still queued can be popped.
  void Stop() {
    std::lock_guard lock(mutex_);
    stopped_ = true;
    not_empty_.notify_all();
    not_full_.notify_all();
  }

  bool stopped() const {
    std::lock_guard lock(mutex_);
    return stopped_;
  }
  // Items discarded by kDropOldest so far.
  size_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }
  size_t size() const {
    std::lock_guard lock(mutex_);
    return items_.size();
  }

 private:
  const size_t capacity_;
  const QueueFullPolicy policy_;
  mutable std::mutex mutex_;
  std::condition_variable not_empty_;
  std::condition_variable not_full_;
  std::deque<T> items_;
  bool stopped_ = false;
  size_t dropped_ = 0;
};

}  // namespace stereodist
