// What a SANET run measures (thesis Sec. 6.8-6.9): the hierarchic social entropy of the agents'
// task probabilities and positions by both clustering methods, and snapshots of every agent's
// task probabilities, both periodically from t = 0.
#pragma once

#include <vector>

#include "dolsim/sanet/social_entropy.h"
#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class TaskAllocation;

class Measurement {
 public:
  explicit Measurement(SanetContext& ctx) : ctx_(ctx) {}
  void Init(const TaskAllocation* tasks) { tasks_ = tasks; }

  // Events (each schedules its next sample).
  void OnEntropy();
  void OnSnapshot();

  std::vector<EntropySample>& entropy_samples() { return entropy_; }
  std::vector<TaskSnapshot>& snapshots() { return snapshots_; }

 private:
  SanetContext& ctx_;
  const TaskAllocation* tasks_ = nullptr;
  std::vector<EntropySample> entropy_;
  std::vector<TaskSnapshot> snapshots_;
  std::vector<sanet::AgentPoint> points_;  // scratch of the entropy samples
};

}  // namespace dolsim::sanet
