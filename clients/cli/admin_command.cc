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
#include <cstdio>
#include <filesystem>
#include <string>

#include "commands.h"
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
  return {admin, [o, backup] { return backup->parsed() ? RunBackup(*o) : kExitBadInput; }};
}

}  // namespace dolsim::cli
