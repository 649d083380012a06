// The one adapter from the protobuf spec to the engine's config structs: the engine never sees
// protobuf.
#pragma once

#include <string>

#include "dolsim/foraging/foraging_config.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

// The engine config of one run: DefaultRobotModel(spec robot) and the struct defaults, with every
// override the spec sets applied, then the run's factor values and seeds from `plan`.
// REQUIRES: ValidateSpec(spec).ok(); plan comes from ExpandRuns(spec, ...).
dolsim::foraging::ForagingRunConfig ToForagingRunConfig(const dolsim::v1::ExperimentSpec& spec,
                                                        const RunPlan& plan);

// The robot model of the spec: DefaultRobotModel(f.robot()) with the robot overrides applied.
// REQUIRES: f.robot() is SBOT or MINDSBOT.
dolsim::foraging::RobotModel ToRobotModel(const dolsim::v1::ForagingSpec& f);

// The arena a run of `group_size` robots gets: the struct defaults with the spec's arena
// overrides, scaled by ScaleArenaForGroup when arenaOverrides.scaleArenaWithGroup is set.
dolsim::foraging::ArenaParams ToArenaParams(const dolsim::v1::ForagingSpec& f, int group_size);

// The spec's class thresholds over the engine's defaults (the classes and the most active robots
// of the engine's result, the summary and the analysis service). REQUIRES: validated.
dolsim::foraging::ClassThresholds ToClassThresholds(const dolsim::v1::ClassThresholds& thresholds);

// Enum mappings (REQUIRES: a valid, specified value; PHYSICS_UNSPECIFIED maps to kPlanar).
dolsim::foraging::RobotKind ToRobotKind(dolsim::v1::RobotModel robot);
dolsim::foraging::Fidelity ToFidelity(dolsim::v1::Physics physics);
// Not WHEELED_DRIVE_UNSPECIFIED (the robot model's default; ToForagingRunConfig keeps it).
dolsim::foraging::WheeledDrive ToWheeledDrive(dolsim::v1::WheeledDrive drive);
dolsim::foraging::PolicyKind ToPolicyKind(dolsim::v1::RestPolicy policy);
// The kind of a policy by its RestPolicy name, as storage holds it ("ALLIANCE"); an unknown name
// (never stored from a valid spec) maps to kVariableDelta.
dolsim::foraging::PolicyKind ToPolicyKind(const std::string& name);

}  // namespace dolsim::spec
