// The prey schedule of an instance (Sec. 4.7.1, 4.8): determinism, density, coupling, positions.
#include "dolsim/foraging/prey_schedule.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {
namespace {

std::vector<PreyAppearance> Schedule(uint64_t seed, double density, double duration_s,
                                     const std::vector<DensityChange>& changes = {}) {
  return MakePreySchedule(seed, density, changes, duration_s, ArenaParams{});
}

bool Same(const PreyAppearance& a, const PreyAppearance& b) {
  return a.t_s == b.t_s && a.x_m == b.x_m && a.y_m == b.y_m;
}

TEST(DensityAtTest, LastChangeInForceWins) {
  const std::vector<DensityChange> changes = {{3600, 0.04}, {5000, 0.0}, {6000, 1.0}};
  EXPECT_DOUBLE_EQ(DensityAt(0.005, {}, 100), 0.005);
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 1), 0.005);
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 3599), 0.005);
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 3600), 0.04);  // at_s <= t: in force at at_s
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 4999.5), 0.04);
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 5000), 0.0);
  EXPECT_DOUBLE_EQ(DensityAt(0.005, changes, 1e9), 1.0);
}

TEST(PreyScheduleTest, SameSeedSameSchedule) {
  const auto a = Schedule(42, 0.02, 3600);
  const auto b = Schedule(42, 0.02, 3600);
  ASSERT_FALSE(a.empty());
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(Same(a[i], b[i])) << i;
}

TEST(PreyScheduleTest, DifferentSeedsDiffer) {
  const auto a = Schedule(1, 0.02, 3600);
  const auto b = Schedule(2, 0.02, 3600);
  ASSERT_FALSE(a.empty());
  ASSERT_FALSE(b.empty());
  bool differ = a.size() != b.size();
  for (size_t i = 0; !differ && i < a.size(); ++i) differ = !Same(a[i], b[i]);
  EXPECT_TRUE(differ);
}

TEST(PreyScheduleTest, WholeSecondsInOrderWithinDuration) {
  const auto s = Schedule(7, 0.05, 1000.7);
  ASSERT_FALSE(s.empty());
  double last = 0;
  for (const auto& p : s) {
    EXPECT_EQ(p.t_s, std::floor(p.t_s));
    EXPECT_GT(p.t_s, last);  // at most one prey per second, strictly increasing
    EXPECT_GE(p.t_s, 1.0);
    EXPECT_LE(p.t_s, 1000.0);
    last = p.t_s;
  }
}

TEST(PreyScheduleTest, ExtremeDensities) {
  EXPECT_TRUE(Schedule(3, 0.0, 3600).empty());
  const auto every = Schedule(3, 1.0, 10.7);  // u < 1 always: a prey each second 1..10
  ASSERT_EQ(every.size(), 10u);
  for (size_t i = 0; i < every.size(); ++i) EXPECT_EQ(every[i].t_s, static_cast<double>(i + 1));
  EXPECT_TRUE(Schedule(3, 1.0, 0.5).empty());
  EXPECT_TRUE(Schedule(3, 1.0, 0.0).empty());
}

TEST(PreyScheduleTest, MeanCountMatchesDensity) {
  // 100 instances of 3600 s at D = 0.01: expected 3600 prey in all, sd sqrt(3600 * 0.99) = 59.7.
  int64_t total = 0;
  for (uint64_t seed = 1; seed <= 100; ++seed) total += static_cast<int64_t>(Schedule(seed, 0.01, 3600).size());
  EXPECT_NEAR(static_cast<double>(total), 3600.0, 5 * 59.7);
}

TEST(PreyScheduleTest, DensityChangeIsRespected) {
  // Sec. 4.11: 0.005 until 3600 s, then 0.04. Summed over 50 instances:
  // before: t = 1..3599, n = 179950, mean 899.75, sd sqrt(n p (1-p)) = 29.9;
  // from:   t = 3600..7200, n = 180050, mean 7202, sd 83.1. Bounds at 5 sd.
  const std::vector<DensityChange> changes = {{3600, 0.04}};
  int64_t before = 0, after = 0;
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    for (const auto& p : Schedule(seed, 0.005, 7200, changes)) (p.t_s < 3600 ? before : after)++;
  }
  EXPECT_NEAR(static_cast<double>(before), 899.75, 5 * 29.9);
  EXPECT_NEAR(static_cast<double>(after), 7202.0, 5 * 83.1);

  // A change to zero stops appearances from its time on; from zero, none before the change.
  for (const auto& p : Schedule(9, 1.0, 200, {{100, 0.0}})) EXPECT_LT(p.t_s, 100.0);
  const auto late = Schedule(9, 0.0, 200, {{100, 1.0}});
  ASSERT_EQ(late.size(), 101u);  // t = 100..200
  EXPECT_EQ(late.front().t_s, 100.0);
}

TEST(PreyScheduleTest, DensitiesAreCoupled) {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const auto low = Schedule(seed, 0.01, 3600);
    const auto high = Schedule(seed, 0.02, 3600);
    EXPECT_GE(high.size(), low.size());
    size_t j = 0;
    for (const auto& p : low) {
      while (j < high.size() && high[j].t_s < p.t_s) ++j;
      ASSERT_LT(j, high.size()) << "seed " << seed << " t " << p.t_s;
      EXPECT_TRUE(Same(p, high[j])) << "seed " << seed << " t " << p.t_s;
    }
    // The coupling holds across a density change too: the changed schedule agrees with the
    // constant one on each side of the change.
    const auto changed = Schedule(seed, 0.01, 3600, {{1800, 0.02}});
    for (const auto& p : changed) {
      const auto& reference = p.t_s < 1800 ? low : high;
      bool found = false;
      for (const auto& q : reference) found = found || Same(p, q);
      EXPECT_TRUE(found) << "seed " << seed << " t " << p.t_s;
    }
  }
}

TEST(PreyScheduleTest, PositionsInTheAnnulusUniformByArea) {
  const ArenaParams arena;  // annulus [0.5, 1.1] m
  const auto s = MakePreySchedule(11, 1.0, {}, 20000, arena);
  ASSERT_EQ(s.size(), 20000u);
  // Median radius by area: r_med^2 = (0.5^2 + 1.1^2) / 2 = 0.73, r_med = 0.854 m.
  const double r_med = std::sqrt((0.25 + 1.21) / 2);
  int inside = 0, right = 0, top = 0;
  for (const auto& p : s) {
    const double r = std::hypot(p.x_m, p.y_m);
    EXPECT_GE(r, arena.prey_min_r_m - 1e-12);
    EXPECT_LE(r, arena.prey_max_r_m + 1e-12);
    inside += r < r_med ? 1 : 0;
    right += p.x_m > 0 ? 1 : 0;
    top += p.y_m > 0 ? 1 : 0;
  }
  // Each fraction has sd sqrt(0.25 / 20000) = 0.0035; allow 0.02 (~5.7 sd).
  EXPECT_NEAR(inside / 20000.0, 0.5, 0.02);
  EXPECT_NEAR(right / 20000.0, 0.5, 0.02);
  EXPECT_NEAR(top / 20000.0, 0.5, 0.02);
  // Uniform by radius would put 0.354 / 0.6 = 59% inside r_med; by area exactly half.
}

TEST(PreyScheduleTest, CustomAnnulus) {
  ArenaParams arena;
  arena.prey_min_r_m = 0.0;
  arena.prey_max_r_m = 0.2;
  for (const auto& p : MakePreySchedule(5, 1.0, {}, 500, arena)) {
    EXPECT_LE(std::hypot(p.x_m, p.y_m), 0.2 + 1e-12);
  }
}

}  // namespace
}  // namespace dolsim::foraging
