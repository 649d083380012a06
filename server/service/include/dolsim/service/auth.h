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

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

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

// A budget of failed authentications per peer (a token bucket): each failure (a presented token
// that is not in the table; a missing token is no guess and is not counted) takes one, the
// budget refills at `per_second` up to `burst`. A peer without budget is refused before its token
// is looked at, so a guesser gets at most `per_second` tries a second after its burst. The key is
// the peer's address, never the principal named or guessed: an attacker cannot lock a principal
// out from elsewhere, and a peer is let in again at most 1 / per_second after its last failure.
struct AuthFailureLimit {
  int burst = 10;           // 0: no limit
  double per_second = 1.0;  // refill rate
};

class AuthFailureLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  explicit AuthFailureLimiter(const AuthFailureLimit& limit = {}) : limit_(limit) {}
  // 0 if `key` may try now, else the seconds until it may.
  double RetryAfter(const std::string& key, Clock::time_point now);
  void Failed(const std::string& key, Clock::time_point now);
  size_t tracked() const;
  // Peers tracked at most; beyond it buckets that have refilled are dropped, and if none has,
  // a new peer is not tracked (the limit fails open rather than grow without bound).
  static constexpr size_t kMaxTracked = 65536;

 private:
  struct Bucket {
    double budget;
    Clock::time_point at;
  };
  double Refilled(const Bucket& b, Clock::time_point now) const;
  AuthFailureLimit limit_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Bucket> buckets_;
};

class Authenticator {
 public:
  Authenticator() = default;  // open mode
  explicit Authenticator(auth::TokenTable tokens, const AuthFailureLimit& limit = {});
  // Token mode from a file that Reload() and ReloadIfChanged() read again.
  static absl::StatusOr<std::unique_ptr<Authenticator>> FromFile(const std::string& path,
                                                                 const AuthFailureLimit& limit);
  bool enabled() const { return enabled_; }

  // The caller of `context` if its role is at least `needed`; `method` names the call in the
  // PERMISSION_DENIED message. UNAUTHENTICATED for a missing or unknown token (a failure counted
  // against the peer), RESOURCE_EXHAUSTED while the peer has no failure budget left.
  absl::StatusOr<Caller> Authorize(const grpc::ServerContextBase& context, auth::Role needed,
                                   std::string_view method) const;

  // Reads the token file again (dolsimd does on SIGHUP). On success the new table applies to
  // every later call at once; on failure (a malformed or empty file) the old table stays and the
  // error is returned. Open mode or no file: OK, nothing done.
  absl::Status Reload() const;
  // Reload() when the file's mtime, size or inode changed since it was last read; looks at most
  // once a second (kReloadCheckInterval). Called by Authorize and by open streams.
  void ReloadIfChanged() const;
  static constexpr std::chrono::seconds kReloadCheckInterval{1};
  // Bumped by every reload that changed the table: open streams re-authorize when it moves.
  uint64_t generation() const {
    ReloadIfChanged();
    return generation_.load(std::memory_order_acquire);
  }

  // The open-mode authenticator (for services constructed without one).
  static const Authenticator& Open();

 private:
  struct FileStamp {
    int64_t mtime_ns = 0;
    int64_t size = -1;
    uint64_t inode = 0;
    bool operator==(const FileStamp&) const = default;
  };
  static FileStamp Stamp(const std::string& path);
  // The caller a bearer token in `context` stands for (role not checked yet); *guessed is set
  // when a token was presented and is not in the table (what the failure limit counts).
  static absl::StatusOr<Caller> Authenticate(const grpc::ServerContextBase& context,
                                             const auth::TokenTable& tokens, bool* guessed);
  std::shared_ptr<const auth::TokenTable> tokens() const;

  bool enabled_ = false;
  std::string path_;
  mutable std::mutex mu_;  // guards tokens_ and stamp_
  mutable std::shared_ptr<const auth::TokenTable> tokens_;
  mutable FileStamp stamp_;
  mutable std::atomic<int64_t> next_check_ns_{0};
  mutable std::atomic<uint64_t> generation_{0};
  mutable std::unique_ptr<AuthFailureLimiter> failures_;
};

// The quota key of an unauthenticated caller: the peer's host, or for the REST gateway's
// in-process calls the HTTP client's address from its x-forwarded-for metadata (trusted only on
// that channel).
std::string PeerClientKey(const grpc::ServerContextBase& context);

}  // namespace dolsim::service
