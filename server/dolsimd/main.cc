// dolsimd: the dolsim service. gRPC (dolsim.v1 ExperimentService and TraceService, health
// checking, reflection) and, when built with dolsim_rest, the REST/JSON gateway, over a durable
// job queue in one SQLite file and in-process worker threads.
//
// After binding it prints one line to stdout and flushes it, so that callers that asked for
// ephemeral ports (port 0) can find them:
//   dolsimd listening grpc=127.0.0.1:PORT http=127.0.0.1:PORT     (http=none without REST)
// Logs (one line per request and per job state change) go to stderr.
// SIGTERM / SIGINT: stop accepting, end open streams, put running runs back to the queue, flush
// the writer, exit 0. SIGHUP: read the --auth-tokens file again (docs/security.md).
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <arpa/inet.h>
#include <malloc.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "dolsim/analysis_service/analysis_grpc.h"
#include "dolsim/auth/tls.h"
#include "dolsim/auth/tokens.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/grpc_services.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/service/request_parse_errors.h"
#include "executor_flags.h"
#include "dolsim/workers/worker_service.h"
#include "memory_trim.h"

#if __has_include("dolsim/rest/rest_gateway.h")
#include "dolsim/rest/rest_gateway.h"
#define DOLSIM_HAVE_REST 1
#else
#define DOLSIM_HAVE_REST 0
#endif

namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitBadUsage = 2;

struct Flags {
  std::string db = "./dolsim.db";
  std::string grpc_listen = "127.0.0.1:50051";
  std::string http_listen = "127.0.0.1:8080";
  int workers = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  int64_t max_queued_runs = 1'000'000;
  // Run safety (issue 10; server/service/README.md).
  dolsim::service::JobManagerOptions run_safety;
  std::string run_isolation = "process";
  int64_t run_memory_limit_mb = dolsim::runner::RunLimits{}.max_memory_bytes >> 20;
  std::string log_level = "info";
  double malloc_trim_period_s = 1;

  // Request, connection and stream limits (issue 10, "Bounded resources").
  int64_t max_request_bytes = 1 << 20;
  int grpc_max_concurrent_streams = 256;
  int grpc_max_threads = 2400;
  int max_watch_streams = 2048;
  int max_watch_streams_per_client = 1024;
  int max_db_readers = 16;
  std::vector<std::string> http_allowed_hosts;
  double http_header_timeout_s = 10;
  double http_idle_timeout_s = 5;
  int http_max_connections = 1024;
  int http_threads = 64;
  int http_max_streams = 48;
  // Storage (issue 10).
  bool skip_integrity_check = false;
  // Authentication (issue 10).
  std::string auth_tokens;
  bool insecure_open = false;
  bool allow_plaintext_tokens = false;
  dolsim::service::AuthFailureLimit auth_failures;
  // TLS (issue 10): gRPC and HTTPS with the same certificate.
  dolsim::auth::TlsServerFiles tls;
  // Where runs execute (issue 12): thread or slurm.
  dolsim::dolsimd::ExecutorFlags executor;
  // Remote workers (issue 12; docs/workers.md).
  std::string worker_token_file;
  int worker_max_calls = 4096;
};

// Who may call WorkerService: the tokens of --worker-token-file; without it loopback peers while
// the server is open, nobody with --auth-tokens. Returns the exit code on refusal.
int SetUpWorkerAuth(const Flags& flags, std::unique_ptr<dolsim::workers::WorkerAuth>* out) {
  if (!flags.worker_token_file.empty()) {
    absl::StatusOr<std::unique_ptr<dolsim::service::Authenticator>> tokens =
        dolsim::service::Authenticator::FromFile(flags.worker_token_file, flags.auth_failures);
    if (!tokens.ok()) {
      std::fprintf(stderr, "dolsimd: --worker-token-file: %s\n",
                   std::string(tokens.status().message()).c_str());
      return kExitBadUsage;
    }
    *out = std::make_unique<dolsim::workers::WorkerAuth>(dolsim::workers::WorkerAuth::Tokens(
        std::shared_ptr<const dolsim::service::Authenticator>(*std::move(tokens))));
  } else if (flags.auth_tokens.empty()) {
    *out = std::make_unique<dolsim::workers::WorkerAuth>(
        dolsim::workers::WorkerAuth::LoopbackOnly());
  } else {
    *out = std::make_unique<dolsim::workers::WorkerAuth>(dolsim::workers::WorkerAuth::Closed());
  }
  spdlog::info("event=worker_auth mode={} lease_seconds={}", (*out)->mode(),
               flags.run_safety.lease_seconds);
  return kExitOk;
}

// The limit flags: one block, apart from the others.
void AddLimitFlags(CLI::App& app, Flags& flags) {
  app.add_option("--max-request-bytes", flags.max_request_bytes,
                 "largest gRPC request message and REST body (REST: 413 above it)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{4096}, int64_t{64} << 20));
  app.add_option("--grpc-max-concurrent-streams", flags.grpc_max_concurrent_streams,
                 "concurrent calls per gRPC connection (HTTP/2 SETTINGS_MAX_CONCURRENT_STREAMS)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--grpc-max-threads", flags.grpc_max_threads,
                 "threads of the gRPC server (each call in progress and each open stream holds "
                 "one); calls beyond are RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(16, 1 << 16));
  app.add_option("--max-watch-streams", flags.max_watch_streams,
                 "open WatchExperiment streams, all clients; more are RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(0, 1 << 20));
  app.add_option("--max-watch-streams-per-client", flags.max_watch_streams_per_client,
                 "open WatchExperiment streams per client (principal, else address)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1 << 20));
  app.add_option("--max-db-readers", flags.max_db_readers,
                 "read-only SQLite connections of the RPC handlers (a fixed ceiling; calls wait "
                 "for a free one)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--http-allowed-host", flags.http_allowed_hosts,
                 "a host name REST's Host and Origin headers may name, besides localhost, "
                 "127.0.0.1 and ::1 (repeatable; \"*\" allows any)");
  app.add_option("--http-header-timeout-s", flags.http_header_timeout_s,
                 "a REST connection must send a whole request header within this (then 408)")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 3600.0));
  app.add_option("--http-idle-timeout-s", flags.http_idle_timeout_s,
                 "idle REST keep-alive connections close after this")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 3600.0));
  app.add_option("--http-max-connections", flags.http_max_connections,
                 "REST connections waiting for a request; beyond, the oldest is closed")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--http-threads", flags.http_threads,
                 "threads serving complete REST requests (each open REST stream holds one)")
      ->capture_default_str()
      ->check(CLI::Range(2, 4096));
  app.add_option("--http-max-streams", flags.http_max_streams,
                 "open REST streams (watch, traces); more are 429; below --http-threads")
      ->capture_default_str()
      ->check(CLI::Range(0, 4095));
}

// "host:port" -> host ("[::1]:0" -> "[::1]").
std::string HostOf(const std::string& addr) {
  const size_t colon = addr.rfind(':');
  return colon == std::string::npos ? addr : addr.substr(0, colon);
}

// Whether a listen address can only be reached from this machine: a loopback IP (127.0.0.0/8,
// ::1, ::ffff:127.x), "localhost", or a Unix socket. "0.0.0.0", "[::]", an empty host and every
// other name are not.
bool IsLoopbackListen(const std::string& addr) {
  if (addr.rfind("unix:", 0) == 0 || addr.rfind("unix-abstract:", 0) == 0) return true;
  std::string host = HostOf(addr);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;
}

// The token table, or open mode. Open mode serves loopback addresses only, unless
// --insecure-open: anyone who can reach the port could read every spec and cancel everything.
// Returns the exit code on refusal.
int SetUpAuth(const Flags& flags, std::unique_ptr<dolsim::service::Authenticator>* out) {
  if (!flags.auth_tokens.empty()) {
    absl::StatusOr<std::unique_ptr<dolsim::service::Authenticator>> a =
        dolsim::service::Authenticator::FromFile(flags.auth_tokens, flags.auth_failures);
    if (!a.ok()) {
      std::fprintf(stderr, "dolsimd: --auth-tokens: %s\n",
                   std::string(a.status().message()).c_str());
      return kExitBadUsage;
    }
    spdlog::info("event=auth mode=tokens file=\"{}\"", flags.auth_tokens);
    *out = *std::move(a);
    return kExitOk;
  }
  for (const auto& [flag, addr] : {std::pair<std::string, std::string>{"--grpc-listen", flags.grpc_listen},
                                   {"--http-listen", flags.http_listen}}) {
    if (addr.empty() || IsLoopbackListen(addr)) continue;
    if (flags.insecure_open) {
      spdlog::warn("event=insecure_open {}=\"{}\" note=\"no authentication on a non-loopback "
                   "address: anyone who reaches it may read, submit and cancel\"",
                   flag.substr(2), addr);
      continue;
    }
    std::fprintf(stderr,
                 "dolsimd: %s '%s' is not a loopback address, and without --auth-tokens the "
                 "server is open to anyone who reaches it; give --auth-tokens FILE, listen on "
                 "127.0.0.1, or pass --insecure-open to serve it open anyway\n",
                 flag.c_str(), addr.c_str());
    return kExitBadUsage;
  }
  *out = std::make_unique<dolsim::service::Authenticator>();
  return kExitOk;
}

int Serve(const Flags& flags, const sigset_t& stop_signals) {
  std::unique_ptr<dolsim::service::Authenticator> authenticator;
  if (const int code = SetUpAuth(flags, &authenticator); code != kExitOk) return code;
  std::unique_ptr<dolsim::workers::WorkerAuth> worker_auth;
  if (const int code = SetUpWorkerAuth(flags, &worker_auth); code != kExitOk) return code;
  // TLS material, checked before anything starts (a wrong file is exit code 2 naming it).
  const bool tls = !flags.tls.cert_path.empty() || !flags.tls.key_path.empty() ||
                   !flags.tls.client_ca_path.empty();
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (tls) {
    absl::StatusOr<dolsim::auth::TlsServerMaterial> material =
        dolsim::auth::LoadServerTls(flags.tls);
    if (!material.ok()) {
      std::fprintf(stderr, "dolsimd: %s\n", std::string(material.status().message()).c_str());
      return kExitBadUsage;
    }
    grpc::SslServerCredentialsOptions ssl(
        material->client_ca_pem.empty()
            ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
            : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    ssl.pem_root_certs = material->client_ca_pem;
    ssl.pem_key_cert_pairs.push_back({material->key_pem, material->cert_pem});
    credentials = grpc::SslServerCredentials(ssl);
    spdlog::info("event=tls cert=\"{}\" client_ca=\"{}\"", flags.tls.cert_path,
                 flags.tls.client_ca_path);
  } else if (authenticator->enabled() || !flags.worker_token_file.empty()) {
    // Tokens without TLS on a non-loopback address would cross the network in clear text (user
    // tokens, and the worker tokens of --worker-token-file alike).
    for (const auto& [flag, addr] : {std::pair<std::string, std::string>{"--grpc-listen", flags.grpc_listen},
                                     {"--http-listen", flags.http_listen}}) {
      if (addr.empty() || IsLoopbackListen(addr)) continue;
      if (!flags.allow_plaintext_tokens) {
        std::fprintf(stderr,
                     "dolsimd: %s '%s' is not a loopback address, and without TLS the bearer "
                     "tokens of --auth-tokens / --worker-token-file would cross the network in "
                     "clear text; give "
                     "--tls-cert and --tls-key, listen on 127.0.0.1, or pass "
                     "--allow-plaintext-tokens to serve it anyway\n",
                     flag.c_str(), addr.c_str());
        return kExitBadUsage;
      }
      spdlog::warn("event=plaintext_tokens {}=\"{}\" note=\"bearer tokens cross the network in "
                   "clear text (--allow-plaintext-tokens)\"",
                   flag.substr(2), addr);
    }
  }
  dolsim::service::JobManagerOptions options = flags.run_safety;
  dolsim::runner::ParseRunIsolation(flags.run_isolation, &options.isolation);  // checked by CLI11
  options.run_limits.max_memory_bytes = flags.run_memory_limit_mb << 20;
  options.db_path = flags.db;
  options.workers = flags.workers;
  options.max_queued_runs = flags.max_queued_runs;
  options.max_idle_readers = static_cast<size_t>(flags.max_db_readers);
  options.check_integrity = !flags.skip_integrity_check;
  const dolsim::dolsimd::MemoryTrimmer trimmer(
      std::chrono::milliseconds(std::llround(1000 * flags.malloc_trim_period_s)));
  absl::StatusOr<std::unique_ptr<dolsim::service::JobManager>> jobs =
      dolsim::service::JobManager::Start(options);
  if (!jobs.ok()) {
    spdlog::critical("event=start_failed db=\"{}\" error=\"{}\"", flags.db,
                     jobs.status().ToString());
    // Also plainly, for a person at the terminal: "dolsimd: database 'x.db' is in use by ...".
    std::fprintf(stderr, "dolsimd: %s\n", std::string(jobs.status().message()).c_str());
    return kExitFailure;
  }

  dolsim::service::ExperimentServiceImpl experiments(
      **jobs,
      {.max_streams = flags.max_watch_streams,
       .max_streams_per_client = flags.max_watch_streams_per_client},
      authenticator.get());
  dolsim::service::TraceServiceImpl traces(**jobs, authenticator.get());
  dolsim::analysis_service::AnalysisServiceImpl analysis((*jobs)->readers(), authenticator.get());
  dolsim::workers::WorkerServiceImpl worker_service(
      **jobs, *worker_auth, {.max_active_calls = flags.worker_max_calls});
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int grpc_port = 0;
  builder.AddListeningPort(flags.grpc_listen, credentials, &grpc_port);
  experiments.RegisterWith(builder);  // with the completion queue of its WatchExperiment streams
  builder.RegisterService(&traces);
  builder.RegisterService(&analysis);
  builder.RegisterService(&worker_service);
  // Bounded before any work: message size (a 4 MB message of 4 M packed enums peaked at 528 MB),
  // concurrent calls per connection, and threads (the sync server made one per open Watch with
  // no ceiling).
  builder.SetMaxReceiveMessageSize(static_cast<int>(flags.max_request_bytes));
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, flags.grpc_max_concurrent_streams);
  // A request that does not parse (invalid UTF-8 in a string field) is INVALID_ARGUMENT naming
  // the field, not gRPC's INTERNAL with no message (request_parse_errors.h).
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<dolsim::service::RequestParseErrorInterceptorFactory>());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  grpc::ResourceQuota quota("dolsimd");
  quota.SetMaxThreads(flags.grpc_max_threads);
  builder.SetResourceQuota(quota);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || grpc_port == 0) {
    spdlog::critical("event=start_failed grpc_listen=\"{}\" error=\"cannot listen\"",
                     flags.grpc_listen);
    (*jobs)->Shutdown();
    return kExitFailure;
  }
  experiments.Start();

  std::string http = "none";
#if DOLSIM_HAVE_REST
  std::unique_ptr<dolsim::rest::RestGateway> gateway;
  if (!flags.http_listen.empty()) {
    dolsim::rest::RestGatewayOptions rest;
    rest.allowed_hosts = flags.http_allowed_hosts;
    rest.max_body_bytes = static_cast<size_t>(flags.max_request_bytes);
    rest.header_timeout = std::chrono::milliseconds(std::llround(flags.http_header_timeout_s * 1e3));
    rest.idle_timeout = std::chrono::milliseconds(std::llround(flags.http_idle_timeout_s * 1e3));
    rest.max_waiting_connections = static_cast<size_t>(flags.http_max_connections);
    rest.threads = flags.http_threads;
    rest.max_open_streams = flags.http_max_streams;
    if (tls) rest.tls = flags.tls;  // HTTPS with the same certificate
    // The gateway's own channel: its calls are not limited per connection like a client's.
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(-1);
    absl::StatusOr<std::unique_ptr<dolsim::rest::RestGateway>> started =
        dolsim::rest::RestGateway::Start(server->InProcessChannel(args), flags.http_listen, rest);
    if (!started.ok()) {
      spdlog::critical("event=start_failed http_listen=\"{}\" error=\"{}\"", flags.http_listen,
                       started.status().ToString());
      experiments.Shutdown();
      server->Shutdown();
      (*jobs)->Shutdown();
      return kExitFailure;
    }
    gateway = *std::move(started);
    http = HostOf(flags.http_listen) + ":" + std::to_string(gateway->port());
  }
#else
  if (!flags.http_listen.empty()) {
    spdlog::warn("event=no_rest http_listen=\"{}\" note=\"built without dolsim_rest; REST is off\"",
                 flags.http_listen);
  }
#endif
  // Storage health drives gRPC health (and so /healthz): NOT_SERVING while the database refuses
  // writes (disk full, I/O errors), SERVING again once pending writes and a probe succeed.
  if (grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService()) {
    (*jobs)->SetStorageHealthListener([health](bool healthy) {
      health->SetServingStatus(healthy);
    });
  }
  const std::string grpc = HostOf(flags.grpc_listen) + ":" + std::to_string(grpc_port);
  // The Slurm executor (--executor slurm): started once the port is bound, so that --advertise
  // defaults to it.
  absl::StatusOr<std::unique_ptr<dolsim::executors::SlurmExecutor>> executor =
      dolsim::dolsimd::StartExecutor(flags.executor, flags.db, grpc, (*jobs)->readers());
  if (!executor.ok()) {
    spdlog::critical("event=start_failed executor={} error=\"{}\"", flags.executor.executor,
                     executor.status().ToString());
    std::fprintf(stderr, "dolsimd: %s\n", std::string(executor.status().message()).c_str());
#if DOLSIM_HAVE_REST
    if (gateway != nullptr) gateway->Shutdown();
#endif
    experiments.Shutdown();
    server->Shutdown(std::chrono::system_clock::now());
    (*jobs)->Shutdown();
    return absl::IsInvalidArgument(executor.status()) ? kExitBadUsage : kExitFailure;
  }
  std::printf("dolsimd listening grpc=%s http=%s\n", grpc.c_str(), http.c_str());
  std::fflush(stdout);
  spdlog::info("event=listening grpc={} http={} db=\"{}\" workers={} max_queued_runs={}", grpc,
               http, flags.db, flags.workers, flags.max_queued_runs);

  int signal_number = 0;
  // SIGHUP: read the token file again (a bad file keeps the old tokens; the log says why).
  while (sigwait(&stop_signals, &signal_number) == 0 && signal_number == SIGHUP) {
    spdlog::info("event=sighup");
    (void)authenticator->Reload();
  }
  spdlog::info("event=stopping signal={}", signal_number);
  if (*executor != nullptr) (*executor)->Shutdown();  // its Slurm jobs stay (docs/cluster.md)
  (*jobs)->SetStorageHealthListener(nullptr);
  if (grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService()) {
    health->SetServingStatus(false);
  }
#if DOLSIM_HAVE_REST
  if (gateway != nullptr) gateway->Shutdown();
#endif
  experiments.Shutdown();  // ends WatchExperiment streams
  // Watches are over and trace answers are short, so a second is enough for calls in flight.
  // The grace also bounds the wait for idle client channels: gRPC holds the shutdown until they
  // go away or the deadline passes (a 5 s grace made SIGTERM take 3-5 s with one idle client).
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  server->Wait();
  experiments.Stop();  // the WatchExperiment queue drained, its thread joined
  (*jobs)->Shutdown();  // running runs back to QUEUED, writer flushed
  spdlog::info("event=stopped");
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  // glibc gives busy threads arenas of their own (up to 8 per core) and keeps what they freed:
  // with 128 HTTP threads, large trace answers left hundreds of MB resident. A few shared arenas
  // are enough for this server's allocation rate. MALLOC_ARENA_MAX in the environment still wins.
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) mallopt(M_ARENA_MAX, 4);
  // Block the stop signals in every thread (threads inherit the mask); the main thread waits
  // for them with sigwait.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGHUP);  // reload --auth-tokens
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  Flags flags;
  CLI::App app{"dolsimd: the dolsim service (gRPC + REST over a durable job queue in SQLite)"};
  app.add_option("--db", flags.db, "SQLite file (created if missing)")->capture_default_str();
  app.add_option("--grpc-listen", flags.grpc_listen, "gRPC address host:port (port 0: any free)")
      ->capture_default_str();
  app.add_option("--http-listen", flags.http_listen,
                 "REST address host:port (port 0: any free; empty: no REST)")
      ->capture_default_str();
  app.add_option("--workers", flags.workers,
                 "worker threads running simulations; 0: only remote workers (dolsim worker) "
                 "execute runs")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  // Remote workers (issue 12; docs/workers.md).
  app.add_option("--lease-seconds", flags.run_safety.lease_seconds,
                 "a remote worker's lease on a run lasts this long without a heartbeat (workers "
                 "heartbeat every third of it); then the run goes back to the queue")
      ->capture_default_str()
      ->check(CLI::Range(0.2, 86400.0));
  app.add_option("--worker-token-file", flags.worker_token_file,
                 "tokens of remote workers, in the --auth-tokens format (the role is ignored); "
                 "every WorkerService call then needs 'authorization: Bearer <token>'. Without it "
                 "WorkerService serves loopback peers only, and nobody with --auth-tokens");
  app.add_option("--worker-max-calls", flags.worker_max_calls,
                 "WorkerService calls in progress at once (a pending call holds no thread); "
                 "beyond, UNAVAILABLE, which workers retry with backoff")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app.add_option("--max-queued-runs", flags.max_queued_runs,
                 "at most this many queued runs; more is RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--max-queued-runs-per-client", flags.run_safety.max_queued_runs_per_client,
                 "at most this many queued runs per client (the principal with --auth-tokens, else the "
                 "gRPC peer host); more is "
                 "RESOURCE_EXHAUSTED; 0: no per-client quota")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--max-runs-per-experiment",
                 flags.run_safety.cost_limits.max_runs_per_experiment,
                 "a spec expanding into more runs is INVALID_ARGUMENT")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-physics-steps-per-run",
                 flags.run_safety.cost_limits.max_physics_steps_per_run,
                 "a spec whose runs need more ODE steps each is INVALID_ARGUMENT")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-events-per-run", flags.run_safety.cost_limits.max_events_per_run,
                 "a SANET spec whose runs need more simulation events each (estimate) is "
                 "INVALID_ARGUMENT")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-table-bytes-per-run", flags.run_safety.cost_limits.max_table_bytes_per_run,
                 "a SANET spec whose runs need larger routing tables (4 tasks x nodes^3 x 20 "
                 "bytes) is INVALID_ARGUMENT")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--run-isolation", flags.run_isolation,
                 "process: each run in a supervised child process, an engine fault fails that run "
                 "alone; thread: in the worker thread (an engine fault kills the server)")
      ->capture_default_str()
      ->check(CLI::IsMember({"process", "thread"}));
  app.add_option("--run-memory-limit-mb", flags.run_memory_limit_mb,
                 "memory each run's process may add to the server's (RLIMIT_AS); a run beyond "
                 "it is FAILED; 0: no limit")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 30));
  app.add_option("--run-cpu-limit-s", flags.run_safety.run_limits.max_cpu_seconds,
                 "CPU seconds each run's process may use (RLIMIT_CPU); a run beyond it is "
                 "FAILED; 0: no limit")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  app.add_option("--quarantine-after-crashes", flags.run_safety.quarantine_after_crashes,
                 "a run found RUNNING at this many start-ups is FAILED instead of requeued; 0: "
                 "never")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  app.add_option("--log-level", flags.log_level, "trace, debug, info, warn, error, critical, off")
      ->capture_default_str();
  app.add_option("--malloc-trim-period-s", flags.malloc_trim_period_s,
                 "look this often at the heap's free memory and give it back to the kernel "
                 "(malloc_trim) when 1 MiB more is free than at the last trim, so that RSS "
                 "falls back after a burst of requests; 0: never")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  AddLimitFlags(app, flags);
  dolsim::dolsimd::AddExecutorFlags(app, flags.executor);
  // Storage (issue 10).
  app.add_flag("--skip-integrity-check", flags.skip_integrity_check,
               "start without PRAGMA quick_check of the database (a corrupt file is refused "
               "otherwise)");
  // Authentication (issue 10; README "Authentication and TLS").
  app.add_option("--auth-tokens", flags.auth_tokens,
                 "bearer tokens: a file of '<sha256 hex of the token> <principal> "
                 "<reader|submitter|admin>' lines (dolsim admin hash-token prints the hash); "
                 "every call then needs 'authorization: Bearer <token>'");
  app.add_flag("--insecure-open", flags.insecure_open,
               "without --auth-tokens, serve a non-loopback address anyway (refused otherwise)");
  app.add_flag("--allow-plaintext-tokens", flags.allow_plaintext_tokens,
               "with --auth-tokens and without TLS, serve a non-loopback address anyway (tokens "
               "in clear text; refused otherwise)");
  app.add_option("--auth-failure-burst", flags.auth_failures.burst,
                 "failed authentications a peer address may make at once before it is refused "
                 "(RESOURCE_EXHAUSTED, HTTP 429) until its budget refills; 0: no limit")
      ->capture_default_str()
      ->check(CLI::Range(0, 1 << 20));
  app.add_option("--auth-failure-rate", flags.auth_failures.per_second,
                 "failed authentications per second a peer address regains")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 1e6));
  app.add_option("--tls-cert", flags.tls.cert_path,
                 "TLS for gRPC and REST (HTTPS): the server's certificate chain, PEM");
  app.add_option("--tls-key", flags.tls.key_path, "the private key of --tls-cert, PEM");
  app.add_option("--tls-client-ca", flags.tls.client_ca_path,
                 "mutual TLS: clients must present a certificate signed by a CA in this PEM file");
  try {
    app.parse(argc, argv);
    if (flags.http_max_streams >= flags.http_threads) {
      throw CLI::ValidationError("--http-max-streams",
                                 "must be below --http-threads (unary calls need a thread)");
    }
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitBadUsage;
  }
  if (dolsim::dolsimd::WorkersDefaultToZero(app, flags.executor)) flags.workers = 0;

  auto logger = spdlog::stderr_logger_mt("dolsimd");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e%z %l %v");
  spdlog::set_level(spdlog::level::from_str(flags.log_level));
  spdlog::flush_on(spdlog::level::info);
  return Serve(flags, stop_signals);
}
