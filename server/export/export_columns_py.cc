// dolsim_export_columns OUT.py: writes the export's column lists (run_metrics.h's RunColumns and
// RobotColumns, experiment_export.h's TraceFiles) as a Python module, for the Python client's
// Client.export (clients/python/dolsim/export.py). Run at build time (clients/python/
// CMakeLists.txt): the lists are written once, here in C++, and the client cannot drift.
#include <cstdio>
#include <string>
#include <vector>

#include "dolsim/export/experiment_export.h"
#include "dolsim/export/run_metrics.h"

namespace {

// A Python string literal of UTF-8 text (JSON's escapes are Python's for these).
std::string Quote(const char* s) {
  std::string out = "\"";
  for (const char* p = s; *p != '\0'; ++p) {
    const unsigned char c = static_cast<unsigned char>(*p);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

std::string Columns(const std::vector<dolsim::exports::MetricColumn>& columns,
                    const char* indent) {
  std::string out = "[\n";
  for (const auto& c : columns) {
    out += std::string(indent) + "    (" + Quote(c.name) + ", " + Quote(c.unit) + ", " +
           Quote(c.description) + "),\n";
  }
  return out + indent + "]";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.py\n", argv[0]);
    return 2;
  }
  std::string py =
      "\"\"\"The columns of an experiment's export, generated at build time from the server's\n"
      "lists (server/export/run_metrics.cc, experiment_export.cc) by dolsim_export_columns:\n"
      "do not edit.\"\"\"\n\n"
      "# (name, unit, what) of runs.csv.\n"
      "RUN_COLUMNS = " +
      Columns(dolsim::exports::RunColumns(), "") +
      "\n# (name, unit, what) of robots.csv.\nROBOT_COLUMNS = " +
      Columns(dolsim::exports::RobotColumns(), "") +
      "\n# file, ExportTrace kind, SANET?, columns after run_id, what.\nTRACE_FILES = [\n";
  for (const dolsim::exports::TraceFile& t : dolsim::exports::TraceFiles()) {
    py += "    (" + Quote(t.file) + ", " +
          Quote(dolsim::v1::ExportTraceRequest::Kind_Name(t.kind).c_str()) + ", " +
          (t.sanet ? "True" : "False") + ",\n     " + Columns(t.columns, "     ") + ",\n     " +
          Quote(t.about) + "),\n";
  }
  py += "]\n";
  std::FILE* f = std::fopen(argv[1], "w");
  if (f == nullptr || std::fwrite(py.data(), 1, py.size(), f) != py.size() || std::fclose(f) != 0) {
    std::perror(argv[1]);
    return 1;
  }
  return 0;
}
