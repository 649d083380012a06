// Bit-identity of every example, for refactors (issue 11, "Done means"): each spec in examples/
// goes through the same path as a stored run (parse, validate, expand, the adapter to the engine's
// config, RunForaging / RunSanet), at a reduced scale, and an FNV-1a hash over every field of the
// run's result and of every trace record it sends to the sink is compared with the value checked
// into tests/data/example-hashes.txt.
//
// Scale: one instance (k = 0) of every factor cell. Foraging runs are cut to 600 s, with density
// changes moved by the same factor so that they still happen, and groups larger than 20 robots
// (large-groups.json, up to 200) to 600 x 20 / G s, the robot-seconds of 20 robots; SANET runs keep their full duration
// (3600 s for ch6-sanet: help requests are rare, and the help protocol is what a shorter run would
// miss). About 10 s on one core.
//
// The values hold for one platform: they were recorded on x86-64 with FMA and AVX2, Debian 12,
// GCC 12.2, glibc 2.36 (glibc picks its exp / log / pow variants by CPU). On another platform,
// record them on a commit known to be good before refactoring.
//
// A change that is meant to change results (a new default, a fixed model bug) updates the file:
//   DOLSIM_UPDATE_EXAMPLE_HASHES=1 build/tests/spec_tests --gtest_filter='ExampleHashes*'
// and says so in its commit message. A refactor must never need that.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "tests/common/fnv_hash.h"

namespace dolsim::spec {
namespace {

constexpr double kForagingDurationS = 600;
constexpr int kFullDurationRobots = 20;  // larger groups run shorter (the same robot-seconds)

std::filesystem::path SourceDir() {
#ifdef DOLSIM_SOURCE_DIR_PATH
  return DOLSIM_SOURCE_DIR_PATH;
#else
  return std::filesystem::path(__FILE__).parent_path().parent_path().parent_path();
#endif
}
std::filesystem::path HashesFile() { return SourceDir() / "tests" / "data" / "example-hashes.txt"; }

std::vector<std::string> ExampleNames() {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(SourceDir() / "examples")) {
    if (entry.path().extension() == ".json") names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

// FNV-1a, 64 bits, over the bytes of each value in turn (never over a struct with padding).
using Hasher = test_hash::Fnv1a;

class ForagingHashSink : public foraging::RunSink {
 public:
  explicit ForagingHashSink(Hasher* h) : h_(h) {}
  void OnPlChanges(std::span<const foraging::PlChange> changes) override {
    for (const foraging::PlChange& c : changes) {
      h_->Mix(uint8_t{1});
      h_->Mix(c.t_s);
      h_->Mix(c.robot);
      h_->Mix(c.pl);
      h_->Mix(c.tl_s);
    }
  }
  void OnStateTransitions(std::span<const foraging::StateTransition> transitions) override {
    for (const foraging::StateTransition& t : transitions) {
      h_->Mix(uint8_t{2});
      h_->Mix(t.t_s);
      h_->Mix(t.robot);
      h_->Mix(t.from);
      h_->Mix(t.to);
    }
  }

 private:
  Hasher* h_;
};

class SanetHashSink : public sanet::SanetSink {
 public:
  explicit SanetHashSink(Hasher* h) : h_(h) {}
  void OnEntropy(std::span<const sanet::EntropySample> samples) override {
    for (const sanet::EntropySample& e : samples) {
      h_->Mix(uint8_t{3});
      h_->Mix(e.t_s);
      h_->Mix(e.single_linkage);
      h_->Mix(e.balch_cu);
    }
  }
  void OnTaskSnapshots(std::span<const sanet::TaskSnapshot> snapshots) override {
    for (const sanet::TaskSnapshot& s : snapshots) {
      h_->Mix(uint8_t{4});
      h_->Mix(s.t_s);
      h_->Mix(s.agent);
      h_->Mix(s.kind);
      h_->Mix(s.x_m);
      h_->Mix(s.y_m);
      for (double p : s.p) h_->Mix(p);
    }
  }

 private:
  Hasher* h_;
};

uint64_t ForagingRunHash(const v1::ExperimentSpec& spec, const RunPlan& plan) {
  Hasher h;
  ForagingHashSink sink(&h);
  const foraging::RunResult r = foraging::RunForaging(ToForagingRunConfig(spec, plan), &sink);
  h.Mix(r.prey_appeared);
  h.Mix(r.prey_retrieved);
  h.Mix(r.group_duty_time_s);
  h.Mix(r.efficiency);
  h.Mix(r.simulated_s);
  h.Mix(r.cancelled);
  h.Mix(r.robots.size());
  for (const foraging::RobotResult& rr : r.robots) {
    h.Mix(rr.robot);
    h.Mix(rr.speed_factor);
    h.Mix(rr.retrieved);
    h.Mix(rr.failures);
    h.Mix(rr.duty_time_s);
    h.Mix(rr.final_pl);
    h.Mix(rr.final_mean_rest_s);
    h.Mix(rr.final_class);
  }
  return h.hash();
}

uint64_t SanetRunHash(const v1::ExperimentSpec& spec, const RunPlan& plan) {
  Hasher h;
  SanetHashSink sink(&h);
  const sanet::SanetRunResult r = sanet::RunSanet(ToSanetRunConfig(spec, plan), &sink);
  h.Mix(r.motes);
  h.Mix(r.robots);
  h.Mix(r.simulated_s);
  h.Mix(r.cancelled);
  h.Mix(r.events);
  h.Mix(r.lower_bound);
  h.Mix(r.upper_bound_estimate);
  h.Mix(r.final_entropy);
  for (const sanet::PacketCounters& c : r.packets) {
    h.Mix(c.originated);
    h.Mix(c.transmissions);
    h.Mix(c.delivered_to_base);
    h.Mix(c.filtered);
    h.Mix(c.route_failures);
    h.Mix(c.mac_drops);
    h.Mix(c.collisions);
  }
  h.Mix(r.delivery_ratio);
  h.Mix(r.help_raised);
  h.Mix(r.help_served);
  h.Mix(r.help_served_ratio);
  h.Mix(r.median_time_to_serve_s);
  h.Mix(r.help.size());
  for (const sanet::HelpRecord& rec : r.help) {
    h.Mix(rec.mote);
    h.Mix(rec.raised_s);
    h.Mix(rec.served_s);
    h.Mix(rec.robot);
  }
  h.Mix(r.final_p.size());
  for (const auto& p : r.final_p) {
    for (double v : p) h.Mix(v);
  }
  return h.hash();
}

v1::ExperimentSpec LoadScaled(const std::string& name) {
  std::ifstream in(SourceDir() / "examples" / name);
  std::stringstream text;
  text << in.rdbuf();
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(text.str());
  EXPECT_TRUE(spec.ok()) << name << ": " << spec.status();
  if (!spec.ok()) return {};
  int largest = 0;
  if (spec->has_foraging()) {
    for (int g : spec->foraging().group_sizes()) largest = std::max(largest, g);
  }
  const double duration =
      largest > kFullDurationRobots ? kForagingDurationS * kFullDurationRobots / largest
                                    : kForagingDurationS;
  if (spec->has_foraging() && spec->foraging().duration_s() > duration) {
    v1::ForagingSpec& f = *spec->mutable_foraging();
    const double factor = duration / f.duration_s();
    f.set_duration_s(duration);
    for (v1::DensityChange& c : *f.mutable_density_changes()) c.set_at_s(c.at_s() * factor);
  }
  const absl::Status valid = ValidateSpec(*spec);
  EXPECT_TRUE(valid.ok()) << name << ": " << valid;
  return *spec;
}

// "<example> <run_index> <hash as 16 hex digits>" per line; '#' starts a comment.
std::map<std::string, std::map<int, std::string>> ReadExpected() {
  std::map<std::string, std::map<int, std::string>> expected;
  std::ifstream in(HashesFile());
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string example, hash;
    int run = -1;
    if (fields >> example >> run >> hash) expected[example][run] = hash;
  }
  return expected;
}

std::string Hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

std::string CellName(const RunPlan& p) {
  std::ostringstream s;
  if (p.kind() == RunKind::kSanet) {
    s << "robots=" << p.sanet().robots << " help=" << p.sanet().help_density;
  } else {
    const ForagingFactors& f = p.foraging();
    s << "group=" << f.group_size << " density=" << f.density << " " << f.policy_name;
    if (f.speed_group >= 0) s << " speed_group=" << f.speed_group;
  }
  if (!p.factor_levels.empty()) s << " " << FactorLevelsLabel(p.factor_levels);
  return s.str();
}

class ExampleHashes : public ::testing::TestWithParam<std::string> {};

TEST_P(ExampleHashes, EveryCellIsBitIdentical) {
  ode::GlobalInit();
  ode::ThreadInit();
  const std::string name = GetParam();
  const v1::ExperimentSpec spec = LoadScaled(name);
  const std::vector<RunPlan> plans = ExpandRuns(spec, 1);
  ASSERT_FALSE(plans.empty());
  std::vector<std::string> lines;
  const auto expected = ReadExpected();
  const auto it = expected.find(name);
  const bool update = std::getenv("DOLSIM_UPDATE_EXAMPLE_HASHES") != nullptr;
  if (!update) {
    ASSERT_NE(it, expected.end()) << name << " has no hashes in " << HashesFile()
                                  << " (DOLSIM_UPDATE_EXAMPLE_HASHES=1 writes them)";
    EXPECT_EQ(it->second.size(), plans.size()) << name << ": the expansion changed";
  }
  for (const RunPlan& plan : plans) {
    const uint64_t hash = plan.kind() == RunKind::kSanet ? SanetRunHash(spec, plan)
                                                       : ForagingRunHash(spec, plan);
    lines.push_back(name + " " + std::to_string(plan.run_index) + " " + Hex(hash) + "  # " +
                    CellName(plan));
    if (update) continue;
    const auto run = it->second.find(plan.run_index);
    ASSERT_NE(run, it->second.end()) << name << " run " << plan.run_index;
    EXPECT_EQ(Hex(hash), run->second) << name << " run " << plan.run_index << " (" << CellName(plan)
                                      << ") differs from " << HashesFile();
  }
  ode::ThreadCleanup();
  if (!update) return;
  // Rewrite this example's lines, keeping the others'.
  std::vector<std::string> kept;
  {
    std::ifstream in(HashesFile());
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind(name + " ", 0) != 0) kept.push_back(line);
    }
  }
  if (kept.empty()) {
    kept.push_back("# FNV-1a of each example's runs at test scale (spec_example_hashes_test.cc).");
    kept.push_back("# <example> <run_index> <hash>  # <cell>");
  }
  kept.insert(kept.end(), lines.begin(), lines.end());
  std::vector<std::string> header, body;
  for (const std::string& l : kept) (l.rfind('#', 0) == 0 ? header : body).push_back(l);
  std::stable_sort(body.begin(), body.end(), [](const std::string& a, const std::string& b) {
    const std::string ea = a.substr(0, a.find(' ')), eb = b.substr(0, b.find(' '));
    if (ea != eb) return ea < eb;
    return std::stoi(a.substr(ea.size() + 1)) < std::stoi(b.substr(eb.size() + 1));
  });
  std::ofstream out(HashesFile(), std::ios::trunc);
  for (const std::string& l : header) out << l << '\n';
  for (const std::string& l : body) out << l << '\n';
}

INSTANTIATE_TEST_SUITE_P(Examples, ExampleHashes, ::testing::ValuesIn(ExampleNames()),
                         [](const ::testing::TestParamInfo<std::string>& param) {
                           std::string n = param.param.substr(0, param.param.size() - 5);
                           for (char& c : n) {
                             if (c == '-' || c == '.') c = '_';
                           }
                           return n;
                         });

}  // namespace
}  // namespace dolsim::spec
