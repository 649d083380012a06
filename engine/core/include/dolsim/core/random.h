// Seeded random streams. Every run, robot and instance draws from its own stream, derived from
// (seed, stream id) by SplitMix64, so results never depend on scheduling or thread count.
// xoshiro256** with hand-written uniform/normal transforms: bit-identical on every platform and
// standard library (std::*_distribution is implementation-defined).
#pragma once

#include <cmath>
#include <cstdint>
#include <initializer_list>

namespace dolsim {

// SplitMix64 step: a good 64-bit mixer, used to seed streams and to hash keys.
inline uint64_t SplitMix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Mixes a list of 64-bit words into one seed (order matters).
inline uint64_t MixSeed(std::initializer_list<uint64_t> words) {
  uint64_t state = 0x6A09E667F3BCC909ull;
  uint64_t h = 0;
  for (uint64_t w : words) {
    state ^= w + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h = SplitMix64(state);
  }
  return h;
}

class Rng {
 public:
  explicit Rng(uint64_t seed) {
    uint64_t sm = seed;
    for (auto& w : s_) w = SplitMix64(sm);
  }
  // A stream for (seed, stream id): independent of every other stream id.
  static Rng Stream(uint64_t seed, uint64_t stream) { return Rng(MixSeed({seed, stream})); }

  uint64_t Next() {
    const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }
  // Uniform in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  bool Bernoulli(double p) { return Uniform() < p; }
  // Standard normal by the Box-Muller transform (no cached second value: one call, two draws).
  double Normal() {
    const double u1 = 1.0 - Uniform();  // (0, 1]
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  double Normal(double mean, double sd) { return mean + sd * Normal(); }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
};

}  // namespace dolsim
