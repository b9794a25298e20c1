// GroupCommit on its own: every change a run() returned is committed, concurrent changes share
// commits, a change that throws rolls back alone while its batch commits, and a failed COMMIT
// fails every change of its batch.
#include "server/group_commit.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "server/sqlite.h"

namespace granrheo::server {
namespace {

class GroupCommitTest : public testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/granrheo-group-commit-XXXXXX";
    folder_ = mkdtemp(pattern);
    db_ = std::make_unique<sqlite::Database>(folder_ + "/test.db");
    db_->execute("CREATE TABLE rows (id INTEGER PRIMARY KEY, value INTEGER NOT NULL)");
    sqlite3_commit_hook(
        db_->handle(),
        [](void* commits) {
          ++*static_cast<std::atomic<int>*>(commits);
          return 0;
        },
        &commits_);
  }
  void TearDown() override {
    db_.reset();
    std::system(("rm -rf " + folder_).c_str());
  }
  int64_t count() { return static_cast<int64_t>(values().size()); }
  std::vector<int64_t> values() {
    std::lock_guard lock(mutex_);
    std::vector<int64_t> stored;
    sqlite::Statement query(*db_, "SELECT value FROM rows ORDER BY id");
    while (query.step()) stored.push_back(query.column_int64(0));
    return stored;
  }
  // A change that inserts `value` and returns it.
  auto change(int value) {
    return [this, value] {
      insert(value);
      return value;
    };
  }
  void insert(int value) {
    sqlite::Statement insert(*db_, "INSERT INTO rows (value) VALUES (?1)");
    insert.bind(1, value);
    insert.run();
  }

  std::string folder_;
  std::unique_ptr<sqlite::Database> db_;
  std::mutex mutex_;
  std::atomic<int> commits_{0};
};

TEST_F(GroupCommitTest, ConcurrentChangesAreEachCommittedAndShareCommits) {
  GroupCommit commit(*db_, mutex_);
  constexpr int kThreads = 8, kChanges = 100;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kChanges; ++i) {
        EXPECT_EQ(commit.run(change(t * kChanges + i)), t * kChanges + i);
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(count(), kThreads * kChanges);
  EXPECT_GE(commits_.load(), 1);
  EXPECT_LT(commits_.load(), kThreads * kChanges) << "no two changes shared a commit";
}

TEST_F(GroupCommitTest, AChangeThatThrowsRollsBackAloneAndTheNextOneCommits) {
  GroupCommit commit(*db_, mutex_);
  EXPECT_THROW(commit.run([&]() -> int {
    insert(1);
    throw std::invalid_argument("refused");
  }),
               std::invalid_argument);
  EXPECT_EQ(commit.run(change(2)), 2);
  EXPECT_EQ(values(), std::vector<int64_t>{2});
}

// A change that throws inside a batch another change leads: its own insert is rolled back (its
// savepoint), the leader's commits. The second change is started from inside the first and
// given 200 ms to queue on the mutex, so that it joins the open batch.
TEST_F(GroupCommitTest, AChangeThatThrowsInsideABatchRollsBackAloneWhileTheBatchCommits) {
  GroupCommit commit(*db_, mutex_);
  std::thread refused;
  EXPECT_EQ(commit.run([&] {
    insert(10);
    refused = std::thread([&] {
      EXPECT_THROW(commit.run([&]() -> int {
        insert(20);
        throw std::invalid_argument("refused");
      }),
                   std::invalid_argument);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    return 10;
  }),
            10);
  refused.join();
  EXPECT_EQ(values(), std::vector<int64_t>{10});
  EXPECT_EQ(commits_.load(), 1);
}

TEST_F(GroupCommitTest, AFailedCommitFailsItsChangeAndStoresNothing) {
  GroupCommit commit(*db_, mutex_);
  // A commit hook that returns non-zero turns the COMMIT into a rollback (SQLITE_CONSTRAINT).
  sqlite3_commit_hook(
      db_->handle(), [](void*) { return 1; }, nullptr);
  EXPECT_THROW(commit.run(change(1)), std::runtime_error);
  sqlite3_commit_hook(db_->handle(), nullptr, nullptr);
  EXPECT_EQ(commit.run(change(3)), 3);
  EXPECT_EQ(values(), std::vector<int64_t>{3});
}

}  // namespace
}  // namespace granrheo::server
