#include "sanet/measurement.h"

#include <algorithm>

#include "sanet/task_allocation.h"

namespace dolsim::sanet {

void Measurement::OnEntropy() {
  std::vector<sanet::AgentPoint>& pts = points_;
  pts.resize(static_cast<size_t>(ctx_.agents));
  const double side = ctx_.cfg.scenario.area_side_m;
  for (int a = 0; a < ctx_.agents; ++a) {
    pts[a].p = tasks_->TaskProbabilities(a);
    pts[a].x_norm = std::clamp(ctx_.pos[a].x / side, 0.0, 1.0);
    pts[a].y_norm = std::clamp(ctx_.pos[a].y / side, 0.0, 1.0);
    pts[a].mobile = ctx_.is_robot(a);
  }
  entropy_.push_back(EntropySample{ctx_.now_s(),
                                   sanet::SocialEntropy(pts, EntropyMethod::kSingleLinkage),
                                   sanet::SocialEntropy(pts, EntropyMethod::kBalchCu)});
  ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.measurement.entropy_period_s), kEvEntropy, -1, 0, 100);
}

void Measurement::OnSnapshot() {
  for (int a = 0; a < ctx_.agents; ++a) {
    snapshots_.push_back(TaskSnapshot{ctx_.now_s(), a,
                                      ctx_.is_robot(a) ? AgentKind::kRobot : AgentKind::kMote,
                                      ctx_.pos[a].x, ctx_.pos[a].y, tasks_->TaskProbabilities(a)});
  }
  ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.measurement.snapshot_period_s), kEvSnapshot, -1, 0, 100);
}

}  // namespace dolsim::sanet
