// FNV-1a over the bytes of values, for comparing runs bit for bit (the engine's determinism
// tests hash what a run emits; the worker tests hash what the database stored).
#pragma once

#include <cstdint>
#include <cstring>
#include <string_view>

namespace dolsim::testing_util {

class Fnv1a {
 public:
  template <typename T>
  void Mix(const T& v) {
    unsigned char bytes[sizeof(T)];
    std::memcpy(bytes, &v, sizeof(T));
    for (unsigned char b : bytes) hash_ = (hash_ ^ b) * 1099511628211ull;
  }
  void MixBytes(std::string_view bytes) {
    for (unsigned char b : bytes) hash_ = (hash_ ^ b) * 1099511628211ull;
  }
  uint64_t hash() const { return hash_; }

 private:
  uint64_t hash_ = 1469598103934665603ull;
};

}  // namespace dolsim::testing_util
