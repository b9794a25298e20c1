// Prepared packings by packing_key(), so that the gamma0 values of one sample prepare once on
// this worker (SERVICE.md "A sweep"). Small and least-recently-used.
//
// Slots lease the gamma0 values of one sample side by side (the queue orders jobs mu, gamma0,
// sample), so the same packing is often wanted by two slots at once: the first to ask claims
// it and prepares; the others wait for it instead of preparing it again, calling `tick` about
// once a second meanwhile (heartbeats, stop checks; it may throw to give up waiting). A claim
// whose preparation fails is dropped, and a waiter then claims it for itself.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <list>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <utility>

#include "granrheo/engine/packing.h"

namespace granrheo::worker {

class PackingCache {
 public:
  explicit PackingCache(std::size_t capacity = 16) : capacity_(capacity) {}

  // The packing of `key`: from the cache, from a slot preparing it now (waiting for it), or
  // from `prepare()`, run by this caller once it holds the claim. Exceptions of `prepare` and
  // `tick` propagate; the claim is dropped then.
  engine::Packing get(const std::string& key, const std::function<engine::Packing()>& prepare,
                      const std::function<void()>& tick) {
    {
      std::unique_lock lock(mutex_);
      while (true) {
        if (auto found = entries_.find(key); found != entries_.end()) {
          order_.remove(key);
          order_.push_front(key);
          return found->second;
        }
        if (in_flight_.insert(key).second) break;  // claimed: prepare it below
        ready_.wait_for(lock, std::chrono::seconds(1));
        lock.unlock();
        tick();
        lock.lock();
      }
    }
    try {
      engine::Packing packing = prepare();
      insert(key, packing);
      return packing;
    } catch (...) {
      std::lock_guard lock(mutex_);
      in_flight_.erase(key);
      ready_.notify_all();
      throw;
    }
  }

  std::size_t size() {
    std::lock_guard lock(mutex_);
    return entries_.size();
  }

 private:
  void insert(const std::string& key, const engine::Packing& packing) {
    std::lock_guard lock(mutex_);
    in_flight_.erase(key);
    if (entries_.emplace(key, packing).second) order_.push_front(key);
    while (order_.size() > capacity_) {
      entries_.erase(order_.back());
      order_.pop_back();
    }
    ready_.notify_all();
  }

  const std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::map<std::string, engine::Packing> entries_;
  std::list<std::string> order_;
  std::set<std::string> in_flight_;
};

}  // namespace granrheo::worker
