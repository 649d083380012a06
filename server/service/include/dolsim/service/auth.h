// Who calls (issue 10, "Authentication, authorization, TLS"). With a token table (dolsimd
// --auth-tokens) every call of dolsim.v1's services must carry `authorization: Bearer <token>`
// metadata (the REST gateway forwards the HTTP header of the same name): a missing or unknown
// token is UNAUTHENTICATED (HTTP 401), a role below the method's PERMISSION_DENIED (403).
// Roles: readers read everything, submitters also submit and cancel their own experiments,
// admins also cancel anyone's. grpc.health.v1 and reflection stay open (no data).
// Without a table (open mode, loopback only unless --insecure-open) every caller may do
// everything and owns nothing: its experiments get owner "".
// The caller's client key (queue quota, Watch caps, fair queueing) is "principal:<name>" with
// authentication, else "peer:<host>" (ClientKeyFromPeer).
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include <grpcpp/server_context.h>

#include "absl/status/statusor.h"
#include "dolsim/auth/tokens.h"

namespace dolsim::service {

struct Caller {
  std::string principal;  // "" in open mode
  auth::Role role = auth::Role::kAdmin;
  std::string client_key;
  bool authenticated = false;
  // May cancel an experiment owned by `owner`.
  bool MayCancel(const std::string& owner) const {
    return role == auth::Role::kAdmin || (!principal.empty() && owner == principal);
  }
};

class Authenticator {
 public:
  Authenticator() = default;  // open mode
  explicit Authenticator(auth::TokenTable tokens) : tokens_(std::move(tokens)) {}
  bool enabled() const { return tokens_.has_value(); }

  // The caller of `context` if its role is at least `needed`; `method` names the call in the
  // PERMISSION_DENIED message.
  absl::StatusOr<Caller> Authorize(const grpc::ServerContext& context, auth::Role needed,
                                   std::string_view method) const;

  // The open-mode authenticator (for services constructed without one).
  static const Authenticator& Open();

 private:
  std::optional<auth::TokenTable> tokens_;
};

// The quota key of an unauthenticated caller: the peer's host, or for the REST gateway's
// in-process calls the HTTP client's address from its x-forwarded-for metadata (trusted only on
// that channel).
std::string PeerClientKey(const grpc::ServerContext& context);

}  // namespace dolsim::service
