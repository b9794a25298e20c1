// The worker's packing cache: one preparation per packing even when two slots want it at the
// same time, a failed preparation handing the claim on, waiting that can be given up, LRU size.
#include "worker/packing_cache.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <thread>

namespace granrheo::worker {
namespace {

engine::Packing packing_of_size(double box) {
  engine::Packing packing;
  packing.box_length = box;
  return packing;
}

TEST(PackingCache, TwoSlotsWantingOnePackingPrepareItOnce) {
  PackingCache cache;
  std::atomic<int> preparations{0};
  std::atomic<bool> second_is_waiting{false};
  engine::Packing first, second;
  std::thread a([&] {
    first = cache.get(
        "k",
        [&] {
          ++preparations;
          // Hold the claim until the other slot is waiting for it (its tick runs while it waits).
          while (!second_is_waiting) std::this_thread::sleep_for(std::chrono::milliseconds(5));
          return packing_of_size(7.0);
        },
        [] {});
  });
  while (preparations == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  std::thread b([&] {
    second = cache.get(
        "k",
        [&] {
          ++preparations;
          return packing_of_size(-1.0);
        },
        [&] { second_is_waiting = true; });
  });
  a.join();
  b.join();
  EXPECT_EQ(preparations, 1);
  EXPECT_EQ(first.box_length, 7.0);
  EXPECT_EQ(second.box_length, 7.0);
  // A later ask is a plain cache hit.
  EXPECT_EQ(cache
                .get(
                    "k", [] { return packing_of_size(-2.0); }, [] {})
                .box_length,
            7.0);
}

TEST(PackingCache, AFailedPreparationHandsTheClaimToAWaiter) {
  PackingCache cache;
  std::atomic<bool> waiting{false}, claimed{false};
  std::thread a([&] {
    EXPECT_THROW(cache.get(
                     "k",
                     [&]() -> engine::Packing {
                       claimed = true;
                       while (!waiting) std::this_thread::sleep_for(std::chrono::milliseconds(5));
                       throw std::runtime_error("preparation failed");
                     },
                     [] {}),
                 std::runtime_error);
  });
  while (!claimed) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const engine::Packing got = cache.get(
      "k", [] { return packing_of_size(3.0); }, [&] { waiting = true; });
  a.join();
  EXPECT_EQ(got.box_length, 3.0);
}

TEST(PackingCache, AWaiterCanGiveUp) {
  PackingCache cache;
  std::atomic<bool> gave_up{false}, claimed{false};
  std::thread a([&] {
    cache.get(
        "k",
        [&] {
          claimed = true;
          while (!gave_up) std::this_thread::sleep_for(std::chrono::milliseconds(5));
          return packing_of_size(1.0);
        },
        [] {});
  });
  while (!claimed) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  struct Stop {};
  EXPECT_THROW(cache.get(
                   "k", [] { return packing_of_size(2.0); }, [] { throw Stop{}; }),
               Stop);
  gave_up = true;
  a.join();
  EXPECT_EQ(cache
                .get(
                    "k", [] { return packing_of_size(2.0); }, [] {})
                .box_length,
            1.0);
}

TEST(PackingCache, KeepsTheMostRecentlyUsed) {
  PackingCache cache(2);
  for (const char* key : {"a", "b", "a", "c"})
    cache.get(
        key, [] { return packing_of_size(1.0); }, [] {});
  EXPECT_EQ(cache.size(), 2u);
  int prepared = 0;
  cache.get(
      "a",
      [&] {
        ++prepared;
        return packing_of_size(1.0);
      },
      [] {});
  EXPECT_EQ(prepared, 0) << "a was used after b, so b went";
  cache.get(
      "b",
      [&] {
        ++prepared;
        return packing_of_size(1.0);
      },
      [] {});
  EXPECT_EQ(prepared, 1);
}

}  // namespace
}  // namespace granrheo::worker
