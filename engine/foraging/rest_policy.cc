// Rest policies: Alg. 1 (fixed delta), Alg. 2 (Variable Delta), Alg. 3 (ALLIANCE), Alg. 4 (Li) and
// the always-out control group. See rest_policy.h for the protocol the controller drives.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <memory>

#include "dolsim/foraging/rest_policy.h"
#include "foraging/rest_policies.h"

namespace dolsim::foraging {

// ---- Alg. 2: Variable Delta ---------------------------------------------------------------------

VariableDeltaPolicy::VariableDeltaPolicy(const VariableDeltaParams& params)
    : params_(params), pl_(params.p_init) {}

bool VariableDeltaPolicy::RestSecond(Rng& rng) { return rng.Uniform() < pl_; }

void VariableDeltaPolicy::OnSuccess(double /*search_time_s*/, double /*trip_time_s*/) {
  ++succ_;
  fail_ = 0;
  pl_ = std::min(params_.p_max, pl_ + succ_ * params_.delta);
}

void VariableDeltaPolicy::OnFailure(double /*search_time_s*/) {
  succ_ = 0;
  ++fail_;
  pl_ = std::max(params_.p_min, pl_ - fail_ * params_.delta);
}

// ---- Alg. 1: Deneubourg et al., fixed increments --------------------------------------------------

FixedDeltaPolicy::FixedDeltaPolicy(const FixedDeltaParams& params)
    : params_(params), pl_(params.p_init) {}

bool FixedDeltaPolicy::RestSecond(Rng& rng) { return rng.Uniform() < pl_; }

void FixedDeltaPolicy::OnSuccess(double /*search_time_s*/, double /*trip_time_s*/) {
  pl_ = std::min(params_.p_max, pl_ + params_.delta_plus);  // Alg. 1: min{1, P_l + Delta_P^+}
}

void FixedDeltaPolicy::OnFailure(double /*search_time_s*/) {
  pl_ = std::max(params_.p_min, pl_ - params_.delta_minus);
}

// ---- Always out ---------------------------------------------------------------------------------

// No draw: the outcome is certain, and a fixed zero draws per second keeps the robot's stream use
// independent of how long it rests.
bool AlwaysOutPolicy::RestSecond(Rng& /*rng*/) { return true; }

// ---- Alg. 3: ALLIANCE -----------------------------------------------------------------------------

namespace {
// m(t) is a sum of per-second increments; a relative slack of 1e-9 stops rounding (e.g. 12 * (1/12)
// = 0.999...) from adding a whole second of rest that the real-valued Alg. 3 would not.
constexpr double kMotivationSlack = 1e-9;
// Eq. 5.4's denominator is a delay in seconds; below 1 s the robot leaves after its first second
// anyway, and the clamp keeps a short or degenerate task time from dividing by zero or a negative.
constexpr double kMinDelayDenominatorS = 1.0;
}  // namespace

AlliancePolicy::AlliancePolicy(const AllianceParams& params, double search_timeout_s)
    : task_time_(params.task_time),
      theta_(params.theta),
      t_max_s_(params.t_max_s),
      min_delay_s_(params.min_delay_s),
      // Sec. 5.4.1: max_delay is the search timeout; low = min_delay, high = max_delay.
      max_delay_s_(params.max_delay_s > 0 ? params.max_delay_s : search_timeout_s),
      low_s_(params.low_s >= 0 ? params.low_s : min_delay_s_),
      scale_factor_(1.0),
      m_(params.m0_fraction * params.theta) {
  const double high_s = params.high_s >= 0 ? params.high_s : max_delay_s_;
  assert(high_s > low_s_);
  scale_factor_ = (max_delay_s_ - min_delay_s_) / (high_s - low_s_);  // Eq. 5.5
  // Before any trial there is no task time: impatience = theta / max_delay. With m(0) = 0.87 theta
  // the first exit comes after 0.13 * max_delay (29.6 s for the MindS-bot's 228 s), the thesis's
  // "first exit from the nest is after about 30 s".
  impatience_ = theta_ / std::max(kMinDelayDenominatorS, max_delay_s_);
}

void AlliancePolicy::OnEnterRest() {
  resting_s_ = 0;
  // Entering the nest, acquiescence is 0, so m = 0 (Eq. 5.1-5.2). The controller also calls this
  // for the first rest at t = 0, which must keep m(0) = 0.87 theta (Alg. 3): skip the reset once.
  if (first_rest_) {
    first_rest_ = false;
  } else {
    m_ = 0;
  }
}

// Alg. 3, rest_in_the_nest: sleep 1 s; m += impatience; past T_max force m = theta; leave at theta.
bool AlliancePolicy::RestSecond(Rng& /*rng*/) {
  ++resting_s_;
  m_ += impatience_;
  if (static_cast<double>(resting_s_) > t_max_s_) m_ = theta_;
  return m_ >= theta_ * (1.0 - kMotivationSlack);
}

double AlliancePolicy::task_time_s() const {
  if (n_ == 0) return 0;
  // Sample standard deviation (n - 1); a single trial has no spread.
  const double sd = n_ > 1 ? std::sqrt(m2_ / static_cast<double>(n_ - 1)) : 0.0;
  return mean_ + sd;
}

// Alg. 3, update_when_returning_to_nest. All trials count (Sec. 5.4.1: "the whole history"); a
// failure contributes the timeout value, which the controller passes as search_time_s.
void AlliancePolicy::AddTrial(double search_time_s) {
  ++n_;
  const double d = search_time_s - mean_;
  mean_ += d / static_cast<double>(n_);
  m2_ += d * (search_time_s - mean_);
  const double denominator = min_delay_s_ + (task_time_s() - low_s_) * scale_factor_;  // Eq. 5.4
  impatience_ = theta_ / std::max(kMinDelayDenominatorS, denominator);
}

double AlliancePolicy::MeanRestS() const { return std::min(t_max_s_, theta_ / impatience_); }

// ---- Alg. 4: Li et al. -----------------------------------------------------------------------------
//
// Alg. 4 as printed has its two columns interleaved; decoded (Tables 5.2-5.4 give the bounds and
// constants; every restrict_to_range clamps to them):
//
//   init: Delta+, Delta-, delta+, delta- from Table 5.3; r <- void; repeat <- false; T_l <- T_init
//   on prey retrieved:                          on timeout:
//     if r = void: repeat <- false                if r = void: repeat <- false
//     elsif r = success:                          elsif r = failure:
//       if repeat:                                  if repeat:
//         Delta- <- E * Delta-                        Delta+ <- E * Delta+
//         delta- <- delta- + F * (delta- - 1)         delta+ <- delta+ + F * (delta+ - 1)
//         restrict(Delta-, delta-)                    restrict(Delta+, delta+)
//       repeat <- not repeat                        repeat <- not repeat
//     elsif r = failure:  (undo the last update)  elsif r = success:
//       T_l <- T_l / delta+ - Delta+                T_l <- T_l / delta- - Delta-
//       restrict(T_l)                               restrict(T_l)
//       Delta+ <- Delta+ / U                        Delta- <- Delta- / U
//       delta+ <- delta+ - V * (delta+ - 1)         delta- <- delta- - V * (delta- - 1)
//       restrict(Delta+, delta+)                    restrict(Delta-, delta-)
//       repeat <- false                             repeat <- false
//     T_l <- delta- * (T_l + Delta-)              T_l <- delta+ * (T_l + Delta+)
//     restrict(T_l); r <- success                 restrict(T_l); r <- failure
//
// Success always shortens T_l, failure lengthens it (Sec. 5.4.2: the search direction is not
// random). A run of the same outcome enlarges that direction's steps every second time; a switch
// undoes the previous step and shrinks the steps of the direction abandoned.

LiPolicy::LiPolicy(const LiParams& params)
    : params_(params),
      offset_plus_(params.offset_plus_init),
      offset_minus_(params.offset_minus_init),
      factor_plus_(params.factor_plus_init),
      factor_minus_(params.factor_minus_init),
      tl_s_(params.t_init_s) {}

void LiPolicy::RestrictTl() { tl_s_ = std::clamp(tl_s_, params_.t_min_s, params_.t_max_s); }

void LiPolicy::RestrictPlus() {
  offset_plus_ = std::clamp(offset_plus_, params_.offset_plus_min, params_.offset_plus_max);
  factor_plus_ = std::clamp(factor_plus_, params_.factor_plus_min, params_.factor_plus_max);
}

void LiPolicy::RestrictMinus() {
  offset_minus_ = std::clamp(offset_minus_, params_.offset_minus_min, params_.offset_minus_max);
  factor_minus_ = std::clamp(factor_minus_, params_.factor_minus_min, params_.factor_minus_max);
}

void LiPolicy::OnSuccess(double /*search_time_s*/, double /*trip_time_s*/) {
  if (r_ == Outcome::kVoid) {
    repeat_ = false;
  } else if (r_ == Outcome::kSuccess) {
    if (repeat_) {
      offset_minus_ = params_.e * offset_minus_;
      factor_minus_ = factor_minus_ + params_.f * (factor_minus_ - 1);
      RestrictMinus();
    }
    repeat_ = !repeat_;
  } else {
    tl_s_ = tl_s_ / factor_plus_ - offset_plus_;
    RestrictTl();
    offset_plus_ = offset_plus_ / params_.u;
    factor_plus_ = factor_plus_ - params_.v * (factor_plus_ - 1);
    RestrictPlus();
    repeat_ = false;
  }
  tl_s_ = factor_minus_ * (tl_s_ + offset_minus_);
  RestrictTl();
  r_ = Outcome::kSuccess;
}

void LiPolicy::OnFailure(double /*search_time_s*/) {
  if (r_ == Outcome::kVoid) {
    repeat_ = false;
  } else if (r_ == Outcome::kFailure) {
    if (repeat_) {
      offset_plus_ = params_.e * offset_plus_;
      factor_plus_ = factor_plus_ + params_.f * (factor_plus_ - 1);
      RestrictPlus();
    }
    repeat_ = !repeat_;
  } else {
    tl_s_ = tl_s_ / factor_minus_ - offset_minus_;
    RestrictTl();
    offset_minus_ = offset_minus_ / params_.u;
    factor_minus_ = factor_minus_ - params_.v * (factor_minus_ - 1);
    RestrictMinus();
    repeat_ = false;
  }
  tl_s_ = factor_plus_ * (tl_s_ + offset_plus_);
  RestrictTl();
  r_ = Outcome::kFailure;
}

// The robot leaves once it has rested T_l, i.e. after ceil(T_l) whole seconds.
bool LiPolicy::RestSecond(Rng& /*rng*/) {
  ++rested_s_;
  return static_cast<double>(rested_s_) >= tl_s_;
}

// ---- Factory --------------------------------------------------------------------------------------

std::unique_ptr<RestPolicy> MakeRestPolicy(const PolicyParams& params, double search_timeout_s) {
  switch (params.kind) {
    case PolicyKind::kVariableDelta:
      return std::make_unique<VariableDeltaPolicy>(params.variable_delta);
    case PolicyKind::kFixedDelta:
      return std::make_unique<FixedDeltaPolicy>(params.fixed_delta);
    case PolicyKind::kAlliance:
      return std::make_unique<AlliancePolicy>(params.alliance, search_timeout_s);
    case PolicyKind::kLi:
      return std::make_unique<LiPolicy>(params.li);
    case PolicyKind::kAlwaysOut:
      return std::make_unique<AlwaysOutPolicy>();
  }
  assert(false && "unknown PolicyKind");
  return nullptr;
}

}  // namespace dolsim::foraging
