// One server per database file. SQLite's own locks let a second process share the file, so
// two servers would each hand out the same queued jobs; a DatabaseLock (an exclusive flock on
// the file's path + ".lock", held while the server runs and released by the kernel when the
// process dies, kill -9 included) makes the second one refuse to start instead.
#pragma once

#include <string>

namespace granrheo::server {

class DatabaseLock {
 public:
  // Takes the lock of `db_path`, writing "pid P on host H" into the lock file. Throws
  // std::runtime_error naming the lock file and the holder it records when another process
  // holds it, or the system's reason when the lock file cannot be made (a read-only file
  // system, for one).
  explicit DatabaseLock(const std::string& db_path);
  ~DatabaseLock();
  DatabaseLock(const DatabaseLock&) = delete;
  DatabaseLock& operator=(const DatabaseLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace granrheo::server
