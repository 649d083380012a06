// Samples for the thesis's tests, and their pairing by instance (Sec. 4.8: every policy, group
// size and speed group meets the same problem instances, so values of the same instance are
// paired). Plain data, no storage or protos: the analysis builds Observations from its runs, and
// these functions pair them and describe them.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <variant>
#include <vector>

namespace dolsim::stats {

// The level of one factor in a run (a policy name, a group size, a density, ...).
using FactorValue = std::variant<int64_t, double, std::string>;

// What identifies a pair: the instance, the levels of the factors that some group leaves free (in
// a fixed order for every observation of a comparison), and the robot for per-robot values (-1
// for per-run values). Ordered as a tuple (instance, factors, robot), which is the order of pairs.
struct PairKey {
  int32_t instance = 0;
  std::vector<FactorValue> factors;
  int32_t robot = -1;
};
bool operator<(const PairKey& a, const PairKey& b);
bool operator==(const PairKey& a, const PairKey& b);

struct Observation {
  PairKey key;
  double value = 0;
};
using Sample = std::vector<Observation>;  // in run order

// The values of a sample, in its order.
std::vector<double> ValuesOf(const Sample& s);

// n, median (mean of the middle two for even n) and mean; 0 for an empty sample.
struct Description {
  int n = 0;
  double median = 0;
  double mean = 0;
};
Description Describe(std::span<const double> values);

// Two or more samples paired by key: the keys present in every sample, in key order, and each
// sample's value at them (values[sample][pair]). A key twice in one sample is ambiguous: then
// duplicate_sample is that sample's index and duplicate its key, and nothing else is set.
struct PairedSamples {
  std::vector<PairKey> keys;
  std::vector<std::vector<double>> values;
  int duplicate_sample = -1;
  PairKey duplicate;
  bool ok() const { return duplicate_sample < 0; }
};
PairedSamples PairByKey(std::span<const Sample> samples);

// Blocks x groups, row-major (one block per pair), as FriedmanTest takes them.
std::vector<double> BlocksOf(const PairedSamples& paired);

}  // namespace dolsim::stats
