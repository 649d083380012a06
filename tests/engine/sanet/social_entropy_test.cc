#include "dolsim/sanet/social_entropy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "dolsim/core/random.h"

namespace dolsim::sanet {
namespace {

using sanet::EntropyMethod;
constexpr auto kSingle = EntropyMethod::kSingleLinkage;
constexpr auto kCu = EntropyMethod::kBalchCu;

// H of cluster sizes {2, 1}: log2(3) - 2/3 bits.
const double kLog2Of3 = std::log2(3.0);
const double kH21 = kLog2Of3 - 2.0 / 3.0;

TEST(SocialEntropyTest, TwoPointsGiveTheirDistance) {
  // H = 1 bit until d reaches the distance, then 0.
  const std::vector<double> pts = {0.1, 0.2, 0.4, 0.6};  // distance 0.5
  EXPECT_NEAR(SocialEntropy(pts, 2, kSingle), 0.5, 1e-12);
  EXPECT_NEAR(SocialEntropy(pts, 2, kCu), 0.5, 1e-12);
}

TEST(SocialEntropyTest, ThreeCollinearPointsHandComputed) {
  // Points 0, 1, 3 on a line. Single linkage merges at 1 and 2:
  //   S = log2(3) * 1 + H(2,1) * (2 - 1).
  // Complete linkage (Cu) merges {0,1} at 1, then {0,1}+{3} at diameter 3:
  //   S = log2(3) * 1 + H(2,1) * (3 - 1).
  const std::vector<double> pts = {0.0, 1.0, 3.0};
  EXPECT_NEAR(SocialEntropy(pts, 1, kSingle), kLog2Of3 + kH21, 1e-12);
  EXPECT_NEAR(SocialEntropy(pts, 1, kCu), kLog2Of3 + 2 * kH21, 1e-12);
}

TEST(SocialEntropyTest, CuDiffersFromSingleLinkageOnAChain) {
  // Equally spaced 0, 1, 2: single linkage joins all at d = 1 (chaining), S = log2(3);
  // Cu needs d = 2 for the class {0, 1, 2}: S = log2(3) + H(2,1) * 1.
  const std::vector<double> pts = {0.0, 1.0, 2.0};
  EXPECT_NEAR(SocialEntropy(pts, 1, kSingle), kLog2Of3, 1e-12);
  EXPECT_NEAR(SocialEntropy(pts, 1, kCu), kLog2Of3 + kH21, 1e-12);
  // Four points 0, 1, 2, 3: single linkage S = 2 bits * 1; complete linkage: {0,1} at 1,
  // {2,3} at 1 (ties by lowest index pair), then all at 3: S = 2 * 1 + 1 * (3 - 1) = 4.
  const std::vector<double> four = {0.0, 1.0, 2.0, 3.0};
  EXPECT_NEAR(SocialEntropy(four, 1, kSingle), 2.0, 1e-12);
  EXPECT_NEAR(SocialEntropy(four, 1, kCu), 4.0, 1e-12);
}

TEST(SocialEntropyTest, IdenticalPointsGiveZero) {
  const std::vector<double> pts(5 * 7, 0.3);
  EXPECT_EQ(SocialEntropy(pts, 5, kSingle), 0.0);
  EXPECT_EQ(SocialEntropy(pts, 5, kCu), 0.0);
  EXPECT_EQ(SocialEntropy(std::vector<double>{}, 5, kSingle), 0.0);
  EXPECT_EQ(SocialEntropy(std::vector<double>{0.2, 0.2}, 2, kSingle), 0.0);  // one point
}

TEST(SocialEntropyTest, DuplicatesJoinAtZero) {
  // {0, 0, 1}: at d = 0 the duplicates are one class, H(2,1) until d = 1.
  const std::vector<double> pts = {0.0, 0.0, 1.0};
  EXPECT_NEAR(SocialEntropy(pts, 1, kSingle), kH21, 1e-12);
  const EntropyCurve c = EntropyCurveOf(pts, 1, kSingle);
  ASSERT_EQ(c.levels.size(), 2u);
  EXPECT_EQ(c.levels[0], 0.0);
  EXPECT_NEAR(c.values[0], kH21, 1e-12);
  EXPECT_EQ(c.levels[1], 1.0);
  EXPECT_EQ(c.values[1], 0.0);
}

std::vector<double> RandomPoints(uint64_t seed, int n, int dims) {
  Rng rng(seed);
  std::vector<double> v(static_cast<size_t>(n) * dims);
  for (double& x : v) x = rng.Uniform();
  return v;
}

double Integral(const EntropyCurve& c) {
  double s = 0;
  for (size_t i = 0; i + 1 < c.levels.size(); ++i) s += c.values[i] * (c.levels[i + 1] - c.levels[i]);
  return s;
}

TEST(SocialEntropyTest, CurveIsMonotoneAndIntegratesToS) {
  for (auto method : {kSingle, kCu}) {
    const auto pts = RandomPoints(7, 37, 5);
    const EntropyCurve c = EntropyCurveOf(pts, 5, method);
    ASSERT_EQ(c.levels.size(), c.values.size());
    ASSERT_GE(c.levels.size(), 2u);
    EXPECT_NEAR(c.values.front(), std::log2(37.0), 1e-12);
    EXPECT_EQ(c.values.back(), 0.0);
    for (size_t i = 1; i < c.levels.size(); ++i) {
      EXPECT_GT(c.levels[i], c.levels[i - 1]);
      EXPECT_LT(c.values[i], c.values[i - 1]);  // H decreases with d (Sec. 6.8.1)
    }
    EXPECT_NEAR(Integral(c), SocialEntropy(pts, 5, method), 1e-12);
  }
}

TEST(SocialEntropyTest, CuIsAtLeastSingleLinkage) {
  // Complete-linkage clusters at level d refine single-linkage ones, so H_Cu(d) >= H_SL(d).
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const auto pts = RandomPoints(seed, 20, 3);
    EXPECT_GE(SocialEntropy(pts, 3, kCu), SocialEntropy(pts, 3, kSingle) - 1e-12);
  }
}

TEST(SocialEntropyTest, InvariantToPermutationTranslationAndScalesLinearly) {
  const int n = 15, dims = 4;
  const auto pts = RandomPoints(3, n, dims);
  for (auto method : {kSingle, kCu}) {
    const double s = SocialEntropy(pts, dims, method);
    std::vector<double> reversed(pts.size()), shifted(pts), scaled(pts);
    for (int i = 0; i < n; ++i)
      for (int c = 0; c < dims; ++c) reversed[(n - 1 - i) * dims + c] = pts[i * dims + c];
    for (size_t k = 0; k < pts.size(); ++k) {
      shifted[k] += 0.75;
      scaled[k] *= 2.5;
    }
    EXPECT_NEAR(SocialEntropy(reversed, dims, method), s, 1e-12);
    EXPECT_NEAR(SocialEntropy(shifted, dims, method), s, 1e-12);
    EXPECT_NEAR(SocialEntropy(scaled, dims, method), 2.5 * s, 1e-11);
  }
}

TEST(SocialEntropyTest, SeparatingTwoGroupsIncreasesS) {
  // Two tight groups of 3 on a line; moving them apart by t adds H({3,3}) = 1 bit * t (the
  // last merge height is gap - 0.02 for single linkage, gap + 0.02 for Cu).
  auto make = [](double gap) {
    return std::vector<double>{0, 0.01, 0.02, gap, gap + 0.01, gap + 0.02};
  };
  for (auto method : {kSingle, kCu}) {
    const double a = SocialEntropy(make(0.5), 1, method);
    const double b = SocialEntropy(make(0.7), 1, method);
    EXPECT_NEAR(b - a, 0.2, 1e-9);
  }
}

TEST(SocialEntropyTest, ClusteringPointDropsTheLastTask) {
  AgentPoint a{{0.1, 0.2, 0.3, 0.4}, 0.5, 0.6, false};
  const auto p = ClusteringPoint(a);
  static_assert(kEntropyDims == 5);
  EXPECT_EQ(p[0], 0.1);
  EXPECT_EQ(p[1], 0.2);
  EXPECT_EQ(p[2], 0.3);
  EXPECT_EQ(p[3], 0.5);
  EXPECT_EQ(p[4], 0.6);
  // The AgentPoint overload equals the point overload.
  AgentPoint b{{0.7, 0.1, 0.1, 0.1}, 0.2, 0.9, true};
  std::vector<AgentPoint> agents = {a, b};
  const auto pb = ClusteringPoint(b);
  std::vector<double> pts(p.begin(), p.end());
  pts.insert(pts.end(), pb.begin(), pb.end());
  EXPECT_NEAR(SocialEntropy(agents, kSingle), SocialEntropy(pts, kEntropyDims, kSingle), 1e-15);
}

// The Sec. 6.7 scenario, normalised: 25 motes on a 5 x 5 grid (cell centres) and 12 robots at the
// corners, all with uniform task probabilities.
std::vector<AgentPoint> GridScenario(int robots) {
  std::vector<AgentPoint> agents;
  const std::array<double, 4> uniform = {0.25, 0.25, 0.25, 0.25};
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) agents.push_back({uniform, 0.1 + 0.2 * c, 0.1 + 0.2 * r, false});
  const double corners[4][2] = {{0.004, 0.004}, {0.996, 0.004}, {0.004, 0.996}, {0.996, 0.996}};
  for (int k = 0; k < robots; ++k) {
    const auto& cn = corners[k % 4];
    agents.push_back({uniform, cn[0] + 0.004 * (k / 4), cn[1], true});
  }
  return agents;
}

TEST(SocialEntropyTest, LowerBoundIsBelowUpperBoundEstimate) {
  for (auto method : {kSingle, kCu}) {
    const auto agents = GridScenario(12);
    const double lower = EntropyLowerBound(agents, method);
    const UpperBoundEstimate upper = EstimateEntropyUpperBound(agents, method, 4, 500, 42);
    ASSERT_EQ(upper.local_maxima.size(), 4u);
    EXPECT_GT(lower, 0.0);
    EXPECT_GT(upper.median, lower);
    for (double m : upper.local_maxima) EXPECT_GT(m, lower);
  }
}

TEST(SocialEntropyTest, LowerBoundIgnoresTaskProbabilities) {
  auto agents = GridScenario(4);
  const double lower = EntropyLowerBound(agents, kSingle);
  EXPECT_NEAR(SocialEntropy(agents, kSingle), lower, 1e-15);  // already uniform
  agents[3].p = {1, 0, 0, 0};
  EXPECT_NEAR(EntropyLowerBound(agents, kSingle), lower, 1e-15);
  EXPECT_GT(SocialEntropy(agents, kSingle), lower);
}

TEST(SocialEntropyTest, UpperBoundIsDeterministicForASeed) {
  const auto agents = GridScenario(8);
  const auto a = EstimateEntropyUpperBound(agents, kSingle, 3, 300, 9);
  const auto b = EstimateEntropyUpperBound(agents, kSingle, 3, 300, 9);
  const auto c = EstimateEntropyUpperBound(agents, kSingle, 3, 300, 10);
  EXPECT_EQ(a.local_maxima, b.local_maxima);
  EXPECT_EQ(a.median, b.median);
  EXPECT_NE(a.local_maxima, c.local_maxima);
}

TEST(SocialEntropyTest, UpperBoundMedianOfLocalMaxima) {
  const auto agents = GridScenario(4);
  const auto u = EstimateEntropyUpperBound(agents, kSingle, 5, 200, 1);
  std::vector<double> sorted = u.local_maxima;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(u.median, sorted[2]);
}

TEST(SocialEntropyTest, UpperBoundAtDefaultsIsAboveTheLowerBound) {
  // Sec. 6.7 with 12 robots: 37 agents, the default 8 starts x 2000 iterations. Its cost is
  // measured by BM_EntropyUpperBound in bench/sanet_bench.cc, not asserted here.
  const auto agents = GridScenario(12);
  for (auto method : {kSingle, kCu}) {
    const auto u = EstimateEntropyUpperBound(agents, method, 8, 2000, 1);
    ASSERT_EQ(u.local_maxima.size(), 8u);
    const double lower = EntropyLowerBound(agents, method);
    EXPECT_GT(u.median, lower);
    for (double m : u.local_maxima) {
      EXPECT_TRUE(std::isfinite(m));
      EXPECT_GT(m, lower);
    }
  }
}

}  // namespace
}  // namespace dolsim::sanet
