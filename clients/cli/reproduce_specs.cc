#include "reproduce_specs.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"

namespace dolsim::cli {

const std::vector<EmbeddedSpec>& ReproduceSpecs() {
  // reproduce_specs.inc: {"name", "chapter", R"dolsim_spec(<file text>)dolsim_spec"}, ...
  static const std::vector<EmbeddedSpec> kSpecs = {
#include "reproduce_specs.inc"
  };
  return kSpecs;
}

int ScaledInstances(int instances, double scale) {
  const double scaled = std::round(instances * scale);  // half away from zero
  return static_cast<int>(std::clamp(scaled, 2.0, static_cast<double>(spec::kMaxInstances)));
}

absl::StatusOr<std::vector<ReproduceExperiment>> LoadReproduceExperiments(
    double scale, const std::vector<std::string>& chapters) {
  std::vector<ReproduceExperiment> out;
  for (const EmbeddedSpec& e : ReproduceSpecs()) {
    if (!chapters.empty() &&
        std::find(chapters.begin(), chapters.end(), e.chapter) == chapters.end()) {
      continue;
    }
    absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(e.json);
    if (!spec.ok()) {
      return absl::InvalidArgumentError("examples/" + std::string(e.name) +
                                        ".json: " + std::string(spec.status().message()));
    }
    spec->set_instances(ScaledInstances(spec->instances(), scale));
    if (const absl::Status valid = spec::ValidateSpec(*spec); !valid.ok()) {
      return absl::InvalidArgumentError("examples/" + std::string(e.name) + ".json at scale " +
                                        std::to_string(scale) + ": " +
                                        std::string(valid.message()));
    }
    out.push_back({std::string(e.name), std::string(e.chapter), *std::move(spec)});
  }
  return out;
}

int StaticPartner(const std::vector<ReproduceExperiment>& experiments, size_t i) {
  constexpr std::string_view kDynamic = "-dynamic";
  const std::string& name = experiments[i].name;
  if (name.size() <= kDynamic.size() ||
      name.compare(name.size() - kDynamic.size(), kDynamic.size(), kDynamic) != 0) {
    return -1;
  }
  const std::string partner = name.substr(0, name.size() - kDynamic.size()) + "-static";
  for (size_t j = 0; j < experiments.size(); ++j) {
    if (experiments[j].name == partner) return static_cast<int>(j);
  }
  return -1;
}

}  // namespace dolsim::cli
