// The adapter from the protobuf SANET spec to the engine's config structs (mirrors
// foraging_adapter.h): the engine never sees protobuf.
#pragma once

#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

// The engine config of one SANET run: the struct defaults (sanet_config.h), with every override
// the spec sets applied, then the run's factors (robots, help density), duration and seeds from
// `plan`. REQUIRES: ValidateSpec(spec).ok(), spec.has_sanet(); plan from ExpandRuns(spec, ...).
dolsim::sanet::SanetRunConfig ToSanetRunConfig(const dolsim::v1::ExperimentSpec& spec,
                                               const RunPlan& plan);

// Enum mappings; the *_UNSPECIFIED values map to the engine default (kUnitDisk, kSingleLinkage).
dolsim::sanet::PropagationModel ToPropagationModel(dolsim::v1::PropagationModel m);
dolsim::sanet::EntropyMethod ToEntropyMethod(dolsim::v1::EntropyMethod m);

}  // namespace dolsim::spec
