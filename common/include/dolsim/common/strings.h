// Strings across std and Abseil. Debian's Abseil is built with its own absl::string_view, which
// std::string_view does not convert to (so neither absl::StrCat nor absl::EqualsIgnoreCase take
// a std::string_view): ToAbsl converts, Cat is an absl::StrCat that also takes std::string_view,
// EqualsIgnoreCase compares ASCII letters without case (header names, "Bearer").
#pragma once

#include <string>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace dolsim {

inline absl::string_view ToAbsl(std::string_view s) { return absl::string_view(s.data(), s.size()); }

namespace common_internal {
inline absl::string_view CatArg(std::string_view s) { return ToAbsl(s); }
template <typename T>
const T& CatArg(const T& v) {
  return v;
}
}  // namespace common_internal

template <typename... T>
std::string Cat(const T&... v) {
  return absl::StrCat(common_internal::CatArg(v)...);
}

// ASCII case-insensitive equality.
bool EqualsIgnoreCase(std::string_view a, std::string_view b);

}  // namespace dolsim
