#include "server/db_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "common/text.h"

namespace granrheo::server {

DatabaseLock::DatabaseLock(const std::string& db_path) {
  const std::string path = db_path + ".lock";
  fd_ = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd_ < 0) {
    throw std::runtime_error("cannot create the lock file " + path + " of database " + db_path +
                             ": " + std::strerror(errno) +
                             " (the server needs a writable folder for its database)");
  }
  if (flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[256] = {};
    const ssize_t got = pread(fd_, holder, sizeof holder - 1, 0);
    close(fd_);
    fd_ = -1;
    if (error != EWOULDBLOCK) {
      throw std::runtime_error("cannot lock " + path + ": " + std::strerror(error));
    }
    std::string who = got > 0 ? std::string(holder, static_cast<size_t>(got)) : "";
    while (!who.empty() && (who.back() == '\n' || who.back() == '\0')) who.pop_back();
    throw std::runtime_error("database " + db_path + " is in use by another granrheo server (" +
                             (who.empty() ? "holder unknown" : common::escape_text(who)) +
                             ", lock file " + path +
                             "): stop that one first, or give this one another --db");
  }
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  const std::string holder = "pid " + std::to_string(getpid()) + " on " + host + "\n";
  // Best effort: the record only makes the second server's message more helpful.
  if (ftruncate(fd_, 0) == 0) {
    [[maybe_unused]] const ssize_t written = pwrite(fd_, holder.data(), holder.size(), 0);
  }
}

DatabaseLock::~DatabaseLock() {
  if (fd_ >= 0) close(fd_);
}

}  // namespace granrheo::server
