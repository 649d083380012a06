// The layering of docs/architecture.md, checked on the sources and on the build's link graph:
// - engine/ includes nothing of server/, storage/, proto/ (dolsim/v1), common/, gRPC, protobuf
//   or SQLite; engine/core includes no other engine library; engine/stats and engine/core
//   include nothing of ODE or of the simulations;
// - storage/ includes nothing of server/, engine/ or proto/, gRPC or protobuf;
// - common/ includes nothing above it (engine, storage, server, proto, gRPC, protobuf, SQLite);
// - dolsim_stats, dolsim_core, the *_model libraries, dolsim_spec(_core), the kinds' models
//   (dolsim_task_*_model, dolsim_task_models) and dolsim_analysis link no ODE (nothing above
//   engine/ links ODE unless it runs a simulation); a kind's model links neither the other kind's
//   nor storage nor gRPC; dolsim_storage and dolsim_common link no engine library, protobuf or
//   gRPC;
// - the Task seam: the kinds meet only through it (TaskKindsMeetOnlyThroughTheSeam).
// Includes are read from every .h/.cc file (#include lines only); links from the transitive
// closure CMake computed at configure time (link_closure.cmake -> DOLSIM_LINK_CLOSURES_PATH).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <utility>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

const fs::path kRoot = DOLSIM_SOURCE_DIR_PATH;

struct Include {
  std::string file;  // relative to the source root
  int line = 0;
  std::string target;  // what is between the quotes or angle brackets
};

// The includes of every source under `dir`, or of the file `dir`.
std::vector<Include> IncludesUnder(const std::string& dir) {
  static const std::regex kInclude(R"(^\s*#\s*include\s*[<"]([^">]+)[">])");
  std::vector<Include> out;
  const fs::path base = kRoot / dir;
  if (!fs::exists(base)) return out;
  std::vector<fs::path> files;
  if (fs::is_regular_file(base)) {
    files.push_back(base);
  } else {
    for (const auto& entry : fs::recursive_directory_iterator(base)) {
      if (entry.is_regular_file()) files.push_back(entry.path());
    }
  }
  for (const fs::path& file : files) {
    const std::string ext = file.extension().string();
    if (ext != ".h" && ext != ".cc" && ext != ".hpp" && ext != ".cpp") continue;
    std::ifstream in(file);
    std::string text;
    int n = 0;
    while (std::getline(in, text)) {
      ++n;
      std::smatch m;
      if (std::regex_search(text, m, kInclude)) {
        out.push_back({fs::relative(file, kRoot).string(), n, m[1].str()});
      }
    }
  }
  return out;
}

// Every include under `dir` whose target starts with one of `forbidden`.
std::vector<std::string> Violations(const std::string& dir,
                                    const std::vector<std::string>& forbidden) {
  std::vector<std::string> out;
  for (const Include& inc : IncludesUnder(dir)) {
    for (const std::string& prefix : forbidden) {
      if (inc.target.rfind(prefix, 0) == 0) {
        out.push_back(inc.file + ":" + std::to_string(inc.line) + ": #include " + inc.target);
      }
    }
  }
  return out;
}

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const std::string& x : v) s += "  " + x + "\n";
  return s;
}

const std::vector<std::string> kGrpcProtobufSqlite = {
    "grpc/", "grpcpp/", "grpc++/", "google/protobuf/", "google/api/", "sqlite3.h"};
const std::vector<std::string> kProject = {
    "server/", "storage/", "proto/", "clients/", "common/", "dolsim/v1/", "dolsim/spec/",
    "dolsim/storage/", "dolsim/service/", "dolsim/runner/", "dolsim/summary/", "dolsim/auth/",
    "dolsim/rest/", "dolsim/analysis/", "dolsim/analysis_service/", "dolsim/common/",
    "dolsim/tasks/"};
const std::vector<std::string> kEngine = {"dolsim/core/", "dolsim/ode/", "dolsim/stats/",
                                          "dolsim/foraging/", "dolsim/sanet/", "engine/",
                                          "foraging/", "sanet/", "ode/"};

std::vector<std::string> Concat(std::initializer_list<std::vector<std::string>> lists) {
  std::vector<std::string> out;
  for (const auto& l : lists) out.insert(out.end(), l.begin(), l.end());
  return out;
}

TEST(Layering, EngineIncludesNothingAboveIt) {
  const auto v = Violations("engine", Concat({kGrpcProtobufSqlite, kProject, {"absl/"}}));
  EXPECT_TRUE(v.empty()) << "engine/ must stand alone:\n" << Join(v);
}

TEST(Layering, StatsAndCoreIncludeNoOdeNorSimulation) {
  for (const char* dir : {"engine/stats", "engine/core"}) {
    std::vector<std::string> forbidden = {"ode/", "dolsim/ode/", "dolsim/foraging/",
                                          "dolsim/sanet/", "foraging/", "sanet/"};
    const auto v = Violations(dir, forbidden);
    EXPECT_TRUE(v.empty()) << dir << " must not include ODE or the simulations:\n" << Join(v);
  }
  const auto core = Violations("engine/core", {"dolsim/stats/", "Eigen/", "boost/"});
  EXPECT_TRUE(core.empty()) << "engine/core is header-only with no dependencies:\n" << Join(core);
  // The public headers of stats include neither Eigen nor Boost (server code includes them).
  const auto headers = Violations("engine/stats/include", {"Eigen/", "boost/"});
  EXPECT_TRUE(headers.empty()) << Join(headers);
}

TEST(Layering, ModelLibrariesIncludeNoOde) {
  // dolsim_foraging_model and dolsim_sanet_model: their public headers and sources.
  for (const char* file : {"engine/foraging/include", "engine/sanet/include"}) {
    const auto v = Violations(file, {"ode/", "dolsim/ode/"});
    EXPECT_TRUE(v.empty()) << Join(v);
  }
}

TEST(Layering, StorageIncludesNoServerEngineOrProto) {
  const auto v = Violations("storage", Concat({{"grpc/", "grpcpp/", "google/protobuf/", "server/",
                                                "engine/", "proto/", "dolsim/v1/",
                                                "dolsim/spec/", "dolsim/service/",
                                                "dolsim/runner/", "dolsim/summary/",
                                                "dolsim/analysis/", "dolsim/auth/",
                                                "dolsim/tasks/"},
                                               {"dolsim/core/", "dolsim/ode/", "dolsim/stats/",
                                                "dolsim/foraging/", "dolsim/sanet/"}}));
  EXPECT_TRUE(v.empty()) << "storage/ must stand alone:\n" << Join(v);
}

TEST(Layering, CommonIncludesNothingAboveIt) {
  std::vector<std::string> forbidden = Concat({kGrpcProtobufSqlite, kEngine});
  for (const std::string& p : kProject) {
    if (p != "common/" && p != "dolsim/common/") forbidden.push_back(p);
  }
  const auto v = Violations("common", forbidden);
  EXPECT_TRUE(v.empty()) << "common/ is below server/ and storage/:\n" << Join(v);
}

// The Task seam (server/tasks/): each kind's folder includes nothing of another kind's folder,
// nothing outside server/tasks/ includes a kind's private header (the layers above reach a kind
// only through dolsim/tasks/task.h, dolsim/tasks/model.h and their registries), a kind's model
// (<kind>_model.*: validation and expansion) includes nothing of the run part (task.h, storage,
// the service protos, gRPC, ODE), and server/spec reaches the seam only through the models:
// ValidateSpec and ExpandRuns (validate.cc, run_plan.cc: dolsim_spec) include dolsim/tasks/model.h,
// the rest of server/spec (dolsim_spec_core, which the models use) nothing of the seam.
TEST(Layering, TaskKindsMeetOnlyThroughTheSeam) {
  const std::vector<std::string> kinds = {"foraging", "sanet"};
  for (const std::string& kind : kinds) {
    std::vector<std::string> others;
    for (const std::string& other : kinds) {
      if (other == kind) continue;
      // Its folder, its engine library and its adapter.
      for (const std::string& prefix :
           {other + "/", "dolsim/" + other + "/", "dolsim/spec/" + other + "_adapter.h"}) {
        others.push_back(prefix);
      }
    }
    const auto v = Violations("server/tasks/" + kind, others);
    EXPECT_TRUE(v.empty()) << "server/tasks/" << kind << " includes another kind:\n" << Join(v);
    for (const char* ext : {".h", ".cc"}) {
      const std::string model = "server/tasks/" + kind + "/" + kind + "_model" + ext;
      ASSERT_TRUE(fs::exists(kRoot / model)) << model;
      const auto m = Violations(model, {"grpc/", "grpcpp/", "grpc++/", "sqlite3.h",
                                        "dolsim/tasks/task.h", "dolsim/storage/",
                                        "dolsim/v1/service", "dolsim/runner/", "ode/",
                                        "dolsim/ode/", kind + "/" + kind + "_task.h"});
      EXPECT_TRUE(m.empty()) << model << " is the model only (no run, no storage):\n" << Join(m);
    }
  }
  for (const char* dir : {"server/spec", "server/runner", "server/service", "server/workers",
                          "server/summary", "server/analysis", "server/export", "server/rest",
                          "server/dolsimd", "clients", "storage", "engine", "common"}) {
    const auto v = Violations(dir, {"foraging/foraging_task.h", "sanet/sanet_task.h",
                                    "foraging/foraging_model.h", "sanet/sanet_model.h",
                                    "server/tasks/"});
    EXPECT_TRUE(v.empty()) << dir << " reaches a kind past the seam:\n" << Join(v);
  }
  const auto spec = Violations("server/spec", {"dolsim/tasks/task.h", "dolsim/runner/"});
  EXPECT_TRUE(spec.empty()) << "server/spec is below the run part of the seam:\n" << Join(spec);
  for (const Include& inc : IncludesUnder("server/spec")) {
    if (inc.target.rfind("dolsim/tasks/", 0) != 0) continue;
    const bool whole_spec_call =
        inc.file == "server/spec/validate.cc" || inc.file == "server/spec/run_plan.cc";
    EXPECT_TRUE(whole_spec_call && inc.target == "dolsim/tasks/model.h")
        << inc.file << ":" << inc.line << ": #include " << inc.target
        << " (only ValidateSpec and ExpandRuns dispatch to the kinds' models; the models use the "
           "rest of server/spec)";
  }
}

// target -> its transitive link closure.
std::map<std::string, std::set<std::string>> LinkClosures() {
  std::map<std::string, std::set<std::string>> out;
  std::ifstream in(DOLSIM_LINK_CLOSURES_PATH);
  std::string line;
  while (std::getline(in, line)) {
    const size_t colon = line.find(": ");
    if (colon == std::string::npos) continue;
    std::set<std::string>& deps = out[line.substr(0, colon)];
    std::stringstream rest(line.substr(colon + 2));
    std::string dep;
    while (std::getline(rest, dep, ';')) {
      if (!dep.empty()) deps.insert(dep);
    }
  }
  return out;
}

bool LinksOde(const std::set<std::string>& deps) {
  for (const std::string& d : deps) {
    if (d == "dolsim_ode" || d == "PkgConfig::ODE" || d == "ode" || d == "dolsim_foraging" ||
        d == "dolsim_sanet" || d.find("libode") != std::string::npos) {
      return true;
    }
  }
  return false;
}

TEST(Layering, LinkGraph) {
  const auto closures = LinkClosures();
  ASSERT_FALSE(closures.empty()) << "no link closures in " << DOLSIM_LINK_CLOSURES_PATH;
  for (const char* t : {"dolsim_stats", "dolsim_foraging_model", "dolsim_sanet_model",
                        "dolsim_spec_core", "dolsim_spec", "dolsim_task_models",
                        "dolsim_task_foraging_model", "dolsim_task_sanet_model",
                        "dolsim_summary", "dolsim_analysis", "dolsim_common", "dolsim_storage"}) {
    auto it = closures.find(t);
    if (it == closures.end()) continue;  // targets not built in this configuration
    EXPECT_FALSE(LinksOde(it->second)) << t << " links ODE (it runs no simulation)";
  }
  // The kinds' models (validation, expansion): no storage, no gRPC, not the other kind's model,
  // and not the run part of the seam. (Both reach the engine's two *_model libraries through
  // server/spec's core, whose adapters and cost estimate cover both kinds.)
  for (const auto& [model, other] :
       std::vector<std::pair<std::string, std::string>>{
           {"dolsim_task_foraging_model", "sanet"}, {"dolsim_task_sanet_model", "foraging"}}) {
    auto it = closures.find(model);
    ASSERT_NE(it, closures.end()) << model << " is missing from " << DOLSIM_LINK_CLOSURES_PATH;
    for (const std::string& d :
         {"dolsim_task_" + other + "_model", "dolsim_" + other, std::string("dolsim_tasks"),
          std::string("dolsim_storage"), std::string("dolsim_grpc_proto"),
          std::string("SQLite::SQLite3")}) {
      EXPECT_EQ(it->second.count(d), 0u) << model << " links " << d;
    }
  }
  for (const char* t : {"dolsim_spec_core", "dolsim_spec", "dolsim_task_models"}) {
    auto it = closures.find(t);
    if (it == closures.end()) continue;
    for (const char* d :
         {"dolsim_tasks", "dolsim_storage", "dolsim_grpc_proto", "SQLite::SQLite3"}) {
      EXPECT_EQ(it->second.count(d), 0u) << t << " links " << d;
    }
  }
  // server/spec's core is below the kinds' models: it links none of them.
  if (auto it = closures.find("dolsim_spec_core"); it != closures.end()) {
    for (const char* d : {"dolsim_task_models", "dolsim_task_foraging_model",
                          "dolsim_task_sanet_model", "dolsim_spec"}) {
      EXPECT_EQ(it->second.count(d), 0u) << "dolsim_spec_core links " << d;
    }
  }
  for (const char* t : {"dolsim_stats", "dolsim_core", "dolsim_ode", "dolsim_foraging",
                        "dolsim_sanet", "dolsim_foraging_model", "dolsim_sanet_model",
                        "dolsim_storage", "dolsim_common"}) {
    auto it = closures.find(t);
    if (it == closures.end()) continue;
    for (const std::string& d : it->second) {
      EXPECT_TRUE(d.find("protobuf") == std::string::npos && d.find("gRPC") == std::string::npos &&
                  d.find("dolsim_proto") == std::string::npos &&
                  d.find("dolsim_grpc_proto") == std::string::npos)
          << t << " links " << d;
    }
  }
  for (const char* t : {"dolsim_storage", "dolsim_common"}) {
    auto it = closures.find(t);
    if (it == closures.end()) continue;
    for (const char* engine : {"dolsim_core", "dolsim_stats", "dolsim_ode", "dolsim_foraging",
                               "dolsim_sanet", "dolsim_foraging_model", "dolsim_sanet_model"}) {
      EXPECT_EQ(it->second.count(engine), 0u) << t << " links " << engine;
    }
  }
  for (const char* t : {"dolsim_stats", "dolsim_core", "dolsim_foraging", "dolsim_sanet",
                        "dolsim_common"}) {
    auto it = closures.find(t);
    if (it == closures.end()) continue;
    EXPECT_EQ(it->second.count("SQLite::SQLite3"), 0u) << t << " links SQLite";
  }
}

}  // namespace
