// The concrete rest policies behind MakeRestPolicy (rest_policy.h). Private to the engine; exposed
// here so that the unit tests can inspect each rule's internal state.
#pragma once

#include <algorithm>

#include <cstdint>

#include "dolsim/foraging/foraging_config.h"
#include "dolsim/core/random.h"
#include "dolsim/foraging/rest_policy.h"

namespace dolsim::foraging {

// Alg. 2 (Variable Delta, Sec. 4.5.3): increments grow with the run of consecutive outcomes.
class VariableDeltaPolicy final : public RestPolicy {
 public:
  explicit VariableDeltaPolicy(const VariableDeltaParams& params);
  bool RestSecond(Rng& rng) override;  // one rng.Uniform() per call
  void OnSuccess(double search_time_s, double trip_time_s) override;
  void OnFailure(double search_time_s) override;
  double Pl() const override { return pl_; }
  double MeanRestS() const override { return 1.0 / pl_; }

  int succ() const { return succ_; }
  int fail() const { return fail_; }

 private:
  VariableDeltaParams params_;
  int succ_ = 0;  // consecutive successes
  int fail_ = 0;  // consecutive failures
  double pl_;
};

// Alg. 1 (Deneubourg et al. 1987, Sec. 4.4): fixed increments Delta+ and Delta-.
class FixedDeltaPolicy final : public RestPolicy {
 public:
  explicit FixedDeltaPolicy(const FixedDeltaParams& params);
  bool RestSecond(Rng& rng) override;  // one rng.Uniform() per call
  void OnSuccess(double search_time_s, double trip_time_s) override;
  void OnFailure(double search_time_s) override;
  double Pl() const override { return pl_; }
  double MeanRestS() const override { return 1.0 / pl_; }

 private:
  FixedDeltaParams params_;
  double pl_;
};

// Control group: P_l = 1, the robot leaves after its first second of rest. Draws nothing from rng.
class AlwaysOutPolicy final : public RestPolicy {
 public:
  bool RestSecond(Rng& rng) override;
  void OnSuccess(double, double) override {}
  void OnFailure(double) override {}
  double Pl() const override { return 1.0; }
  double MeanRestS() const override { return 1.0; }
};

// Alg. 3 (ALLIANCE ported to prey retrieval, Sec. 5.4.1). Deterministic: draws nothing from rng.
class AlliancePolicy final : public RestPolicy {
 public:
  // search_timeout_s (T_L) is max_delay when params.max_delay_s is 0.
  AlliancePolicy(const AllianceParams& params, double search_timeout_s);
  void OnEnterRest() override;
  bool RestSecond(Rng& rng) override;
  void OnSuccess(double search_time_s, double trip_time_s) override {
    AddTrial(task_time_ == AllianceTaskTime::kTripTime ? trip_time_s : search_time_s);
  }
  void OnFailure(double search_time_s) override { AddTrial(search_time_s); }
  // Rest is simulated in whole seconds (RestSecond), so a rest under 1 s (tMaxS < 1) is 1 s: P_l
  // stays a probability (it was 1 / 0.155 = 6.4 for tMaxS 0.155; found by fuzz_engine).
  double Pl() const override { return 1.0 / std::max(1.0, MeanRestS()); }
  // T_l: the rest implied by the current impatience, capped at T_max.
  double MeanRestS() const override;
  bool TimeBased() const override { return true; }

  double motivation() const { return m_; }
  double impatience() const { return impatience_; }
  double task_time_s() const;  // mean + sample sd of the trials so far; 0 before any trial
  int64_t trials() const { return n_; }
  double max_delay_s() const { return max_delay_s_; }

 private:
  void AddTrial(double search_time_s);

  AllianceTaskTime task_time_;
  double theta_;
  double t_max_s_;
  double min_delay_s_;
  double max_delay_s_;
  double low_s_;
  double scale_factor_;
  double m_;                // motivation m(t)
  double impatience_;       // delta_fast, per second
  int64_t resting_s_ = 0;   // whole seconds in the current rest
  bool first_rest_ = true;  // the rest at t = 0 keeps m(0) = m0_fraction * theta
  // Welford's running mean and sum of squared deviations of the task times.
  int64_t n_ = 0;
  double mean_ = 0;
  double m2_ = 0;
};

// Alg. 4 (Li et al. ported, Sec. 5.4.2, Tables 5.2-5.4). Deterministic: draws nothing from rng.
class LiPolicy final : public RestPolicy {
 public:
  enum class Outcome : uint8_t { kVoid, kSuccess, kFailure };

  explicit LiPolicy(const LiParams& params);
  void OnEnterRest() override { rested_s_ = 0; }
  bool RestSecond(Rng& rng) override;
  void OnSuccess(double search_time_s, double trip_time_s) override;
  void OnFailure(double search_time_s) override;
  double Pl() const override { return 1.0 / std::max(1.0, tl_s_); }  // as ALLIANCE's
  double MeanRestS() const override { return tl_s_; }
  bool TimeBased() const override { return true; }

  double tl_s() const { return tl_s_; }
  double offset_plus() const { return offset_plus_; }
  double offset_minus() const { return offset_minus_; }
  double factor_plus() const { return factor_plus_; }
  double factor_minus() const { return factor_minus_; }
  bool repeat() const { return repeat_; }
  Outcome last() const { return r_; }

 private:
  void RestrictTl();
  void RestrictPlus();
  void RestrictMinus();

  LiParams params_;
  double offset_plus_;   // Delta_+
  double offset_minus_;  // Delta_-
  double factor_plus_;   // delta_+
  double factor_minus_;  // delta_-
  double tl_s_;          // T_l
  Outcome r_ = Outcome::kVoid;
  bool repeat_ = false;
  int64_t rested_s_ = 0;
};

}  // namespace dolsim::foraging
