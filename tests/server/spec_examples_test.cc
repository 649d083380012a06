// Every spec in examples/ parses, validates and expands into the runs the thesis describes.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"

namespace dolsim::spec {
namespace {

std::filesystem::path ExamplesDir() {
  // ctest sets DOLSIM_SOURCE_DIR; a direct run falls back to this file's place in the tree.
  const char* source = std::getenv("DOLSIM_SOURCE_DIR");
  if (source != nullptr && *source != '\0') return std::filesystem::path(source) / "examples";
  return std::filesystem::path(__FILE__).parent_path().parent_path().parent_path() / "examples";
}

v1::ExperimentSpec LoadExample(const std::string& name) {
  const std::filesystem::path path = ExamplesDir() / name;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot read " << path;
  std::stringstream text;
  text << in.rdbuf();
  const absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(text.str());
  EXPECT_TRUE(spec.ok()) << path << ": " << spec.status();
  if (!spec.ok()) return {};
  const absl::Status valid = ValidateSpec(*spec);
  EXPECT_TRUE(valid.ok()) << path << ": " << valid;
  return *spec;
}

TEST(ExamplesTest, EveryExampleParsesAndValidates) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(ExamplesDir())) {
    if (entry.path().extension() != ".json") continue;
    SCOPED_TRACE(entry.path().string());
    const v1::ExperimentSpec spec = LoadExample(entry.path().filename().string());
    EXPECT_FALSE(spec.name().empty());
    EXPECT_NE(spec.seed(), 0u);
    EXPECT_FALSE(ExpandRuns(spec).empty());
    // The canonical form reads back as the same spec.
    const absl::StatusOr<v1::ExperimentSpec> again = ParseSpecJson(CanonicalSpecJson(spec));
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(again->SerializeAsString(), spec.SerializeAsString());
    ++count;
  }
  EXPECT_GE(count, 5);
}

// Issue 14: VD against always-out beyond the thesis's nest, in the arena scaled with the group.
TEST(ExamplesTest, LargeGroupsGoTo200RobotsInAScaledArena) {
  const v1::ExperimentSpec spec = LoadExample("large-groups.json");
  EXPECT_TRUE(spec.foraging().arena_overrides().scale_arena_with_group());
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  EXPECT_EQ(runs.size(), 6u * 2 * 10);
  std::set<int> sizes;
  for (const RunPlan& r : runs) sizes.insert(r.foraging().group_size);
  EXPECT_EQ(sizes, (std::set<int>{8, 16, 32, 64, 128, 200}));
}

TEST(ExamplesTest, Ch4EfficiencyIs2000Runs) {
  const v1::ExperimentSpec spec = LoadExample("ch4-efficiency.json");
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  EXPECT_EQ(runs.size(), 5u * 4 * 2 * 50);
  std::map<std::tuple<int, double, std::string>, int> cells;
  std::set<uint64_t> run_seeds;
  for (const RunPlan& r : runs) {
    ++cells[{r.foraging().group_size, r.foraging().density, r.foraging().policy_name}];
    run_seeds.insert(r.run_seed);
    EXPECT_EQ(r.foraging().robot_name, "SBOT");
    EXPECT_EQ(r.foraging().fidelity_name, "PLANAR");
  }
  EXPECT_EQ(cells.size(), 40u);
  for (const auto& [cell, n] : cells) EXPECT_EQ(n, 50);
  EXPECT_EQ(run_seeds.size(), runs.size());
  // Paired design: instance k has one prey schedule across all 40 cells.
  std::map<int, std::set<uint64_t>> instance_seeds;
  for (const RunPlan& r : runs) instance_seeds[r.instance].insert(r.instance_seed);
  EXPECT_EQ(instance_seeds.size(), 50u);
  for (const auto& [k, seeds] : instance_seeds) EXPECT_EQ(seeds.size(), 1u) << k;
}

TEST(ExamplesTest, Ch4HeterogeneousIs15GroupsOf4) {
  const std::vector<RunPlan> runs = ExpandRuns(LoadExample("ch4-heterogeneous.json"));
  EXPECT_EQ(runs.size(), 15u * 50);
  std::set<std::vector<double>> groups;
  for (const RunPlan& r : runs) {
    EXPECT_EQ(r.foraging().speed_factors.size(), 4u);
    groups.insert(r.foraging().speed_factors);
  }
  EXPECT_EQ(groups.size(), 15u);
  EXPECT_EQ(*groups.begin(), (std::vector<double>{0.5, 0.7, 0.9, 1.1}));
}

TEST(ExamplesTest, OtherExamplesCounts) {
  EXPECT_EQ(ExpandRuns(LoadExample("ch4-dynamic.json")).size(), 4u * 50);
  EXPECT_EQ(ExpandRuns(LoadExample("ch5-comparison.json")).size(), 3u * 3 * 3 * 40);
  EXPECT_EQ(ExpandRuns(LoadExample("ch5-dynamic.json")).size(), 3u * 3 * 40);
}

TEST(ExamplesTest, Ch6SanetIsTheThesisSweep) {
  const v1::ExperimentSpec spec = LoadExample("ch6-sanet.json");
  ASSERT_TRUE(spec.has_sanet());
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  EXPECT_EQ(runs.size(), 3u * 3 * 40);  // 4/8/12 robots x 3 help densities x 40 (Sec. 6.7)
  EXPECT_EQ(RunDurationS(spec), 3600);
  EXPECT_EQ(runs.front().sanet().robots, 4);
  EXPECT_EQ(runs.back().sanet().robots, 12);
  EXPECT_EQ(runs.back().sanet().help_density, 50e-6);
  const v1::ExperimentSpec small = LoadExample("sanet-small.json");
  EXPECT_LE(ExpandRuns(small).size(), 4u);
  EXPECT_LE(RunDurationS(small), 600);
}

}  // namespace
}  // namespace dolsim::spec
