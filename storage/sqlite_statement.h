// Small RAII helpers over the SQLite C API, private to dolsim_storage.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dolsim::storage {

// Maps an SQLite (extended) result code to an absl::Status with context and the connection's
// message. SQLITE_OK, SQLITE_ROW and SQLITE_DONE map to OkStatus.
absl::Status SqliteStatus(int code, sqlite3* db, std::string_view context);

// Runs one or more statements without results (DDL, PRAGMA, BEGIN/COMMIT).
absl::Status Exec(sqlite3* db, std::string_view sql);

// A prepared statement, finalized on destruction. Use: Bind*, then Step until it returns false,
// then Reset (or let a ScopedReset do it) so that the statement holds no read snapshot and can be
// reused. Bind errors are remembered and returned by the next Step.
class Statement {
 public:
  Statement() = default;
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(Statement&& other) noexcept : stmt_(other.stmt_), bind_error_(other.bind_error_) {
    other.stmt_ = nullptr;
  }
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Prepares with SQLITE_PREPARE_PERSISTENT (the statement is kept for the connection's life).
  static absl::StatusOr<Statement> Prepare(sqlite3* db, std::string_view sql);

  bool prepared() const { return stmt_ != nullptr; }
  sqlite3_stmt* get() const { return stmt_; }

  // Parameters are 1-based, as in SQLite.
  void BindInt64(int i, int64_t v) { Check(sqlite3_bind_int64(stmt_, i, v)); }
  void BindUint64(int i, uint64_t v) { BindInt64(i, static_cast<int64_t>(v)); }
  // NaN is bound as NULL (SQLite would do so anyway; explicit here).
  void BindDouble(int i, double v);
  void BindText(int i, std::string_view v);  // copied (SQLITE_TRANSIENT)
  void BindNull(int i) { Check(sqlite3_bind_null(stmt_, i)); }
  void BindOptionalText(int i, const std::optional<std::string>& v);
  void BindOptionalInt64(int i, const std::optional<int64_t>& v);

  // true: a row is available; false: done. Errors carry context.
  absl::StatusOr<bool> Step(std::string_view context);
  // Steps a statement that returns no row.
  absl::Status Run(std::string_view context);
  // Resets and clears bindings.
  void Reset();

  // Columns are 0-based, as in SQLite.
  bool IsNull(int i) const { return sqlite3_column_type(stmt_, i) == SQLITE_NULL; }
  int64_t ColumnInt64(int i) const { return sqlite3_column_int64(stmt_, i); }
  int32_t ColumnInt32(int i) const { return static_cast<int32_t>(sqlite3_column_int64(stmt_, i)); }
  uint64_t ColumnUint64(int i) const { return static_cast<uint64_t>(ColumnInt64(i)); }
  // NULL reads as NaN.
  double ColumnDouble(int i) const;
  std::string ColumnText(int i) const;
  std::string_view ColumnTextView(int i) const;  // valid until the next Step or Reset
  std::optional<std::string> ColumnOptionalText(int i) const;
  std::optional<int64_t> ColumnOptionalInt64(int i) const;
  std::optional<double> ColumnOptionalDouble(int i) const;

 private:
  explicit Statement(sqlite3_stmt* stmt) : stmt_(stmt) {}
  void Check(int rc) {
    if (rc != SQLITE_OK && bind_error_ == SQLITE_OK) bind_error_ = rc;
  }

  sqlite3_stmt* stmt_ = nullptr;
  int bind_error_ = SQLITE_OK;
};

// Resets a statement when leaving scope, whatever the path.
class ScopedReset {
 public:
  explicit ScopedReset(Statement& s) : s_(s) {}
  ~ScopedReset() { s_.Reset(); }
  ScopedReset(const ScopedReset&) = delete;
  ScopedReset& operator=(const ScopedReset&) = delete;

 private:
  Statement& s_;
};

// A transaction that rolls back on destruction unless committed.
class Transaction {
 public:
  // BEGIN IMMEDIATE (write: takes the write lock now, so it cannot fail to upgrade later) or
  // BEGIN DEFERRED (read: one snapshot for several statements).
  enum class Mode { kRead, kWrite };
  static absl::StatusOr<Transaction> Begin(sqlite3* db, Mode mode);
  // Inside a transaction already open on the connection (Database::BeginBatch), Begin opens a
  // SAVEPOINT instead: Commit releases it, destruction without Commit rolls back to it, and the
  // outer transaction decides what reaches the file.
  Transaction(Transaction&& other) noexcept : db_(other.db_), nested_(other.nested_) {
    other.db_ = nullptr;
  }
  Transaction& operator=(Transaction&&) = delete;
  Transaction(const Transaction&) = delete;
  ~Transaction();

  absl::Status Commit();

 private:
  Transaction(sqlite3* db, bool nested) : db_(db), nested_(nested) {}
  sqlite3* db_;  // null once committed or rolled back
  bool nested_ = false;
};

}  // namespace dolsim::storage
