// dolsim compare ID --test T [--test T]... --group SEL --group SEL... [--metric M]
//                   [--alternative A] [--paired] [--median] [--at S] [--forager-above X]
//                   [--permutations N] [--seed S] [--no-correction] [--json] [--server ADDR]
// dolsim compare ID --request FILE       (a CompareGroupsRequest in protobuf's JSON mapping)
// The thesis's tests on groups of runs (AnalysisService.CompareGroups). A group SEL is a policy
// name and/or factors: "VARIABLE_DELTA", "ALLIANCE,G=4,D=0.01", "G=2"; a swept factor by its path
// ("VARIABLE_DELTA,policyOverrides.variableDelta.delta=0.005"); "experiment=7" takes the group's
// runs from experiment 7 (run with the same seed and instances). Each --test is one comparison of
// the same groups; several are Bonferroni-corrected unless --no-correction.
// Names are case-sensitive, as in specs (docs/model.md, "Names"): enum values as in the proto
// (VARIABLE_DELTA, WILCOXON_SIGNED_RANK, EFFICIENCY, TWO_SIDED), the CLI's own words in lower case
// (wilcoxon, rank-sum, efficiency, two-sided), G and D as in the thesis. Another case is refused
// with the right spelling.
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <cctype>
#include <cstdlib>
#include <sstream>

#include "analysis_format.h"
#include "commands.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "dolsim/v1/spec.pb.h"
#include "google/protobuf/util/json_util.h"
#include "read_file.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

struct CompareOptions {
  int64_t id = 0;
  std::string server;
  std::vector<std::string> tests;
  std::vector<std::string> groups;
  std::string metric = "efficiency";
  std::string alternative = "two-sided";
  bool paired = false;
  bool median = false;
  std::optional<double> at_s;
  std::optional<double> forager_above;
  int permutations = 0;
  uint64_t seed = 0;
  bool no_correction = false;
  std::string request_file;
  bool json = false;
};

// " (did you mean X?)" when `text` is one of `names` but for case or '-' for '_'.
std::string CaseHint(const std::string& text, const std::vector<std::string>& names) {
  const auto fold = [](std::string v) {
    for (char& c : v) c = c == '_' ? '-' : static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return v;
  };
  for (const std::string& n : names) {
    if (fold(n) == fold(text)) return "; did you mean " + n + "? (names are case-sensitive)";
  }
  return "";
}

// The enum value of `type` named exactly `text`, or the alias `text` in `aliases`.
template <typename E>
bool ParseName(const std::string& text, const google::protobuf::EnumDescriptor& type,
               const std::map<std::string, E>& aliases, E* out, std::vector<std::string>* names) {
  for (const auto& [alias, value] : aliases) names->push_back(alias);
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names->push_back(type.value(i)->name());
  }
  if (auto it = aliases.find(text); it != aliases.end()) {
    *out = it->second;
    return true;
  }
  const google::protobuf::EnumValueDescriptor* v = type.FindValueByName(text);
  if (v == nullptr || v->number() == 0) return false;
  *out = static_cast<E>(v->number());
  return true;
}

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t"), e = s.find_last_not_of(" \t");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

bool ParseTest(const std::string& text, dolsim::v1::StatisticalTest* out,
               std::vector<std::string>* names) {
  static const std::map<std::string, dolsim::v1::StatisticalTest> kTests = {
      {"sign", dolsim::v1::SIGN},
      {"wilcoxon", dolsim::v1::WILCOXON_SIGNED_RANK},
      {"signed-rank", dolsim::v1::WILCOXON_SIGNED_RANK},
      {"wilcoxon-signed-rank", dolsim::v1::WILCOXON_SIGNED_RANK},
      {"rank-sum", dolsim::v1::RANK_SUM},
      {"mann-whitney", dolsim::v1::RANK_SUM},
      {"permutation", dolsim::v1::PERMUTATION},
      {"friedman", dolsim::v1::FRIEDMAN},
      {"ks", dolsim::v1::KOLMOGOROV_SMIRNOV},
      {"kolmogorov-smirnov", dolsim::v1::KOLMOGOROV_SMIRNOV},
      {"chi-squared", dolsim::v1::CHI_SQUARED},
      {"chisq", dolsim::v1::CHI_SQUARED},
      {"anova", dolsim::v1::TWO_WAY_ANOVA},
      {"two-way-anova", dolsim::v1::TWO_WAY_ANOVA}};
  return ParseName(text, *dolsim::v1::StatisticalTest_descriptor(), kTests, out, names);
}

bool ParseMetric(const std::string& text, dolsim::v1::Metric* out,
                 std::vector<std::string>* names) {
  static const std::map<std::string, dolsim::v1::Metric> kMetrics = {
      {"efficiency", dolsim::v1::EFFICIENCY},
      {"performance", dolsim::v1::PREY_RETRIEVED},
      {"prey-retrieved", dolsim::v1::PREY_RETRIEVED},
      {"relative-performance", dolsim::v1::RELATIVE_PERFORMANCE},
      {"duty-time", dolsim::v1::GROUP_DUTY_TIME},
      {"group-duty-time", dolsim::v1::GROUP_DUTY_TIME},
      {"final-pl", dolsim::v1::FINAL_PL},
      {"pl", dolsim::v1::FINAL_PL},
      {"final-mean-rest", dolsim::v1::FINAL_MEAN_REST},
      {"final-tl", dolsim::v1::FINAL_MEAN_REST},
      {"tl", dolsim::v1::FINAL_MEAN_REST},
      {"foragers", dolsim::v1::FORAGERS}};
  return ParseName(text, *dolsim::v1::Metric_descriptor(), kMetrics, out, names);
}

// "POLICY", "policy=P", "G=4", "D=0.01", "PATH=VALUE" (a swept factor: its path has a '.'),
// "experiment=N", comma-separated.
bool ParseGroup(const std::string& text, dolsim::v1::GroupSelector* out, std::string* error) {
  std::istringstream in(text);
  for (std::string piece; std::getline(in, piece, ',');) {
    const std::string token = Trim(piece);
    if (token.empty()) continue;
    const size_t eq = token.find('=');
    const std::string key = eq == std::string::npos ? "policy" : token.substr(0, eq);
    const std::string value = eq == std::string::npos ? token : token.substr(eq + 1);
    if (key == "policy") {
      const google::protobuf::EnumDescriptor& policies = *dolsim::v1::RestPolicy_descriptor();
      const google::protobuf::EnumValueDescriptor* p = policies.FindValueByName(value);
      if (p == nullptr || p->number() == 0) {
        std::vector<std::string> names;
        for (int i = 1; i < policies.value_count(); ++i) names.push_back(policies.value(i)->name());
        std::string allowed;
        for (const std::string& n : names) allowed += (allowed.empty() ? "" : ", ") + n;
        *error = "'" + value + "' is not a policy; allowed " + allowed + CaseHint(value, names);
        return false;
      }
      out->set_policy(value);
    } else if (key == "G" || key == "group-size") {
      char* end = nullptr;
      const long g = std::strtol(value.c_str(), &end, 10);
      if (value.empty() || *end != '\0') {
        *error = "group size '" + value + "' is not an integer";
        return false;
      }
      out->set_group_size(static_cast<int32_t>(g));
    } else if (key == "D" || key == "density") {
      char* end = nullptr;
      const double d = std::strtod(value.c_str(), &end);
      if (value.empty() || *end != '\0') {
        *error = "density '" + value + "' is not a number";
        return false;
      }
      out->set_density(d);
    } else if (key.find('.') != std::string::npos) {
      out->add_factor_levels(token);  // checked by the service against the experiment's factors
    } else if (key == "experiment") {
      char* end = nullptr;
      const long long id = std::strtoll(value.c_str(), &end, 10);
      if (value.empty() || *end != '\0' || id < 1) {
        *error = "experiment '" + value + "' is not an experiment id (an integer >= 1)";
        return false;
      }
      out->set_experiment_id(id);
    } else {
      *error = "unknown key '" + key +
               "'; allowed policy, G (group size), D (density), experiment, or a factor's path "
               "(e.g. policyOverrides.variableDelta.delta)" +
               CaseHint(key, {"policy", "G", "D", "group-size", "density", "experiment"});
      return false;
    }
  }
  return true;
}

int BadInput(const std::string& message) {
  std::fprintf(stderr, "dolsim compare: %s\n", message.c_str());
  return kExitBadInput;
}

int RunCompare(const CompareOptions& o) {
  dolsim::v1::CompareGroupsRequest request;
  if (!o.request_file.empty()) {
    std::string json;
    if (!ReadFile(o.request_file, &json)) return BadInput("cannot read " + o.request_file);
    const auto status = google::protobuf::util::JsonStringToMessage(json, &request);
    if (!status.ok()) {
      return BadInput(o.request_file + ": " + std::string(status.message()));
    }
  } else {
    if (o.tests.empty()) return BadInput("--test is required (or --request FILE)");
    dolsim::v1::Comparison base;
    dolsim::v1::Metric metric;
    std::vector<std::string> names;
    if (!ParseMetric(o.metric, &metric, &names)) {
      return BadInput("--metric: '" + o.metric +
                      "' is not a metric; allowed efficiency, performance, relative-performance, "
                      "duty-time, final-pl, final-mean-rest, foragers" + CaseHint(o.metric, names));
    }
    base.set_metric(metric);
    static const std::map<std::string, dolsim::v1::TestAlternative> kAlternatives = {
        {"two-sided", dolsim::v1::TWO_SIDED},
        {"less", dolsim::v1::LESS},
        {"greater", dolsim::v1::GREATER}};
    dolsim::v1::TestAlternative alternative;
    names.clear();
    if (!ParseName(o.alternative, *dolsim::v1::TestAlternative_descriptor(), kAlternatives,
                   &alternative, &names)) {
      return BadInput("--alternative: '" + o.alternative +
                      "' is not an alternative; allowed two-sided, less, greater" +
                      CaseHint(o.alternative, names));
    }
    base.set_alternative(alternative);
    for (const std::string& g : o.groups) {
      std::string error;
      if (!ParseGroup(g, base.add_groups(), &error)) return BadInput("--group '" + g + "': " + error);
    }
    base.set_paired(o.paired);
    base.set_median(o.median);
    if (o.at_s) base.set_at_s(*o.at_s);
    if (o.forager_above) base.set_forager_above(*o.forager_above);
    for (const std::string& t : o.tests) {
      dolsim::v1::StatisticalTest test;
      std::vector<std::string> test_names;
      if (!ParseTest(t, &test, &test_names)) {
        return BadInput("--test: '" + t +
                        "' is not a test; allowed sign, wilcoxon, rank-sum, permutation, "
                        "friedman, ks, chi-squared, anova (or the names of StatisticalTest)" +
                        CaseHint(t, test_names));
      }
      dolsim::v1::Comparison* c = request.add_comparisons();
      *c = base;
      c->set_test(test);
    }
    request.set_permutations(o.permutations);
    request.set_seed(o.seed);
  }
  request.set_experiment_id(o.id);
  if (o.no_correction) request.set_correction(dolsim::v1::CompareGroupsRequest::NONE);

  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::AnalysisService::NewStub(channel);
  dolsim::v1::GroupComparisons out;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->CompareGroups(ctx.get(), request, &out);
  if (!status.ok()) return ReportRpcError("compare", o.server, status, *channel);
  if (o.json) {
    std::printf("%s\n", AnalysisJson(out).c_str());
    return kExitOk;
  }
  std::printf("experiment %lld\n", static_cast<long long>(out.experiment_id()));
  PrintComparisons(out);
  return kExitOk;
}

}  // namespace

Command AddCompareCommand(CLI::App& app) {
  auto o = std::make_shared<CompareOptions>();
  CLI::App* sub = app.add_subcommand("compare", "Compare groups of runs with the thesis's tests");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  sub->add_option("--test", o->tests,
                  "sign, wilcoxon (signed-rank, paired), rank-sum, permutation, friedman, ks, "
                  "chi-squared, anova (repeatable: one comparison each)");
  sub->add_option("--group", o->groups,
                  "a group of runs: POLICY and/or G=N, D=X, PATH=VALUE (a swept factor), "
                  "experiment=N, comma-separated (repeatable, in order)");
  sub->add_option("--metric", o->metric,
                  "efficiency, performance, relative-performance, duty-time, final-pl, "
                  "final-mean-rest, foragers")
      ->capture_default_str();
  sub->add_option("--alternative", o->alternative,
                  "two-sided, less or greater (about the first group)")
      ->capture_default_str();
  sub->add_flag("--paired", o->paired, "permutation: permute signs of paired differences");
  sub->add_flag("--median", o->median, "permutation: compare medians instead of means");
  sub->add_option("--at", o->at_s, "per-robot metrics at this time (s; default: the end)");
  sub->add_option("--forager-above", o->forager_above,
                  "P_l above this makes a forager (default 0.025, Sec. 4.10)");
  sub->add_option("--permutations", o->permutations, "permutation: relabellings (default 10000)");
  sub->add_option("--seed", o->seed, "permutation: random stream (default 1)");
  sub->add_flag("--no-correction", o->no_correction, "no Bonferroni correction");
  sub->add_option("--request", o->request_file,
                  "a CompareGroupsRequest as JSON (instead of the flags above)");
  sub->add_flag("--json", o->json, "print the results as one JSON object");
  return {sub, [o] { return RunCompare(*o); }};
}

}  // namespace dolsim::cli
