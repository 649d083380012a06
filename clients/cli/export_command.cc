// dolsim export ID --out DIR [--force] [--server ADDR]: an experiment's data as files, for
// spreadsheets and scripts: the files of server/export (experiment_export.h), which REST
// `GET /v1/experiments/{id}:export` streams as a zip or tar.
// DIR is created; an existing non-empty DIR is refused (exit 2) unless --force.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/export/experiment_export.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

namespace fs = std::filesystem;

struct ExportOptions {
  int64_t id = 0;
  std::string out;
  bool force = false;
  std::string server;
};

// The files of the export, in DIR.
class DirectorySink : public exports::FileSink {
 public:
  explicit DirectorySink(fs::path dir) : dir_(std::move(dir)) {}
  bool Open(const std::string& name) override {
    path_ = dir_ / name;
    out_.open(path_, std::ios::binary | std::ios::trunc);
    return out_ ? true : Fail("create");
  }
  bool Write(std::string_view data) override {
    out_.write(data.data(), static_cast<std::streamsize>(data.size()));
    return out_ ? true : Fail("write");
  }
  bool Close() override {
    out_.close();
    return out_ ? true : Fail("write");
  }
  std::string error() const override { return error_; }

 private:
  bool Fail(const char* what) {
    error_ = std::string("cannot ") + what + " " + path_.string();
    return false;
  }
  fs::path dir_;
  fs::path path_;
  std::ofstream out_;
  std::string error_;
};

int RunExport(const ExportOptions& o) {
  const fs::path dir(o.out);
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) {
    std::fprintf(stderr, "dolsim export: --out %s is not a directory\n", dir.c_str());
    return kExitBadInput;
  }
  if (fs::is_directory(dir, ec) && !fs::is_empty(dir, ec) && !o.force) {
    std::fprintf(stderr, "dolsim export: --out %s is not empty; --force overwrites its files\n",
                 dir.c_str());
    return kExitBadInput;
  }
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  const exports::ContextFactory context = [](std::chrono::seconds t) { return NewContext(t); };
  exports::ExportData data;
  if (grpc::Status s = exports::FetchExport(*channel, o.id, context, &data); !s.ok()) {
    return ReportRpcError("export", o.server, s, *channel);
  }
  fs::create_directories(dir, ec);
  if (ec) {
    std::fprintf(stderr, "dolsim export: cannot create %s\n", dir.c_str());
    return kExitFailure;
  }
  DirectorySink sink(dir);
  if (grpc::Status s = exports::WriteExport(*channel, data, context, sink); !s.ok()) {
    if (s.error_code() == grpc::StatusCode::ABORTED && !sink.error().empty()) {
      std::fprintf(stderr, "dolsim export: %s\n", sink.error().c_str());
      return kExitFailure;
    }
    return ReportRpcError("export", o.server, s, *channel);
  }
  std::fprintf(stderr, "exported experiment %lld (%zu runs, %d succeeded) to %s\n",
               static_cast<long long>(data.experiment.id()), data.rows.size(), data.succeeded,
               dir.c_str());
  return kExitOk;
}

}  // namespace

Command AddExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* sub = app.add_subcommand(
      "export", "Write an experiment's spec, run metrics and traces as CSV files in a directory");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  sub->add_option("--out", o->out, "directory to write (created)")->required();
  sub->add_flag("--force", o->force, "write into a non-empty directory, overwriting its files");
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunExport(*o); }};
}

}  // namespace dolsim::cli
