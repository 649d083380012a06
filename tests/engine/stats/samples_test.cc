// Pairing by instance (dolsim/stats/samples.h): keys present in every sample, in key order, a
// key twice in one sample refused, and the descriptions of a sample.
#include "dolsim/stats/samples.h"

#include <gtest/gtest.h>

#include <vector>

namespace dolsim::stats {
namespace {

PairKey K(int32_t instance, std::vector<FactorValue> factors = {}, int32_t robot = -1) {
  return PairKey{instance, std::move(factors), robot};
}

TEST(PairByKey, KeepsTheKeysOfEverySampleInKeyOrder) {
  // Instance 3 is missing from b; a lists its runs out of order.
  const Sample a = {{K(2), 20}, {K(1), 10}, {K(3), 30}};
  const Sample b = {{K(1), 11}, {K(2), 21}};
  const std::vector<Sample> samples = {a, b};
  const PairedSamples p = PairByKey(samples);
  ASSERT_TRUE(p.ok());
  ASSERT_EQ(p.keys.size(), 2u);
  EXPECT_EQ(p.keys[0].instance, 1);
  EXPECT_EQ(p.keys[1].instance, 2);
  EXPECT_EQ(p.values[0], (std::vector<double>{10, 20}));
  EXPECT_EQ(p.values[1], (std::vector<double>{11, 21}));
}

TEST(PairByKey, FactorsAndRobotsTellPairsApart) {
  // Same instance, two densities left free and two robots: four pairs, ordered by
  // (instance, factors, robot) with the density compared as a number (0.005 < 0.01).
  const Sample a = {{K(1, {std::string("VD"), 0.01}, 0), 1}, {K(1, {std::string("VD"), 0.005}, 0), 2},
                    {K(1, {std::string("VD"), 0.01}, 1), 3}, {K(1, {std::string("VD"), 0.005}, 1), 4}};
  const Sample b = a;
  const std::vector<Sample> samples = {a, b};
  const PairedSamples p = PairByKey(samples);
  ASSERT_TRUE(p.ok());
  ASSERT_EQ(p.keys.size(), 4u);
  EXPECT_EQ(p.values[0], (std::vector<double>{2, 4, 1, 3}));
}

TEST(PairByKey, RefusesAKeyTwiceInOneSample) {
  const Sample a = {{K(1), 1}, {K(2), 2}};
  const Sample b = {{K(1), 1}, {K(2), 2}, {K(2), 3}};
  const std::vector<Sample> samples = {a, b};
  const PairedSamples p = PairByKey(samples);
  EXPECT_FALSE(p.ok());
  EXPECT_EQ(p.duplicate_sample, 1);
  EXPECT_EQ(p.duplicate.instance, 2);
  EXPECT_TRUE(p.keys.empty());
}

TEST(PairByKey, NoCommonKeyGivesNoPairs) {
  const std::vector<Sample> samples = {{{K(1), 1}}, {{K(2), 2}}, {{K(1), 3}}};
  const PairedSamples p = PairByKey(samples);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(p.keys.empty());
}

TEST(BlocksOf, IsRowMajorOneBlockPerPair) {
  const std::vector<Sample> samples = {{{K(1), 1}, {K(2), 2}}, {{K(1), 10}, {K(2), 20}},
                                       {{K(2), 200}, {K(1), 100}}};
  const PairedSamples p = PairByKey(samples);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(BlocksOf(p), (std::vector<double>{1, 10, 100, 2, 20, 200}));
}

TEST(Describe, MedianAndMean) {
  EXPECT_EQ(Describe(std::vector<double>{}).n, 0);
  const Description odd = Describe(std::vector<double>{3, 1, 2});
  EXPECT_EQ(odd.n, 3);
  EXPECT_DOUBLE_EQ(odd.median, 2);
  EXPECT_DOUBLE_EQ(odd.mean, 2);
  const Description even = Describe(std::vector<double>{4, 1, 2, 10});
  EXPECT_DOUBLE_EQ(even.median, 3);
  EXPECT_DOUBLE_EQ(even.mean, 4.25);
}

}  // namespace
}  // namespace dolsim::stats
