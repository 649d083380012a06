// What an experiment costs, estimated from its spec before anything is expanded or stored, and the
// ceilings a server (dolsimd) or a local run (`dolsim sim`) refuses it beyond.
//
// The estimate is arithmetic on the spec: no run is expanded. Physics steps are ODE world steps of
// one run (duration / physics step, both kinds); a foraging step of G > 20 robots (the thesis's
// nest) counts G / 20 steps, its cost being flat per robot. SANET events are the discrete-event kernel's events
// of one run, estimated from its periodic sources (hellos, task selections with the expected
// task's packets over the grid, help requests, robot physics and control, measurements); the model
// and its calibration against a measured run are in cost.cc (SanetEvents).
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

struct CostLimits {
  // ODE world steps one run may take. Default 5e7: the longest allowed run (durationS 1e6) at the
  // default 20 ms step, 100 times the thesis's 10 000 s runs.
  double max_physics_steps_per_run = 5e7;
  // SANET kernel events one run may take (estimate). Default 5e9: about 450 times the estimate of
  // the thesis's 3600 s runs with 12 robots (1.1e7; 1.5e6 measured), so that the longest allowed
  // run (1e6 s) at the defaults passes.
  double max_events_per_run = 5e9;
  // Runs one experiment may expand into. Default 100 000 (the thesis's largest sweep is 3 000).
  int64_t max_runs_per_experiment = 100'000;
  // SANET: bytes of one run's AntHocNet routing tables, which grow with the cube of the nodes
  // (motes + robots + the base). Default 1 GiB: moteGridN 15 with 12 robots; the thesis's 5 x 5
  // grid with 12 robots needs 4 MiB. moteGridN 20 (allowed up to 100) asked for 5 GB at once.
  double max_table_bytes_per_run = double{1 << 30};
};

struct CostEstimate {
  int64_t runs = 0;                 // the expansion's size: factor levels x instances
  double physics_steps_per_run = 0; // ODE world steps of one run (x G / 20 above 20 robots)
  double events_per_run = 0;        // SANET: kernel events of one run (estimate); foraging: 0
  double table_bytes_per_run = 0;   // SANET: routing-table bytes of one run; foraging: 0
};

// REQUIRES: ValidateSpec(spec).ok().
CostEstimate EstimateCost(const dolsim::v1::ExperimentSpec& spec);

// OK, or InvalidArgument naming each estimate that is above its ceiling, with the fields it comes
// from and the ceiling, e.g.
//   foraging.timing.physicsStepS: 1e-05 gives 1e+09 physics steps per run (durationS 10000 /
//   physicsStepS 1e-05); allowed at most 5e+07 (--max-physics-steps-per-run)
// REQUIRES: ValidateSpec(spec).ok().
absl::Status CheckCost(const dolsim::v1::ExperimentSpec& spec, const CostLimits& limits);

}  // namespace dolsim::spec
