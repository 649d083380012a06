#include "dolsim/executors/command.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/str_cat.h"

extern char** environ;

namespace dolsim::executors {
namespace {

struct Pipe {
  int fd[2] = {-1, -1};
  ~Pipe() {
    for (int f : fd) {
      if (f >= 0) close(f);
    }
  }
};

bool NeedsQuotes(const std::string& w) {
  if (w.empty()) return true;
  for (char c : w) {
    if (!(isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '=' ||
          c == '/' || c == '.' || c == ':' || c == ',' || c == '%' || c == '@' || c == '+')) {
      return true;
    }
  }
  return false;
}

}  // namespace

std::string FormatArgv(const std::vector<std::string>& argv) {
  std::string line;
  for (const std::string& w : argv) {
    if (!line.empty()) line.push_back(' ');
    if (!NeedsQuotes(w)) {
      line += w;
      continue;
    }
    line.push_back('\'');
    for (char c : w) {
      if (c == '\'') {
        line += "'\\''";
      } else {
        line.push_back(c);
      }
    }
    line.push_back('\'');
  }
  return line;
}

absl::StatusOr<CommandResult> RunCommand(const std::vector<std::string>& argv,
                                         std::chrono::milliseconds timeout,
                                         const std::atomic<bool>* stop) {
  if (argv.empty() || argv[0].empty()) return absl::InvalidArgumentError("RunCommand: no command");
  const auto stopped = [stop] { return stop != nullptr && stop->load(); };
  if (stopped()) {
    return absl::CancelledError(absl::StrCat("'", FormatArgv(argv), "' not run: stopping"));
  }
  Pipe out, err;
  if (pipe2(out.fd, O_CLOEXEC) != 0 || pipe2(err.fd, O_CLOEXEC) != 0) {
    return absl::UnavailableError(absl::StrCat("pipe: ", std::strerror(errno)));
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, out.fd[1], 1);
  posix_spawn_file_actions_adddup2(&actions, err.fd[1], 2);
  // The child starts with the default signal mask and dispositions (dolsimd blocks SIGTERM and
  // SIGINT in every thread and ignores SIGPIPE; a child must not inherit that).
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t empty, all;
  sigemptyset(&empty);
  sigfillset(&all);
  posix_spawnattr_setsigmask(&attr, &empty);
  posix_spawnattr_setsigdefault(&attr, &all);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, argv[0].c_str(), &actions, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) {
    return absl::UnavailableError(absl::StrCat("cannot run '", argv[0], "': ", std::strerror(rc)));
  }
  close(out.fd[1]);
  out.fd[1] = -1;
  close(err.fd[1]);
  err.fd[1] = -1;

  CommandResult result;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  bool timed_out = false;
  bool cancelled = false;
  // A stop request is looked at every 100 ms (every second without one).
  const int64_t slice_ms = stop != nullptr ? 100 : 1000;
  pollfd fds[2] = {{out.fd[0], POLLIN, 0}, {err.fd[0], POLLIN, 0}};
  std::string* sinks[2] = {&result.out, &result.err};
  int open_fds = 2;
  char buf[8192];
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    if (stopped()) {
      cancelled = true;
      break;
    }
    const int n = poll(fds, 2, static_cast<int>(std::min<int64_t>(left.count(), slice_ms)));
    if (n < 0 && errno != EINTR) break;
    for (int k = 0; k < 2; ++k) {
      if (fds[k].fd < 0 || (fds[k].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      const ssize_t got = read(fds[k].fd, buf, sizeof buf);
      if (got > 0) {
        const size_t room = kMaxCapture - std::min(kMaxCapture, sinks[k]->size());
        sinks[k]->append(buf, std::min(room, static_cast<size_t>(got)));
      } else if (got == 0 || (errno != EINTR && errno != EAGAIN)) {
        fds[k].fd = -1;
        --open_fds;
      }
    }
  }
  int status = 0;
  // Its output closed; it may still run (a child that closed both): the same deadline and stop.
  while (!timed_out && !cancelled) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid || (r < 0 && errno != EINTR)) break;
    if (std::chrono::steady_clock::now() >= deadline) {
      timed_out = true;
    } else if (stopped()) {
      cancelled = true;
    } else {
      usleep(10000);
    }
  }
  if (timed_out || cancelled) {
    kill(pid, SIGKILL);  // our own child, by its pid
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  }
  if (cancelled) {
    return absl::CancelledError(
        absl::StrCat("'", FormatArgv(argv), "' killed: the executor is stopping"));
  }
  if (timed_out) {
    return absl::UnavailableError(absl::StrCat("'", FormatArgv(argv), "' did not finish within ",
                                               timeout.count(), " ms (killed)"));
  }
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status)
                                       : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return result;
}

}  // namespace dolsim::executors
