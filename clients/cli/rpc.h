// What the server commands share: the --server option, the channel, deadlines, and the mapping
// of a failed call to a message on stderr and an exit code.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>
#include <grpcpp/support/status.h>

namespace dolsim::cli {

inline constexpr char kDefaultServer[] = "127.0.0.1:50051";
// Deadline of every unary call.
inline constexpr std::chrono::seconds kCallTimeout{30};

// The global options of every server command (on the app, also accepted after the subcommand):
// --token (env DOLSIM_TOKEN) sent as 'authorization: Bearer <token>' on every call; TLS:
// --tls (system CAs), --tls-ca FILE (env DOLSIM_TLS_CA), and --tls-cert/--tls-key for mTLS.
struct ClientSecurity {
  std::string token;
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key;  // paths
  // Read by LoadClientSecurity:
  std::string ca_pem, cert_pem, key_pem;
};
ClientSecurity& Security();
void AddSecurityOptions(CLI::App& app);
// Checks the token and reads the TLS files after parsing; false (the message printed on stderr,
// naming the option) when they are unusable: exit code 2.
bool LoadClientSecurity();

// Adds --server ADDR to `sub`; default $DOLSIM_SERVER, else kDefaultServer.
void AddServerOption(CLI::App* sub, std::string* server);

// Adds the positional experiment (or run) id, a positive integer.
void AddIdArgument(CLI::App* sub, const char* name, const char* description, int64_t* id);

// A channel to `server`: plaintext (dolsimd listens on loopback by default), or TLS when --tls,
// --tls-ca or --tls-cert is given.
std::shared_ptr<grpc::Channel> Connect(const std::string& server);

// A context whose deadline is `timeout` from now, with the --token metadata.
std::unique_ptr<grpc::ClientContext> NewContext(std::chrono::seconds timeout = kCallTimeout);

// Exit code for a failed call: 2 bad input (INVALID_ARGUMENT, ALREADY_EXISTS, OUT_OF_RANGE),
// 3 NOT_FOUND, 4 unreachable (UNAVAILABLE, or DEADLINE_EXCEEDED before the channel connected),
// 1 otherwise.
int ExitCodeFor(const grpc::Status& status, grpc::Channel& channel);

// Prints "dolsim COMMAND: <what went wrong>" on stderr and returns ExitCodeFor(status).
int ReportRpcError(const char* command, const std::string& server, const grpc::Status& status,
                   grpc::Channel& channel);

}  // namespace dolsim::cli
