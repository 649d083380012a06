#include "server/service/work_eta.h"

#include <algorithm>

namespace dolsim::service {

RunWeights RunWeightsOf(const dolsim::v1::ExperimentSpec& spec) {
  if (!spec.has_sanet()) return RunWeights{0, 1};
  // sanet.scenario.moteGridN: default 5 (spec.proto).
  const double n = spec.sanet().scenario().has_mote_grid_n()
                       ? spec.sanet().scenario().mote_grid_n()
                       : 5;
  return RunWeights{n * n, 1};
}

double WorkEta::EtaSeconds(double now_s, double done_work) const {
  const double elapsed = now_s - t0_s_;
  const double since = done_work - done0_;
  const double left = total_ - done_work;
  if (!(elapsed > 0) || !(since > 1e-12 * std::max(1.0, total_)) || !(left > 0)) return 0;
  return left * elapsed / since;
}

}  // namespace dolsim::service
