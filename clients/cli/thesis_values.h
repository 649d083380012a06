// The thesis's fitted efficiency models (Eq. 4.5), shared by `dolsim report` (the fit beside the
// thesis) and `dolsim reproduce` (the fidelity sheet).
#pragma once

#include <cmath>
#include <cstddef>
#include <string_view>

namespace dolsim::cli {

// A thesis value with its 95 % interval.
struct ThesisValue {
  double value, lower, upper;
};
struct ThesisFit {
  const char* policy;
  ThesisValue alpha, beta, gamma;
};
// Table 4.4 (s-bots, Sec. 4.8.4: learning = VD, control = always out).
inline constexpr ThesisFit kTable44[] = {
    {"VARIABLE_DELTA", {0.65, 0.63, 0.66}, {0.78, 0.76, 0.81}, {0.33, 0.30, 0.36}},
    {"ALWAYS_OUT", {0.97, 0.95, 0.98}, {0.95, 0.93, 0.98}, {0.85, 0.79, 0.92}}};
// Table 5.5 (simulated MindS-bots, Sec. 5.6.3).
inline constexpr ThesisFit kTable55[] = {
    {"VARIABLE_DELTA", {0.70, 0.66, 0.74}, {0.58, 0.52, 0.63}, {0.16, 0.13, 0.20}},
    {"ALLIANCE", {0.60, 0.55, 0.65}, {0.52, 0.46, 0.58}, {0.13, 0.01, 0.16}},
    {"LI", {0.69, 0.65, 0.72}, {0.55, 0.50, 0.60}, {0.15, 0.13, 0.19}}};

// The thesis's fit of `policy` in `table`, or nullptr.
template <size_t N>
const ThesisFit* FindThesisFit(const ThesisFit (&table)[N], std::string_view policy) {
  for (const ThesisFit& f : table) {
    if (policy == f.policy) return &f;
  }
  return nullptr;
}

// Eq. 4.5 with a thesis fit: nu = gamma D^alpha / G^beta.
inline double ThesisEfficiency(const ThesisFit& f, double density, double group_size) {
  return f.gamma.value * std::pow(density, f.alpha.value) / std::pow(group_size, f.beta.value);
}

}  // namespace dolsim::cli
