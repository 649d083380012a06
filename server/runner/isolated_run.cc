#include "dolsim/runner/isolated_run.h"

#include <fcntl.h>
#include <ode/ode.h>
#include <poll.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <new>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace dolsim::runner {
namespace {

// Shared between the parent and the child (a MAP_SHARED page): lock-free atomics only.
struct SharedControl {
  std::atomic<bool> cancel{false};
  std::atomic<double> progress_s{0};
};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<double>::is_always_lock_free);

constexpr int kExitException = 3;
constexpr int kExitWriteFailed = 4;
constexpr int kExitOrphan = 5;
constexpr auto kSupervisionInterval = std::chrono::milliseconds(20);
constexpr size_t kStderrTailBytes = 1500;

// ---- The output as bytes (same binary on both sides: trivially copyable rows are copied). ----

class Writer {
 public:
  template <typename T>
  void Pod(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void Str(const std::string& s) {
    Pod(s.size());
    bytes_.append(s);
  }
  template <typename T>
  void Vec(const std::vector<T>& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    Pod(v.size());
    bytes_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  template <typename T>
  void Pod(T& v) {
    if (!Take(sizeof v)) return;
    std::memcpy(&v, bytes_.data() + pos_ - sizeof v, sizeof v);
  }
  void Str(std::string& s) {
    size_t n = 0;
    Pod(n);
    if (!Take(n)) return;
    s.assign(bytes_.data() + pos_ - n, n);
  }
  template <typename T>
  void Vec(std::vector<T>& v) {
    size_t n = 0;
    Pod(n);
    if (!ok_ || n > bytes_.size() / sizeof(T) || !Take(n * sizeof(T))) {
      ok_ = false;
      return;
    }
    v.resize(n);
    std::memcpy(v.data(), bytes_.data() + pos_ - n * sizeof(T), n * sizeof(T));
  }
  bool ok() const { return ok_ && pos_ == bytes_.size(); }

 private:
  bool Take(size_t n) {
    if (!ok_ || bytes_.size() - pos_ < n) {
      ok_ = false;
      return false;
    }
    pos_ += n;
    return true;
  }
  std::string_view bytes_;
  size_t pos_ = 0;
  bool ok_ = true;
};

// Both directions with one field list.
template <typename IO>
void Transfer(IO& io, storage::RunResultRow& r) {
  io.Pod(r.prey_appeared);
  io.Pod(r.prey_retrieved);
  io.Pod(r.group_duty_time_s);
  io.Pod(r.efficiency);
  io.Pod(r.simulated_s);
  io.Vec(r.robots);
}
template <typename IO>
void Transfer(IO& io, storage::SanetResultRow& r) {
  io.Pod(r.motes);
  io.Pod(r.robots);
  io.Pod(r.simulated_s);
  io.Pod(r.events);
  io.Str(r.entropy_method);
  io.Pod(r.lower_bound);
  io.Pod(r.upper_bound_estimate);
  io.Pod(r.final_entropy);
  io.Pod(r.delivery_ratio);
  io.Pod(r.help_raised);
  io.Pod(r.help_served);
  io.Pod(r.help_served_ratio);
  io.Pod(r.median_time_to_serve_s);
}
template <typename IO>
void Transfer(IO& io, storage::PacketCounterRow& p) {
  io.Str(p.type);
  io.Pod(p.originated);
  io.Pod(p.transmissions);
  io.Pod(p.delivered_to_base);
  io.Pod(p.filtered);
  io.Pod(p.route_failures);
  io.Pod(p.mac_drops);
  io.Pod(p.collisions);
}
template <typename IO>
void Transfer(IO& io, storage::SanetRunOutput& s) {
  Transfer(io, s.result);
  size_t packets = s.packets.size();
  io.Pod(packets);
  if (packets > 64) packets = 0;  // a corrupt length: Reader::ok() fails below
  s.packets.resize(packets);
  for (storage::PacketCounterRow& p : s.packets) Transfer(io, p);
  io.Vec(s.help);
  io.Vec(s.entropy);
  io.Vec(s.snapshots);
  io.Pod(s.wall_seconds);
}
template <typename IO>
void Transfer(IO& io, storage::RunOutput& o) {
  Transfer(io, o.result);
  io.Vec(o.pl_changes);
  io.Vec(o.transitions);
  io.Pod(o.wall_seconds);
}
// The cancelled flag, the kind (the variant's index) and the kind's output.
template <typename IO>
void Transfer(IO& io, ExecutedRun& run) {
  bool cancelled = run.cancelled;
  size_t kind = run.output.index();
  io.Pod(cancelled);
  io.Pod(kind);
  run.cancelled = cancelled;
  if (kind != run.output.index()) {
    if (kind == 1) {
      run.output.emplace<1>();
    } else {
      run.output.emplace<0>();  // 0 (a child never writes another index)
    }
  }
  std::visit([&](auto& o) { Transfer(io, o); }, run.output);
}

bool WriteAll(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = write(fd, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

bool ReadAll(int fd, std::string* out) {
  struct stat st {};
  if (fstat(fd, &st) != 0) return false;
  out->resize(static_cast<size_t>(st.st_size));
  size_t done = 0;
  while (done < out->size()) {
    const ssize_t n = pread(fd, out->data() + done, out->size() - done, static_cast<off_t>(done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return true;
}

// The last lines the child wrote on stderr, on one line.
std::string StderrTail(int fd) {
  std::string all;
  if (!ReadAll(fd, &all)) return {};
  std::string tail = all.size() > kStderrTailBytes ? all.substr(all.size() - kStderrTailBytes) : all;
  for (char& c : tail) {
    if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  }
  return std::string(absl::StripAsciiWhitespace(tail));
}

// Test-only fault injection (documented in server/service/README.md): with
// DOLSIM_TEST_FAULT_RUN_INDEX=n in the environment, the run with run_index n trips a real ODE
// assertion (a body given a zero mass: dMassCheck) in its child process.
void MaybeInjectFault(const spec::RunPlan& plan) {
  const char* env = std::getenv("DOLSIM_TEST_FAULT_RUN_INDEX");
  int index = -1;
  if (env == nullptr || !absl::SimpleAtoi(env, &index) || index != plan.run_index) return;
  dWorldID world = dWorldCreate();
  dBodyID body = dBodyCreate(world);
  dMass mass;
  dMassSetZero(&mass);
  dBodySetMass(body, &mass);  // "ODE INTERNAL ERROR ... invalid mass parameters": abort()
}

// Keeps only stdin, stdout, stderr and the output memfd. Everything else the server had open
// would otherwise live as long as this run: the database lock (storage/file_lock.h: an flock
// lasts until every copy of its descriptor is closed, so a run outliving a killed server would
// refuse the restart), SQLite's files and gRPC's sockets.
void CloseInheritedDescriptors(int keep) {
  if (keep > 3) close_range(3, static_cast<unsigned>(keep) - 1, 0);
  close_range(static_cast<unsigned>(std::max(keep, 2)) + 1, ~0U, 0);
}

// The address space this process has mapped (/proc/self/statm's first field), or 0.
int64_t AddressSpaceBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  long long pages = 0;
  const bool ok = std::fscanf(f, "%lld", &pages) == 1;
  std::fclose(f);
  return ok ? pages * sysconf(_SC_PAGESIZE) : 0;
}

// The private writable memory this process has mapped (/proc/self/status's VmData: what
// RLIMIT_DATA counts), or 0.
int64_t DataBytes() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (f == nullptr) return 0;
  char line[256];
  long long kib = 0;
  bool found = false;
  while (!found && std::fgets(line, sizeof line, f) != nullptr) {
    found = std::sscanf(line, "VmData: %lld kB", &kib) == 1;
  }
  std::fclose(f);
  return found ? kib * 1024 : 0;
}

// What the child inherits, measured by the parent before the fork.
struct InheritedMemory {
  int64_t address_space = 0;  // AddressSpaceBytes()
  int64_t data = 0;           // DataBytes()
};

// The child's limits: RLIMIT_AS and RLIMIT_DATA at the inherited sizes plus the run's allowance,
// RLIMIT_CPU with one second between SIGXCPU and SIGKILL, no core files. RLIMIT_AS alone let a
// run fill the address space the server had reserved but not used: a malloc arena keeps up to
// 64 MiB reserved (PROT_NONE, counted as inherited) and grows into it with mprotect, and glibc
// moves a thread whose allocation failed to an arena of an exited thread. RLIMIT_DATA counts
// that memory once it becomes writable.
void ApplyLimits(const RunLimits& limits, const InheritedMemory& inherited) {
  const rlimit no_core{0, 0};
  setrlimit(RLIMIT_CORE, &no_core);
  if (limits.max_memory_bytes > 0) {
    const auto as = static_cast<rlim_t>(inherited.address_space + limits.max_memory_bytes);
    const rlimit r{as, as};
    setrlimit(RLIMIT_AS, &r);
    const auto data = static_cast<rlim_t>(inherited.data + limits.max_memory_bytes);
    const rlimit d{data, data};
    setrlimit(RLIMIT_DATA, &d);
  }
  if (limits.max_cpu_seconds > 0) {
    const auto cpu = static_cast<rlim_t>(limits.max_cpu_seconds);
    const rlimit r{cpu, cpu + 1};
    setrlimit(RLIMIT_CPU, &r);
  }
}

[[noreturn]] void ChildMain(const PreparedRun& prepared, const spec::RunPlan& plan,
                            SharedControl* shared, pid_t parent, int out_fd, int err_fd,
                            const RunLimits& limits, const InheritedMemory& inherited) {
  // A session of its own, so a scheduling group of its own: with the kernel's autogroup
  // (/proc/sys/kernel/sched_autogroup_enabled, on by default) CFS shares the CPU between sessions
  // first, so the runs of every worker thread in dolsimd's or `dolsim sim`'s session shared one
  // session's share, and on a loaded machine 2 threads were no faster than 1 (issue 14, item 3:
  // T_2 / T_1 = 0.99 at load average 25; two 1-thread processes in sessions of their own, 0.57).
  // Each run now competes as a process of its own would. Signals reach it through its supervisor:
  // cancel and shutdown kill it by pid, and it dies with its supervising thread (below).
  setsid();
  // Die with the supervising thread: a killed server leaves no run simulating on its own.
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != parent) _exit(kExitOrphan);
  dup2(err_fd, STDERR_FILENO);
  CloseInheritedDescriptors(out_fd);
  ApplyLimits(limits, inherited);
  MaybeInjectFault(plan);
  try {
    const RunControl control{&shared->cancel, &shared->progress_s};
    ExecutedRun run = ExecutePrepared(prepared, control);
    Writer writer;
    Transfer(writer, run);
    _exit(WriteAll(out_fd, writer.bytes()) ? 0 : kExitWriteFailed);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "run failed: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "run failed: unknown exception\n");
  }
  std::fflush(stderr);
  _exit(kExitException);
}

// Closes a file descriptor on scope exit.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) close(fd);
  }
};

ExecutedRun CancelledRun(const PreparedRun& prepared, double simulated_s) {
  return tasks::TaskFor(prepared).Cancelled(simulated_s);
}

absl::StatusOr<ExecutedRun> ExecuteInProcess(const PreparedRun& prepared,
                                             const spec::RunPlan& plan,
                                             const RunControl& control, const RunLimits& limits) {
  void* page = mmap(nullptr, sizeof(SharedControl), PROT_READ | PROT_WRITE,
                    MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (page == MAP_FAILED) {
    return absl::InternalError(absl::StrCat("run isolation: mmap failed: ", std::strerror(errno)));
  }
  auto* shared = new (page) SharedControl();
  struct Unmap {
    void* p;
    ~Unmap() { munmap(p, sizeof(SharedControl)); }
  } unmap{page};
  Fd out{memfd_create("dolsim-run-output", MFD_CLOEXEC)};
  Fd err{memfd_create("dolsim-run-stderr", MFD_CLOEXEC)};
  if (out.fd < 0 || err.fd < 0) {
    return absl::InternalError(
        absl::StrCat("run isolation: memfd_create failed: ", std::strerror(errno)));
  }
  const pid_t parent = getpid();
  InheritedMemory inherited;
  if (limits.max_memory_bytes > 0) inherited = {AddressSpaceBytes(), DataBytes()};
  const pid_t pid = fork();
  if (pid < 0) {
    return absl::InternalError(absl::StrCat("run isolation: fork failed: ", std::strerror(errno)));
  }
  if (pid == 0) {
    ChildMain(prepared, plan, shared, parent, out.fd, err.fd, limits, inherited);
  }

  Fd pidfd{static_cast<int>(syscall(SYS_pidfd_open, pid, 0))};
  bool killed = false;
  int status = 0;
  rusage usage{};  // the child's, once it has ended
  for (;;) {
    const pid_t r = wait4(pid, &status, WNOHANG, &usage);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) {
      return absl::InternalError(
          absl::StrCat("run isolation: waitpid failed: ", std::strerror(errno)));
    }
    if (control.progress_s != nullptr) {
      control.progress_s->store(shared->progress_s.load(std::memory_order_relaxed),
                                std::memory_order_relaxed);
    }
    if (!killed && control.cancel != nullptr && control.cancel->load(std::memory_order_relaxed)) {
      // The output of a cancelled run is dropped: no need to wait for the engine to notice.
      kill(pid, SIGKILL);
      killed = true;
    }
    if (pidfd.fd >= 0) {
      pollfd p{pidfd.fd, POLLIN, 0};
      poll(&p, 1, static_cast<int>(kSupervisionInterval.count()));
    } else {
      std::this_thread::sleep_for(kSupervisionInterval);
    }
  }
  const double reached = shared->progress_s.load(std::memory_order_relaxed);
  if (control.progress_s != nullptr) control.progress_s->store(reached, std::memory_order_relaxed);
  if (killed) return CancelledRun(prepared, reached);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    // Read in place (mmap of the memfd): the output is copied once, into the rows.
    struct stat st {};
    if (fstat(out.fd, &st) != 0 || st.st_size <= 0) {
      return absl::InternalError("run isolation: the run's output is missing");
    }
    const size_t size = static_cast<size_t>(st.st_size);
    void* bytes = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, out.fd, 0);
    if (bytes == MAP_FAILED) {
      return absl::InternalError(
          absl::StrCat("run isolation: mapping the run's output failed: ", std::strerror(errno)));
    }
    ExecutedRun run;
    Reader reader(std::string_view(static_cast<const char*>(bytes), size));
    Transfer(reader, run);
    munmap(bytes, size);
    if (!reader.ok()) return absl::InternalError("run isolation: the run's output is truncated");
    return run;
  }
  const std::string tail = StderrTail(err.fd);
  std::string what;
  const double cpu_s = static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
                       1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
  if (WIFSIGNALED(status) && limits.max_cpu_seconds > 0 &&
      (WTERMSIG(status) == SIGXCPU ||
       (WTERMSIG(status) == SIGKILL && cpu_s >= static_cast<double>(limits.max_cpu_seconds)))) {
    what = absl::StrCat("the simulation process used its CPU limit of ", limits.max_cpu_seconds,
                        " s (--run-cpu-limit-s) and was killed by signal ", WTERMSIG(status));
  } else if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    const char* name = sigdescr_np(sig);
    what = absl::StrCat("the simulation process was killed by signal ", sig, " (",
                        name != nullptr ? name : "unknown", ")");
  } else {
    what = absl::StrCat("the simulation process exited with status ", WEXITSTATUS(status));
  }
  // A run over its memory limit fails wherever its allocation failed (an exception, ODE's
  // abort, a signal): name the limit with any failure.
  const std::string memory =
      limits.max_memory_bytes > 0
          ? absl::StrCat(" (its memory is limited to ", limits.max_memory_bytes >> 20,
                         " MiB beyond the server's: --run-memory-limit-mb)")
          : std::string();
  return absl::InternalError(absl::StrCat(
      what, " at simulated time ", reached, " s", memory,
      tail.empty() ? std::string() : absl::StrCat("; its last output: ", tail)));
}

}  // namespace

bool ParseRunIsolation(const std::string& text, RunIsolation* out) {
  if (text == "process") {
    *out = RunIsolation::kProcess;
    return true;
  }
  if (text == "thread") {
    *out = RunIsolation::kThread;
    return true;
  }
  return false;
}

absl::StatusOr<ExecutedRun> ExecuteRunIsolated(const dolsim::v1::ExperimentSpec& spec,
                                               const spec::RunPlan& plan,
                                               const RunControl& control, RunIsolation isolation,
                                               const RunLimits& limits) {
  const PreparedRun prepared = PrepareRun(spec, plan);
  if (isolation == RunIsolation::kProcess) return ExecuteInProcess(prepared, plan, control, limits);
  try {
    return ExecutePrepared(prepared, control);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("run failed: ", e.what()));
  } catch (...) {
    return absl::InternalError("run failed: unknown exception");
  }
}

}  // namespace dolsim::runner
