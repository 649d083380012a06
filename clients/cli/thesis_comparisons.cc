#include "thesis_comparisons.h"

#include <algorithm>

#include "dolsim/v1/spec.pb.h"

namespace dolsim::cli {
namespace {

bool Has(const std::vector<std::string>& v, const char* s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

dolsim::v1::Comparison Make(const char* label, dolsim::v1::StatisticalTest test,
                            dolsim::v1::Metric metric, dolsim::v1::TestAlternative alt,
                            std::vector<std::string> policies) {
  dolsim::v1::Comparison c;
  c.set_label(label);
  c.set_test(test);
  c.set_metric(metric);
  c.set_alternative(alt);
  for (const std::string& p : policies) c.add_groups()->set_policy(p);
  return c;
}

}  // namespace

ExperimentKind KindOf(const dolsim::v1::ForagingSpec& f, const std::vector<std::string>& policies) {
  ExperimentKind kind;
  kind.learning_vs_control = Has(policies, "VARIABLE_DELTA") && Has(policies, "ALWAYS_OUT");
  kind.three_rules =
      Has(policies, "VARIABLE_DELTA") && Has(policies, "ALLIANCE") && Has(policies, "LI");
  kind.heterogeneous = f.speed_factor_pool_size() > 0;
  kind.dynamic = f.density_changes_size() > 0;
  kind.fittable = f.densities_size() >= 2 && f.group_sizes_size() >= 2;
  return kind;
}

std::vector<std::string> PolicyNames(const dolsim::v1::ForagingSpec& f) {
  std::vector<std::string> policies;
  for (int p : f.policies()) {
    policies.push_back(dolsim::v1::RestPolicy_Name(static_cast<dolsim::v1::RestPolicy>(p)));
  }
  return policies;
}

std::vector<dolsim::v1::Comparison> ThesisComparisons(const ExperimentKind& k,
                                                      const std::vector<std::string>& policies) {
  using namespace dolsim::v1;
  std::vector<Comparison> out;
  if (k.learning_vs_control) {
    const std::vector<std::string> vc = {"VARIABLE_DELTA", "ALWAYS_OUT"};
    out.push_back(Make("4.8.3 fn.7", SIGN, EFFICIENCY, GREATER, vc));
    out.push_back(Make("4.8.3 fn.8", RANK_SUM, EFFICIENCY, GREATER, vc));
    out.push_back(Make("4.8.3 fn.9", PERMUTATION, PREY_RETRIEVED, GREATER, vc));
    out.push_back(Make("4.8.3 fn.10", RANK_SUM, PREY_RETRIEVED, GREATER, vc));
  }
  if (k.three_rules) {
    const std::vector<std::string> all = {"VARIABLE_DELTA", "ALLIANCE", "LI"};
    out.push_back(Make("5.6.3 fn.9", FRIEDMAN, EFFICIENCY, TWO_SIDED, all));
    out.push_back(Make("5.6.3 fn.10", PERMUTATION, EFFICIENCY, GREATER, {"ALLIANCE", "VARIABLE_DELTA"}));
    out.push_back(Make("5.6.3 fn.10", PERMUTATION, EFFICIENCY, GREATER, {"ALLIANCE", "LI"}));
    out.push_back(Make("5.6.3 fn.11", PERMUTATION, EFFICIENCY, TWO_SIDED, {"VARIABLE_DELTA", "LI"}));
    out.push_back(Make("5.6.3 fn.12", FRIEDMAN, PREY_RETRIEVED, TWO_SIDED, all));
    out.push_back(Make("5.6.3 fn.13", PERMUTATION, PREY_RETRIEVED, LESS, {"ALLIANCE", "VARIABLE_DELTA"}));
    out.push_back(Make("5.6.3 fn.13", PERMUTATION, PREY_RETRIEVED, LESS, {"ALLIANCE", "LI"}));
    out.push_back(Make("5.6.3 fn.14", PERMUTATION, PREY_RETRIEVED, TWO_SIDED, {"VARIABLE_DELTA", "LI"}));
  }
  if (k.heterogeneous) {
    for (const std::string& p : policies) {
      out.push_back(Make("4.10.3 fn.12", CHI_SQUARED, FORAGERS, TWO_SIDED, {p}));
      out.push_back(Make("4.10.3 fn.13", TWO_WAY_ANOVA, FORAGERS, TWO_SIDED, {p}));
    }
  }
  if (out.empty() && policies.size() >= 2) {
    // No thesis counterpart: efficiency of the first policy against each other one.
    for (size_t i = 1; i < policies.size(); ++i) {
      out.push_back(Make("efficiency", RANK_SUM, EFFICIENCY, TWO_SIDED, {policies[0], policies[i]}));
    }
    if (policies.size() >= 3) out.push_back(Make("efficiency", FRIEDMAN, EFFICIENCY, TWO_SIDED, policies));
  }
  return out;
}

}  // namespace dolsim::cli
