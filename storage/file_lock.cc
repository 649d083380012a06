#include "dolsim/storage/file_lock.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string>

#include "storage/status_util.h"

namespace dolsim::storage {
namespace {

// What the holder wrote in the lock file: "pid=1234 program=dolsimd\n".
struct Holder {
  std::string pid;  // as written
  std::string program;
};
std::optional<Holder> ReadHolder(int fd) {
  char buf[256];
  const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
  if (n <= 0) return std::nullopt;
  std::string text(buf, static_cast<size_t>(n));
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  const size_t p = text.find("pid=");
  const size_t g = text.find(" program=");
  if (p != 0 || g == std::string::npos) return std::nullopt;
  return Holder{text.substr(4, g - 4), text.substr(g + 9)};
}

// "dolsimd (pid 1234", or "" if unreadable.
std::string DescribeHolder(int fd) {
  const std::optional<Holder> h = ReadHolder(fd);
  if (!h) return {};
  return Cat(h->program.empty() ? std::string("another process") : h->program, " (pid ", h->pid);
}

// The holder wrote its pid, and no such process exists: it died, and the lock is held only by
// what it forked (a run process, killed with it, may take a moment to exit).
bool HolderIsDead(int fd) {
  const std::optional<Holder> h = ReadHolder(fd);
  const long pid = h ? std::strtol(h->pid.c_str(), nullptr, 10) : 0;
  return pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

}  // namespace

std::string LockFilePath(const std::string& db_path) { return db_path + "-lock"; }

absl::StatusOr<std::unique_ptr<DatabaseLock>> DatabaseLock::Acquire(const std::string& db_path,
                                                                    std::string_view program) {
  if (db_path.empty() || db_path == ":memory:") {
    return std::unique_ptr<DatabaseLock>(new DatabaseLock(-1, ""));
  }
  const std::string path = LockFilePath(db_path);
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int err = errno;
    return absl::UnavailableError(
        Cat("database '", db_path, "': cannot open its lock file '", path, "': ",
            std::strerror(err)));
  }
  // flock, not fcntl: its lock belongs to this open file description, so a second open in the
  // same process conflicts too (fcntl locks would not), and closing another descriptor of the
  // file does not drop it.
  // While the recorded holder is dead, wait (up to 5 s) for its children to let go.
  auto try_lock = [fd] { return ::flock(fd, LOCK_EX | LOCK_NB) == 0 ? 0 : errno; };
  int err = try_lock();
  for (int tries = 0; err == EWOULDBLOCK && tries < 250 && HolderIsDead(fd); ++tries) {
    ::usleep(20'000);
    err = try_lock();
  }
  if (err != 0) {
    std::string holder = err == EWOULDBLOCK ? DescribeHolder(fd) : std::string();
    ::close(fd);
    if (err != EWOULDBLOCK) {
      return absl::UnavailableError(Cat("database '", db_path, "': cannot lock '", path,
                                        "': ", std::strerror(err)));
    }
    if (holder.empty()) holder = "another process (pid unknown";
    return absl::FailedPreconditionError(
        Cat("database '", db_path, "' is in use by ", holder, "; lock file '", path,
            "'): stop it first, or use another database file"));
  }
  const std::string line = Cat("pid=", static_cast<long>(::getpid()), " program=", program, "\n");
  if (::ftruncate(fd, 0) != 0 ||
      ::pwrite(fd, line.data(), line.size(), 0) != static_cast<ssize_t>(line.size())) {
    // The lock holds anyway; only the refusal message of a second process loses the pid.
  }
  return std::unique_ptr<DatabaseLock>(new DatabaseLock(fd, path));
}

DatabaseLock::~DatabaseLock() {
  if (fd_ >= 0) {
    ::flock(fd_, LOCK_UN);
    ::close(fd_);
  }
}

}  // namespace dolsim::storage
