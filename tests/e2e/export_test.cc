// Exports (issue 13, item 3) against the real dolsimd: `dolsim runs --format table|csv|json` with
// each run's metrics, equal to GetRunResult; `dolsim export --out DIR` writes the spec, the
// experiment, the summary, runs.csv, robots.csv and the traces, each trace file the server's
// ExportTrace of every SUCCEEDED run prefixed with run_id, and a README naming every column of
// every CSV file with its unit; a non-empty DIR is refused (exit 2) unless --force; the exported
// spec submits again.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include <archive.h>
#include <archive_entry.h>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

using ExportTest = DolsimdTest;

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream in(line);
  for (std::string f; std::getline(in, f, ',');) out.push_back(f);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

// CSV without quoted fields (ours have none here): header + rows as column -> value.
std::vector<std::map<std::string, std::string>> ReadCsv(const std::string& text,
                                                        std::vector<std::string>* header) {
  std::vector<std::string> lines = Lines(text);
  EXPECT_FALSE(lines.empty());
  std::vector<std::map<std::string, std::string>> rows;
  if (lines.empty()) return rows;
  *header = SplitCsv(lines[0]);
  for (size_t i = 1; i < lines.size(); ++i) {
    const std::vector<std::string> f = SplitCsv(lines[i]);
    EXPECT_EQ(f.size(), header->size()) << lines[i];
    std::map<std::string, std::string> row;
    for (size_t c = 0; c < f.size() && c < header->size(); ++c) row[(*header)[c]] = f[c];
    rows.push_back(row);
  }
  return rows;
}

TEST_F(ExportTest, RunsFormatsAndExportDirectory) {
  SpecBuilder spec;
  spec.name = "e2e-export";
  spec.instances = 2;
  spec.group_sizes = {2, 3};
  spec.policies = {"VARIABLE_DELTA", "ALWAYS_OUT"};
  spec.duration_s = 300;
  const v1::Experiment e = SubmitAndWait(spec);
  ASSERT_EQ(e.state(), v1::SUCCEEDED);
  const std::string id = std::to_string(e.id());
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 8u);

  // csv: one line a run, the metrics equal to GetRunResult.
  const ProcessResult csv = RunCli({"runs", id, "--format", "csv", "--server", address()});
  ASSERT_EQ(csv.exit_code, kExitOk) << csv.Describe();
  std::vector<std::string> header;
  const auto rows = ReadCsv(csv.out, &header);
  ASSERT_EQ(rows.size(), runs.size());
  for (const char* col : {"run_id", "policy", "group_size", "density", "efficiency",
                          "prey_retrieved", "group_duty_time_s", "foragers", "undecided",
                          "loafers"}) {
    EXPECT_NE(std::find(header.begin(), header.end(), col), header.end()) << col;
  }
  for (size_t i = 0; i < runs.size(); ++i) {
    v1::RunResult r;
    v1::GetRunResultRequest req;
    req.set_run_id(runs[i].id());
    ASSERT_TRUE(rpc_.traces->GetRunResult(Ctx().get(), req, &r).ok());
    EXPECT_EQ(rows[i].at("run_id"), std::to_string(runs[i].id()));
    EXPECT_EQ(std::stod(rows[i].at("efficiency")), r.efficiency());
    EXPECT_EQ(std::stoi(rows[i].at("prey_retrieved")), r.prey_retrieved());
    EXPECT_EQ(std::stod(rows[i].at("group_duty_time_s")), r.group_duty_time_s());
    int classes = std::stoi(rows[i].at("foragers")) + std::stoi(rows[i].at("undecided")) +
                  std::stoi(rows[i].at("loafers"));
    EXPECT_EQ(classes, runs[i].group_size());
    EXPECT_EQ(rows[i].at("final_entropy"), "");  // SANET columns do not apply
  }

  // json: an array of objects, numbers unquoted, null where a column does not apply.
  const ProcessResult json = RunCli({"runs", id, "--format", "json", "--server", address()});
  ASSERT_EQ(json.exit_code, kExitOk) << json.Describe();
  google::protobuf::Value parsed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(json.out, &parsed).ok()) << json.out;
  ASSERT_EQ(parsed.list_value().values_size(), 8);
  const auto& first = parsed.list_value().values(0).struct_value().fields();
  EXPECT_EQ(first.at("run_id").number_value(), static_cast<double>(runs[0].id()));
  EXPECT_EQ(first.at("policy").string_value(), "VARIABLE_DELTA");
  EXPECT_EQ(first.at("efficiency").number_value(), std::stod(rows[0].at("efficiency")));
  EXPECT_TRUE(first.at("final_entropy").has_null_value());

  // table: a line a run with nu and the classes.
  const ProcessResult table = RunCli({"runs", id, "--server", address()});
  ASSERT_EQ(table.exit_code, kExitOk) << table.Describe();
  EXPECT_NE(table.out.find("F/U/L"), std::string::npos) << table.out;
  EXPECT_EQ(Lines(table.out).size(), 9u) << table.out;
  EXPECT_EQ(RunCli({"runs", id, "--format", "xml", "--server", address()}).exit_code,
            kExitBadInput);

  // export.
  const std::filesystem::path dir = dir_.path() / "export";
  const ProcessResult ex = RunCli({"export", id, "--out", dir.string(), "--server", address()});
  ASSERT_EQ(ex.exit_code, kExitOk) << ex.Describe();
  for (const char* f : {"README.md", "spec.json", "experiment.json", "summary.json", "runs.csv",
                        "robots.csv", "pl.csv", "transitions.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "entropy.csv"));  // SANET only
  EXPECT_EQ(ReadFileOrEmpty((dir / "runs.csv").string()), csv.out);
  const std::string readme = ReadFileOrEmpty((dir / "README.md").string());
  // Every column of every CSV file is named in the README, with its unit column.
  for (const char* f : {"runs.csv", "robots.csv", "pl.csv", "transitions.csv"}) {
    EXPECT_NE(readme.find(std::string("## ") + f), std::string::npos) << f;
    std::vector<std::string> cols;
    ReadCsv(ReadFileOrEmpty((dir / f).string()), &cols);
    for (const std::string& c : cols) {
      EXPECT_NE(readme.find("| " + c + " |"), std::string::npos) << f << ": " << c;
    }
  }
  EXPECT_NE(readme.find("| efficiency | 1/s |"), std::string::npos) << readme;
  EXPECT_NE(readme.find("| pl | 1/s |"), std::string::npos) << readme;
  // robots.csv: a line per robot of each run.
  std::vector<std::string> cols;
  EXPECT_EQ(ReadCsv(ReadFileOrEmpty((dir / "robots.csv").string()), &cols).size(), 2u * 4 + 3u * 4);
  // pl.csv: each run's ExportTrace lines after the header, prefixed with its id.
  std::string want = "run_id,robot,t_s,pl,tl_s\n";
  for (const v1::Run& r : runs) {
    v1::ExportTraceRequest req;
    req.set_run_id(r.id());
    const std::unique_ptr<grpc::ClientContext> ctx = Ctx();
    auto reader = rpc_.traces->ExportTrace(ctx.get(), req);
    std::string all;
    v1::ExportTraceChunk chunk;
    while (reader->Read(&chunk)) all += chunk.csv();
    ASSERT_TRUE(reader->Finish().ok());
    const std::vector<std::string> lines = Lines(all);
    ASSERT_EQ(lines[0], "robot,t_s,pl,tl_s");
    for (size_t i = 1; i < lines.size(); ++i) want += std::to_string(r.id()) + "," + lines[i] + "\n";
  }
  EXPECT_EQ(ReadFileOrEmpty((dir / "pl.csv").string()), want);

  // A non-empty directory is refused, unless --force.
  const ProcessResult again = RunCli({"export", id, "--out", dir.string(), "--server", address()});
  EXPECT_EQ(again.exit_code, kExitBadInput) << again.Describe();
  EXPECT_NE(again.err.find("not empty"), std::string::npos) << again.Describe();
  EXPECT_EQ(RunCli({"export", id, "--out", dir.string(), "--force", "--server", address()}).exit_code,
            kExitOk);
  EXPECT_EQ(RunCli({"export", "999", "--out", (dir_.path() / "none").string(), "--server",
                    address()}).exit_code,
            kExitNotFound);

  // The exported spec runs again: the same expansion.
  const ProcessResult resubmit =
      RunCli({"submit", (dir / "spec.json").string(), "--server", address()});
  ASSERT_EQ(resubmit.exit_code, kExitOk) << resubmit.Describe();
  v1::Experiment e2;
  ASSERT_TRUE(rpc_.Get(std::stoll(LastLine(resubmit.out)), &e2).ok());
  EXPECT_EQ(e2.runs_total(), 8);
  EXPECT_EQ(e2.spec().SerializeAsString(), e.spec().SerializeAsString());
}

// The files of an archive (zip or tar, libarchive reads both): path -> content.
std::map<std::string, std::string> ReadArchive(const std::string& bytes) {
  std::map<std::string, std::string> files;
  struct archive* a = archive_read_new();
  archive_read_support_format_zip(a);
  archive_read_support_format_tar(a);
  EXPECT_EQ(archive_read_open_memory(a, bytes.data(), bytes.size()), ARCHIVE_OK)
      << archive_error_string(a);
  struct archive_entry* entry;
  int r;
  while ((r = archive_read_next_header(a, &entry)) == ARCHIVE_OK) {
    std::string& content = files[archive_entry_pathname(entry)];
    char block[8192];
    for (la_ssize_t n; (n = archive_read_data(a, block, sizeof block)) > 0;) content.append(block, n);
  }
  EXPECT_EQ(r, ARCHIVE_EOF) << archive_error_string(a);
  archive_read_free(a);
  return files;
}

TEST_F(ExportTest, RestArchivesHoldTheFilesOfDolsimExport) {
  SpecBuilder spec;
  spec.name = "e2e-export-rest";
  spec.instances = 1;
  spec.group_sizes = {2};
  spec.policies = {"VARIABLE_DELTA", "ALWAYS_OUT"};
  spec.duration_s = 60;  // shorter than GetDivisionOfLabour's 100 s grid (below)
  const v1::Experiment e = SubmitAndWait(spec);
  ASSERT_EQ(e.state(), v1::SUCCEEDED);
  const std::string id = std::to_string(e.id());
  const std::filesystem::path dir = dir_.path() / "cli";
  const ProcessResult ex = RunCli({"export", id, "--out", dir.string(), "--server", address()});
  ASSERT_EQ(ex.exit_code, kExitOk) << ex.Describe();
  std::map<std::string, std::string> want;
  for (const auto& f : std::filesystem::directory_iterator(dir)) {
    want["experiment-" + id + "/" + f.path().filename().string()] =
        ReadFileOrEmpty(f.path().string());
  }
  ASSERT_EQ(want.size(), 8u);

  // zip by default and by Accept; tar by ?format=tar and by Accept.
  struct Case {
    std::string target;
    std::string accept;
    std::string type;
  };
  for (const Case& c : {Case{"/v1/experiments/" + id + ":export", "", "application/zip"},
                        Case{"/v1/experiments/" + id + ":export?format=tar", "", "application/x-tar"},
                        Case{"/v1/experiments/" + id + ":export", "application/x-tar", "application/x-tar"},
                        Case{"/v1/experiments/" + id + ":export?format=zip", "application/x-tar",
                             "application/zip"}}) {
    rest::test_http::HttpRequest req;
    req.target = c.target;
    if (!c.accept.empty()) req.headers.push_back({"Accept", c.accept});
    const std::optional<HttpResponse> r = rest::test_http::Fetch(server_.http_port(), req);
    ASSERT_TRUE(r) << c.target;
    ASSERT_EQ(r->status, 200) << c.target << ": " << r->body.substr(0, 300);
    EXPECT_TRUE(r->complete) << c.target;
    EXPECT_EQ(r->Header("content-type"), c.type) << c.target;
    EXPECT_NE(r->Header("content-disposition").find("experiment-" + id), std::string::npos);
    const std::map<std::string, std::string> got = ReadArchive(r->body);
    EXPECT_EQ(got.size(), want.size()) << c.target;
    for (const auto& [name, content] : want) {
      ASSERT_EQ(got.count(name), 1u) << c.target << ": " << name;
      EXPECT_EQ(got.at(name), content) << c.target << ": " << name;
    }
  }

  // `dolsim cancel` of an experiment that had ended says so, with its state, and exits 0.
  const ProcessResult cancel = RunCli({"cancel", id, "--server", address()});
  EXPECT_EQ(cancel.exit_code, kExitOk) << cancel.Describe();
  EXPECT_NE(cancel.err.find("had already ended (SUCCEEDED); nothing cancelled"), std::string::npos)
      << cancel.Describe();

  // GetDivisionOfLabour's default most-active grid adapts to runs shorter than 100 s; a step
  // given too long says why.
  std::optional<HttpResponse> dol = http().Get("/v1/experiments/" + id + "/division-of-labour");
  ASSERT_TRUE(dol);
  EXPECT_EQ(dol->status, 200) << dol->body;
  dol = http().Get("/v1/experiments/" + id + "/division-of-labour?mostActiveStepS=100");
  ASSERT_TRUE(dol);
  EXPECT_EQ(dol->status, 400) << dol->body;
  EXPECT_NE(dol->body.find("up to the runs' duration (60 s)"), std::string::npos) << dol->body;

  // An unknown id is 404, a bad one or a bad format 400, naming what is wrong.
  std::optional<HttpResponse> r = http().Get("/v1/experiments/999:export");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404) << r->body;
  EXPECT_NE(r->body.find("experiment 999 not found"), std::string::npos) << r->body;
  r = http().Get("/v1/experiments/x:export");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(r->body.find("path variable \\\"id\\\""), std::string::npos) << r->body;
  r = http().Get("/v1/experiments/" + id + ":export?format=rar");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(r->body.find("is not one of zip, tar"), std::string::npos) << r->body;
}

}  // namespace
}  // namespace dolsim::e2e
