#include "analysis_format.h"

#include <cstdio>
#include <string>

#include "absl/strings/str_format.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::cli {

std::string FactorLevelsText(
    const google::protobuf::RepeatedPtrField<dolsim::v1::FactorLevel>& levels) {
  std::string out;
  for (const dolsim::v1::FactorLevel& l : levels) {
    out += (out.empty() ? "" : ", ") + l.path() + "=" + l.value();
  }
  return out;
}

std::string AnalysisJson(const google::protobuf::Message& message) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  return out;
}

namespace {

std::string Estimate(const dolsim::v1::ParameterEstimate& p) {
  return absl::StrFormat("%.3f [%.3f, %.3f]", p.value(), p.lower(), p.upper());
}

}  // namespace

void PrintEfficiencyModel(const dolsim::v1::EfficiencyModel& m) {
  std::printf("Eq. 4.5: ln nu = alpha ln D - beta ln G + ln gamma, least squares per policy; "
              "%.0f%% confidence intervals\n",
              100 * m.confidence());
  std::printf("outliers: %s\n", m.outlier_rule().c_str());
  std::printf("%-15s %-22s %-22s %-22s %6s %6s %5s %8s %7s\n", "policy", "alpha", "beta", "gamma",
              "runs", "used", "nu=0", "outliers", "R^2");
  for (const auto& f : m.fits()) {
    std::printf("%-15s %-22s %-22s %-22s %6d %6d %5d %8d %7.4f\n", f.policy().c_str(),
                Estimate(f.alpha()).c_str(), Estimate(f.beta()).c_str(),
                Estimate(f.gamma()).c_str(), f.n_input(), f.n_used(), f.n_zero_efficiency(),
                f.n_outliers(), f.r_squared());
    if (f.factor_levels_size() > 0) {
      std::printf("    at %s\n", FactorLevelsText(f.factor_levels()).c_str());
    }
  }
  for (const auto& f : m.fits()) {
    const std::string at = f.factor_levels_size() > 0
                               ? " at " + FactorLevelsText(f.factor_levels())
                               : std::string();
    for (const auto& o : f.outliers()) {
      std::printf("  outlier %s%s: run %lld (D %.4g, G %d, nu %.6g)\n", f.policy().c_str(),
                  at.c_str(), static_cast<long long>(o.run_id()), o.density(), o.group_size(),
                  o.efficiency());
    }
  }
  for (const auto& x : m.crossovers()) std::printf("crossover: %s\n", x.description().c_str());
  if (m.crossovers_size() == 0 && m.has_crossover()) {
    std::printf("crossover: %s\n", m.crossover().description().c_str());
  }
}

std::string FormatStatistic(const dolsim::v1::TestOutcome& t) {
  std::string s = absl::StrFormat("%s = %.4g", t.statistic_name(), t.statistic());
  if (t.df2() > 0) {
    s += absl::StrFormat(" (df %g, %g)", t.df(), t.df2());
  } else if (t.df() > 0) {
    s += absl::StrFormat(" (df %g)", t.df());
  }
  return s;
}

void PrintComparisons(const dolsim::v1::GroupComparisons& c) {
  std::printf("%-34s %-22s %-44s %5s %-24s %9s %9s %-9s %s\n", "test", "metric", "groups (median)",
              "n", "statistic", "p", "p_raw", "alt", "effect size");
  for (const auto& t : c.results()) {
    std::string groups;
    for (const auto& g : t.groups()) {
      if (!groups.empty()) groups += " vs ";
      groups += g.median() != 0 || g.mean() != 0
                    ? absl::StrFormat("%s (%.4g)", g.label(), g.median())
                    : g.label();
    }
    std::string test = t.test();
    if (!t.term().empty()) test += " [" + t.term() + "]";
    if (!t.label().empty()) test = t.label() + ": " + test;
    std::printf("%-34s %-22s %-44s %5d %-24s %9.3g %9.3g %-9s %s = %.3g\n", test.c_str(),
                t.metric().c_str(), groups.c_str(), t.n(), FormatStatistic(t).c_str(),
                t.p_value(), t.p_value_unadjusted(), t.alternative().c_str(),
                t.effect_size_name().c_str(), t.effect_size());
  }
  std::printf("correction: %s\n", c.correction().c_str());
}

}  // namespace dolsim::cli
