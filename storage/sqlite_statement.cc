#include "storage/sqlite_statement.h"

#include <cmath>
#include <limits>
#include <utility>

#include "storage/status_util.h"

namespace dolsim::storage {

absl::Status SqliteStatus(int code, sqlite3* db, std::string_view context) {
  if (code == SQLITE_OK || code == SQLITE_ROW || code == SQLITE_DONE) return absl::OkStatus();
  // sqlite3_errmsg describes the most recent failure on the connection, which is this one.
  const std::string message =
      Cat(context, ": ", db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(code),
                   " (sqlite code ", code, ")");
  switch (code) {
    case SQLITE_CONSTRAINT_UNIQUE:
    case SQLITE_CONSTRAINT_PRIMARYKEY:
      return absl::AlreadyExistsError(message);
    case SQLITE_CONSTRAINT_FOREIGNKEY:
      return absl::FailedPreconditionError(message);
    case SQLITE_RANGE:
    case SQLITE_TOOBIG:
    case SQLITE_MISMATCH:
      return absl::InvalidArgumentError(message);
    default:
      break;
  }
  switch (code & 0xff) {
    case SQLITE_CONSTRAINT:  // CHECK, NOT NULL, DATATYPE (STRICT tables)
      return absl::InvalidArgumentError(message);
    // Transient storage faults are Unavailable: the caller may retry the same call later
    // (dolsimd keeps the work pending and retries with backoff; REST answers 503).
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return absl::UnavailableError(message);
    case SQLITE_FULL:
      return absl::UnavailableError(Cat("database disk is full: ", message));
    case SQLITE_IOERR:
      return absl::UnavailableError(Cat("database I/O error: ", message));
    case SQLITE_READONLY:
      return absl::FailedPreconditionError(message);
    case SQLITE_NOMEM:
      return absl::ResourceExhaustedError(message);
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(Cat("database file is corrupt: ", message));
    case SQLITE_CANTOPEN:
      return absl::NotFoundError(message);
    case SQLITE_PERM:
    case SQLITE_AUTH:
      return absl::PermissionDeniedError(message);
    case SQLITE_INTERRUPT:
      return absl::CancelledError(message);
    default:
      return absl::InternalError(message);
  }
}

absl::Status Exec(sqlite3* db, std::string_view sql) {
  const std::string text(sql);  // sqlite3_exec needs a NUL-terminated string
  const int rc = sqlite3_exec(db, text.c_str(), nullptr, nullptr, nullptr);
  return SqliteStatus(rc, db, Cat("exec `", sql.substr(0, 60), "`"));
}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    sqlite3_finalize(stmt_);
    stmt_ = std::exchange(other.stmt_, nullptr);
    bind_error_ = other.bind_error_;
  }
  return *this;
}

absl::StatusOr<Statement> Statement::Prepare(sqlite3* db, std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  const char* tail = nullptr;
  const int rc = sqlite3_prepare_v3(db, sql.data(), static_cast<int>(sql.size()),
                                    SQLITE_PREPARE_PERSISTENT, &stmt, &tail);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    return SqliteStatus(rc, db, Cat("prepare `", sql.substr(0, 80), "`"));
  }
  if (stmt == nullptr) return absl::InternalError(Cat("prepare: empty SQL `", sql, "`"));
  return Statement(stmt);
}

void Statement::BindDouble(int i, double v) {
  Check(std::isnan(v) ? sqlite3_bind_null(stmt_, i) : sqlite3_bind_double(stmt_, i, v));
}

void Statement::BindText(int i, std::string_view v) {
  Check(sqlite3_bind_text64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
}

void Statement::BindOptionalText(int i, const std::optional<std::string>& v) {
  if (v.has_value()) {
    BindText(i, *v);
  } else {
    BindNull(i);
  }
}

void Statement::BindOptionalInt64(int i, const std::optional<int64_t>& v) {
  if (v.has_value()) {
    BindInt64(i, *v);
  } else {
    BindNull(i);
  }
}

absl::StatusOr<bool> Statement::Step(std::string_view context) {
  sqlite3* db = sqlite3_db_handle(stmt_);
  if (bind_error_ != SQLITE_OK) {
    const int rc = std::exchange(bind_error_, SQLITE_OK);
    return SqliteStatus(rc, db, Cat(context, ": bind"));
  }
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqliteStatus(rc, db, context);
}

absl::Status Statement::Run(std::string_view context) {
  absl::StatusOr<bool> row = Step(context);
  if (!row.ok()) return row.status();
  if (*row) return absl::InternalError(Cat(context, ": statement returned a row"));
  return absl::OkStatus();
}

void Statement::Reset() {
  sqlite3_reset(stmt_);  // its return value repeats the last Step's error, already reported
  sqlite3_clear_bindings(stmt_);
  bind_error_ = SQLITE_OK;
}

double Statement::ColumnDouble(int i) const {
  return IsNull(i) ? std::numeric_limits<double>::quiet_NaN() : sqlite3_column_double(stmt_, i);
}

std::string Statement::ColumnText(int i) const { return std::string(ColumnTextView(i)); }

std::string_view Statement::ColumnTextView(int i) const {
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, i));
  if (text == nullptr) return {};
  return std::string_view(text, static_cast<size_t>(sqlite3_column_bytes(stmt_, i)));
}

std::optional<std::string> Statement::ColumnOptionalText(int i) const {
  if (IsNull(i)) return std::nullopt;
  return ColumnText(i);
}

std::optional<int64_t> Statement::ColumnOptionalInt64(int i) const {
  if (IsNull(i)) return std::nullopt;
  return ColumnInt64(i);
}

std::optional<double> Statement::ColumnOptionalDouble(int i) const {
  if (IsNull(i)) return std::nullopt;
  return sqlite3_column_double(stmt_, i);
}

absl::StatusOr<Transaction> Transaction::Begin(sqlite3* db, Mode mode) {
  if (sqlite3_get_autocommit(db) == 0) {  // inside a batch: a savepoint
    absl::Status st = Exec(db, "SAVEPOINT dolsim_nested");
    if (!st.ok()) return st;
    return Transaction(db, true);
  }
  absl::Status st = Exec(db, mode == Mode::kWrite ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED");
  if (!st.ok()) return st;
  return Transaction(db, false);
}

Transaction::~Transaction() {
  if (db_ != nullptr) {
    // Failing here leaves nothing to do: SQLite rolls back on close at the latest.
    if (nested_) {
      sqlite3_exec(db_, "ROLLBACK TO dolsim_nested; RELEASE dolsim_nested", nullptr, nullptr,
                   nullptr);
    } else {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
  }
}

absl::Status Transaction::Commit() {
  if (db_ == nullptr) return absl::FailedPreconditionError("transaction already finished");
  absl::Status st = Exec(db_, nested_ ? "RELEASE dolsim_nested" : "COMMIT");
  if (st.ok()) db_ = nullptr;  // on failure the destructor rolls back
  return st;
}

}  // namespace dolsim::storage
