#include "server/group_commit.h"

namespace granrheo::server {

void GroupCommit::join_batch() {
  check_invariants();
  if (batch_open_) return;
  try {
    db_.execute("BEGIN IMMEDIATE");  // SQLITE_BUSY after the busy timeout, or a full disk
  } catch (...) {
    // This change never joined a batch: a leader must not wait for it.
    arriving_.fetch_sub(1);
    gathered_.notify_all();
    throw;
  }
  batch_open_ = true;
  ++batch_;
}

void GroupCommit::leave_unapplied() {
  arriving_.fetch_sub(1);
  if (batch_size_ == 0 && !leader_) {
    db_.execute("ROLLBACK");  // nothing else in the batch: close it
    batch_open_ = false;
  }
  gathered_.notify_all();
  check_invariants();
}

void GroupCommit::commit_or_wait(std::unique_lock<std::mutex>& lock, uint64_t batch) {
  assert(lock.owns_lock() && batch_open_ && batch == batch_);
  if (leader_) {
    committed_.wait(lock, [&] { return committed_batch_ >= batch; });
    return;
  }
  leader_ = true;
  gathered_.wait(lock, [&] { return arriving_.load() == 0 || batch_size_ >= kMaxBatch; });
  try {
    db_.execute("COMMIT");
  } catch (const std::exception& error) {
    // Kept until each of the batch's changes has read it: a member may wake only after later
    // batches have failed too (a full disk fails them one after another).
    failed_batches_[batch] = {batch_size_, error.what()};
    try {
      db_.execute("ROLLBACK");
    } catch (const sqlite::SqliteError&) {
      // A failed COMMIT may have rolled the transaction back already.
    }
  }
  batch_open_ = false;
  batch_size_ = 0;
  leader_ = false;
  committed_batch_ = batch;
  check_invariants();
  committed_.notify_all();
}

void GroupCommit::throw_if_failed(uint64_t batch) {
  const auto failed = failed_batches_.find(batch);
  if (failed == failed_batches_.end()) return;
  const std::string error = failed->second.error;
  if (--failed->second.unread == 0) failed_batches_.erase(failed);
  throw std::runtime_error("storage: the commit failed, nothing was stored: " + error);
}

}  // namespace granrheo::server
