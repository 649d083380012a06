// FNV-1a (64 bits) over the bytes of values, one at a time: the hash behind the determinism,
// golden and example-hash tests (tests/data/example-hashes.txt records values of it, so the
// algorithm must never change). Mix only trivially copyable scalars or padding-free types:
// a struct's padding bytes are indeterminate.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <type_traits>

namespace dolsim::test_hash {

class Fnv1a {
 public:
  template <typename T>
  void Mix(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    unsigned char bytes[sizeof(T)];
    std::memcpy(bytes, &v, sizeof(T));
    for (unsigned char b : bytes) hash_ = (hash_ ^ b) * 1099511628211ull;
  }
  uint64_t hash() const { return hash_; }
  // The hash as 16 lower-case hex digits.
  std::string hex() const {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(hash_));
    return buf;
  }

 private:
  uint64_t hash_ = 1469598103934665603ull;
};

}  // namespace dolsim::test_hash
