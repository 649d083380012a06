// Test-only access to a Database's connection (the LevelDB TEST_ pattern, without sqlite3.h in
// the tests). Not for production code.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/storage/database.h"
#include "storage/migrations.h"

namespace dolsim::storage {

class DatabaseTestPeer {
 public:
  // ApplyMigrations() on db's connection with a caller's list instead of SchemaMigrations().
  static absl::Status ApplyMigrations(Database& db, std::span<const Migration> migrations);
  // Runs one statement and returns its rows as text (NULL as "NULL").
  static absl::StatusOr<std::vector<std::vector<std::string>>> Query(Database& db,
                                                                    std::string_view sql);
  // Runs statements without results.
  static absl::Status Exec(Database& db, std::string_view sql);

  // The SQL of the statements whose query plans the tests check (the text Database prepares).
  enum class HotStatement { kGetRun, kListRuns, kQueueHead, kSumRunRobots, kPlAtTime,
                         kTaskHistogram, kTaskHistogramRuns };
  static std::string_view Sql(HotStatement statement);
};

}  // namespace dolsim::storage
