#include "dolsim/service/auth.h"

#include "absl/strings/str_cat.h"
#include "dolsim/service/experiments.h"

namespace dolsim::service {
namespace {

bool IEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

}  // namespace

std::string PeerClientKey(const grpc::ServerContext& context) {
  const std::string peer = context.peer();
  const bool in_process = peer.empty() || peer == "unknown" || peer.rfind("inproc", 0) == 0;
  if (in_process) {
    const auto& metadata = context.client_metadata();
    if (auto it = metadata.find("x-forwarded-for"); it != metadata.end()) {
      return "peer:" + std::string(it->second.data(), it->second.size());
    }
  }
  return ClientKeyFromPeer(peer);
}

const Authenticator& Authenticator::Open() {
  static const Authenticator* const open = new Authenticator();
  return *open;
}

absl::StatusOr<Caller> Authenticator::Authorize(const grpc::ServerContext& context,
                                                auth::Role needed, std::string_view method) const {
  Caller caller;
  if (!tokens_) {
    caller.role = auth::Role::kAdmin;
    caller.client_key = PeerClientKey(context);
    return caller;
  }
  const auto& metadata = context.client_metadata();
  const auto range = metadata.equal_range("authorization");
  if (range.first == range.second) {
    return absl::UnauthenticatedError(
        "authentication required: send the metadata 'authorization: Bearer <token>' (HTTP: the "
        "Authorization header; dolsim --token or DOLSIM_TOKEN)");
  }
  if (std::next(range.first) != range.second) {
    return absl::UnauthenticatedError("more than one authorization value");
  }
  const std::string_view value(range.first->second.data(), range.first->second.size());
  const size_t space = value.find(' ');
  if (space == std::string_view::npos || !IEquals(value.substr(0, space), "Bearer")) {
    return absl::UnauthenticatedError(
        "the authorization value must be 'Bearer <token>' (no other scheme is accepted)");
  }
  std::string_view token = value.substr(space + 1);
  while (!token.empty() && token.front() == ' ') token.remove_prefix(1);
  while (!token.empty() && token.back() == ' ') token.remove_suffix(1);
  const std::optional<auth::Principal> principal =
      token.empty() ? std::nullopt : tokens_->Find(token);
  if (!principal) return absl::UnauthenticatedError("the bearer token is not valid");
  caller.principal = principal->name;
  caller.role = principal->role;
  caller.authenticated = true;
  caller.client_key = "principal:" + principal->name;
  if (static_cast<int>(caller.role) < static_cast<int>(needed)) {
    return absl::PermissionDeniedError(absl::StrCat(
        "principal '", caller.principal, "' has role ", auth::RoleName(caller.role), "; ",
        std::string(method),
        " needs ", auth::RoleName(needed), " or above"));
  }
  return caller;
}

}  // namespace dolsim::service
