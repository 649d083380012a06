// dolsim trace RUN [--kind pl|entropy|tasks] [--robot R] [--agent A] [--from S] [--to S]
//                  [--step S] [--format csv|json] [--server ADDR] [--page-size N]
// A run's trace, every page of it: P_l (prey retrieval: change points, or resampled every --step
// seconds), the hierarchic social entropy (SANET) or the task-probability snapshots (SANET).
#include <charconv>
#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "commands.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

// One page (at most 100000 points) streams in well under this.
constexpr std::chrono::seconds kPageTimeout{120};

struct TraceOptions {
  int64_t run_id = 0;
  std::string server;
  std::optional<int> robot;
  std::optional<double> from_s;
  std::optional<double> to_s;
  double step_s = 0;
  int page_size = 0;  // 0: the server's default
  std::string format = "csv";
  std::string kind = "pl";
  std::optional<int> agent;  // --kind tasks
};

google::protobuf::util::JsonPrintOptions RowJsonOptions() {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;  // as `dolsim sim --json`
  options.always_print_primitive_fields = true;
  return options;
}

// Shortest text that reads back as the same double.
void AppendDouble(double v, std::string* out) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  out->append(buf, ec == std::errc() ? end : buf);
}

// Writes points as they arrive: CSV rows, or the elements of one JSON object's "points".
class TracePrinter {
 public:
  TracePrinter(bool json, int64_t run_id) : json_(json), run_id_(run_id) {}

  void Add(const dolsim::v1::PlPoint& p) {
    Begin();
    std::string line;
    if (json_) {
      google::protobuf::util::JsonPrintOptions options;
      options.preserve_proto_field_names = true;  // as `dolsim sim --json`
      options.always_print_primitive_fields = true;
      line = first_ ? "\n" : ",\n";
      std::string point;
      (void)google::protobuf::util::MessageToJsonString(p, &point, options);
      line += point;
    } else {
      line = std::to_string(p.robot()) + ",";
      AppendDouble(p.t_s(), &line);
      line += ',';
      AppendDouble(p.pl(), &line);
      line += ',';
      if (p.has_tl_s()) AppendDouble(p.tl_s(), &line);
      line += '\n';
    }
    first_ = false;
    std::fwrite(line.data(), 1, line.size(), stdout);
  }

  void End() {
    Begin();
    if (json_) std::printf("%s]}\n", first_ ? "" : "\n");
  }

 private:
  void Begin() {
    if (begun_) return;
    begun_ = true;
    if (json_) {
      std::printf("{\"run_id\":%lld,\"points\":[", static_cast<long long>(run_id_));
    } else {
      std::printf("robot,t_s,pl,tl_s\n");
    }
  }

  const bool json_;
  const int64_t run_id_;
  bool begun_ = false;
  bool first_ = true;
};

// Writes rows of any message kind: CSV lines from `csv`, or the elements of one JSON object's
// `list` member.
class RowPrinter {
 public:
  RowPrinter(bool json, int64_t run_id, std::string header, std::string list)
      : json_(json), run_id_(run_id), header_(std::move(header)), list_(std::move(list)) {}

  void Add(const google::protobuf::Message& m, const std::string& csv_line) {
    Begin();
    std::string line;
    if (json_) {
      line = first_ ? "\n" : ",\n";
      std::string row;
      (void)google::protobuf::util::MessageToJsonString(m, &row, RowJsonOptions());
      line += row;
    } else {
      line = csv_line + "\n";
    }
    first_ = false;
    std::fwrite(line.data(), 1, line.size(), stdout);
  }
  void End() {
    Begin();
    if (json_) std::printf("%s]}\n", first_ ? "" : "\n");
  }

 private:
  void Begin() {
    if (begun_) return;
    begun_ = true;
    if (json_) {
      std::printf("{\"run_id\":%lld,\"%s\":[", static_cast<long long>(run_id_), list_.c_str());
    } else {
      std::printf("%s\n", header_.c_str());
    }
  }

  const bool json_;
  const int64_t run_id_;
  const std::string header_, list_;
  bool begun_ = false;
  bool first_ = true;
};

// The server names its RPCs when a run is of the other kind (SANET vs prey retrieval); the CLI
// user chose a --kind, so name the flag instead (issue 13, item 4). Other errors pass through.
int ReportTraceError(const TraceOptions& o, const grpc::Status& status, grpc::Channel& channel) {
  const std::string& m = status.error_message();
  const std::string prefix = "run_id: run ";
  const size_t is_a = m.find(" is a ");
  const size_t end = m.find(" run; ");
  if (status.error_code() == grpc::StatusCode::INVALID_ARGUMENT && m.rfind(prefix, 0) == 0 &&
      is_a != std::string::npos && end != std::string::npos && is_a < end) {
    const std::string kind = m.substr(is_a + 6, end - is_a - 6);
    std::fprintf(stderr, "dolsim trace: run %lld is a %s run; --kind %s is for %s (use --kind %s)\n",
                 static_cast<long long>(o.run_id), kind.c_str(), o.kind.c_str(),
                 o.kind == "pl" ? "prey-retrieval runs" : "SANET runs",
                 o.kind == "pl" ? "entropy or --kind tasks" : "pl");
    return kExitBadInput;
  }
  return ReportRpcError("trace", o.server, status, channel);
}

int RunEntropyTrace(const TraceOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::TraceService::NewStub(channel);
  dolsim::v1::GetEntropyTraceRequest request;
  request.set_run_id(o.run_id);
  if (o.from_s) request.set_from_s(*o.from_s);
  if (o.to_s) request.set_to_s(*o.to_s);
  dolsim::v1::EntropyTrace trace;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext(kPageTimeout);
  const grpc::Status status = stub->GetEntropyTrace(ctx.get(), request, &trace);
  if (!status.ok()) return ReportTraceError(o, status, *channel);
  RowPrinter printer(o.format == "json", o.run_id, "t_s,single_linkage,balch_cu", "points");
  for (const dolsim::v1::EntropyPoint& p : trace.points()) {
    std::string line;
    AppendDouble(p.t_s(), &line);
    line += ',';
    AppendDouble(p.single_linkage(), &line);
    line += ',';
    AppendDouble(p.balch_cu(), &line);
    printer.Add(p, line);
  }
  printer.End();
  return kExitOk;
}

int RunTaskSnapshots(const TraceOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::TraceService::NewStub(channel);
  dolsim::v1::GetTaskSnapshotsRequest request;
  request.set_run_id(o.run_id);
  if (o.agent) request.set_agent(*o.agent);
  if (o.from_s) request.set_from_s(*o.from_s);
  if (o.to_s) request.set_to_s(*o.to_s);
  request.set_page_size(o.page_size);
  RowPrinter printer(o.format == "json", o.run_id, "t_s,agent,kind,x_m,y_m,p1,p2,p3,p4",
                     "snapshots");
  do {
    dolsim::v1::TaskSnapshots page;
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext(kPageTimeout);
    const grpc::Status status = stub->GetTaskSnapshots(ctx.get(), request, &page);
    if (!status.ok()) {
      std::fflush(stdout);
      return ReportTraceError(o, status, *channel);
    }
    for (const dolsim::v1::TaskSnapshot& t : page.snapshots()) {
      std::string line;
      AppendDouble(t.t_s(), &line);
      // StrAppend, not `"," + std::to_string(...)`: GCC 12 warns (-Wrestrict, a false positive of
      // operator+(const char*, string&&)) and it makes three temporaries.
      absl::StrAppend(&line, ",", t.agent(), ",", t.kind(), ",");
      AppendDouble(t.x_m(), &line);
      line += ',';
      AppendDouble(t.y_m(), &line);
      for (double p : t.p()) {
        line += ',';
        AppendDouble(p, &line);
      }
      printer.Add(t, line);
    }
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  printer.End();
  return kExitOk;
}

int RunTrace(const TraceOptions& o) {
  if (o.kind == "entropy") return RunEntropyTrace(o);
  if (o.kind == "tasks") return RunTaskSnapshots(o);
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::TraceService::NewStub(channel);
  dolsim::v1::GetPlTraceRequest request;
  request.set_run_id(o.run_id);
  if (o.robot) request.set_robot(*o.robot);
  if (o.from_s) request.set_from_s(*o.from_s);
  if (o.to_s) request.set_to_s(*o.to_s);
  request.set_step_s(o.step_s);
  request.set_page_size(o.page_size);
  TracePrinter printer(o.format == "json", o.run_id);
  // Each page is one stream of chunks; the last chunk of a capped page names the next page.
  do {
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext(kPageTimeout);
    auto reader = stub->GetPlTrace(ctx.get(), request);
    dolsim::v1::PlTraceChunk chunk;
    std::string next;
    while (reader->Read(&chunk)) {
      for (const dolsim::v1::PlPoint& p : chunk.points()) printer.Add(p);
      if (!chunk.next_page_token().empty()) next = chunk.next_page_token();
    }
    const grpc::Status status = reader->Finish();
    if (!status.ok()) {
      std::fflush(stdout);
      return ReportTraceError(o, status, *channel);
    }
    request.set_page_token(next);
  } while (!request.page_token().empty());
  printer.End();
  return kExitOk;
}

}  // namespace

Command AddTraceCommand(CLI::App& app) {
  auto o = std::make_shared<TraceOptions>();
  CLI::App* sub = app.add_subcommand(
      "trace", "Print a run's trace (every page): P_l, or for SANET entropy or task snapshots");
  AddIdArgument(sub, "run", "run id", &o->run_id);
  AddServerOption(sub, &o->server);
  sub->add_option("--kind", o->kind,
                  "pl (prey retrieval: P_l), entropy or tasks (SANET: social entropy, task "
                  "snapshots)")
      ->check(CLI::IsMember({"pl", "entropy", "tasks"}))
      ->capture_default_str();
  sub->add_option("--robot", o->robot, "one robot, --kind pl (default: every robot)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--agent", o->agent, "one agent, --kind tasks (default: every agent)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--from", o->from_s, "window start, simulated s (default: the start)");
  sub->add_option("--to", o->to_s, "window end, simulated s (default: the end)");
  sub->add_option("--step", o->step_s,
                  "--kind pl: resample every S simulated s from --from (default 0: the change "
                  "points)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--page-size", o->page_size,
                  "points per request; every page is read (default: the server's, 100000)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--format", o->format,
                  "csv (pl: robot,t_s,pl,tl_s; entropy: t_s,single_linkage,balch_cu; tasks: "
                  "t_s,agent,kind,x_m,y_m,p1,p2,p3,p4) or json")
      ->check(CLI::IsMember({"csv", "json"}))
      ->capture_default_str();
  return {sub, [o] {
            if (o->kind != "pl" && o->step_s > 0) {
              std::fprintf(stderr, "dolsim trace: --step resamples P_l; not with --kind %s\n",
                           o->kind.c_str());
              return kExitBadInput;
            }
            if (o->kind != "pl" && o->robot) {
              std::fprintf(stderr, "dolsim trace: --robot is for --kind pl; use --agent\n");
              return kExitBadInput;
            }
            if (o->kind != "tasks" && o->agent) {
              std::fprintf(stderr, "dolsim trace: --agent is for --kind tasks\n");
              return kExitBadInput;
            }
            return RunTrace(*o);
          }};
}

}  // namespace dolsim::cli
