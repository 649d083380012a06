// dolsim admin backup --db FILE --out FILE: an online backup of a dolsim database.
//
// Local by design: it reads the database file itself, through a read-only SQLite connection and
// SQLite's backup API (storage::Database::BackupTo: every page copied in one step under one read
// transaction). The file is in WAL mode, so this works while dolsimd (or `dolsim sim`) writes it,
// without stopping or locking the writer, and the copy is exactly one committed state. The copy
// is quick_checked, fsynced and renamed into place, so FILE is either the old file or a whole
// backup. It runs on the machine that holds the database (as the server's own disk is where a
// backup belongs); a remote client would need the server to stream the file, which this does not
// do. Restore: stop dolsimd, copy the backup over the database file (remove its -wal and -shm),
// start dolsimd.
//
// dolsim admin hash-token [TOKEN] [--principal NAME --role ROLE] [--generate]: the line of a
// dolsimd --auth-tokens file for a token (the file holds its SHA-256, never the token).
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

#include "commands.h"
#include "dolsim/auth/tokens.h"
#include "dolsim/storage/database.h"

namespace dolsim::cli {
namespace {

struct BackupOptions {
  std::string db_path;
  std::string out_path;
};

int RunBackup(const BackupOptions& o) {
  std::error_code ec;
  if (!std::filesystem::exists(o.db_path, ec)) {
    std::fprintf(stderr, "dolsim admin backup: database '%s' does not exist\n",
                 o.db_path.c_str());
    return kExitNotFound;
  }
  if (std::filesystem::exists(o.out_path, ec) &&
      std::filesystem::equivalent(o.db_path, o.out_path, ec)) {
    std::fprintf(stderr, "dolsim admin backup: --out '%s' is the database itself\n",
                 o.out_path.c_str());
    return kExitBadInput;
  }
  absl::StatusOr<std::unique_ptr<storage::Database>> db =
      storage::Database::Open(o.db_path, {.read_only = true});
  absl::Status st = db.ok() ? (*db)->BackupTo(o.out_path) : db.status();
  if (!st.ok()) {
    std::fprintf(stderr, "dolsim admin backup: %s\n", std::string(st.message()).c_str());
    return st.code() == absl::StatusCode::kInvalidArgument ? kExitBadInput : kExitFailure;
  }
  absl::StatusOr<int> version = (*db)->SchemaVersion();
  const auto bytes = std::filesystem::file_size(o.out_path, ec);
  std::printf("backup of %s written to %s (%llu bytes, schema version %d)\n", o.db_path.c_str(),
              o.out_path.c_str(), static_cast<unsigned long long>(ec ? 0 : bytes),
              version.ok() ? *version : -1);
  return kExitOk;
}

struct HashTokenOptions {
  std::string token;
  std::string principal;
  std::string role;
  bool generate = false;
};

// Tokens shorter than this are refused: the file's hash of a short token is easy to invert.
constexpr size_t kMinTokenChars = 16;

int RunHashToken(HashTokenOptions o) {
  if (o.principal.empty() != o.role.empty()) {
    std::fprintf(stderr, "dolsim admin hash-token: --principal and --role go together\n");
    return kExitBadInput;
  }
  if (!o.principal.empty()) {
    if (absl::Status s = auth::CheckPrincipalName(o.principal); !s.ok()) {
      std::fprintf(stderr, "dolsim admin hash-token: --principal: %s\n",
                   std::string(s.message()).c_str());
      return kExitBadInput;
    }
    if (!auth::ParseRole(o.role)) {
      std::fprintf(stderr,
                   "dolsim admin hash-token: --role '%s' is not one of reader, submitter, admin\n",
                   o.role.c_str());
      return kExitBadInput;
    }
  }
  if (o.generate) {
    if (!o.token.empty()) {
      std::fprintf(stderr, "dolsim admin hash-token: --generate takes no TOKEN\n");
      return kExitBadInput;
    }
    absl::StatusOr<std::string> token = auth::GenerateToken();
    if (!token.ok()) {
      std::fprintf(stderr, "dolsim admin hash-token: %s\n",
                   std::string(token.status().message()).c_str());
      return kExitFailure;
    }
    o.token = *token;
    std::printf("%s\n", o.token.c_str());  // first line: the token, for the client
  } else if (o.token.empty()) {
    // From stdin, so that the token stays out of the shell history and the process list.
    std::getline(std::cin, o.token);
    if (!o.token.empty() && o.token.back() == '\r') o.token.pop_back();
  }
  if (o.token.size() < kMinTokenChars) {
    std::fprintf(stderr,
                 "dolsim admin hash-token: the token has %zu characters; at least %zu are required "
                 "(--generate makes a random one)\n",
                 o.token.size(), kMinTokenChars);
    return kExitBadInput;
  }
  for (char c : o.token) {
    if (static_cast<unsigned char>(c) < 0x21 || static_cast<unsigned char>(c) > 0x7e) {
      std::fprintf(stderr,
                   "dolsim admin hash-token: the token holds a space or a non-printable byte; "
                   "tokens are printable ASCII (HTTP and gRPC headers carry them)\n");
      return kExitBadInput;
    }
  }
  const std::string hash = auth::HashToken(o.token);
  if (o.principal.empty()) {
    std::printf("%s\n", hash.c_str());
  } else {
    std::printf("%s %s %s\n", hash.c_str(), o.principal.c_str(), o.role.c_str());
  }
  return kExitOk;
}

}  // namespace

Command AddAdminCommand(CLI::App& app) {
  CLI::App* admin = app.add_subcommand("admin", "Maintenance of a dolsim database");
  admin->require_subcommand(1);
  auto o = std::make_shared<BackupOptions>();
  CLI::App* backup = admin->add_subcommand(
      "backup",
      "Online backup of a database file (consistent while dolsimd writes it; SQLite backup API)");
  backup->add_option("--db", o->db_path, "the database file to back up")->required();
  backup->add_option("--out", o->out_path, "the backup file to write (replaced atomically)")
      ->required();
  auto h = std::make_shared<HashTokenOptions>();
  CLI::App* hash = admin->add_subcommand(
      "hash-token",
      "Print the SHA-256 of a bearer token, the form dolsimd --auth-tokens files hold (one line "
      "'<hash> <principal> <role>' per token)");
  hash->add_option("token", h->token, "the token (default: one line read from stdin)");
  hash->add_option("--principal", h->principal, "print the whole file line, for this principal");
  hash->add_option("--role", h->role, "reader, submitter or admin (with --principal)");
  hash->add_flag("--generate", h->generate,
                 "make a random token (32 bytes, base64url) and print it first, then its line");
  return {admin, [o, backup, h, hash] {
            if (backup->parsed()) return RunBackup(*o);
            if (hash->parsed()) return RunHashToken(*h);
            return kExitBadInput;
          }};
}

}  // namespace dolsim::cli
