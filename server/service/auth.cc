#include "dolsim/service/auth.h"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "dolsim/common/strings.h"
#include "dolsim/service/experiments.h"
#include "spdlog/spdlog.h"

namespace dolsim::service {

std::string PeerClientKey(const grpc::ServerContextBase& context) {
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

double AuthFailureLimiter::Refilled(const Bucket& b, Clock::time_point now) const {
  const double elapsed = std::chrono::duration<double>(now - b.at).count();
  return std::min<double>(limit_.burst, b.budget + std::max(0.0, elapsed) * limit_.per_second);
}

double AuthFailureLimiter::RetryAfter(const std::string& key, Clock::time_point now) {
  if (limit_.burst <= 0) return 0;
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = buckets_.find(key);
  if (it == buckets_.end()) return 0;
  const double budget = Refilled(it->second, now);
  if (budget >= 1) return 0;
  return (1 - budget) / limit_.per_second;
}

void AuthFailureLimiter::Failed(const std::string& key, Clock::time_point now) {
  if (limit_.burst <= 0) return;
  std::lock_guard<std::mutex> lock(mu_);
  auto it = buckets_.find(key);
  if (it == buckets_.end()) {
    if (buckets_.size() >= kMaxTracked) {
      std::erase_if(buckets_, [&](const auto& kv) { return Refilled(kv.second, now) >= limit_.burst; });
      if (buckets_.size() >= kMaxTracked) return;
    }
    it = buckets_.emplace(key, Bucket{static_cast<double>(limit_.burst), now}).first;
  }
  it->second.budget = std::max(0.0, Refilled(it->second, now) - 1);
  it->second.at = now;
}

size_t AuthFailureLimiter::tracked() const {
  std::lock_guard<std::mutex> lock(mu_);
  return buckets_.size();
}

Authenticator::Authenticator(auth::TokenTable tokens, const AuthFailureLimit& limit)
    : enabled_(true),
      tokens_(std::make_shared<const auth::TokenTable>(std::move(tokens))),
      failures_(std::make_unique<AuthFailureLimiter>(limit)) {}

absl::StatusOr<std::unique_ptr<Authenticator>> Authenticator::FromFile(
    const std::string& path, const AuthFailureLimit& limit) {
  const FileStamp stamp = Stamp(path);
  absl::StatusOr<auth::TokenTable> tokens = auth::TokenTable::Load(path);
  if (!tokens.ok()) return tokens.status();
  auto a = std::make_unique<Authenticator>(*std::move(tokens), limit);
  a->path_ = path;
  a->stamp_ = stamp;
  return a;
}

Authenticator::FileStamp Authenticator::Stamp(const std::string& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) return {};
  return {static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec,
          static_cast<int64_t>(st.st_size), static_cast<uint64_t>(st.st_ino)};
}

std::shared_ptr<const auth::TokenTable> Authenticator::tokens() const {
  std::lock_guard<std::mutex> lock(mu_);
  return tokens_;
}

absl::Status Authenticator::Reload() const {
  if (!enabled_ || path_.empty()) return absl::OkStatus();
  // The stamp is taken before the read: a write during the read changes it again, and the next
  // check reads once more.
  const FileStamp stamp = Stamp(path_);
  absl::StatusOr<auth::TokenTable> tokens = auth::TokenTable::Load(path_);
  std::lock_guard<std::mutex> lock(mu_);
  stamp_ = stamp;  // a bad file is reported once, not every second
  if (!tokens.ok()) {
    spdlog::error("event=auth_reload_failed file=\"{}\" error=\"{}\" note=\"the previous {} "
                  "tokens stay in force\"",
                  path_, std::string(tokens.status().message()), tokens_->size());
    return tokens.status();
  }
  spdlog::info("event=auth_reloaded file=\"{}\" tokens={}", path_, tokens->size());
  tokens_ = std::make_shared<const auth::TokenTable>(*std::move(tokens));
  generation_.fetch_add(1, std::memory_order_acq_rel);
  return absl::OkStatus();
}

void Authenticator::ReloadIfChanged() const {
  if (!enabled_ || path_.empty()) return;
  const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::steady_clock::now().time_since_epoch())
                          .count();
  int64_t due = next_check_ns_.load(std::memory_order_relaxed);
  if (now < due) return;
  const int64_t next =
      now + std::chrono::duration_cast<std::chrono::nanoseconds>(kReloadCheckInterval).count();
  if (!next_check_ns_.compare_exchange_strong(due, next)) return;  // another thread checks
  const FileStamp stamp = Stamp(path_);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stamp == stamp_) return;
  }
  (void)Reload();
}

const Authenticator& Authenticator::Open() {
  static const Authenticator* const open = new Authenticator();
  return *open;
}

absl::StatusOr<Caller> Authenticator::Authorize(const grpc::ServerContextBase& context,
                                                auth::Role needed, std::string_view method) const {
  Caller caller;
  if (!enabled_) {
    caller.role = auth::Role::kAdmin;
    caller.client_key = PeerClientKey(context);
    return caller;
  }
  ReloadIfChanged();
  const std::string peer = PeerClientKey(context);
  const AuthFailureLimiter::Clock::time_point now = AuthFailureLimiter::Clock::now();
  if (const double wait = failures_->RetryAfter(peer, now); wait > 0) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "too many failed authentications from this address; retry in %.1f s", wait));
  }
  bool guessed = false;  // a token was presented and is not valid (not: none sent)
  absl::StatusOr<Caller> authenticated = Authenticate(context, *tokens(), &guessed);
  if (guessed) {
    failures_->Failed(peer, now);
    spdlog::warn("event=auth_failed {} error=\"{}\"", peer, std::string(authenticated.status().message()));
    return authenticated.status();
  }
  if (!authenticated.ok()) return authenticated.status();
  caller = *std::move(authenticated);
  if (static_cast<int>(caller.role) < static_cast<int>(needed)) {
    return absl::PermissionDeniedError(absl::StrCat(
        "principal '", caller.principal, "' has role ", auth::RoleName(caller.role), "; ",
        std::string(method),
        " needs ", auth::RoleName(needed), " or above"));
  }
  return caller;
}

absl::StatusOr<Caller> Authenticator::Authenticate(const grpc::ServerContextBase& context,
                                                   const auth::TokenTable& tokens, bool* guessed) {
  Caller caller;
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
  if (space == std::string_view::npos || !EqualsIgnoreCase(value.substr(0, space), "Bearer")) {
    return absl::UnauthenticatedError(
        "the authorization value must be 'Bearer <token>' (no other scheme is accepted)");
  }
  std::string_view token = value.substr(space + 1);
  while (!token.empty() && token.front() == ' ') token.remove_prefix(1);
  while (!token.empty() && token.back() == ' ') token.remove_suffix(1);
  const std::optional<auth::Principal> principal =
      token.empty() ? std::nullopt : tokens.Find(token);
  if (!principal) {
    *guessed = true;
    return absl::UnauthenticatedError("the bearer token is not valid");
  }
  caller.principal = principal->name;
  caller.role = principal->role;
  caller.authenticated = true;
  caller.client_key = "principal:" + principal->name;
  return caller;
}

}  // namespace dolsim::service
