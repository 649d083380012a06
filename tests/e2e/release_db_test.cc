// A database written by a released dolsim must open, upgrade and serve the same answers (issue 11
// item 1: the storage of factors moves to one table per kind, "a migration that also moves
// existing data").
//
// tests/data/release-db/release-v8.db was written by `dolsim sim` at schema version 8 (main at
// e53a73d, before the Task seam) from the three specs next to it: a foraging experiment with a
// factor over VD's delta, a heterogeneous one (speed-factor pool) and a SANET one with a factor
// over the radio range (tests/data/release-db/make.sh, README.md). answers.txt holds what that
// commit's dolsimd answered on it: every experiment, run, result, summary and trace, the
// distributions of a cell, and the refusals of a trace call of the other kind.
//
// The test copies the file, starts the current dolsimd on the copy (which migrates it to the
// latest schema), asks the same questions and compares: every field of a recorded answer must
// be in the new answer with the same value (numbers bit for bit); fields the recorded release
// did not have may be added. Then it restarts the server on the upgraded copy (a second open
// migrates nothing) and asks again.
//
// The answers are recorded only on the commit that wrote the database (make.sh sets
// DOLSIM_UPDATE_RELEASE_DB_ANSWERS=1); a later commit must never need that.
#include <gtest/gtest.h>

#include <sqlite3.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <utility>
#include <sstream>
#include <string>
#include <vector>

#include <google/protobuf/struct.pb.h>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

fs::path DataDir() { return fs::path(DOLSIM_SOURCE_DIR_PATH) / "tests" / "data" / "release-db"; }

bool Updating() {
  const char* v = std::getenv("DOLSIM_UPDATE_RELEASE_DB_ANSWERS");
  return v != nullptr && std::string(v) == "1";
}

// One recorded answer: a label naming the call and its arguments, and the answer as JSON (the
// message's protobuf JSON mapping, or {"code": ..., "message": ...} for an error).
struct Answer {
  std::string label;
  std::string json;
};

// A JSON string literal of `text`.
std::string Quoted(const std::string& text) {
  google::protobuf::Value v;
  v.set_string_value(text);
  return ToJson(v);
}

std::string StatusJson(const grpc::Status& s) {
  return "{\"code\":" + Quoted(CodeName(s.error_code())) +
         ",\"message\":" + Quoted(s.error_message()) + "}";
}

template <typename M>
std::string AnswerJson(const grpc::Status& s, const M& m) {
  return s.ok() ? ToJson(m) : StatusJson(s);
}

// Every field of `want` is in `got` with the same value; lists have the same length and their
// elements compare the same way. Differences are appended to `out` with their JSON path.
void Contains(const google::protobuf::Value& want, const google::protobuf::Value& got,
              const std::string& path, std::vector<std::string>* out) {
  using google::protobuf::Value;
  if (out->size() > 20) return;
  if (want.kind_case() != got.kind_case()) {
    out->push_back(path + ": recorded " + ToJson(want) + ", now " + ToJson(got));
    return;
  }
  switch (want.kind_case()) {
    case Value::kStructValue:
      for (const auto& [key, value] : want.struct_value().fields()) {
        const auto it = got.struct_value().fields().find(key);
        if (it == got.struct_value().fields().end()) {
          out->push_back(path + "." + key + ": recorded " + ToJson(value) + ", now absent");
        } else {
          Contains(value, it->second, path + "." + key, out);
        }
      }
      return;
    case Value::kListValue: {
      const auto& a = want.list_value().values();
      const auto& b = got.list_value().values();
      if (a.size() != b.size()) {
        out->push_back(path + ": recorded " + std::to_string(a.size()) + " elements, now " +
                       std::to_string(b.size()));
        return;
      }
      for (int i = 0; i < a.size(); ++i) {
        Contains(a[i], b[i], path + "[" + std::to_string(i) + "]", out);
      }
      return;
    }
    case Value::kNumberValue: {
      // Bit for bit (JSON's shortest round trip of a double reads back as the same double).
      const double w = want.number_value(), g = got.number_value();
      if (std::memcmp(&w, &g, sizeof(double)) != 0 && !(w == 0 && g == 0)) {
        out->push_back(path + ": recorded " + ToJson(want) + ", now " + ToJson(got));
      }
      return;
    }
    default:
      if (ToJson(want) != ToJson(got)) {
        out->push_back(path + ": recorded " + ToJson(want) + ", now " + ToJson(got));
      }
      return;
  }
}

class ReleaseDbTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 1;
    return o;
  }
  void SetUp() override {
    const fs::path db = DataDir() / "release-v8.db";
    ASSERT_TRUE(fs::exists(db)) << db;
    fs::copy_file(db, db_path());
    fs::permissions(db_path(), fs::perms::owner_read | fs::perms::owner_write);
    DolsimdTest::SetUp();
  }

  // Asks every question of answers.txt, in its order.
  std::vector<Answer> Ask() {
    std::vector<Answer> answers;
    auto add = [&](const std::string& label, const std::string& json) {
      answers.push_back({label, json});
    };

    std::vector<v1::Experiment> experiments;
    const grpc::Status listed = rpc_.AllExperiments(&experiments, 2);
    EXPECT_TRUE(listed.ok()) << Describe(listed);
    {
      v1::ListExperimentsResponse all;
      for (const v1::Experiment& e : experiments) *all.add_experiments() = e;
      add("ListExperiments", ToJson(all));
    }
    for (const v1::Experiment& e : experiments) {
      const std::string ex = "experiment " + std::to_string(e.id());
      v1::Experiment got;
      grpc::Status s = rpc_.Get(e.id(), &got);
      add("GetExperiment " + ex, AnswerJson(s, got));

      std::vector<v1::Run> runs;
      s = rpc_.AllRuns(e.id(), &runs, 3);  // several pages
      EXPECT_TRUE(s.ok()) << Describe(s);
      v1::ListRunsResponse all_runs;
      for (const v1::Run& r : runs) *all_runs.add_runs() = r;
      add("ListRuns " + ex, AnswerJson(s, all_runs));

      v1::ExperimentSummary summary;
      s = rpc_.Summary(e.id(), &summary);
      add("GetExperimentSummary " + ex, AnswerJson(s, summary));

      {
        v1::ListRunResultsRequest req;
        req.set_experiment_id(e.id());
        req.set_page_size(0);
        v1::ListRunResultsResponse resp;
        s = rpc_.traces->ListRunResults(Ctx().get(), req, &resp);
        add("ListRunResults " + ex, AnswerJson(s, resp));
      }

      const bool sanet = e.spec().has_sanet();
      for (size_t i = 0; i < runs.size(); ++i) {
        const v1::Run& r = runs[i];
        const std::string run = "run " + std::to_string(r.id());
        v1::RunResult result;
        s = rpc_.Result(r.id(), &result);
        add("GetRunResult " + run, AnswerJson(s, result));
        if (!sanet) {
          v1::GetPlTraceRequest req;
          req.set_run_id(r.id());
          std::vector<v1::PlPoint> points;
          s = ReadWholeTrace(*rpc_.traces, req, &points);
          v1::PlTraceChunk whole;
          for (const v1::PlPoint& p : points) *whole.add_points() = p;
          add("GetPlTrace " + run, AnswerJson(s, whole));
          req.set_step_s(25);
          req.set_robot(1);
          points.clear();
          s = ReadWholeTrace(*rpc_.traces, req, &points);
          v1::PlTraceChunk grid;
          for (const v1::PlPoint& p : points) *grid.add_points() = p;
          add("GetPlTrace " + run + " robot 1 step 25", AnswerJson(s, grid));
        } else {
          v1::GetEntropyTraceRequest req;
          req.set_run_id(r.id());
          v1::EntropyTrace trace;
          s = rpc_.traces->GetEntropyTrace(Ctx().get(), req, &trace);
          add("GetEntropyTrace " + run, AnswerJson(s, trace));
          v1::GetTaskSnapshotsRequest sreq;
          sreq.set_run_id(r.id());
          v1::TaskSnapshots snapshots;
          s = rpc_.traces->GetTaskSnapshots(Ctx().get(), sreq, &snapshots);
          add("GetTaskSnapshots " + run, AnswerJson(s, snapshots));
        }
        if (i == 0) {
          // Exports, and the refusal of the other kind's trace calls.
          for (const auto kind : {v1::ExportTraceRequest::PL, v1::ExportTraceRequest::TRANSITIONS,
                                  v1::ExportTraceRequest::ENTROPY, v1::ExportTraceRequest::TASKS}) {
            v1::ExportTraceRequest req;
            req.set_run_id(r.id());
            req.set_kind(kind);
            auto ctx = Ctx();
            auto reader = rpc_.traces->ExportTrace(ctx.get(), req);
            v1::ExportTraceChunk chunk;
            std::string csv;
            while (reader->Read(&chunk)) csv += chunk.csv();
            s = reader->Finish();
            // The CSV as text (its bytes are UTF-8), not as the message's base64.
            add("ExportTrace " + run + " " + v1::ExportTraceRequest::Kind_Name(kind),
                s.ok() ? "{\"csv\":" + Quoted(csv) + "}" : StatusJson(s));
          }
          if (sanet) {
            v1::GetPlTraceRequest req;
            req.set_run_id(r.id());
            std::vector<v1::PlPoint> points;
            s = ReadWholeTrace(*rpc_.traces, req, &points);
            add("GetPlTrace " + run + " (a SANET run)", StatusJson(s));
          } else {
            v1::GetEntropyTraceRequest req;
            req.set_run_id(r.id());
            v1::EntropyTrace trace;
            s = rpc_.traces->GetEntropyTrace(Ctx().get(), req, &trace);
            add("GetEntropyTrace " + run + " (a foraging run)", AnswerJson(s, trace));
            v1::GetTaskSnapshotsRequest sreq;
            sreq.set_run_id(r.id());
            v1::TaskSnapshots snapshots;
            s = rpc_.traces->GetTaskSnapshots(Ctx().get(), sreq, &snapshots);
            add("GetTaskSnapshots " + run + " (a foraging run)", AnswerJson(s, snapshots));
          }
        }
      }

      if (!sanet && !runs.empty()) {
        // The P_l distribution of the first run's cell, both values.
        for (const auto value : {v1::GetPlDistributionRequest::PL,
                                 v1::GetPlDistributionRequest::MEAN_REST_S}) {
          v1::GetPlDistributionRequest req;
          req.set_experiment_id(e.id());
          req.set_policy(runs[0].policy());
          req.set_group_size(runs[0].group_size());
          req.set_density(runs[0].density());
          req.set_value(value);
          req.set_time_bin_s(100);
          req.set_value_bins(5);
          v1::PlDistribution d;
          s = rpc_.traces->GetPlDistribution(Ctx().get(), req, &d);
          add("GetPlDistribution " + ex + " " + v1::GetPlDistributionRequest::Value_Name(value),
              AnswerJson(s, d));
        }
      }
      if (sanet && !runs.empty()) {
        v1::ListEntropySamplesRequest lreq;
        lreq.set_experiment_id(e.id());
        for (const double t : {0.0, 150.0, 300.0}) lreq.add_times_s(t);
        v1::ListEntropySamplesResponse samples;
        s = rpc_.traces->ListEntropySamples(Ctx().get(), lreq, &samples);
        add("ListEntropySamples " + ex + " at 0 150 300", AnswerJson(s, samples));
        std::set<std::pair<int32_t, double>> cells;
        for (const v1::Run& r : runs) {
          if (!cells.insert({r.robots(), r.help_density()}).second) continue;
          for (const auto agents : {v1::GetTaskDistributionRequest::ALL,
                                    v1::GetTaskDistributionRequest::ROBOTS}) {
            v1::GetTaskDistributionRequest req;
            req.set_experiment_id(e.id());
            req.set_robots(r.robots());
            req.set_help_density(r.help_density());
            req.set_agents(agents);
            req.set_time_bin_s(100);
            req.set_value_bins(4);
            v1::TaskDistribution d;
            s = rpc_.traces->GetTaskDistribution(Ctx().get(), req, &d);
            add("GetTaskDistribution " + ex + " robots " + std::to_string(r.robots()) + " " +
                    v1::GetTaskDistributionRequest::Agents_Name(agents),
                AnswerJson(s, d));
          }
        }
      }
    }
    return answers;
  }

  static std::string Format(const std::vector<Answer>& answers) {
    std::string text =
        "# What dolsimd answered on release-v8.db (tests/e2e/release_db_test.cc; make.sh).\n"
        "# One question per '## ' line, its answer as protobuf JSON on the next line.\n";
    for (const Answer& a : answers) text += "## " + a.label + "\n" + a.json + "\n";
    return text;
  }

  static std::vector<Answer> Parse(const std::string& text) {
    std::vector<Answer> answers;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("## ", 0) == 0) {
        answers.push_back({line.substr(3), ""});
      } else if (!line.empty() && line[0] != '#' && !answers.empty()) {
        answers.back().json += line;
      }
    }
    return answers;
  }

  void CheckAgainstRecorded(const std::string& round) {
    const std::vector<Answer> now = Ask();
    const fs::path file = DataDir() / "answers.txt";
    if (Updating()) {
      std::ofstream(file) << Format(now);
      GTEST_SKIP() << "recorded " << now.size() << " answers in " << file;
    }
    const std::vector<Answer> recorded = Parse(ReadFileOrEmpty(file.string()));
    ASSERT_GT(recorded.size(), 50u) << file;
    ASSERT_EQ(now.size(), recorded.size()) << round;
    for (size_t i = 0; i < now.size(); ++i) {
      ASSERT_EQ(now[i].label, recorded[i].label) << round;
      const auto want = ParseValue(recorded[i].json);
      const auto got = ParseValue(now[i].json);
      ASSERT_TRUE(want.has_value()) << recorded[i].label << ": " << recorded[i].json;
      ASSERT_TRUE(got.has_value()) << now[i].label << ": " << now[i].json;
      std::vector<std::string> diffs;
      Contains(*want, *got, "", &diffs);
      std::string report;
      for (const std::string& d : diffs) report += "  " + d + "\n";
      EXPECT_TRUE(diffs.empty()) << round << ": " << now[i].label << ":\n" << report;
    }
  }

  static std::optional<google::protobuf::Value> ParseValue(const std::string& json) {
    google::protobuf::Value v;
    if (!FromJson(json, &v).empty()) return std::nullopt;
    return v;
  }
};

TEST_F(ReleaseDbTest, OpensUpgradesAndServesTheSameAnswers) {
  ASSERT_NO_FATAL_FAILURE(CheckAgainstRecorded("first start (migrated the copy)"));
  if (Updating()) return;
  // The upgraded file is at the latest version (its factors in their kinds' tables); a restart
  // migrates nothing and answers the same.
  rpc_ = Clients();  // our channel first: the server's shutdown waits for connected clients
  server_.Terminate();
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(db_path().c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &st, nullptr), SQLITE_OK);
    ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
    EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "ok");
    sqlite3_finalize(st);
    // Schema version 9 moved every run's factors into its kind's table (the file's 19 foraging
    // and 4 SANET runs) and dropped them from runs.
    const auto count = [db](const char* sql) {
      sqlite3_stmt* q = nullptr;
      EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &q, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
      const int64_t n = sqlite3_step(q) == SQLITE_ROW ? sqlite3_column_int64(q, 0) : -1;
      sqlite3_finalize(q);
      return n;
    };
    EXPECT_EQ(count("SELECT count(*) FROM runs AS r JOIN experiments AS e ON e.id = "
                    "r.experiment_id JOIN foraging_factors AS f ON f.run_id = r.id "
                    "WHERE e.kind = 'foraging'"),
              19);
    EXPECT_EQ(count("SELECT count(*) FROM runs AS r JOIN experiments AS e ON e.id = "
                    "r.experiment_id JOIN sanet_factors AS s ON s.run_id = r.id "
                    "WHERE e.kind = 'sanet'"),
              4);
    EXPECT_EQ(count("SELECT count(*) FROM runs"), 23);
    EXPECT_EQ(count("SELECT count(*) FROM pragma_table_info('runs') WHERE name IN ('policy', "
                    "'robot_kind', 'fidelity', 'group_size', 'density', 'speed_factors')"),
              0);
    sqlite3_close(db);
  }
  ASSERT_NO_FATAL_FAILURE(StartServer());
  ASSERT_NO_FATAL_FAILURE(CheckAgainstRecorded("after a restart on the upgraded file"));
}

}  // namespace
}  // namespace dolsim::e2e
