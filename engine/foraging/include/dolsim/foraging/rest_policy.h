// Rest policies: the rules that decide when a resting robot leaves the nest and how that changes
// with successes and failures (Alg. 1-4 and the always-out control group). Each is an exact
// transcription of its algorithm; every constant comes from PolicyParams.
//
// Protocol, driven by the controller once per robot:
//   OnEnterRest()            the robot enters the nest to rest (after Deposit or GiveUp, and at t=0)
//   RestSecond(rng) -> bool  called once per whole second of rest; true = leave now (Rest->Search)
//   OnSuccess(search_time_s, trip_time_s)  Deposit -> Rest (a prey was retrieved)
//   OnFailure(search_time_s) Search -> GiveUp (the search timeout expired); search_time_s = T_L
// search_time_s is the time spent in Search on that trip; trip_time_s the time from leaving the
// nest to the deposit (search, grip, pull home, LeavePrey). ALLIANCE's task time is one of them
// (AllianceParams::task_time, Sec. 5.4.1).
#pragma once

#include <memory>

#include "dolsim/foraging/foraging_config.h"
#include "dolsim/core/random.h"

namespace dolsim::foraging {

class RestPolicy {
 public:
  virtual ~RestPolicy() = default;
  virtual void OnEnterRest() {}
  virtual bool RestSecond(Rng& rng) = 0;
  virtual void OnSuccess(double search_time_s, double trip_time_s) = 0;
  virtual void OnFailure(double search_time_s) = 0;
  // P_l: the probability to leave the nest per second. Time-based rules report 1 / T_l.
  virtual double Pl() const = 0;
  // Mean rest time (s): 1 / P_l for probability rules, T_l for ALLIANCE and Li (Sec. 5.7).
  virtual double MeanRestS() const = 0;
  // True if the rule adapts a rest time T_l (ALLIANCE, Li) rather than a probability.
  virtual bool TimeBased() const { return false; }
};

// search_timeout_s is T_L of the robot model (ALLIANCE's max_delay when it is 0).
std::unique_ptr<RestPolicy> MakeRestPolicy(const PolicyParams& params, double search_timeout_s);

}  // namespace dolsim::foraging
