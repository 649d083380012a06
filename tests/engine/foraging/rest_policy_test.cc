// Rest policies against sequences worked out by hand from Alg. 1-4 (thesis Sec. 4.4, 4.5.3, 5.4).
#include <cmath>
#include <cstdint>
#include <memory>

#include <gtest/gtest.h>

#include "dolsim/foraging/foraging_config.h"
#include "dolsim/core/random.h"
#include "dolsim/foraging/rest_policy.h"
#include "engine/foraging/rest_policies.h"

namespace dolsim::foraging {
namespace {

constexpr double kEps = 1e-12;

// Number of RestSecond calls until the policy says leave (the whole seconds of that rest).
int SecondsUntilLeave(RestPolicy& policy, Rng& rng, int limit = 100000) {
  for (int s = 1; s <= limit; ++s) {
    if (policy.RestSecond(rng)) return s;
  }
  return -1;
}

// True if a and b are at the same point of their sequence.
bool SameState(Rng a, Rng b) { return a.Next() == b.Next() && a.Next() == b.Next(); }

// ---- Alg. 2: Variable Delta (defaults: Delta 0.005, P_min 0.0015, P_max 0.05, P_init 0.033) ----

TEST(VariableDeltaTest, StartsAtPInit) {
  VariableDeltaPolicy p(VariableDeltaParams{});
  EXPECT_DOUBLE_EQ(p.Pl(), 0.033);
  EXPECT_NEAR(p.MeanRestS(), 1.0 / 0.033, kEps);  // ~30.3 s, Sec. 5.4.1's "30 s on average"
  EXPECT_FALSE(p.TimeBased());
  EXPECT_EQ(p.succ(), 0);
  EXPECT_EQ(p.fail(), 0);
}

TEST(VariableDeltaTest, ConsecutiveSuccessesGrowTheIncrementUpToPMax) {
  VariableDeltaPolicy p(VariableDeltaParams{});
  p.OnSuccess(10, 10);
  EXPECT_EQ(p.succ(), 1);
  EXPECT_NEAR(p.Pl(), 0.038, kEps);  // 0.033 + 1 * 0.005
  p.OnSuccess(10, 10);
  EXPECT_EQ(p.succ(), 2);
  EXPECT_NEAR(p.Pl(), 0.048, kEps);  // 0.038 + 2 * 0.005
  p.OnSuccess(10, 10);
  EXPECT_EQ(p.succ(), 3);
  EXPECT_NEAR(p.Pl(), 0.05, kEps);  // min(0.05, 0.048 + 3 * 0.005 = 0.063)
  EXPECT_NEAR(p.MeanRestS(), 20.0, 1e-9);  // 1 / 0.05
}

TEST(VariableDeltaTest, FailureResetsSuccessesAndGrowsTheDecrementDownToPMin) {
  VariableDeltaPolicy p(VariableDeltaParams{});
  p.OnSuccess(10, 10);  // 0.038
  p.OnSuccess(10, 10);  // 0.048
  p.OnSuccess(10, 10);  // 0.05 (capped)
  p.OnFailure(71.2);
  EXPECT_EQ(p.succ(), 0);
  EXPECT_EQ(p.fail(), 1);
  EXPECT_NEAR(p.Pl(), 0.045, kEps);  // 0.05 - 1 * 0.005
  p.OnFailure(71.2);
  EXPECT_NEAR(p.Pl(), 0.035, kEps);  // 0.045 - 2 * 0.005
  p.OnFailure(71.2);
  EXPECT_NEAR(p.Pl(), 0.020, kEps);  // 0.035 - 3 * 0.005
  p.OnFailure(71.2);
  EXPECT_EQ(p.fail(), 4);
  EXPECT_NEAR(p.Pl(), 0.0015, kEps);  // max(0.0015, 0.020 - 4 * 0.005 = 0)
  p.OnFailure(71.2);
  EXPECT_NEAR(p.Pl(), 0.0015, kEps);  // stays at P_min
  EXPECT_NEAR(p.MeanRestS(), 1.0 / 0.0015, 1e-9);  // 667 s = ALLIANCE's T_max
  // A success resets the failure counter and restarts the increment at 1 * Delta.
  p.OnSuccess(10, 10);
  EXPECT_EQ(p.succ(), 1);
  EXPECT_EQ(p.fail(), 0);
  EXPECT_NEAR(p.Pl(), 0.0065, kEps);  // 0.0015 + 1 * 0.005
}

TEST(VariableDeltaTest, AlternatingOutcomesUseSingleDeltas) {
  VariableDeltaPolicy p(VariableDeltaParams{});
  p.OnFailure(71.2);
  EXPECT_NEAR(p.Pl(), 0.028, kEps);  // 0.033 - 0.005
  p.OnSuccess(10, 10);
  EXPECT_NEAR(p.Pl(), 0.033, kEps);  // 0.028 + 0.005
  p.OnFailure(71.2);
  EXPECT_NEAR(p.Pl(), 0.028, kEps);
  EXPECT_EQ(p.fail(), 1);
  EXPECT_EQ(p.succ(), 0);
}

TEST(VariableDeltaTest, CustomBounds) {
  VariableDeltaParams params;
  params.delta = 0.1;
  params.p_min = 0.2;
  params.p_max = 0.6;
  params.p_init = 0.3;
  VariableDeltaPolicy p(params);
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.4, kEps);  // 0.3 + 0.1
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.6, kEps);  // 0.4 + 0.2
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.6, kEps);  // min(0.6, 0.9)
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.5, kEps);  // 0.6 - 0.1
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.3, kEps);  // 0.5 - 0.2
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.2, kEps);  // max(0.2, 0.3 - 0.3 = 0)
}

TEST(VariableDeltaTest, OneDrawPerRestSecond) {
  VariableDeltaPolicy p(VariableDeltaParams{});
  Rng rng(7), reference(7);
  for (int i = 0; i < 25; ++i) {
    const bool leave = p.RestSecond(rng);
    EXPECT_EQ(leave, reference.Uniform() < 0.033);
  }
  EXPECT_TRUE(SameState(rng, reference));
}

TEST(VariableDeltaTest, LeavesWithFrequencyPl) {
  VariableDeltaPolicy p(VariableDeltaParams{});  // P_l = 0.033, never updated here
  Rng rng = Rng::Stream(12345, 1);
  constexpr int kSeconds = 200000;
  int leaves = 0;
  for (int i = 0; i < kSeconds; ++i) leaves += p.RestSecond(rng) ? 1 : 0;
  // sd of the frequency = sqrt(0.033 * 0.967 / 2e5) = 4.0e-4; allow 5 sd.
  EXPECT_NEAR(static_cast<double>(leaves) / kSeconds, 0.033, 0.002);

  // Rest lengths are geometric with mean 1 / P_l = 30.3 s (sd of the mean of 20000: 0.21 s).
  constexpr int kRests = 20000;
  double total = 0;
  for (int i = 0; i < kRests; ++i) total += SecondsUntilLeave(p, rng);
  EXPECT_NEAR(total / kRests, p.MeanRestS(), 1.2);
}

// ---- Alg. 1: fixed delta (defaults: Delta+ = Delta- = 0.005, P_min 0.0015, max 1, init P_min) ----

TEST(FixedDeltaTest, FixedIncrementsAndBounds) {
  FixedDeltaPolicy p(FixedDeltaParams{});
  EXPECT_NEAR(p.Pl(), 0.0015, kEps);  // Alg. 1: P_l <- P_min
  EXPECT_FALSE(p.TimeBased());
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.0065, kEps);  // 0.0015 + 0.005
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.0115, kEps);  // 0.0065 + 0.005: the increment does not grow
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.0065, kEps);  // 0.0115 - 0.005
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.0015, kEps);  // 0.0065 - 0.005
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.0015, kEps);  // max(P_min, -0.0035)
  EXPECT_NEAR(p.MeanRestS(), 1.0 / 0.0015, 1e-9);
}

TEST(FixedDeltaTest, AsymmetricDeltasAndPMax) {
  FixedDeltaParams params;
  params.delta_plus = 0.3;
  params.delta_minus = 0.1;
  params.p_min = 0.05;
  params.p_max = 0.8;
  params.p_init = 0.2;
  FixedDeltaPolicy p(params);
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.5, kEps);  // 0.2 + 0.3
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.8, kEps);  // 0.5 + 0.3
  p.OnSuccess(1, 1);
  EXPECT_NEAR(p.Pl(), 0.8, kEps);  // min(0.8, 1.1)
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.7, kEps);  // 0.8 - 0.1
  p.OnFailure(1);
  EXPECT_NEAR(p.Pl(), 0.6, kEps);  // 0.7 - 0.1: no growth with consecutive failures
}

TEST(FixedDeltaTest, OneDrawPerRestSecond) {
  FixedDeltaParams params;
  params.p_init = 0.5;
  FixedDeltaPolicy p(params);
  Rng rng(3), reference(3);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(p.RestSecond(rng), reference.Uniform() < 0.5);
  EXPECT_TRUE(SameState(rng, reference));
}

// ---- Always out ----

TEST(AlwaysOutTest, LeavesAfterTheFirstSecondAndDrawsNothing) {
  AlwaysOutPolicy p;
  Rng rng(9), reference(9);
  for (int rest = 0; rest < 3; ++rest) {
    p.OnEnterRest();
    EXPECT_EQ(SecondsUntilLeave(p, rng), 1);
    p.OnSuccess(5, 5);
    p.OnFailure(71.2);
  }
  EXPECT_TRUE(SameState(rng, reference));
  EXPECT_EQ(p.Pl(), 1.0);
  EXPECT_EQ(p.MeanRestS(), 1.0);
  EXPECT_FALSE(p.TimeBased());
}

// ---- Alg. 3: ALLIANCE (theta 1, m(0) 0.87, T_max 667, min_delay 12; MindS-bot T_L = 228 s) ----

AllianceParams MindSAlliance() { return AllianceParams{}; }
constexpr double kMindSTimeout = 228.0;

TEST(AllianceTest, FirstRestKeepsM0AndExitsAfterAbout30s) {
  AlliancePolicy p(MindSAlliance(), kMindSTimeout);
  EXPECT_TRUE(p.TimeBased());
  EXPECT_DOUBLE_EQ(p.max_delay_s(), 228.0);  // max_delay_s = 0 -> T_L
  EXPECT_NEAR(p.impatience(), 1.0 / 228, kEps);  // theta / max_delay before any trial
  EXPECT_NEAR(p.MeanRestS(), 228.0, 1e-9);
  EXPECT_NEAR(p.Pl(), 1.0 / 228, kEps);
  EXPECT_NEAR(p.motivation(), 0.87, kEps);
  p.OnEnterRest();  // t = 0: must not reset m(0)
  EXPECT_NEAR(p.motivation(), 0.87, kEps);
  Rng rng(1), reference(1);
  // 0.87 + 29 / 228 = 0.99719 < 1; 0.87 + 30 / 228 = 1.00158 >= 1.
  EXPECT_EQ(SecondsUntilLeave(p, rng), 30);
  EXPECT_NEAR(p.motivation(), 0.87 + 30.0 / 228, 1e-9);
  EXPECT_TRUE(SameState(rng, reference));  // deterministic: no draws
}

// Found by fuzz_engine (fuzz/corpus/engine/alliance-tmax-below-1s.json): with tMaxS 0.155 the
// rest is one simulated second, but P_l was 1 / 0.155 = 6.4, out of [0, 1]. Li's T_l likewise.
TEST(AllianceTest, PlStaysAProbabilityWhenTheRestIsUnderASecond) {
  AllianceParams params = MindSAlliance();
  params.t_max_s = 0.155;
  AlliancePolicy p(params, kMindSTimeout);
  EXPECT_NEAR(p.MeanRestS(), 0.155, 1e-12);
  EXPECT_DOUBLE_EQ(p.Pl(), 1.0);
  LiParams li;
  li.t_init_s = 0.5;
  li.t_min_s = 0.1;
  LiPolicy l(li);
  EXPECT_NEAR(l.tl_s(), 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(l.Pl(), 1.0);
}

TEST(AllianceTest, SBotFirstExit) {
  AlliancePolicy p(MindSAlliance(), 71.2);
  p.OnEnterRest();
  Rng rng(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 10);  // 0.13 * 71.2 = 9.256 s -> the 10th second
}

TEST(AllianceTest, LaterRestsResetMotivationAndUseTaskTime) {
  AlliancePolicy p(MindSAlliance(), kMindSTimeout);
  Rng rng(1);
  p.OnEnterRest();
  ASSERT_EQ(SecondsUntilLeave(p, rng), 30);
  p.OnSuccess(40, 40);
  // task_time = 40 (one trial, sd 0); delta_fast = 1 / (12 + (40 - 12) * 1) = 1 / 40.
  EXPECT_EQ(p.trials(), 1);
  EXPECT_NEAR(p.task_time_s(), 40.0, kEps);
  EXPECT_NEAR(p.impatience(), 0.025, kEps);
  EXPECT_NEAR(p.MeanRestS(), 40.0, 1e-9);
  EXPECT_NEAR(p.Pl(), 0.025, kEps);
  p.OnEnterRest();
  EXPECT_EQ(p.motivation(), 0.0);  // acquiescence = 0 on entering the nest
  EXPECT_EQ(SecondsUntilLeave(p, rng), 40);  // 40 * 0.025 = 1 (rounding must not add a second)
  p.OnEnterRest();
  EXPECT_EQ(p.motivation(), 0.0);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 40);  // impatience unchanged without a new trial
}

TEST(AllianceTest, TaskTimeCanBeTheTripTime) {
  AllianceParams params = MindSAlliance();
  AlliancePolicy search(params, kMindSTimeout);
  params.task_time = AllianceTaskTime::kTripTime;
  AlliancePolicy trip(params, kMindSTimeout);
  search.OnSuccess(40, 55);  // found after 40 s, deposited 55 s after leaving the nest
  trip.OnSuccess(40, 55);
  EXPECT_NEAR(search.task_time_s(), 40.0, 1e-9);
  EXPECT_NEAR(trip.task_time_s(), 55.0, 1e-9);
  trip.OnFailure(228);  // a failure contributes the timeout value either way
  EXPECT_NEAR(trip.task_time_s(), 141.5 + 86.5 * std::sqrt(2.0), 1e-9);
}

TEST(AllianceTest, TaskTimeIsMeanPlusSampleSdOfAllTrials) {
  AlliancePolicy p(MindSAlliance(), kMindSTimeout);
  p.OnSuccess(40, 40);
  p.OnFailure(228);  // a failure counts with the timeout value
  // mean = 134; sample sd = sqrt(((40-134)^2 + (228-134)^2) / 1) = 94 sqrt(2) = 132.936;
  // task_time = 266.936; denominator = 12 + (266.936 - 12) * 1 = 266.936.
  const double tt2 = 134.0 + 94.0 * std::sqrt(2.0);
  EXPECT_NEAR(p.task_time_s(), tt2, 1e-9);
  EXPECT_NEAR(p.impatience(), 1.0 / tt2, kEps);
  EXPECT_NEAR(p.MeanRestS(), tt2, 1e-9);
  p.OnSuccess(100, 100);
  // mean = 368 / 3 = 122.667; sum of squares about the mean = 1600 + 51984 + 10000 - 368^2 / 3
  // = 18442.667; sd = sqrt(18442.667 / 2) = 96.028; task_time = 218.694.
  const double tt3 = 368.0 / 3 + std::sqrt((63584.0 - 368.0 * 368.0 / 3) / 2);
  EXPECT_NEAR(tt3, 218.694, 1e-3);
  EXPECT_NEAR(p.task_time_s(), tt3, 1e-9);
  EXPECT_NEAR(p.MeanRestS(), tt3, 1e-9);
  p.OnEnterRest();  // first call: m stays 0.87
  Rng rng(1);
  // 0.87 + n / 218.694 >= 1  <=>  n >= 28.43.
  EXPECT_EQ(SecondsUntilLeave(p, rng), 29);
  p.OnEnterRest();
  EXPECT_EQ(SecondsUntilLeave(p, rng), 219);  // ceil(218.694)
}

TEST(AllianceTest, RestIsCappedAtTMax) {
  AlliancePolicy p(MindSAlliance(), kMindSTimeout);
  p.OnFailure(1000);  // task_time 1000 -> delta_fast = 1 / 1000, implied rest 1000 s > T_max
  EXPECT_NEAR(p.impatience(), 0.001, kEps);
  EXPECT_NEAR(p.MeanRestS(), 667.0, kEps);  // min(T_max, 1000)
  EXPECT_NEAR(p.Pl(), 1.0 / 667, kEps);
  p.OnEnterRest();  // first rest: m(0) = 0.87 -> leaves after 130 s (0.87 + 130 * 0.001 = 1)
  Rng rng(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 130);
  p.OnEnterRest();
  // m(667) = 0.667 < 1; at 668 s resting_time > T_max forces m = theta.
  EXPECT_EQ(SecondsUntilLeave(p, rng), 668);
  EXPECT_DOUBLE_EQ(p.motivation(), 1.0);
}

TEST(AllianceTest, ShortTaskTimeClampsTheDelayToOneSecond) {
  AlliancePolicy p(MindSAlliance(), kMindSTimeout);
  p.OnSuccess(0.5, 0.5);  // 12 + (0.5 - 12) = 0.5 s -> clamped to 1 s
  EXPECT_NEAR(p.impatience(), 1.0, kEps);
  EXPECT_NEAR(p.MeanRestS(), 1.0, kEps);
  p.OnEnterRest();
  p.OnEnterRest();
  Rng rng(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 1);
}

TEST(AllianceTest, ExplicitDelaysAndRange) {
  AllianceParams params;
  params.theta = 2.0;
  params.min_delay_s = 10;
  params.max_delay_s = 100;
  params.low_s = 20;
  params.high_s = 60;
  AlliancePolicy p(params, kMindSTimeout);
  EXPECT_DOUBLE_EQ(p.max_delay_s(), 100.0);
  EXPECT_NEAR(p.motivation(), 1.74, kEps);       // 0.87 * 2
  EXPECT_NEAR(p.impatience(), 2.0 / 100, kEps);  // theta / max_delay
  p.OnSuccess(30, 30);
  // scale_factor = (100 - 10) / (60 - 20) = 2.25; delta_fast = 2 / (10 + (30 - 20) * 2.25) = 2 / 32.5
  EXPECT_NEAR(p.impatience(), 2.0 / 32.5, kEps);
  EXPECT_NEAR(p.MeanRestS(), 32.5, 1e-9);  // theta / impatience
}

// ---- Alg. 4: Li (Tables 5.2-5.4: T_init 30, Delta+ 5, Delta- -5, delta+ 2.4, delta- 0.5,
// E 1.9, F 0.3, U 2, V 0.5; T_l in [1, 667]) ----

TEST(LiTest, Initialisation) {
  LiPolicy p(LiParams{});
  EXPECT_TRUE(p.TimeBased());
  EXPECT_DOUBLE_EQ(p.tl_s(), 30.0);
  EXPECT_DOUBLE_EQ(p.MeanRestS(), 30.0);
  EXPECT_NEAR(p.Pl(), 1.0 / 30, kEps);
  EXPECT_EQ(p.last(), LiPolicy::Outcome::kVoid);
  EXPECT_FALSE(p.repeat());
  p.OnEnterRest();
  Rng rng(1), reference(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 30);
  EXPECT_TRUE(SameState(rng, reference));  // deterministic: no draws
}

TEST(LiTest, ConsecutiveSuccessesEnlargeEverySecondRepeat) {
  LiPolicy p(LiParams{});
  p.OnSuccess(10, 10);  // r = void: repeat = false; T = 0.5 * (30 - 5) = 12.5
  EXPECT_NEAR(p.tl_s(), 12.5, kEps);
  EXPECT_FALSE(p.repeat());
  EXPECT_EQ(p.last(), LiPolicy::Outcome::kSuccess);
  p.OnSuccess(10, 10);  // r = success, repeat false: no enlarge; repeat = true; T = 0.5 * 7.5
  EXPECT_NEAR(p.tl_s(), 3.75, kEps);
  EXPECT_TRUE(p.repeat());
  EXPECT_DOUBLE_EQ(p.offset_minus(), -5.0);
  EXPECT_DOUBLE_EQ(p.factor_minus(), 0.5);
  p.OnSuccess(10, 10);  // repeat: Delta- = 1.9 * -5 = -9.5; delta- = 0.5 + 0.3 * (0.5 - 1) = 0.35
  EXPECT_NEAR(p.offset_minus(), -9.5, kEps);
  EXPECT_NEAR(p.factor_minus(), 0.35, kEps);
  EXPECT_FALSE(p.repeat());
  EXPECT_DOUBLE_EQ(p.tl_s(), 1.0);  // 0.35 * (3.75 - 9.5) = -2.01 -> T_min
  p.OnSuccess(10, 10);  // no enlarge; repeat = true
  EXPECT_NEAR(p.offset_minus(), -9.5, kEps);
  EXPECT_TRUE(p.repeat());
  p.OnSuccess(10, 10);  // Delta- = -18.05; delta- = 0.35 + 0.3 * (-0.65) = 0.155 -> 0.2
  EXPECT_NEAR(p.offset_minus(), -18.05, 1e-9);
  EXPECT_DOUBLE_EQ(p.factor_minus(), 0.2);
  p.OnSuccess(10, 10);  // no enlarge
  p.OnSuccess(10, 10);  // Delta- = -34.295 -> -30; delta- = 0.2 + 0.3 * (-0.8) = -0.04 -> 0.2
  EXPECT_DOUBLE_EQ(p.offset_minus(), -30.0);
  EXPECT_DOUBLE_EQ(p.factor_minus(), 0.2);
  EXPECT_DOUBLE_EQ(p.tl_s(), 1.0);
  // The + side is untouched by successes.
  EXPECT_DOUBLE_EQ(p.offset_plus(), 5.0);
  EXPECT_DOUBLE_EQ(p.factor_plus(), 2.4);
  p.OnEnterRest();
  Rng rng(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 1);
}

TEST(LiTest, ConsecutiveFailuresEnlargeAndHitTheBounds) {
  LiPolicy p(LiParams{});
  p.OnFailure(228);  // r = void; T = 2.4 * (30 + 5) = 84
  EXPECT_NEAR(p.tl_s(), 84.0, 1e-9);
  EXPECT_EQ(p.last(), LiPolicy::Outcome::kFailure);
  p.OnFailure(228);  // no enlarge; repeat = true; T = 2.4 * (84 + 5) = 213.6
  EXPECT_NEAR(p.tl_s(), 213.6, 1e-9);
  p.OnFailure(228);  // Delta+ = 9.5; delta+ = 2.4 + 0.3 * 1.4 = 2.82; T = 2.82 * 223.1 = 629.142
  EXPECT_NEAR(p.offset_plus(), 9.5, kEps);
  EXPECT_NEAR(p.factor_plus(), 2.82, kEps);
  EXPECT_NEAR(p.tl_s(), 629.142, 1e-9);
  p.OnFailure(228);  // T = 2.82 * 638.642 = 1801 -> T_max
  EXPECT_DOUBLE_EQ(p.tl_s(), 667.0);
  EXPECT_NEAR(p.Pl(), 1.0 / 667, kEps);
  p.OnFailure(228);  // Delta+ = 18.05; delta+ = 2.82 + 0.3 * 1.82 = 3.366
  EXPECT_NEAR(p.offset_plus(), 18.05, 1e-9);
  EXPECT_NEAR(p.factor_plus(), 3.366, 1e-9);
  p.OnFailure(228);
  p.OnFailure(228);  // Delta+ = 34.295 -> 30; delta+ = 3.366 + 0.3 * 2.366 = 4.0758
  EXPECT_DOUBLE_EQ(p.offset_plus(), 30.0);
  EXPECT_NEAR(p.factor_plus(), 4.0758, 1e-9);
  p.OnFailure(228);
  p.OnFailure(228);  // delta+ = 4.0758 + 0.3 * 3.0758 = 4.99854
  EXPECT_NEAR(p.factor_plus(), 4.99854, 1e-9);
  p.OnFailure(228);
  p.OnFailure(228);  // delta+ = 4.99854 + 0.3 * 3.99854 = 6.198 -> 5
  EXPECT_DOUBLE_EQ(p.factor_plus(), 5.0);
  EXPECT_DOUBLE_EQ(p.tl_s(), 667.0);
  EXPECT_DOUBLE_EQ(p.offset_minus(), -5.0);  // the - side is untouched by failures
  EXPECT_DOUBLE_EQ(p.factor_minus(), 0.5);
  p.OnEnterRest();
  Rng rng(1);
  EXPECT_EQ(SecondsUntilLeave(p, rng), 667);
}

// Sec. 5.4.2: the constants were tuned so that a few consecutive updates cross [1, 667]. With the
// decoded Alg. 4 it takes five (the first update, from r = void, never enlarges).
TEST(LiTest, FiveConsecutiveUpdatesCrossTheRange) {
  LiParams params;
  params.t_init_s = 1.0;
  LiPolicy up(params);
  // 2.4 * 6 = 14.4; 2.4 * 19.4 = 46.56; 2.82 * 56.06 = 158.09; 2.82 * 167.59 = 472.60;
  // 3.366 * 490.65 = 1651.5 -> 667.
  const double expected_up[] = {14.4, 46.56, 158.0892, 472.601544, 667.0};
  for (double expected : expected_up) {
    up.OnFailure(228);
    EXPECT_NEAR(up.tl_s(), expected, 1e-6);
  }
  params.t_init_s = 667.0;
  LiPolicy down(params);
  // 0.5 * 662 = 331; 0.5 * 326 = 163; 0.35 * 153.5 = 53.725; 0.35 * 44.225 = 15.47875;
  // 0.2 * (15.47875 - 18.05) < 0 -> 1.
  const double expected_down[] = {331.0, 163.0, 53.725, 15.47875, 1.0};
  for (double expected : expected_down) {
    down.OnSuccess(10, 10);
    EXPECT_NEAR(down.tl_s(), expected, 1e-9);
  }
}

TEST(LiTest, DirectionSwitchUndoesTheLastUpdateAndShrinks) {
  LiPolicy p(LiParams{});
  p.OnFailure(228);  // T = 2.4 * 35 = 84
  p.OnSuccess(10, 10);
  // Undo: 84 / 2.4 - 5 = 30. Shrink +: Delta+ = 5 / 2 = 2.5; delta+ = 2.4 - 0.5 * 1.4 = 1.7.
  // Then T = 0.5 * (30 - 5) = 12.5.
  EXPECT_NEAR(p.offset_plus(), 2.5, kEps);
  EXPECT_NEAR(p.factor_plus(), 1.7, kEps);
  EXPECT_FALSE(p.repeat());
  EXPECT_NEAR(p.tl_s(), 12.5, 1e-9);
  EXPECT_EQ(p.last(), LiPolicy::Outcome::kSuccess);
  p.OnFailure(228);
  // Undo: 12.5 / 0.5 - (-5) = 30. Shrink -: Delta- = -2.5; delta- = 0.5 - 0.5 * (-0.5) = 0.75.
  // Then T = 1.7 * (30 + 2.5) = 55.25.
  EXPECT_NEAR(p.offset_minus(), -2.5, kEps);
  EXPECT_NEAR(p.factor_minus(), 0.75, kEps);
  EXPECT_NEAR(p.tl_s(), 55.25, 1e-9);
  EXPECT_EQ(p.last(), LiPolicy::Outcome::kFailure);
  p.OnSuccess(10, 10);
  // Undo: 55.25 / 1.7 - 2.5 = 30. Delta+ = 1.25 -> 2 (bound); delta+ = 1.7 - 0.5 * 0.7 = 1.35.
  // Then T = 0.75 * (30 - 2.5) = 20.625.
  EXPECT_DOUBLE_EQ(p.offset_plus(), 2.0);
  EXPECT_NEAR(p.factor_plus(), 1.35, kEps);
  EXPECT_NEAR(p.tl_s(), 20.625, 1e-9);
  p.OnFailure(228);
  // Undo: 20.625 / 0.75 + 2.5 = 30. Delta- = -1.25 -> -2; delta- = 0.75 + 0.5 * 0.25 = 0.875.
  // Then T = 1.35 * (30 + 2) = 43.2.
  EXPECT_DOUBLE_EQ(p.offset_minus(), -2.0);
  EXPECT_NEAR(p.factor_minus(), 0.875, kEps);
  EXPECT_NEAR(p.tl_s(), 43.2, 1e-9);
  // Repeated shrinking: delta+ -> 1.35 - 0.5 * 0.35 = 1.175 -> 1.1 after two more switches.
  p.OnSuccess(10, 10);
  EXPECT_NEAR(p.factor_plus(), 1.175, kEps);
  p.OnFailure(228);
  p.OnSuccess(10, 10);
  EXPECT_DOUBLE_EQ(p.factor_plus(), 1.1);  // 1.175 - 0.5 * 0.175 = 1.0875 -> 1.1
}

TEST(LiTest, SwitchClearsRepeatSoTheNextSameOutcomeDoesNotEnlarge) {
  LiPolicy p(LiParams{});
  p.OnSuccess(10, 10);  // 12.5
  p.OnSuccess(10, 10);  // 3.75, repeat = true
  ASSERT_TRUE(p.repeat());
  p.OnFailure(228);
  // Undo: 3.75 / 0.5 + 5 = 12.5; Delta- = -2.5; delta- = 0.75; repeat = false;
  // T = 2.4 * (12.5 + 5) = 42.
  EXPECT_FALSE(p.repeat());
  EXPECT_NEAR(p.tl_s(), 42.0, 1e-9);
  p.OnFailure(228);  // r = failure, repeat false: no enlarge; repeat = true; T = 2.4 * 47 = 112.8
  EXPECT_DOUBLE_EQ(p.offset_plus(), 5.0);
  EXPECT_TRUE(p.repeat());
  EXPECT_NEAR(p.tl_s(), 112.8, 1e-9);
}

TEST(LiTest, UndoAfterAClampedUpdateIsNotExact) {
  LiPolicy p(LiParams{});
  p.OnSuccess(10, 10);  // 12.5
  p.OnSuccess(10, 10);  // 3.75
  p.OnSuccess(10, 10);  // Delta- = -9.5, delta- = 0.35; 0.35 * (3.75 - 9.5) < 0 -> 1
  ASSERT_DOUBLE_EQ(p.tl_s(), 1.0);
  p.OnFailure(228);
  // Undo from the clamped value: 1 / 0.35 + 9.5 = 12.357; Delta- = -4.75;
  // delta- = 0.35 + 0.5 * 0.65 = 0.675; T = 2.4 * (12.357 + 5) = 41.657.
  EXPECT_NEAR(p.offset_minus(), -4.75, kEps);
  EXPECT_NEAR(p.factor_minus(), 0.675, kEps);
  EXPECT_NEAR(p.tl_s(), 2.4 * (1.0 / 0.35 + 9.5 + 5.0), 1e-9);
}

TEST(LiTest, RestLastsCeilTl) {
  LiPolicy p(LiParams{});
  p.OnSuccess(10, 10);  // T_l = 12.5
  Rng rng(1);
  p.OnEnterRest();
  EXPECT_EQ(SecondsUntilLeave(p, rng), 13);
  p.OnEnterRest();  // resets the rest counter
  EXPECT_EQ(SecondsUntilLeave(p, rng), 13);
}

// ---- Factory and names ----

TEST(MakeRestPolicyTest, BuildsEachRule) {
  PolicyParams params;
  params.kind = PolicyKind::kVariableDelta;
  auto vd = MakeRestPolicy(params, 71.2);
  ASSERT_NE(dynamic_cast<VariableDeltaPolicy*>(vd.get()), nullptr);
  EXPECT_DOUBLE_EQ(vd->Pl(), 0.033);

  params.kind = PolicyKind::kFixedDelta;
  auto fd = MakeRestPolicy(params, 71.2);
  ASSERT_NE(dynamic_cast<FixedDeltaPolicy*>(fd.get()), nullptr);
  EXPECT_DOUBLE_EQ(fd->Pl(), 0.0015);

  params.kind = PolicyKind::kAlwaysOut;
  auto ao = MakeRestPolicy(params, 71.2);
  ASSERT_NE(dynamic_cast<AlwaysOutPolicy*>(ao.get()), nullptr);
  EXPECT_DOUBLE_EQ(ao->Pl(), 1.0);

  params.kind = PolicyKind::kAlliance;
  auto al = MakeRestPolicy(params, 228);
  ASSERT_NE(dynamic_cast<AlliancePolicy*>(al.get()), nullptr);
  EXPECT_TRUE(al->TimeBased());
  EXPECT_NEAR(al->MeanRestS(), 228.0, 1e-9);  // the search timeout became max_delay

  params.kind = PolicyKind::kLi;
  auto li = MakeRestPolicy(params, 228);
  ASSERT_NE(dynamic_cast<LiPolicy*>(li.get()), nullptr);
  EXPECT_TRUE(li->TimeBased());
  EXPECT_DOUBLE_EQ(li->MeanRestS(), 30.0);
}

TEST(NamesTest, MatchTheProtobufEnumSpellings) {
  EXPECT_EQ(ToString(RobotKind::kSBot), "SBOT");
  EXPECT_EQ(ToString(RobotKind::kMindSBot), "MINDSBOT");
  EXPECT_EQ(ToString(Fidelity::kPlanar), "PLANAR");
  EXPECT_EQ(ToString(Fidelity::kWheeled), "WHEELED");
  EXPECT_EQ(ToString(WheeledDrive::kDrivenContacts), "DRIVEN_CONTACTS");
  EXPECT_EQ(ToString(WheeledDrive::kHingedWheels), "HINGED_WHEELS");
  EXPECT_EQ(ToString(PolicyKind::kVariableDelta), "VARIABLE_DELTA");
  EXPECT_EQ(ToString(PolicyKind::kFixedDelta), "FIXED_DELTA");
  EXPECT_EQ(ToString(PolicyKind::kAlliance), "ALLIANCE");
  EXPECT_EQ(ToString(PolicyKind::kLi), "LI");
  EXPECT_EQ(ToString(PolicyKind::kAlwaysOut), "ALWAYS_OUT");
}

}  // namespace
}  // namespace dolsim::foraging
