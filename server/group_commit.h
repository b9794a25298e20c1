// Group commit: concurrent changes to one SQLite database share one transaction, so that one
// fsync acknowledges many (many streaming workers cost one fsync per batch, not per report).
//
// The first change of a batch opens it (BEGIN IMMEDIATE) and leads: it waits, with the mutex
// released, until no other change is on its way in (or the batch is full), then commits and
// wakes the batch. Each change runs in its own savepoint, so a refused one rolls back alone.
// Nobody returns before the COMMIT that holds its change succeeded; when it failed, every
// change of the batch throws.
//
// Locking: `mutex` (the owner's, which also guards the database for its readers) is taken by
// run() and held while a change applies and while the batch state is read or written; it is
// released only inside the two condition waits. Every member below is guarded by it; the
// debug build asserts the batch invariants at each step.
#pragma once

#include <atomic>
#include <cassert>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>

#include "server/sqlite.h"

namespace granrheo::server {

class GroupCommit {
 public:
  // At most this many changes share a commit.
  static constexpr int kMaxBatch = 256;

  // REQUIRES: `db` and `mutex` outlive this; every change to `db` goes through run().
  GroupCommit(sqlite::Database& db, std::mutex& mutex) : db_(db), mutex_(mutex) {}

  // Runs `apply` (a change to the database, under the mutex) in the current batch and returns
  // its result once the batch is committed; rethrows what `apply` threw, with its change
  // rolled back; throws std::runtime_error when the batch's COMMIT failed.
  template <typename Apply>
  auto run(Apply&& apply) -> decltype(apply());

 private:
  // Opens a batch if none is open. REQUIRES: the mutex is held.
  void join_batch();
  // After this change left the batch unapplied (apply threw): closes an empty batch.
  void leave_unapplied();
  // Leads the batch to its COMMIT (the first change to finish applying), or waits for it.
  void commit_or_wait(std::unique_lock<std::mutex>& lock, uint64_t batch);
  // Throws when batch `batch`'s COMMIT failed (each change of the batch reads it once).
  void throw_if_failed(uint64_t batch);
  void check_invariants() const {
    assert(batch_open_ || (batch_size_ == 0 && !leader_));
    assert(committed_batch_ <= batch_);
  }

  sqlite::Database& db_;
  std::mutex& mutex_;
  std::atomic<int> arriving_{0};  // changes between entering run() and being applied
  bool batch_open_ = false;
  bool leader_ = false;
  int batch_size_ = 0;
  uint64_t batch_ = 0;            // the open (or last) batch
  uint64_t committed_batch_ = 0;  // the last batch whose COMMIT finished
  // Batches whose COMMIT failed, with why and how many of their changes have yet to learn it.
  struct FailedBatch {
    int unread = 0;
    std::string error;
  };
  std::map<uint64_t, FailedBatch> failed_batches_;
  std::condition_variable gathered_;
  std::condition_variable committed_;
};

template <typename Apply>
auto GroupCommit::run(Apply&& apply) -> decltype(apply()) {
  arriving_.fetch_add(1);
  std::unique_lock lock(mutex_);
  join_batch();
  const uint64_t batch = batch_;
  std::optional<decltype(apply())> result;
  try {
    db_.execute("SAVEPOINT change");
    try {
      result.emplace(apply());
      db_.execute("RELEASE change");
    } catch (...) {
      db_.execute("ROLLBACK TO change");
      db_.execute("RELEASE change");
      throw;
    }
  } catch (...) {
    leave_unapplied();
    throw;
  }
  arriving_.fetch_sub(1);
  ++batch_size_;
  gathered_.notify_all();
  commit_or_wait(lock, batch);
  throw_if_failed(batch);
  return std::move(*result);
}

}  // namespace granrheo::server
