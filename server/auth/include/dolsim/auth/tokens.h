// Bearer tokens of dolsimd (issue 10, "Authentication, authorization, TLS"): the token file of
// `dolsimd --auth-tokens FILE`, the hash it stores, and the roles.
//
// The file holds hashes, never tokens: one entry a line,
//   <sha256 hex of the token> <principal> <role>
// with `#` comments and blank lines allowed. The hash may carry a "sha256:" prefix (what
// `dolsim admin hash-token` prints). Principals are 1-64 characters of [A-Za-z0-9._@-]; roles are
// reader, submitter and admin. Tokens are meant to be random (`dolsim admin hash-token --generate`
// makes 32 random bytes), so a plain SHA-256 is enough: there is no dictionary to attack, and a
// stolen file gives no token.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "absl/status/statusor.h"

namespace dolsim::auth {

// Ordered: each role may do what the roles below it may.
enum class Role { kReader = 1, kSubmitter = 2, kAdmin = 3 };

const char* RoleName(Role role);  // "reader", "submitter", "admin"
std::optional<Role> ParseRole(std::string_view name);

// A principal with its role (what a valid token stands for).
struct Principal {
  std::string name;
  Role role = Role::kReader;
};

// "sha256:" + the lower-case hex SHA-256 of `token` (OpenSSL's EVP digest).
std::string HashToken(std::string_view token);

// A random token: 32 bytes from OpenSSL's RAND_bytes, web-safe base64 without padding (43
// characters). Internal error if the generator fails.
absl::StatusOr<std::string> GenerateToken();

// Principals must match this (InvalidArgument naming the value otherwise).
absl::Status CheckPrincipalName(std::string_view name);

class TokenTable {
 public:
  // Parses a token file (see above). InvalidArgument naming the file, the line, the field and
  // the value for anything else: a malformed hash, a bad principal, an unknown role, a hash given
  // twice. A file without any entry is an error too (it would lock everyone out).
  static absl::StatusOr<TokenTable> Parse(std::string_view text, const std::string& file_name);
  // Reads and parses `path`; NotFound / InvalidArgument naming the path.
  static absl::StatusOr<TokenTable> Load(const std::string& path);

  // The principal of a presented token, or nullopt.
  std::optional<Principal> Find(std::string_view token) const;
  size_t size() const { return by_hash_.size(); }

 private:
  std::unordered_map<std::string, Principal> by_hash_;  // key: lower-case hex, no prefix
};

}  // namespace dolsim::auth
