// Per-run metrics of an experiment (issue 13, exports): every run of ListRuns with, for the
// SUCCEEDED ones, its result, flattened into one row of named columns with units. The one list of
// columns: `dolsim runs --format table|csv|json`, `dolsim export`, REST
// `GET /v1/experiments/{id}:export` (experiment_export.h) and, through its README, the Python
// client's export.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>
#include <grpcpp/support/status.h>

#include "dolsim/v1/service.pb.h"

namespace dolsim::exports {

// A client context for one call, its deadline `timeout` from now, with the caller's credentials
// (the CLI's --token; the REST request's Authorization header). Shared: the REST gateway also
// keeps it, to cancel it at shutdown.
using ContextFactory =
    std::function<std::shared_ptr<grpc::ClientContext>(std::chrono::seconds timeout)>;

struct RunRow {
  dolsim::v1::Run run;
  std::optional<dolsim::v1::RunResult> result;  // SUCCEEDED runs only
};

// Every run of experiment `id` (all pages), and the result of each SUCCEEDED run.
grpc::Status FetchRunRows(grpc::Channel& channel, int64_t id, const ContextFactory& context,
                          std::vector<RunRow>* rows);

// A column of runs.csv: its name, its unit ("" when none) and what it holds.
struct MetricColumn {
  const char* name;
  const char* unit;
  const char* description;
};
// Every column, in order (runs.csv, `runs --format csv|json`).
const std::vector<MetricColumn>& RunColumns();
// The row's value of each column of RunColumns(), as CSV text ("" when not applicable, e.g. the
// prey-retrieval metrics of a SANET run or of a run that did not succeed).
std::vector<std::string> RunValues(const RunRow& row);
// Whether column `i` holds a number (JSON prints it unquoted).
bool RunColumnIsNumber(size_t i);

// The columns of robots.csv (one line per robot of each SUCCEEDED prey-retrieval run).
const std::vector<MetricColumn>& RobotColumns();
std::vector<std::vector<std::string>> RobotValues(const RunRow& row);

// "a,b" quoted per RFC 4180 when it holds a comma, a quote or a line break.
std::string CsvField(const std::string& value);
std::string CsvLine(const std::vector<std::string>& values);

}  // namespace dolsim::exports
