#include "server/service/work_eta.h"

#include <algorithm>

#include "dolsim/tasks/model.h"

namespace dolsim::service {

RunWeights RunWeightsOf(const dolsim::v1::ExperimentSpec& spec) {
  const tasks::TaskModel::WorkWeights w = tasks::ModelFor(spec).WorkPerSimulatedSecond(spec);
  return RunWeights{w.per_run, w.per_robot};
}

double WorkEta::EtaSeconds(double now_s, double done_work) const {
  const double elapsed = now_s - t0_s_;
  const double since = done_work - done0_;
  const double left = total_ - done_work;
  if (!(elapsed > 0) || !(since > 1e-12 * std::max(1.0, total_)) || !(left > 0)) return 0;
  return left * elapsed / since;
}

}  // namespace dolsim::service
