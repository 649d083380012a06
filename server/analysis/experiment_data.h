// Private to dolsim_analysis_service: an experiment's SUCCEEDED runs with their results, read
// once per call, and the helpers every analysis call shares (levels, formatting, field checks).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "dolsim/common/format.h"
#include "dolsim/common/strings.h"
#include "dolsim/stats/statistical_tests.h"
#include "dolsim/storage/database.h"
#include "dolsim/v1/analysis_service.pb.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::analysis_service::internal {

// ToAbsl (Debian's Abseil has its own absl::string_view) and FormatDouble come from common/.
using dolsim::FormatDouble;
using dolsim::ToAbsl;

struct RunData {
  storage::RunRow run;
  storage::RunResultRow result;  // robots ordered by robot
  // The run's levels of the spec's factors (FactorLevelsOf), in the spec's order; empty without
  // factors.
  std::vector<dolsim::v1::FactorLevel> levels;
};

// The one place the analysis reads a run's factor levels (sweeps, ExperimentSpec.factors), so that
// a change of how storage keeps them is one change here: the levels, and a text equal for runs at
// equal levels (the grouping key of factor cells).
std::vector<dolsim::v1::FactorLevel> FactorLevelsOf(const storage::RunRow& run);
const std::string& FactorKeyOf(const RunData& r);

struct ExperimentData {
  storage::ExperimentRow row;
  dolsim::v1::ExperimentSpec spec;
  std::vector<RunData> runs;  // SUCCEEDED, in run_index order
  int64_t runs_total = 0;
  double duration_s = 0;
  std::vector<std::string> policies;  // the spec's, as RestPolicy names, in spec order
};

// Reads the experiment, its spec and every SUCCEEDED run with its result. InvalidArgument for
// id < 1, NotFound for an unknown id, FailedPrecondition for a SANET experiment or one without
// SUCCEEDED runs (`call` names the RPC in messages).
absl::StatusOr<ExperimentData> LoadExperiment(storage::Database& db, int64_t experiment_id,
                                              std::string_view call);

// The level index of each of the spec's factors named by `named` ("path=value" each; -1 for a
// factor not named): spec::MatchFactorLevels, its errors naming `field`.
absl::StatusOr<std::vector<int>> NamedLevels(
    const ExperimentData& data, const google::protobuf::RepeatedPtrField<std::string>& named,
    std::string_view field);
// Whether the run is at every level of `indices` (from NamedLevels).
bool AtLevels(const ExperimentData& data, const RunData& r, const std::vector<int>& indices);
// The first run of each factor cell (the runs at one combination of the factors' levels) among
// the runs at `indices`, in run order; one entry without factors.
std::vector<const RunData*> FactorCells(const ExperimentData& data,
                                        const std::vector<int>& indices);
// " at policyOverrides.variableDelta.delta=0.005" ("" without levels), for labels and messages.
std::string AtLabel(const std::vector<dolsim::v1::FactorLevel>& levels);

// Groups of two experiments pair by instance only when instance k has the same prey schedule in
// both: the same seed and number of instances (spec/run_plan.h). InvalidArgument naming `field`,
// both experiments' seeds and instances otherwise.
absl::Status RequirePairedDesigns(const ExperimentData& a, const ExperimentData& b,
                                  std::string_view field);

// The spec's density level equal to `density` (relative 1e-12), if any.
std::optional<double> DensityLevel(const dolsim::v1::ExperimentSpec& spec, double density);
// "[a, b, c]" of the levels, for messages.
std::string Levels(const std::vector<std::string>& levels);
std::string DensityLevels(const dolsim::v1::ExperimentSpec& spec);
std::string GroupSizeLevels(const dolsim::v1::ExperimentSpec& spec);

// InvalidArgument "field: 'name' is not a policy of experiment N; allowed [...]" unless `name` is
// one of data.policies.
absl::Status RequirePolicy(const ExperimentData& data, const std::string& name,
                           std::string_view field);

// The mean rest time of a robot: T_l when set (ALLIANCE, Li), else 1 / P_l (Sec. 5.7).
double MeanRestS(double pl, double tl_s);

// The value of every robot of every given run at t_s (the P_l and T_l holding then), keyed by
// (run_id, robot): PlAtTime once per factor cell of the runs (built-in factors and levels).
struct RobotValue {
  double pl = 0;
  double tl_s = 0;  // NaN when not applicable
};
absl::StatusOr<std::map<std::pair<int64_t, int32_t>, RobotValue>> ValuesAt(
    storage::Database& db, const ExperimentData& data, const std::vector<const RunData*>& runs,
    double t_s);

// A TestResult as a TestOutcome (p_value_unadjusted = p_value).
dolsim::v1::TestOutcome ToProto(const stats::TestResult& r);

}  // namespace dolsim::analysis_service::internal
