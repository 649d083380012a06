// The thesis's experiments that `dolsim reproduce` runs: the spec files of examples/, embedded at
// build time (CMake reads them into reproduce_specs.inc; a test checks the copies equal the
// files), and the scaling of their instance counts.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::cli {

struct EmbeddedSpec {
  std::string_view name;     // the file's stem, e.g. "ch4-efficiency"
  std::string_view chapter;  // "ch4", "ch5" or "ch6"
  std::string_view json;     // the file's text
};

// Every experiment, in the order they are submitted (most expensive first, so the queue's tail is
// short runs and the ETA settles early).
const std::vector<EmbeddedSpec>& ReproduceSpecs();

// Instances at `scale`: round(instances * scale) half away from zero, at least 2 (a cell needs two
// instances for an interval and for the paired tests), at most the spec's kMaxInstances.
// REQUIRES: scale > 0.
int ScaledInstances(int instances, double scale);

struct ReproduceExperiment {
  std::string name;     // EmbeddedSpec::name
  std::string chapter;
  dolsim::v1::ExperimentSpec spec;  // parsed, validated, instances scaled
};

// The specs of `chapters` (empty: all), parsed, validated and scaled. An error names the spec.
absl::StatusOr<std::vector<ReproduceExperiment>> LoadReproduceExperiments(
    double scale, const std::vector<std::string>& chapters);

// The index in `experiments` of the static experiment that gives Fig. 4.16's third bar for
// experiments[i] (a group at the final density from the start, Sec. 4.11): "chN-static" for
// "chN-dynamic" when both are in the list; -1 for every other experiment or when it is absent.
int StaticPartner(const std::vector<ReproduceExperiment>& experiments, size_t i);

}  // namespace dolsim::cli
