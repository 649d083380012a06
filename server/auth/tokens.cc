#include "dolsim/auth/tokens.h"

#include <openssl/evp.h>
#include <openssl/rand.h>

#include <cctype>
#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace dolsim::auth {
namespace {

constexpr std::string_view kHashPrefix = "sha256:";
constexpr size_t kHexDigits = 64;

bool IsLowerHex(std::string_view s) {
  for (char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// A value quoted for an error message, cut and with control bytes escaped.
std::string Quote(std::string_view s) {
  std::string cut(s.substr(0, 80));
  return absl::StrCat("'", absl::CHexEscape(cut), s.size() > 80 ? "...'" : "'");
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kReader: return "reader";
    case Role::kSubmitter: return "submitter";
    case Role::kAdmin: return "admin";
  }
  return "reader";
}

std::optional<Role> ParseRole(std::string_view name) {
  if (name == "reader") return Role::kReader;
  if (name == "submitter") return Role::kSubmitter;
  if (name == "admin") return Role::kAdmin;
  return std::nullopt;
}

std::string HashToken(std::string_view token) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(token.data(), token.size(), digest, &length, EVP_sha256(), nullptr) != 1) {
    return "";  // never for SHA-256; an empty hash matches no entry
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out(kHashPrefix);
  for (unsigned int i = 0; i < length; ++i) {
    out.push_back(kHex[digest[i] >> 4]);
    out.push_back(kHex[digest[i] & 15]);
  }
  return out;
}

// 32 random bytes, web-safe base64 (43 characters). A token starting with '-' (1 in 64 draws)
// would read as an option on a command line (`dolsim admin hash-token TOKEN`, `--token TOKEN`), so
// such a draw is replaced by a fresh one: the token keeps 256 - log2(64/63) bits of entropy.
absl::StatusOr<std::string> GenerateToken() {
  for (;;) {
    unsigned char bytes[32];
    if (RAND_bytes(bytes, sizeof bytes) != 1) {
      return absl::InternalError("the random generator failed (OpenSSL RAND_bytes)");
    }
    std::string token = absl::WebSafeBase64Escape(
        absl::string_view(reinterpret_cast<const char*>(bytes), sizeof bytes));
    if (token.front() != '-') return token;
  }
}

absl::Status CheckPrincipalName(std::string_view name) {
  if (name.empty() || name.size() > 64) {
    return absl::InvalidArgumentError(absl::StrCat("principal ", Quote(name), " must have 1 to 64 characters"));
  }
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '@' ||
          c == '-')) {
      return absl::InvalidArgumentError(absl::StrCat(
          "principal ", Quote(name), " may hold only letters, digits and . _ @ -"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<TokenTable> TokenTable::Parse(std::string_view text, const std::string& file_name) {
  TokenTable table;
  size_t line_number = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_number;
    if (const size_t hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    std::vector<std::string_view> fields;
    size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
      size_t j = i;
      while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
      if (j > i) fields.push_back(line.substr(i, j - i));
      i = j;
    }
    if (fields.empty()) continue;
    const std::string where = absl::StrCat(file_name, " line ", line_number, ": ");
    if (fields.size() != 3) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, fields.size(), " fields; expected 3: <sha256 hex of the token> <principal> "
          "<role> (dolsim admin hash-token prints the hash)"));
    }
    std::string_view hash = fields[0];
    if (hash.substr(0, kHashPrefix.size()) == kHashPrefix) hash.remove_prefix(kHashPrefix.size());
    const std::string hex = Lower(hash);
    if (hex.size() != kHexDigits || !IsLowerHex(hex)) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, "hash ", Quote(fields[0]),
          " is not a SHA-256 in hex (64 hex digits, optionally after 'sha256:'); the file holds "
          "hashes, not tokens: dolsim admin hash-token prints one"));
    }
    if (absl::Status s = CheckPrincipalName(fields[1]); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(where, s.message()));
    }
    const std::optional<Role> role = ParseRole(fields[2]);
    if (!role) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, "role ", Quote(fields[2]), " is not one of reader, submitter, admin"));
    }
    if (!table.by_hash_.emplace(hex, Principal{std::string(fields[1]), *role}).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "the hash ", Quote(fields[0]), " is listed twice"));
    }
  }
  if (table.by_hash_.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file_name, ": no token entries (expected lines of '<sha256 hex> <principal> "
                     "<role>')"));
  }
  return table;
}

absl::StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read the token file '", path, "'"));
  std::ostringstream text;
  text << in.rdbuf();
  const std::string content = text.str();
  if (content.size() > (16u << 20)) {
    return absl::InvalidArgumentError(absl::StrCat("token file '", path, "' is over 16 MiB"));
  }
  return Parse(content, path);
}

std::optional<Principal> TokenTable::Find(std::string_view token) const {
  const std::string hash = HashToken(token);
  if (hash.size() != kHashPrefix.size() + kHexDigits) return std::nullopt;
  auto it = by_hash_.find(hash.substr(kHashPrefix.size()));
  if (it == by_hash_.end()) return std::nullopt;
  return it->second;
}

}  // namespace dolsim::auth
