#include "dolsim/stats/samples.h"

#include <algorithm>
#include <map>
#include <numeric>
#include <tuple>

namespace dolsim::stats {

bool operator<(const PairKey& a, const PairKey& b) {
  return std::tie(a.instance, a.factors, a.robot) < std::tie(b.instance, b.factors, b.robot);
}

bool operator==(const PairKey& a, const PairKey& b) {
  return a.instance == b.instance && a.factors == b.factors && a.robot == b.robot;
}

std::vector<double> ValuesOf(const Sample& s) {
  std::vector<double> v;
  v.reserve(s.size());
  for (const Observation& o : s) v.push_back(o.value);
  return v;
}

Description Describe(std::span<const double> values) {
  Description d;
  d.n = static_cast<int>(values.size());
  if (values.empty()) return d;
  std::vector<double> sorted(values.begin(), values.end());
  std::sort(sorted.begin(), sorted.end());
  const size_t n = sorted.size();
  d.median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  d.mean = std::accumulate(sorted.begin(), sorted.end(), 0.0) / static_cast<double>(n);
  return d;
}

PairedSamples PairByKey(std::span<const Sample> samples) {
  PairedSamples out;
  std::vector<std::map<PairKey, double>> by_key(samples.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    for (const Observation& o : samples[k]) {
      if (!by_key[k].emplace(o.key, o.value).second) {
        out.duplicate_sample = static_cast<int>(k);
        out.duplicate = o.key;
        return out;
      }
    }
  }
  if (samples.empty()) return out;
  for (const auto& [key, v] : by_key[0]) {
    bool everywhere = true;
    for (size_t k = 1; k < samples.size(); ++k) everywhere &= by_key[k].count(key) > 0;
    if (everywhere) out.keys.push_back(key);
  }
  out.values.assign(samples.size(), {});
  for (size_t k = 0; k < samples.size(); ++k) {
    out.values[k].reserve(out.keys.size());
    for (const PairKey& key : out.keys) out.values[k].push_back(by_key[k].at(key));
  }
  return out;
}

std::vector<double> BlocksOf(const PairedSamples& paired) {
  std::vector<double> y;
  const size_t groups = paired.values.size();
  y.reserve(paired.keys.size() * groups);
  for (size_t i = 0; i < paired.keys.size(); ++i) {
    for (size_t k = 0; k < groups; ++k) y.push_back(paired.values[k][i]);
  }
  return y;
}

}  // namespace dolsim::stats
