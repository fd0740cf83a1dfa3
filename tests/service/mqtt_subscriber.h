// A real MQTT subscriber (libmosquitto) recording every message under a topic filter.
#pragma once

#include <mosquitto.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <string>
#include <vector>

namespace stereodist::testing {

class Subscriber {
 public:
  struct Message {
    std::chrono::steady_clock::time_point at;
    std::string topic;
    std::string payload;
    bool retain = false;
  };
  // Connects in the background and reconnects quickly (the broker may restart).
  Subscriber(int port, std::string filter) : filter_(std::move(filter)) {
    mosquitto_lib_init();
    mosq_ = mosquitto_new(nullptr, true, this);
    mosquitto_connect_callback_set(mosq_, [](mosquitto* m, void* obj, int rc) {
      auto* self = static_cast<Subscriber*>(obj);
      if (rc == 0) {
        mosquitto_subscribe(m, nullptr, self->filter_.c_str(), 0);
        ++self->connects_;
      }
    });
    mosquitto_subscribe_callback_set(mosq_, [](mosquitto*, void* obj, int, int, const int*) {
      ++static_cast<Subscriber*>(obj)->subscribed_;
    });
    mosquitto_message_callback_set(mosq_, [](mosquitto*, void* obj, const mosquitto_message* msg) {
      auto* self = static_cast<Subscriber*>(obj);
      std::lock_guard lock(self->mutex_);
      self->messages_.push_back({std::chrono::steady_clock::now(), msg->topic,
                                 std::string(static_cast<const char*>(msg->payload),
                                             static_cast<size_t>(msg->payloadlen)),
                                 msg->retain});
    });
    mosquitto_reconnect_delay_set(mosq_, 1, 1, false);
    mosquitto_connect_async(mosq_, "127.0.0.1", port, 5);
    mosquitto_loop_start(mosq_);
  }
  ~Subscriber() {
    mosquitto_disconnect(mosq_);
    mosquitto_loop_stop(mosq_, false);
    mosquitto_destroy(mosq_);
  }
  int subscribed() const { return subscribed_.load(); }
  int connects() const { return connects_.load(); }
  std::vector<Message> messages() const {
    std::lock_guard lock(mutex_);
    return messages_;
  }
  std::vector<Message> On(const std::string& topic) const {
    std::vector<Message> out;
    for (const Message& m : messages()) {
      if (m.topic == topic) out.push_back(m);
    }
    return out;
  }
  void Clear() {
    std::lock_guard lock(mutex_);
    messages_.clear();
  }

 private:
  std::string filter_;
  mosquitto* mosq_ = nullptr;
  std::atomic<int> subscribed_{0};
  std::atomic<int> connects_{0};
  mutable std::mutex mutex_;
  std::vector<Message> messages_;
};

}  // namespace stereodist::testing
