// Server-sent events: the pipeline thread publishes one line per processed pair, every
// connected client gets it through its own bounded queue (drop-oldest), so a slow client
// loses lines instead of slowing the pipeline.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace stereodist::web {

// Safe to call from any thread.
class EventHub {
 public:
  // `queue_lines`: lines kept per client before the oldest is dropped.
  explicit EventHub(size_t queue_lines = 256) : queue_lines_(queue_lines ? queue_lines : 1) {}

  // One client's queue.
  class Subscription {
   public:
    // Waits up to `timeout_ms` for lines; moves all waiting ones into *out (cleared first).
    // False on timeout or when the hub is stopped.
    bool Wait(int timeout_ms, std::vector<std::string>* out);
    uint64_t dropped() const;

   private:
    friend class EventHub;
    mutable std::mutex mutex_;
    std::condition_variable ready_;
    std::deque<std::string> lines_;
    uint64_t dropped_ = 0;
    bool stopped_ = false;
  };

  // A new client, or null if `max_clients` are already connected.
  std::shared_ptr<Subscription> Subscribe(int max_clients);
  void Unsubscribe(const std::shared_ptr<Subscription>& s);

  // Hands `line` to every client; never blocks on a client.
  void Publish(const std::string& line);

  // Wakes and ends every subscription.
  void Stop();

  // Cheap check for the producer: format a line only if someone listens.
  bool has_subscribers() const { return count_.load(std::memory_order_relaxed) > 0; }
  int subscribers() const { return count_.load(); }

 private:
  size_t queue_lines_;
  std::mutex mutex_;
  std::vector<std::shared_ptr<Subscription>> subs_;
  std::atomic<int> count_{0};
  bool stopped_ = false;
};

}  // namespace stereodist::web
