// Numbered schema migrations, private to dolsim_storage. The schema of version N is what
// migrations 1..N produce; PRAGMA user_version holds the last one applied. Migrations are only
// ever appended: a released migration is never edited (write a new one instead).
#pragma once

#include <span>
#include <string_view>

#include "absl/status/status.h"

struct sqlite3;

namespace dolsim::storage {

struct Migration {
  int version;           // 1, 2, 3, ... with no gaps
  std::string_view sql;  // DDL (and data moves) that take version - 1 to version
};

// dolsim's migrations, in version order.
std::span<const Migration> SchemaMigrations();

// Applies the migrations whose version is above the database's user_version, each in its own
// BEGIN IMMEDIATE transaction that also sets user_version, so a failure leaves the database at the
// last version that succeeded. FailedPrecondition if the database is at a version above the last
// migration (written by a newer binary), InvalidArgument if versions are not 1, 2, 3, ...
absl::Status ApplyMigrations(sqlite3* db, std::span<const Migration> migrations);

}  // namespace dolsim::storage
