// What the fuzz targets check beyond "no crash": a broken property aborts with a message, which
// libFuzzer reports as a crash and saves the input for.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string_view>

namespace dolsim::fuzz {

[[noreturn]] inline void Fail(const char* file, int line, const char* what, std::string_view detail) {
  std::fprintf(stderr, "%s:%d: property failed: %s\n  %.*s\n", file, line, what,
               static_cast<int>(detail.size()), detail.data());
  std::abort();
}

}  // namespace dolsim::fuzz

// FUZZ_CHECK(condition, detail): detail is anything convertible to std::string_view.
#define FUZZ_CHECK(cond, detail) \
  do {                                                                \
    if (!(cond)) ::dolsim::fuzz::Fail(__FILE__, __LINE__, #cond, (detail)); \
  } while (0)
