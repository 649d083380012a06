// The ETA of an experiment from its throughput in robot-seconds (issue 13). Runs of one
// experiment differ in cost: a run of 10 robots takes about ten times the physics of a run of 1,
// and the expansion orders runs by factor, so an experiment whose big groups come last finishes
// its first half of runs in much less than half its time. An ETA from runs (or from each run's
// fraction of simulated time) is then too early; one from work done per second of wall time is
// not, as long as the throughput holds.
//
// Work: a run's weight (RunWeight) times its simulated seconds. A run's finished work is its
// weight times its duration; a run in flight has done its weight times the simulated time it
// reached.
#pragma once

#include <cstdint>

#include "dolsim/v1/spec.pb.h"

namespace dolsim::service {

// The weight of one run per simulated second, by the spec's kind
// (tasks::TaskModel::WorkPerSimulatedSecond): prey retrieval, its robots (the group size); SANET,
// its agents, motes and robots (group_size holds the robots of a SANET run), since the motes'
// network is most of a SANET run's events. per_run + per_robot x robots. The runs of one
// experiment share a duration, so only the ratios matter.
struct RunWeights {
  double per_run = 0;
  double per_robot = 1;
  double Of(int32_t robots) const { return per_run + per_robot * robots; }
};
RunWeights RunWeightsOf(const dolsim::v1::ExperimentSpec& spec);

// ETA = work left / (work done since t0 / wall seconds since t0). Constructed when the
// experiment's first run starts in this process, with the work of its runs finished before.
class WorkEta {
 public:
  WorkEta(double t0_s, double total_work, double done_work)
      : t0_s_(t0_s), total_(total_work), done0_(done_work) {}
  // Seconds left at now_s with done_work done; 0 when unknown (no work done since t0, no time
  // elapsed) or when nothing is left.
  double EtaSeconds(double now_s, double done_work) const;
  double total_work() const { return total_; }

 private:
  double t0_s_;
  double total_;
  double done0_;
};

}  // namespace dolsim::service
