// Spec JSON -> strict JSON check and protobuf's JSON mapping (ParseSpecJson) -> ValidateSpec ->
// CheckCost (dolsimd's default ceilings) -> ExpandRuns -> the engine adapters, on every input.
// Besides "no crash, no leak, no UB", it checks what the service relies on:
// - every refusal is InvalidArgument with a message;
// - a parsed spec's canonical JSON parses back to the same message;
// - the cost estimate's run count is the expansion's size, and run_index is 0..n-1;
// - every plan's factors are within the validated ranges.
// Harness bound (not a property of the code): specs whose expansion is over kMaxFuzzRuns runs are
// only estimated, not expanded, to keep each input within milliseconds; CheckCost has already
// bounded them (--max-runs-per-experiment, 1e5).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "fuzz_check.h"

namespace {

constexpr int64_t kMaxFuzzRuns = 2048;

std::string Serialized(const dolsim::v1::ExperimentSpec& spec) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.SetSerializationDeterministic(true);
  spec.SerializeToCodedStream(&coded);
  coded.Trim();
  return out;
}

void CheckRefusal(const absl::Status& s) {
  FUZZ_CHECK(s.code() == absl::StatusCode::kInvalidArgument, s.ToString());
  FUZZ_CHECK(!s.message().empty(), "empty message");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace spec = dolsim::spec;
  const std::string_view json(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<dolsim::v1::ExperimentSpec> parsed = spec::ParseSpecJson(json);
  if (!parsed.ok()) {
    CheckRefusal(parsed.status());
    return 0;
  }
  // What is stored is the canonical JSON; reading it back must give the same spec.
  const std::string canonical = spec::CanonicalSpecJson(*parsed);
  absl::StatusOr<dolsim::v1::ExperimentSpec> again = spec::ParseSpecJson(canonical);
  FUZZ_CHECK(again.ok(), again.status().ToString() + "\n  canonical: " + canonical);
  FUZZ_CHECK(Serialized(*again) == Serialized(*parsed), canonical);

  if (absl::Status s = spec::ValidateSpec(*parsed); !s.ok()) {
    CheckRefusal(s);
    return 0;
  }
  if (absl::Status s = spec::CheckCost(*parsed, spec::CostLimits{}); !s.ok()) {
    CheckRefusal(s);
    return 0;
  }
  const spec::CostEstimate cost = spec::EstimateCost(*parsed);
  FUZZ_CHECK(cost.runs >= 1, std::to_string(cost.runs));
  FUZZ_CHECK(std::isfinite(cost.physics_steps_per_run) && cost.physics_steps_per_run >= 0,
             std::to_string(cost.physics_steps_per_run));
  FUZZ_CHECK(std::isfinite(spec::RunDurationS(*parsed)) && spec::RunDurationS(*parsed) > 0,
             std::to_string(spec::RunDurationS(*parsed)));
  if (cost.runs > kMaxFuzzRuns) return 0;

  const std::vector<spec::RunPlan> plans = spec::ExpandRuns(*parsed);
  FUZZ_CHECK(static_cast<int64_t>(plans.size()) == cost.runs,
             std::to_string(plans.size()) + " plans, estimate " + std::to_string(cost.runs));
  for (size_t i = 0; i < plans.size(); ++i) {
    const spec::RunPlan& p = plans[i];
    FUZZ_CHECK(p.run_index == static_cast<int>(i), std::to_string(p.run_index));
    FUZZ_CHECK(p.instance >= 0 && p.instance < parsed->instances(), std::to_string(p.instance));
    if (parsed->has_sanet()) {
      FUZZ_CHECK(p.kind() == spec::RunKind::kSanet, "kind");
      const dolsim::sanet::SanetRunConfig c = spec::ToSanetRunConfig(*parsed, p);
      FUZZ_CHECK(c.duration_s == spec::RunDurationS(*parsed), std::to_string(c.duration_s));
    } else {
      FUZZ_CHECK(p.kind() == spec::RunKind::kForaging, "kind");
      const spec::ForagingFactors& f = p.foraging();
      FUZZ_CHECK(f.group_size >= 1 && f.group_size <= spec::kMaxGroupSize,
                 std::to_string(f.group_size));
      FUZZ_CHECK(f.speed_factors.empty() ||
                     static_cast<int>(f.speed_factors.size()) == f.group_size,
                 std::to_string(f.speed_factors.size()));
      const dolsim::foraging::ForagingRunConfig c = spec::ToForagingRunConfig(*parsed, p);
      FUZZ_CHECK(c.group_size == f.group_size, std::to_string(c.group_size));
      FUZZ_CHECK(c.duration_s == spec::RunDurationS(*parsed), std::to_string(c.duration_s));
    }
  }
  return 0;
}
