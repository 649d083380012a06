// End-to-end tests of the `dolsim` binary (issue 2, "Local runner and storage" and "Tests"):
// the binary is spawned as a user would run it, with its exit code, stdout and stderr captured,
// and the SQLite file it writes is read back through the sqlite3 C API.
//
//   * bad specs and bad flags: exit code 2, a message naming the field in its JSON spelling, and
//     a database that is neither created nor touched;
//   * thread-count independence: --threads 1 and --threads 2 store the same rows and print the
//     same --json summary (wall-clock values aside);
//   * the --json summary's shape, and its numbers against the stored runs;
//   * --instances overrides the spec's count; specs, runs, results and traces are stored;
//   * `dolsim calibrate`.
//
// ctest sets DOLSIM_CLI (the dolsim binary). Specs are tiny (300-600 simulated seconds, a few
// runs) so that the whole file runs in seconds.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <variant>
#include <vector>

#include "tests/common/temp_files.h"

extern char** environ;

namespace dolsim::cli {
namespace {

namespace fs = std::filesystem;

constexpr int kExitBadInput = 2;

// ---------------------------------------------------------------------------------------------
// Files and processes
// ---------------------------------------------------------------------------------------------

// TempDir, ReadFileOrEmpty, WriteFile: tests/common/temp_files.h.
using test_files::TempDir;
using test_files::ReadFileOrEmpty;
using test_files::WriteFile;

struct ProcessResult {
  int exit_code = -1;  // -1 unless the process exited normally
  int signal = 0;      // the signal that ended it, if any
  bool timed_out = false;
  std::string spawn_error;
  std::string out, err;

  // For failure messages.
  std::string Describe() const {
    std::ostringstream ss;
    ss << "exit code " << exit_code;
    if (signal != 0) ss << ", killed by signal " << signal;
    if (timed_out) ss << " (timed out)";
    if (!spawn_error.empty()) ss << ", spawn failed: " << spawn_error;
    ss << "\n--- stdout ---\n" << out.substr(0, 4000) << "\n--- stderr ---\n"
       << err.substr(0, 4000);
    return ss.str();
  }
};

std::string CliPath() {
  const char* path = std::getenv("DOLSIM_CLI");
  return path != nullptr ? path : "";
}

// Runs `dolsim ARGS...` with stdin from /dev/null and stdout, stderr captured through files
// (no pipe can fill up), killing it after `timeout_s`.
ProcessResult RunCli(const std::vector<std::string>& args, double timeout_s = 120) {
  ProcessResult result;
  const std::string cli = CliPath();
  if (cli.empty()) {
    result.spawn_error = "DOLSIM_CLI is not set (ctest sets it to the dolsim binary)";
    return result;
  }
  TempDir capture;
  const std::string out_path = capture.File("stdout");
  const std::string err_path = capture.File("stderr");

  std::vector<std::string> argv_storage;
  argv_storage.push_back(cli);
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, out_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, err_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0600);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, cli.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    result.spawn_error = std::string(cli) + ": " + std::strerror(rc);
    return result;
  }

  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  for (;;) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) {
      result.spawn_error = std::string("waitpid: ") + std::strerror(errno);
      return result;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);  // the child we spawned, by its id
      waitpid(pid, &status, 0);
      result.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  if (WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) result.signal = WTERMSIG(status);
  result.out = ReadFileOrEmpty(out_path);
  result.err = ReadFileOrEmpty(err_path);
  return result;
}

// The last non-empty line of `text`.
std::string LastLine(const std::string& text) {
  size_t end = text.size();
  while (end > 0 && (text[end - 1] == '\n' || text[end - 1] == '\r')) --end;
  const size_t begin = text.rfind('\n', end == 0 ? 0 : end - 1);
  return text.substr(begin == std::string::npos ? 0 : begin + 1,
                     end - (begin == std::string::npos ? 0 : begin + 1));
}

// Every file of `dir` (not recursive) with its bytes: what "untouched" is compared on.
std::map<std::string, std::string> DirContents(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    files[e.path().filename().string()] = ReadFileOrEmpty(e.path());
  }
  return files;
}

std::string ListNames(const std::map<std::string, std::string>& files) {
  std::string names;
  for (const auto& [name, bytes] : files) {
    names += name + " (" + std::to_string(bytes.size()) + " bytes) ";
  }
  return names;
}

// ---------------------------------------------------------------------------------------------
// A minimal JSON reader (enough for the --json summaries: objects, arrays, strings, numbers,
// true/false/null).
// ---------------------------------------------------------------------------------------------

struct Json {
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };
  Type type = Type::kNull;
  bool boolean = false;
  double number = 0;
  std::string string;
  std::vector<Json> array;
  std::vector<std::pair<std::string, Json>> object;  // in document order

  const Json* Find(const std::string& key) const {
    for (const auto& [k, v] : object) {
      if (k == key) return &v;
    }
    return nullptr;
  }
};

class JsonParser {
 public:
  explicit JsonParser(const std::string& text) : s_(text) {}

  // The whole text must be one value (surrounding whitespace allowed).
  std::optional<Json> ParseDocument() {
    Json v;
    if (!Value(v, 0)) return std::nullopt;
    SkipSpace();
    if (i_ != s_.size()) {
      Fail("trailing characters");
      return std::nullopt;
    }
    return v;
  }
  const std::string& error() const { return error_; }

 private:
  bool Fail(const std::string& what) {
    if (error_.empty()) error_ = what + " at offset " + std::to_string(i_);
    return false;
  }
  void SkipSpace() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r'))
      ++i_;
  }
  bool Literal(const char* word) {
    const size_t n = std::strlen(word);
    if (s_.compare(i_, n, word) != 0) return false;
    i_ += n;
    return true;
  }
  bool Value(Json& v, int depth) {
    if (depth > 64) return Fail("nesting too deep");
    SkipSpace();
    if (i_ >= s_.size()) return Fail("unexpected end");
    const char c = s_[i_];
    if (c == '{') return Object(v, depth);
    if (c == '[') return Array(v, depth);
    if (c == '"') {
      v.type = Json::Type::kString;
      return String(v.string);
    }
    if (Literal("true")) {
      v.type = Json::Type::kBool;
      v.boolean = true;
      return true;
    }
    if (Literal("false")) {
      v.type = Json::Type::kBool;
      return true;
    }
    if (Literal("null")) return true;
    return Number(v);
  }
  bool Number(Json& v) {
    static const std::regex kNumber(R"(^-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?)");
    std::smatch m;
    const std::string rest = s_.substr(i_, 64);
    if (!std::regex_search(rest, m, kNumber) || m.length(0) == 0) {
      return Fail("expected a value");
    }
    v.type = Json::Type::kNumber;
    v.number = std::strtod(m.str(0).c_str(), nullptr);
    i_ += static_cast<size_t>(m.length(0));
    return true;
  }
  bool String(std::string& out) {
    ++i_;  // opening quote
    while (i_ < s_.size()) {
      const char c = s_[i_++];
      if (c == '"') return true;
      if (static_cast<unsigned char>(c) < 0x20) return Fail("control character in string");
      if (c != '\\') {
        out += c;
        continue;
      }
      if (i_ >= s_.size()) break;
      const char e = s_[i_++];
      switch (e) {
        case '"': out += '"'; break;
        case '\\': out += '\\'; break;
        case '/': out += '/'; break;
        case 'b': out += '\b'; break;
        case 'f': out += '\f'; break;
        case 'n': out += '\n'; break;
        case 'r': out += '\r'; break;
        case 't': out += '\t'; break;
        case 'u': {
          if (i_ + 4 > s_.size()) return Fail("short \\u escape");
          const unsigned long code = std::strtoul(s_.substr(i_, 4).c_str(), nullptr, 16);
          i_ += 4;
          // Enough for the tests: ASCII as is, anything else as one placeholder byte.
          out += code < 0x80 ? static_cast<char>(code) : '?';
          break;
        }
        default:
          return Fail("bad escape");
      }
    }
    return Fail("unterminated string");
  }
  bool Array(Json& v, int depth) {
    v.type = Json::Type::kArray;
    ++i_;
    SkipSpace();
    if (i_ < s_.size() && s_[i_] == ']') {
      ++i_;
      return true;
    }
    for (;;) {
      Json item;
      if (!Value(item, depth + 1)) return false;
      v.array.push_back(std::move(item));
      SkipSpace();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == ']') {
        ++i_;
        return true;
      }
      return Fail("expected , or ]");
    }
  }
  bool Object(Json& v, int depth) {
    v.type = Json::Type::kObject;
    ++i_;
    SkipSpace();
    if (i_ < s_.size() && s_[i_] == '}') {
      ++i_;
      return true;
    }
    for (;;) {
      SkipSpace();
      if (i_ >= s_.size() || s_[i_] != '"') return Fail("expected a key");
      std::string key;
      if (!String(key)) return false;
      SkipSpace();
      if (i_ >= s_.size() || s_[i_] != ':') return Fail("expected :");
      ++i_;
      Json item;
      if (!Value(item, depth + 1)) return false;
      if (v.Find(key) != nullptr) return Fail("duplicate key " + key);
      v.object.emplace_back(std::move(key), std::move(item));
      SkipSpace();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == '}') {
        ++i_;
        return true;
      }
      return Fail("expected , or }");
    }
  }

  const std::string& s_;
  size_t i_ = 0;
  std::string error_;
};

// The --json summary: stdout's last line, which must be one JSON object.
std::optional<Json> ParseSummary(const ProcessResult& r) {
  const std::string line = LastLine(r.out);
  JsonParser parser(line);
  std::optional<Json> json = parser.ParseDocument();
  if (!json.has_value()) {
    ADD_FAILURE() << "stdout's last line is not JSON (" << parser.error() << "): " << line;
    return std::nullopt;
  }
  if (json->type != Json::Type::kObject) {
    ADD_FAILURE() << "stdout's last line is not a JSON object: " << line;
    return std::nullopt;
  }
  return json;
}

// The member `key` of `object` as a number; a test failure (and NaN) if missing or not a number.
double GetNumber(const Json& object, const std::string& key) {
  const Json* v = object.Find(key);
  if (v == nullptr) {
    ADD_FAILURE() << "missing key \"" << key << "\"";
    return std::nan("");
  }
  if (v->type != Json::Type::kNumber) {
    ADD_FAILURE() << "\"" << key << "\" is not a JSON number";
    return std::nan("");
  }
  return v->number;
}

std::string GetString(const Json& object, const std::string& key) {
  const Json* v = object.Find(key);
  if (v == nullptr || v->type != Json::Type::kString) {
    ADD_FAILURE() << "\"" << key << "\" is missing or not a JSON string";
    return "";
  }
  return v->string;
}

const std::vector<Json>& GetArray(const Json& object, const std::string& key) {
  static const std::vector<Json> kEmpty;
  const Json* v = object.Find(key);
  if (v == nullptr || v->type != Json::Type::kArray) {
    ADD_FAILURE() << "\"" << key << "\" is missing or not a JSON array";
    return kEmpty;
  }
  return v->array;
}

// ---------------------------------------------------------------------------------------------
// SQLite
// ---------------------------------------------------------------------------------------------

using Param = std::variant<int64_t, double, std::string>;

// A connection to an existing database file (never creates one).
class Db {
 public:
  explicit Db(const std::string& path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << "cannot open " << path << ": " << (db_ ? sqlite3_errmsg(db_) : "?");
      sqlite3_close(db_);
      db_ = nullptr;
    }
  }
  ~Db() { sqlite3_close(db_); }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  bool ok() const { return db_ != nullptr; }

  // Every row of `sql`, each value rendered exactly and with its storage class: integers in
  // decimal, reals as hexadecimal floats (bit-exact), text as is, NULL as NULL.
  std::vector<std::string> Rows(const std::string& sql, const std::vector<Param>& params = {}) {
    std::vector<std::string> rows;
    sqlite3_stmt* stmt = Prepare(sql, params);
    if (stmt == nullptr) return rows;
    int rc;
    while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
      std::string row;
      for (int c = 0; c < sqlite3_column_count(stmt); ++c) {
        if (c > 0) row += " | ";
        row += Render(stmt, c);
      }
      rows.push_back(std::move(row));
    }
    if (rc != SQLITE_DONE) ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db_);
    sqlite3_finalize(stmt);
    return rows;
  }

  // The numeric columns of every row of `sql`.
  std::vector<std::vector<double>> Numbers(const std::string& sql,
                                           const std::vector<Param>& params = {}) {
    std::vector<std::vector<double>> rows;
    sqlite3_stmt* stmt = Prepare(sql, params);
    if (stmt == nullptr) return rows;
    int rc;
    while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
      std::vector<double> row;
      for (int c = 0; c < sqlite3_column_count(stmt); ++c) {
        row.push_back(sqlite3_column_double(stmt, c));
      }
      rows.push_back(std::move(row));
    }
    if (rc != SQLITE_DONE) ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db_);
    sqlite3_finalize(stmt);
    return rows;
  }

  // The first column of the first row as a number (NaN, and a failure, if there is none).
  double Scalar(const std::string& sql, const std::vector<Param>& params = {}) {
    const std::vector<std::vector<double>> rows = Numbers(sql, params);
    if (rows.empty() || rows[0].empty()) {
      ADD_FAILURE() << sql << ": no row";
      return std::nan("");
    }
    return rows[0][0];
  }
  int64_t Count(const std::string& sql, const std::vector<Param>& params = {}) {
    return static_cast<int64_t>(Scalar(sql, params));
  }

  std::string Text(const std::string& sql, const std::vector<Param>& params = {}) {
    std::string out;
    sqlite3_stmt* stmt = Prepare(sql, params);
    if (stmt == nullptr) return out;
    if (sqlite3_step(stmt) == SQLITE_ROW && sqlite3_column_text(stmt, 0) != nullptr) {
      out = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
    } else {
      ADD_FAILURE() << sql << ": no text row";
    }
    sqlite3_finalize(stmt);
    return out;
  }

  // Row count of every table.
  std::map<std::string, int64_t> TableCounts() {
    std::map<std::string, int64_t> counts;
    for (const std::string& row :
         Rows("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
              "ORDER BY name")) {
      const std::string name = row.substr(2);  // "t:" prefix
      counts[name] = Count("SELECT count(*) FROM \"" + name + "\"");
    }
    return counts;
  }

  void Exec(const std::string& sql) {
    char* error = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
      ADD_FAILURE() << sql << ": " << (error ? error : "?");
    }
    sqlite3_free(error);
  }

 private:
  sqlite3_stmt* Prepare(const std::string& sql, const std::vector<Param>& params) {
    if (db_ == nullptr) return nullptr;
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db_);
      return nullptr;
    }
    for (size_t i = 0; i < params.size(); ++i) {
      const int index = static_cast<int>(i) + 1;
      if (const auto* n = std::get_if<int64_t>(&params[i])) {
        sqlite3_bind_int64(stmt, index, *n);
      } else if (const auto* d = std::get_if<double>(&params[i])) {
        sqlite3_bind_double(stmt, index, *d);
      } else {
        const std::string& s = std::get<std::string>(params[i]);
        sqlite3_bind_text(stmt, index, s.c_str(), static_cast<int>(s.size()), SQLITE_TRANSIENT);
      }
    }
    return stmt;
  }

  static std::string Render(sqlite3_stmt* stmt, int c) {
    switch (sqlite3_column_type(stmt, c)) {
      case SQLITE_NULL:
        return "NULL";
      case SQLITE_INTEGER:
        return "i:" + std::to_string(sqlite3_column_int64(stmt, c));
      case SQLITE_FLOAT: {
        char buf[64];
        std::snprintf(buf, sizeof buf, "r:%a", sqlite3_column_double(stmt, c));
        return buf;
      }
      case SQLITE_TEXT:
        return std::string("t:") + reinterpret_cast<const char*>(sqlite3_column_text(stmt, c));
      default: {
        const auto* bytes = static_cast<const unsigned char*>(sqlite3_column_blob(stmt, c));
        std::string out = "b:";
        char hex[3];
        for (int i = 0; i < sqlite3_column_bytes(stmt, c); ++i) {
          std::snprintf(hex, sizeof hex, "%02x", bytes[i]);
          out += hex;
        }
        return out;
      }
    }
  }

  sqlite3* db_ = nullptr;
};

// Folds the write-ahead log into the main file and closes, so that the database is one file.
void Checkpoint(const std::string& path) {
  Db db(path);
  ASSERT_TRUE(db.ok());
  db.Exec("PRAGMA wal_checkpoint(TRUNCATE)");
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// ---------------------------------------------------------------------------------------------
// Specs
// ---------------------------------------------------------------------------------------------

// Two s-bots, 300 s, one run: a small real experiment (a baseline database for the bad-spec tests).
constexpr const char* kTinySpec = R"({
  "name": "tiny", "seed": 11, "instances": 1,
  "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2], "densities": [0.02],
               "policies": ["VARIABLE_DELTA"], "durationS": 300}
})";

// Mixed policies and two group sizes: 4 cells x 2 instances = 8 runs of 600 s.
constexpr const char* kMixedSpec = R"({
  "name": "mixed", "seed": 20240613, "instances": 2,
  "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2, 3], "densities": [0.02],
               "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 600}
})";

// A spec around `foraging`'s members.
std::string Foraging(const std::string& members) {
  return R"({"name": "bad", "seed": 1, "instances": 1, "foraging": {)" + members + "}}";
}

// ---------------------------------------------------------------------------------------------
// 1. Bad specs and bad flags
// ---------------------------------------------------------------------------------------------

struct BadInput {
  std::string name;                  // test name suffix
  std::optional<std::string> spec;   // the spec file's text; nullopt: no file at all
  std::vector<std::string> flags;    // after `sim SPEC --db DB`
  std::vector<std::string> expected;  // substrings of stderr (field names, allowed ranges)
};

std::ostream& operator<<(std::ostream& os, const BadInput& b) { return os << b.name; }

const std::vector<BadInput>& BadInputs() {
  static const std::vector<BadInput> kCases = {
      {"UnknownField",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300, "preyColour": "red")"),
       {},
       {"foraging.preyColour", "unknown field"}},
      {"UnknownFieldCloseToAKnownOne",  // issue 13, item 5
       Foraging(R"("robot": "SBOT", "groupSize": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSize: unknown field; did you mean groupSizes?"}},
      {"EnumNameInTheWrongCase",  // names are case-sensitive, the right one is named
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["Alliance"], "durationS": 300)"),
       {},
       {"foraging.policies[0]", "did you mean ALLIANCE? (names are case-sensitive)"}},
      {"UnknownTopLevelField",
       R"({"name": "bad", "instances": 1, "seeds": 3, "foraging": {"robot": "SBOT",
          "groupSizes": [2], "densities": [0.02], "policies": ["ALWAYS_OUT"], "durationS": 300}})",
       {},
       {"seeds", "unknown field"}},
      {"UnknownNestedField",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "densityChanges": [{"atS": 100, "dens": 0.1}])"),
       {},
       {"foraging.densityChanges[0].dens", "unknown field"}},
      {"MalformedJson",
       R"({"name": "bad", "instances": 1, "foraging": {"robot": "SBOT", "groupSizes": [2])",
       {},
       {"spec JSON"}},
      {"EmptyFile", "", {}, {"spec JSON"}},
      {"WrongType",
       Foraging(R"("robot": "SBOT", "groupSizes": ["two"], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSizes[0]", "\"two\""}},
      {"NegativeDensity",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [-0.01],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.densities[0]", "-0.01", "[0, 1]"}},
      {"DensityAboveOne",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.01, 1.5],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.densities[1]", "1.5", "[0, 1]"}},
      {"EmptyGroupSizes",
       Foraging(R"("robot": "SBOT", "groupSizes": [], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSizes", "empty", "[1, 20]"}},
      {"EmptyDensities",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.densities", "empty", "[0, 1]"}},
      {"MissingPolicies",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02], "durationS": 300)"),
       {},
       {"foraging.policies", "empty", "VARIABLE_DELTA"}},
      {"EmptyPolicies",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02], "policies": [],
                   "durationS": 300)"),
       {},
       {"foraging.policies", "empty", "ALWAYS_OUT"}},
      {"GroupSizeZero",
       Foraging(R"("robot": "SBOT", "groupSizes": [2, 0], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSizes[1]", "[1, 20]"}},
      {"GroupSizeTooLarge",
       Foraging(R"("robot": "SBOT", "groupSizes": [21], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSizes[0]", "21", "[1, 20]"}},
      {"UnknownPolicy",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA", "SLEEP_FOREVER"], "durationS": 300)"),
       {},
       {"foraging.policies[1]", "SLEEP_FOREVER", "VARIABLE_DELTA", "ALWAYS_OUT"}},
      {"UnknownPolicyNumber",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02], "policies": [9],
                   "durationS": 300)"),
       {},
       {"foraging.policies[0]", "9"}},
      {"UnknownRobot",
       Foraging(R"("robot": "TURTLEBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.robot", "TURTLEBOT", "SBOT", "MINDSBOT"}},
      {"MissingRobot",
       Foraging(R"("groupSizes": [2], "densities": [0.02], "policies": ["VARIABLE_DELTA"],
                   "durationS": 300)"),
       {},
       {"foraging.robot", "missing", "SBOT"}},
      {"DensityChangeAfterDuration",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "densityChanges": [{"atS": 400, "density": 0.04}])"),
       {},
       {"foraging.densityChanges[0].atS", "400", "(0, 300)"}},
      {"DensityChangesOutOfOrder",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "densityChanges": [{"atS": 200, "density": 0.04},
                                      {"atS": 100, "density": 0.01}])"),
       {},
       {"foraging.densityChanges[1].atS"}},
      {"DensityChangeBadDensity",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "densityChanges": [{"atS": 100, "density": 1.2}])"),
       {},
       {"foraging.densityChanges[0].density", "[0, 1]"}},
      {"ZeroDuration",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 0)"),
       {},
       {"foraging.durationS", "(0, 1000000]"}},
      {"ZeroInstances",
       R"({"name": "bad", "instances": 0, "foraging": {"robot": "SBOT", "groupSizes": [2],
          "densities": [0.02], "policies": ["ALWAYS_OUT"], "durationS": 300}})",
       {},
       {"instances", "[1, 100000]"}},
      {"OverridePMinAbovePMax",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "policyOverrides": {"variableDelta": {"pMin": 0.04, "pMax": 0.01}})"),
       {},
       {"foraging.policyOverrides.variableDelta", "pMin", "pMax"}},
      {"OverrideOutOfRange",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "policyOverrides": {"variableDelta": {"pMin": 1.5}})"),
       {},
       {"foraging.policyOverrides.variableDelta.pMin", "1.5", "[0, 1]"}},
      {"RobotOverrideOutOfRange",
       Foraging(R"("robot": "SBOT", "groupSizes": [2], "densities": [0.02],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300,
                   "robotOverrides": {"searchTimeoutS": -5})"),
       {},
       {"foraging.robotOverrides.searchTimeoutS", "(0, 100000]"}},
      {"SeveralErrorsAllNamed",
       Foraging(R"("robot": "SBOT", "groupSizes": [0], "densities": [2],
                   "policies": ["VARIABLE_DELTA"], "durationS": 300)"),
       {},
       {"foraging.groupSizes[0]", "foraging.densities[0]"}},
      {"MissingSpecFile", std::nullopt, {}, {"spec.json"}},
      {"ThreadsZero", kTinySpec, {"--threads", "0"}, {"--threads"}},
      {"ThreadsNotANumber", kTinySpec, {"--threads", "two"}, {"--threads"}},
      {"InstancesZero", kTinySpec, {"--instances", "0"}, {"--instances"}},
      {"InstancesNegative", kTinySpec, {"--instances", "-3"}, {"--instances"}},
      {"UnknownFlag", kTinySpec, {"--fast"}, {"--fast"}},
  };
  return kCases;
}

// Proto spellings that must never reach the user: messages use the JSON names.
const char* const kProtoSpellings[] = {"group_sizes", "density_changes", "policy_overrides",
                                       "variable_delta", "duration_s", "robot_overrides",
                                       "search_timeout_s", "at_s"};

class BadInputTest : public ::testing::TestWithParam<BadInput> {
 protected:
  // Writes the case's spec into `dir` and runs `dolsim sim` on it into `db`.
  static ProcessResult RunCase(const TempDir& dir, const std::string& db) {
    const BadInput& c = GetParam();
    const std::string spec = dir.File("spec.json");
    if (c.spec.has_value()) WriteFile(spec, *c.spec);
    std::vector<std::string> args = {"sim", spec, "--db", db};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    return RunCli(args);
  }

  static void ExpectRefusal(const ProcessResult& r) {
    const BadInput& c = GetParam();
    EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
    for (const std::string& s : c.expected) {
      EXPECT_NE(r.err.find(s), std::string::npos)
          << "stderr does not mention \"" << s << "\"\n" << r.Describe();
    }
    for (const char* proto : kProtoSpellings) {
      EXPECT_EQ(r.err.find(proto), std::string::npos)
          << "stderr uses the proto spelling \"" << proto << "\"\n" << r.Describe();
    }
    EXPECT_EQ(r.out.find("\"groups\""), std::string::npos) << "a summary was printed";
  }
};

TEST_P(BadInputTest, RefusedAndTheDatabaseIsNotCreated) {
  TempDir dir;
  const std::string db = dir.File("new.db");
  const ProcessResult r = RunCase(dir, db);
  ExpectRefusal(r);
  // Nothing but the spec file: no database, no -wal, no -shm, no -journal.
  const std::map<std::string, std::string> files = DirContents(dir.path());
  const size_t expected = GetParam().spec.has_value() ? 1 : 0;
  EXPECT_EQ(files.size(), expected) << "files after the refusal: " << ListNames(files);
  EXPECT_FALSE(fs::exists(db));
}

TEST_P(BadInputTest, RefusedAndAnExistingDatabaseIsUntouched) {
  TempDir dir;
  const std::string db = dir.File("existing.db");
  {
    const std::string good = dir.File("good.json");
    WriteFile(good, kTinySpec);
    const ProcessResult r = RunCli({"sim", good, "--db", db, "--threads", "1"});
    ASSERT_EQ(r.exit_code, 0) << r.Describe();
    fs::remove(good);
  }
  Checkpoint(db);
  std::map<std::string, int64_t> counts_before;
  {
    Db conn(db);
    counts_before = conn.TableCounts();
  }
  // A real baseline: the good run stored its experiment, runs and traces.
  ASSERT_EQ(counts_before["experiments"], 1);
  ASSERT_EQ(counts_before["runs"], 1);
  ASSERT_GT(counts_before["pl_changes"], 0);
  ASSERT_GT(counts_before["state_transitions"], 0);
  const std::map<std::string, std::string> before = DirContents(dir.path());
  // The checkpointed database and the lock file the good run left (storage/file_lock.h: it
  // names the last holder's pid, and a refused run must not take the lock or rewrite it).
  const std::string db_name = fs::path(db).filename().string();
  ASSERT_EQ(before.size(), 2u) << ListNames(before);
  ASSERT_EQ(before.count(db_name), 1u) << ListNames(before);
  ASSERT_EQ(before.count(db_name + "-lock"), 1u) << ListNames(before);

  const ProcessResult r = RunCase(dir, db);
  ExpectRefusal(r);

  std::map<std::string, std::string> after = DirContents(dir.path());
  after.erase("spec.json");
  EXPECT_EQ(ListNames(after), ListNames(before));
  EXPECT_TRUE(after == before) << "the database bytes changed";
  Db conn(db);
  EXPECT_EQ(conn.TableCounts(), counts_before);
}

INSTANTIATE_TEST_SUITE_P(Cli, BadInputTest, ::testing::ValuesIn(BadInputs()),
                         [](const ::testing::TestParamInfo<BadInput>& param) {
                           return param.param.name;
                         });

// One case rule for names (docs/model.md, "Names"): compare's flags are case-sensitive like specs,
// and a name in another case is refused (exit 2, before any call) with the right spelling.
TEST(CliUsageTest, CompareNamesAreCaseSensitive) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--test", "SIGN", "--group", "alliance", "--group", "VARIABLE_DELTA"},
       "--group 'alliance': 'alliance' is not a policy; allowed "},
      {{"--test", "SIGN", "--group", "alliance", "--group", "VARIABLE_DELTA"},
       "; did you mean ALLIANCE? (names are case-sensitive)"},
      {{"--test", "Wilcoxon", "--group", "ALLIANCE", "--group", "VARIABLE_DELTA"},
       "did you mean wilcoxon? (names are case-sensitive)"},
      {{"--test", "sign", "--metric", "Efficiency", "--group", "ALLIANCE", "--group", "LI"},
       "did you mean efficiency? (names are case-sensitive)"},
      {{"--test", "sign", "--group", "ALLIANCE,g=4", "--group", "LI"},
       "unknown key 'g'; allowed policy, G (group size), D (density), experiment, or a factor's "
       "path (e.g. policyOverrides.variableDelta.delta); did you mean G?"},
  };
  for (const auto& [flags, message] : cases) {
    std::vector<std::string> args = {"compare", "1", "--server", "127.0.0.1:1"};
    args.insert(args.end(), flags.begin(), flags.end());
    const ProcessResult r = RunCli(args);
    EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
    EXPECT_NE(r.err.find(message), std::string::npos) << r.Describe();
  }
  // The exact names, and the enum names of the proto, reach the server (here: unreachable, 4).
  for (const std::vector<std::string>& flags :
       {std::vector<std::string>{"--test", "WILCOXON_SIGNED_RANK", "--group", "ALLIANCE,G=4",
                                 "--group", "LI,D=0.01", "--metric", "EFFICIENCY"},
        std::vector<std::string>{"--test", "rank-sum", "--group", "policy=ALLIANCE", "--group",
                                 "LI", "--alternative", "GREATER"}}) {
    std::vector<std::string> args = {"compare", "1", "--server", "127.0.0.1:1"};
    args.insert(args.end(), flags.begin(), flags.end());
    const ProcessResult r = RunCli(args, 60);
    EXPECT_EQ(r.exit_code, 4) << r.Describe();
  }
}

TEST(CliUsageTest, NoOrUnknownSubcommandIsBadInput) {
  TempDir dir;
  const ProcessResult none = RunCli({});
  EXPECT_EQ(none.exit_code, kExitBadInput) << none.Describe();
  const ProcessResult unknown = RunCli({"simulate", dir.File("spec.json")});
  EXPECT_EQ(unknown.exit_code, kExitBadInput) << unknown.Describe();
  const ProcessResult help = RunCli({"sim", "--help"});
  EXPECT_EQ(help.exit_code, 0) << help.Describe();
  EXPECT_NE(help.out.find("--instances"), std::string::npos) << help.Describe();
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

// ---------------------------------------------------------------------------------------------
// 2. Thread-count independence
// ---------------------------------------------------------------------------------------------

// Ordered dumps of everything a run produces, without the wall-clock columns.
const std::pair<const char*, const char*> kDumps[] = {
    {"experiments",
     "SELECT id, name, kind, spec_json, seed, request_id, state FROM experiments ORDER BY id"},
    {"runs",
     "SELECT r.id, r.experiment_id, r.run_index, r.state, f.policy, f.robot_kind, f.fidelity, "
     "f.group_size, f.density, s.robots, s.help_density, r.instance, f.speed_factors, "
     "r.run_seed, r.instance_seed, r.error FROM runs r "
     "LEFT JOIN foraging_factors f ON f.run_id = r.id "
     "LEFT JOIN sanet_factors s ON s.run_id = r.id ORDER BY r.id"},
    {"run_results", "SELECT * FROM run_results ORDER BY run_id"},
    {"robot_results", "SELECT * FROM robot_results ORDER BY run_id, robot"},
    {"pl_changes", "SELECT * FROM pl_changes ORDER BY run_id, robot, t_s, seq"},
    {"state_transitions", "SELECT * FROM state_transitions ORDER BY run_id, robot, seq"},
};

void ExpectSameRows(const std::string& table, const std::vector<std::string>& a,
                    const std::vector<std::string>& b) {
  EXPECT_FALSE(a.empty()) << table << " is empty";
  EXPECT_EQ(a.size(), b.size()) << table << ": row counts differ";
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    if (a[i] != b[i]) {
      ADD_FAILURE() << table << ": first difference at row " << i << "\n  --threads 1: " << a[i]
                    << "\n  --threads 2: " << b[i];
      return;
    }
  }
}

// The summary line with the value of "wall_seconds" blanked (the only wall-clock member).
std::string WithoutWallSeconds(const std::string& line) {
  static const std::regex kWall(R"("wall_seconds":\s*[-+0-9.eE]+)");
  return std::regex_replace(line, kWall, "\"wall_seconds\":_");
}

TEST(CliThreadsTest, OneAndTwoThreadsStoreAndPrintTheSame) {
  TempDir dir;
  const std::string spec = dir.File("mixed.json");
  WriteFile(spec, kMixedSpec);
  const std::string db1 = dir.File("one.db");
  const std::string db2 = dir.File("two.db");
  const ProcessResult r1 = RunCli({"sim", spec, "--db", db1, "--threads", "1", "--json"});
  ASSERT_EQ(r1.exit_code, 0) << r1.Describe();
  const ProcessResult r2 = RunCli({"sim", spec, "--db", db2, "--threads", "2", "--json"});
  ASSERT_EQ(r2.exit_code, 0) << r2.Describe();

  Db a(db1), b(db2);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a.Count("SELECT count(*) FROM run_results"), 8);
  for (const auto& [table, sql] : kDumps) ExpectSameRows(table, a.Rows(sql), b.Rows(sql));

  const std::string line1 = LastLine(r1.out), line2 = LastLine(r2.out);
  ASSERT_TRUE(ParseSummary(r1).has_value());
  ASSERT_TRUE(ParseSummary(r2).has_value());
  ASSERT_NE(WithoutWallSeconds(line1), line1) << "no \"wall_seconds\" in " << line1;
  EXPECT_EQ(WithoutWallSeconds(line1), WithoutWallSeconds(line2));
}

// ---------------------------------------------------------------------------------------------
// 3. The --json summary
// ---------------------------------------------------------------------------------------------

constexpr const char* kGroupKeys[] = {
    "policy",           "robot",
    "group_size",       "density",
    "runs",             "median_efficiency",
    "median_performance", "median_relative_performance",
    "forager_fraction", "undecided_fraction",
    "loafer_fraction",  "classified_by",
    "most_active_fraction"};

// Checks one "groups" row's members and their ranges.
void CheckGroupShape(const Json& g) {
  ASSERT_EQ(g.type, Json::Type::kObject);
  for (const char* key : kGroupKeys) EXPECT_NE(g.Find(key), nullptr) << "missing " << key;
  const double forager = GetNumber(g, "forager_fraction");
  const double undecided = GetNumber(g, "undecided_fraction");
  const double loafer = GetNumber(g, "loafer_fraction");
  for (double f : {forager, undecided, loafer}) {
    EXPECT_GE(f, 0);
    EXPECT_LE(f, 1);
  }
  EXPECT_NEAR(forager + undecided + loafer, 1.0, 1e-9);
  const bool time_based =
      GetString(g, "policy") == "ALLIANCE" || GetString(g, "policy") == "LI";
  EXPECT_EQ(GetString(g, "classified_by"), time_based ? "T_L" : "P_L");
  EXPECT_GE(GetNumber(g, "most_active_fraction"), 0);
  EXPECT_LE(GetNumber(g, "most_active_fraction"), 1);
  EXPECT_GE(GetNumber(g, "median_efficiency"), 0);
  EXPECT_GE(GetNumber(g, "median_performance"), 0);
  const double rel = GetNumber(g, "median_relative_performance");
  EXPECT_GE(rel, 0);
  EXPECT_LE(rel, 1);
}

// The group row's numbers against the stored runs of its cell.
void CheckGroupAgainstDb(Db& db, const Json& g) {
  const std::vector<Param> cell = {GetString(g, "policy"), GetString(g, "robot"),
                                   static_cast<int64_t>(GetNumber(g, "group_size")),
                                   GetNumber(g, "density")};
  const std::vector<std::vector<double>> rows = db.Numbers(
      "SELECT rr.efficiency, rr.prey_retrieved, rr.prey_appeared FROM runs r "
      "JOIN foraging_factors f ON f.run_id = r.id JOIN run_results rr ON rr.run_id = r.id "
      "WHERE f.policy = ?1 AND f.robot_kind = ?2 AND f.group_size = ?3 AND f.density = ?4 "
      "AND r.state = 'SUCCEEDED'",
      cell);
  std::vector<double> efficiency, performance, relative;
  for (const std::vector<double>& row : rows) {
    efficiency.push_back(row[0]);
    performance.push_back(row[1]);
    if (row[2] > 0) relative.push_back(row[1] / row[2]);
  }
  EXPECT_EQ(GetNumber(g, "runs"), static_cast<double>(rows.size()));
  EXPECT_DOUBLE_EQ(GetNumber(g, "median_efficiency"), Median(efficiency));
  EXPECT_DOUBLE_EQ(GetNumber(g, "median_performance"), Median(performance));
  EXPECT_DOUBLE_EQ(GetNumber(g, "median_relative_performance"), Median(relative));
  const std::string robots_of_cell =
      "SELECT count(*) FROM robot_results x JOIN foraging_factors f ON f.run_id = x.run_id "
      "WHERE f.policy = ?1 AND f.robot_kind = ?2 AND f.group_size = ?3 AND f.density = ?4";
  const double robots = static_cast<double>(db.Count(robots_of_cell, cell));
  ASSERT_GT(robots, 0);
  EXPECT_DOUBLE_EQ(GetNumber(g, "forager_fraction"),
                   db.Count(robots_of_cell + " AND x.final_class = 'FORAGER'", cell) / robots);
  EXPECT_DOUBLE_EQ(GetNumber(g, "loafer_fraction"),
                   db.Count(robots_of_cell + " AND x.final_class = 'LOAFER'", cell) / robots);
}

TEST(CliJsonTest, SummaryHasOneRowPerCellMatchingTheDatabase) {
  TempDir dir;
  const std::string spec = dir.File("spec.json");
  // 2 policies x 2 group sizes x 2 densities = 8 cells, 2 instances each.
  WriteFile(spec, R"({
    "name": "json", "seed": 5, "instances": 2,
    "foraging": {"robot": "SBOT", "groupSizes": [1, 2], "densities": [0.01, 0.03],
                 "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 300}
  })");
  const std::string db_path = dir.File("json.db");
  const ProcessResult r = RunCli({"sim", spec, "--db", db_path, "--threads", "2", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  const std::optional<Json> summary = ParseSummary(r);
  ASSERT_TRUE(summary.has_value());

  EXPECT_EQ(GetNumber(*summary, "runs"), 16);
  EXPECT_GT(GetNumber(*summary, "wall_seconds"), 0);
  EXPECT_DOUBLE_EQ(GetNumber(*summary, "simulated_seconds"), 16 * 300.0);
  const std::vector<Json>& groups = GetArray(*summary, "groups");
  ASSERT_EQ(groups.size(), 8u);
  EXPECT_EQ(GetNumber(*summary, "runs"), static_cast<double>(groups.size()) * 2);

  Db db(db_path);
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(db.Count("SELECT count(*) FROM runs WHERE state = 'SUCCEEDED'"), 16);
  std::set<std::tuple<std::string, int, double>> cells;
  double runs = 0;
  for (const Json& g : groups) {
    SCOPED_TRACE(GetString(g, "policy") + " G=" + std::to_string(GetNumber(g, "group_size")) +
                 " D=" + std::to_string(GetNumber(g, "density")));
    CheckGroupShape(g);
    const std::string policy = GetString(g, "policy");
    EXPECT_TRUE(policy == "VARIABLE_DELTA" || policy == "ALWAYS_OUT") << policy;
    EXPECT_EQ(GetString(g, "robot"), "SBOT");
    const double size = GetNumber(g, "group_size");
    EXPECT_TRUE(size == 1 || size == 2) << size;
    const double density = GetNumber(g, "density");
    EXPECT_TRUE(density == 0.01 || density == 0.03) << density;
    EXPECT_EQ(GetNumber(g, "runs"), 2);
    runs += GetNumber(g, "runs");
    cells.emplace(policy, static_cast<int>(size), density);
    if (policy == "ALWAYS_OUT") {  // P_l is 1 throughout: every robot ends a forager
      EXPECT_EQ(GetNumber(g, "forager_fraction"), 1.0);
    }
    // Homogeneous groups have no per-speed-factor rows.
    const Json* by_speed = g.Find("by_speed_factor");
    if (by_speed != nullptr) {
      EXPECT_EQ(by_speed->type, Json::Type::kArray);
      EXPECT_TRUE(by_speed->array.empty());
    }
    CheckGroupAgainstDb(db, g);
  }
  EXPECT_EQ(cells.size(), 8u) << "a cell appears twice";
  EXPECT_EQ(runs, GetNumber(*summary, "runs"));
}

TEST(CliJsonTest, HeterogeneousGroupsReportForagersBySpeedFactor) {
  TempDir dir;
  const std::string spec = dir.File("hetero.json");
  // Every pair from a pool of 3 speed factors: 3 groups, one instance each.
  WriteFile(spec, R"({
    "name": "hetero", "seed": 410, "instances": 1,
    "foraging": {"robot": "SBOT", "groupSizes": [2], "speedFactorPool": [0.5, 1.0, 1.5],
                 "densities": [0.02], "policies": ["VARIABLE_DELTA"], "durationS": 600,
                 "classThresholds": {"foragerPl": 0.025}}
  })");
  const std::string db_path = dir.File("hetero.db");
  const ProcessResult r = RunCli({"sim", spec, "--db", db_path, "--threads", "2", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  const std::optional<Json> summary = ParseSummary(r);
  ASSERT_TRUE(summary.has_value());
  EXPECT_EQ(GetNumber(*summary, "runs"), 3);
  const std::vector<Json>& groups = GetArray(*summary, "groups");
  ASSERT_EQ(groups.size(), 1u);
  const Json& g = groups[0];
  CheckGroupShape(g);
  EXPECT_EQ(GetNumber(g, "group_size"), 2);
  EXPECT_EQ(GetNumber(g, "runs"), 3);

  Db db(db_path);
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(db.Rows("SELECT f.speed_factors FROM runs r JOIN foraging_factors f ON f.run_id = r.id "
                    "ORDER BY r.run_index"),
            (std::vector<std::string>{"t:[0.5,1]", "t:[0.5,1.5]", "t:[1,1.5]"}));
  CheckGroupAgainstDb(db, g);

  const std::vector<Json>& rows = GetArray(g, "by_speed_factor");
  ASSERT_EQ(rows.size(), 3u);
  const double expected_factors[] = {0.5, 1.0, 1.5};
  double foragers = 0, robots = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const double factor = GetNumber(rows[i], "speed_factor");
    EXPECT_EQ(factor, expected_factors[i]);
    const double fraction = GetNumber(rows[i], "forager_fraction");
    EXPECT_GE(fraction, 0);
    EXPECT_LE(fraction, 1);
    // Each factor is in 2 of the 3 pairs; the class uses the spec's foragerPl of 0.025.
    const double n = static_cast<double>(
        db.Count("SELECT count(*) FROM robot_results WHERE speed_factor = ?1", {factor}));
    EXPECT_EQ(n, 2);
    EXPECT_DOUBLE_EQ(fraction, db.Count("SELECT count(*) FROM robot_results "
                                        "WHERE speed_factor = ?1 AND final_pl > 0.025",
                                        {factor}) / n);
    foragers += fraction * n;
    robots += n;
  }
  EXPECT_NEAR(foragers / robots, GetNumber(g, "forager_fraction"), 1e-12);
}

// ---------------------------------------------------------------------------------------------
// 4. --instances and what the database holds
// ---------------------------------------------------------------------------------------------

TEST(CliStorageTest, InstancesOverrideAndStoredSpecRunsResultsTraces) {
  TempDir dir;
  const std::string spec = dir.File("spec.json");
  // 2 group sizes x 2 densities x 1 policy = 4 cells; the spec asks for 5 instances.
  WriteFile(spec, R"({
    "name": "stored", "seed": 99, "instances": 5,
    "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [1, 3],
                 "densities": [0.01, 0.03], "policies": ["VARIABLE_DELTA"], "durationS": 300}
  })");
  const std::string db_path = dir.File("stored.db");
  const ProcessResult r =
      RunCli({"sim", spec, "--db", db_path, "--threads", "2", "--instances", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  EXPECT_NE(r.out.find("8 runs"), std::string::npos) << r.Describe();

  Db db(db_path);
  ASSERT_TRUE(db.ok());
  // The spec, with the instance count actually run.
  EXPECT_EQ(db.Rows("SELECT name, kind, seed, state FROM experiments"),
            (std::vector<std::string>{"t:stored | t:foraging | i:99 | t:SUCCEEDED"}));
  const std::string spec_json = db.Text("SELECT spec_json FROM experiments");
  EXPECT_NE(spec_json.find("\"instances\":2"), std::string::npos) << spec_json;
  EXPECT_NE(spec_json.find("\"densities\":[0.01,0.03]"), std::string::npos) << spec_json;

  // Runs: cells x 2, each cell with instances 0 and 1, instance k's schedule shared by all cells.
  EXPECT_EQ(db.Count("SELECT count(*) FROM runs"), 8);
  EXPECT_EQ(db.Count("SELECT count(*) FROM runs WHERE state = 'SUCCEEDED'"), 8);
  EXPECT_EQ(db.Count("SELECT count(DISTINCT run_index) FROM runs"), 8);
  EXPECT_EQ(db.Rows("SELECT f.group_size, f.density, count(*), count(DISTINCT r.instance), "
                    "min(r.instance), max(r.instance) FROM runs r "
                    "JOIN foraging_factors f ON f.run_id = r.id GROUP BY f.group_size, f.density "
                    "ORDER BY f.group_size, f.density"),
            (std::vector<std::string>{"i:1 | r:0x1.47ae147ae147bp-7 | i:2 | i:2 | i:0 | i:1",
                                      "i:1 | r:0x1.eb851eb851eb8p-6 | i:2 | i:2 | i:0 | i:1",
                                      "i:3 | r:0x1.47ae147ae147bp-7 | i:2 | i:2 | i:0 | i:1",
                                      "i:3 | r:0x1.eb851eb851eb8p-6 | i:2 | i:2 | i:0 | i:1"}));
  EXPECT_EQ(db.Count("SELECT count(*) FROM (SELECT instance FROM runs GROUP BY instance "
                     "HAVING count(DISTINCT instance_seed) = 1)"),
            2);
  EXPECT_EQ(db.Count("SELECT count(DISTINCT instance_seed) FROM runs"), 2);

  // Results: one row per run, one per robot, consistent with each other.
  EXPECT_EQ(db.Count("SELECT count(*) FROM run_results"), 8);
  EXPECT_EQ(db.Count("SELECT count(*) FROM run_results WHERE simulated_s = 300"), 8);
  EXPECT_EQ(db.Count("SELECT count(*) FROM robot_results"), 2 * 2 * (1 + 3));
  EXPECT_EQ(db.Count("SELECT count(*) FROM run_results x WHERE x.prey_retrieved > x.prey_appeared "
                     "OR x.prey_retrieved <> (SELECT sum(retrieved) FROM robot_results y "
                     "WHERE y.run_id = x.run_id)"),
            0);
  EXPECT_GT(db.Count("SELECT sum(prey_appeared) FROM run_results"), 0);

  // Traces: every robot of every run has its initial P_l (VD's P_init, 0.033) at t = 0 ...
  EXPECT_EQ(db.Count("SELECT count(*) FROM (SELECT DISTINCT run_id, robot FROM pl_changes "
                     "WHERE t_s = 0 AND pl = 0.033)"),
            16);
  EXPECT_EQ(db.Count("SELECT count(*) FROM robot_results x WHERE NOT EXISTS (SELECT 1 FROM "
                     "pl_changes p WHERE p.run_id = x.run_id AND p.robot = x.robot AND p.t_s = 0)"),
            0);
  // ... whose last P_l change is its final P_l ...
  EXPECT_EQ(db.Count("SELECT count(*) FROM robot_results x WHERE x.final_pl IS NOT (SELECT p.pl "
                     "FROM pl_changes p WHERE p.run_id = x.run_id AND p.robot = x.robot "
                     "ORDER BY p.t_s DESC, p.seq DESC LIMIT 1)"),
            0);
  // ... and whose state transitions start from Rest and count its successes and failures.
  EXPECT_EQ(db.Count("SELECT count(DISTINCT run_id) FROM state_transitions"), 8);
  EXPECT_EQ(db.Count("SELECT count(*) FROM state_transitions s WHERE s.seq = (SELECT min(seq) "
                     "FROM state_transitions z WHERE z.run_id = s.run_id AND z.robot = s.robot) "
                     "AND s.from_state <> 0"),
            0);
  EXPECT_EQ(db.Count("SELECT count(*) FROM robot_results x WHERE x.retrieved <> (SELECT count(*) "
                     "FROM state_transitions s WHERE s.run_id = x.run_id AND s.robot = x.robot "
                     "AND s.from_state = 3 AND s.to_state = 0)"),
            0);
  EXPECT_EQ(db.Count("SELECT count(*) FROM robot_results x WHERE x.failures <> (SELECT count(*) "
                     "FROM state_transitions s WHERE s.run_id = x.run_id AND s.robot = x.robot "
                     "AND s.from_state = 1 AND s.to_state = 4)"),
            0);
  EXPECT_EQ(db.Count("SELECT count(*) FROM state_transitions WHERE t_s < 0 OR t_s > 300"), 0);
}

TEST(CliStorageTest, InstancesOverrideAlsoShrinksTheSummary) {
  TempDir dir;
  const std::string spec = dir.File("spec.json");
  WriteFile(spec, kTinySpec);  // 1 instance in the spec
  const std::string db_path = dir.File("db.sqlite");
  const ProcessResult r =
      RunCli({"sim", spec, "--db", db_path, "--instances", "3", "--threads", "2", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  const std::optional<Json> summary = ParseSummary(r);
  ASSERT_TRUE(summary.has_value());
  EXPECT_EQ(GetNumber(*summary, "runs"), 3);
  const std::vector<Json>& groups = GetArray(*summary, "groups");
  ASSERT_EQ(groups.size(), 1u);
  EXPECT_EQ(GetNumber(groups[0], "runs"), 3);
  Db db(db_path);
  EXPECT_EQ(db.Count("SELECT count(*) FROM runs"), 3);
  EXPECT_EQ(db.Count("SELECT max(instance) FROM runs"), 2);
}

// ---------------------------------------------------------------------------------------------
// 5. dolsim calibrate
// ---------------------------------------------------------------------------------------------

TEST(CliCalibrateTest, PrintsTheMedianFindTime) {
  const ProcessResult r = RunCli({"calibrate", "--robot", "SBOT", "--trials", "20"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  static const std::regex kMedian(R"(median find time ([0-9]+(\.[0-9]+)?) s\b)");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m, kMedian)) << r.Describe();
  EXPECT_NE(r.out.find("20 trials"), std::string::npos) << r.Describe();
  const double median = std::stod(m[1].str());
  EXPECT_GT(median, 0);
  EXPECT_LT(median, 3600);  // a lone s-bot finds a prey in about a minute, not an hour
  EXPECT_NE(r.out.find("71.2"), std::string::npos) << "the target T_L is shown\n" << r.Describe();
}

TEST(CliCalibrateTest, JsonHasTheMedian) {
  const ProcessResult r =
      RunCli({"calibrate", "--robot", "SBOT", "--trials", "20", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.Describe();
  const std::optional<Json> json = ParseSummary(r);
  ASSERT_TRUE(json.has_value());
  EXPECT_EQ(GetString(*json, "robot"), "SBOT");
  EXPECT_EQ(GetNumber(*json, "trials"), 20);
  EXPECT_GT(GetNumber(*json, "median_find_s"), 0);
  EXPECT_EQ(GetNumber(*json, "target_s"), 71.2);
}

// --solver-iterations reaches the world: the count is echoed, and a lone s-bot's find times at 1
// iteration differ from the default's (contacts with the arena wall need the iterations).
TEST(CliCalibrateTest, SolverIterationsReachTheWorld) {
  const ProcessResult at10 = RunCli({"calibrate", "--robot", "SBOT", "--trials", "20", "--json"});
  const ProcessResult at1 = RunCli(
      {"calibrate", "--robot", "SBOT", "--trials", "20", "--json", "--solver-iterations", "1"});
  ASSERT_EQ(at10.exit_code, 0) << at10.Describe();
  ASSERT_EQ(at1.exit_code, 0) << at1.Describe();
  const std::optional<Json> j10 = ParseSummary(at10), j1 = ParseSummary(at1);
  ASSERT_TRUE(j10.has_value());
  ASSERT_TRUE(j1.has_value());
  EXPECT_EQ(GetNumber(*j10, "solver_iterations"), 10);  // the engine's default
  EXPECT_EQ(GetNumber(*j1, "solver_iterations"), 1);
  EXPECT_NE(GetNumber(*j10, "median_find_s"), GetNumber(*j1, "median_find_s"))
      << "the iteration count did not reach the world\n" << at10.Describe() << at1.Describe();

  // The range is the spec's (timing.solverIterations: [1, 1000]).
  const ProcessResult zero =
      RunCli({"calibrate", "--trials", "20", "--solver-iterations", "0"});
  EXPECT_EQ(zero.exit_code, kExitBadInput) << zero.Describe();
  EXPECT_NE(zero.err.find("--solver-iterations"), std::string::npos) << zero.Describe();
  EXPECT_NE(zero.err.find("1000"), std::string::npos) << zero.Describe();
  const ProcessResult over =
      RunCli({"calibrate", "--trials", "20", "--solver-iterations", "1001"});
  EXPECT_EQ(over.exit_code, kExitBadInput) << over.Describe();
  EXPECT_EQ(over.out.find("median"), std::string::npos) << over.Describe();
}

TEST(CliCalibrateTest, BadFlagsAreBadInput) {
  const ProcessResult robot = RunCli({"calibrate", "--robot", "FOO", "--trials", "20"});
  EXPECT_EQ(robot.exit_code, kExitBadInput) << robot.Describe();
  EXPECT_NE(robot.err.find("--robot"), std::string::npos) << robot.Describe();
  EXPECT_NE(robot.err.find("FOO"), std::string::npos) << robot.Describe();
  EXPECT_EQ(robot.out.find("median"), std::string::npos) << robot.Describe();

  const ProcessResult trials = RunCli({"calibrate", "--robot", "SBOT", "--trials", "0"});
  EXPECT_EQ(trials.exit_code, kExitBadInput) << trials.Describe();
  EXPECT_NE(trials.err.find("--trials"), std::string::npos) << trials.Describe();

  const ProcessResult physics = RunCli({"calibrate", "--physics", "HOVER", "--trials", "20"});
  EXPECT_EQ(physics.exit_code, kExitBadInput) << physics.Describe();
}

// ---------------------------------------------------------------------------------------------
// SANET (issue 4): `dolsim sim` of a SANET spec, `dolsim trace --kind`
// ---------------------------------------------------------------------------------------------

constexpr const char* kSanetSpec = R"({"name": "cli-sanet", "seed": 3, "instances": 2,
  "sanet": {"robots": [4], "helpDensities": [25e-6, 50e-6], "durationS": 240,
            "measurement": {"upperBoundStarts": 2, "upperBoundIterations": 100}}})";

TEST(CliSanetTest, SimPrintsSanetRowsAndIsIndependentOfThreads) {
  TempDir dir;
  const std::string spec = dir.File("sanet.json");
  WriteFile(spec, kSanetSpec);
  const ProcessResult r1 = RunCli({"sim", spec, "--db", dir.File("one.db"), "--threads", "1",
                                   "--json"});
  ASSERT_EQ(r1.exit_code, 0) << r1.Describe();
  const ProcessResult r2 = RunCli({"sim", spec, "--db", dir.File("two.db"), "--threads", "2",
                                   "--json"});
  ASSERT_EQ(r2.exit_code, 0) << r2.Describe();
  EXPECT_EQ(WithoutWallSeconds(LastLine(r1.out)), WithoutWallSeconds(LastLine(r2.out)));
  const std::optional<Json> summary = ParseSummary(r1);
  ASSERT_TRUE(summary.has_value()) << r1.out;
  EXPECT_EQ(GetNumber(*summary, "runs"), 4);
  const std::vector<Json>& rows = GetArray(*summary, "sanet_groups");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_TRUE(GetArray(*summary, "groups").empty());
  for (const Json& g : rows) {
    EXPECT_EQ(GetNumber(g, "robots"), 4);
    EXPECT_EQ(GetNumber(g, "runs"), 2);
    EXPECT_GE(GetNumber(g, "upper_bound_estimate"), GetNumber(g, "lower_bound"));
    const double delivery = GetNumber(g, "delivery_ratio");
    EXPECT_TRUE(delivery >= 0 && delivery <= 1) << delivery;
  }
  EXPECT_EQ(GetNumber(rows[0], "help_density"), 25e-6);
  EXPECT_EQ(GetNumber(rows[1], "help_density"), 50e-6);
  EXPECT_NE(LastLine(r1.out).find(R"("median_entropy":{"0":)"), std::string::npos) << r1.out;
  EXPECT_NE(LastLine(r1.out).find(R"("120":)"), std::string::npos) << r1.out;
  EXPECT_NE(LastLine(r1.out).find(R"("240":)"), std::string::npos) << r1.out;

  Db db(dir.File("one.db"));
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(db.Count("SELECT count(*) FROM experiments WHERE kind = 'sanet'"), 1);
  EXPECT_EQ(db.Count("SELECT count(*) FROM sanet_run_results"), 4);
  EXPECT_EQ(db.Count("SELECT count(*) FROM sanet_entropy"), 4 * 5);  // 0, 60, ..., 240
  EXPECT_EQ(db.Count("SELECT count(*) FROM sanet_task_snapshots"), 4 * 5 * 29);
  EXPECT_EQ(db.Count("SELECT count(*) FROM runs WHERE simulated_s = 240"), 4)
      << ::testing::PrintToString(db.Rows("SELECT simulated_s FROM runs"));

  // The table form.
  const ProcessResult table = RunCli({"sim", spec, "--db", dir.File("three.db")});
  ASSERT_EQ(table.exit_code, 0) << table.Describe();
  EXPECT_NE(table.out.find("median_entropy"), std::string::npos) << table.out;
}

TEST(CliSanetTest, TraceKindOptionsAreChecked) {
  const ProcessResult bogus = RunCli({"trace", "1", "--kind", "bogus", "--server", "127.0.0.1:1"});
  EXPECT_EQ(bogus.exit_code, kExitBadInput) << bogus.Describe();
  const ProcessResult step =
      RunCli({"trace", "1", "--kind", "entropy", "--step", "5", "--server", "127.0.0.1:1"});
  EXPECT_EQ(step.exit_code, kExitBadInput) << step.Describe();
  EXPECT_NE(step.err.find("--step"), std::string::npos) << step.Describe();
  const ProcessResult agent =
      RunCli({"trace", "1", "--kind", "pl", "--agent", "3", "--server", "127.0.0.1:1"});
  EXPECT_EQ(agent.exit_code, kExitBadInput) << agent.Describe();
  const ProcessResult robot =
      RunCli({"trace", "1", "--kind", "tasks", "--robot", "3", "--server", "127.0.0.1:1"});
  EXPECT_EQ(robot.exit_code, kExitBadInput) << robot.Describe();
  // A valid request against no server: unreachable.
  const ProcessResult down =
      RunCli({"trace", "1", "--kind", "entropy", "--server", "127.0.0.1:1"});
  EXPECT_EQ(down.exit_code, 4) << down.Describe();
  const ProcessResult help = RunCli({"trace", "--help"});
  EXPECT_NE(help.out.find("--kind"), std::string::npos) << help.Describe();
}

}  // namespace
}  // namespace dolsim::cli
