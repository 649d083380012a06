// ValidateSpec: the whole-spec checks (name, instances, the factors' paths and values, every
// combination of levels) around the kind's own (tasks::TaskModel::Validate, in
// server/tasks/<kind>/<kind>_model.cc), chosen by the registry of models.
#include "dolsim/spec/validate.h"

#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/spec/checks.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/params.h"
#include "dolsim/tasks/model.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace dolsim::spec {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

// Everything but the factors, for a spec whose factors (if any) have been applied.
void ValidateUnfactored(Errors& errors, const dolsim::v1::ExperimentSpec& spec,
                        double factor_cells) {
  if (spec.name().size() > static_cast<size_t>(kMaxNameBytes)) {
    errors.Add(absl::StrCat("name: ", spec.name().size(), " bytes is too long; allowed at most ",
                            kMaxNameBytes));
  }
  CheckRange(errors, "instances", spec.instances(), Range::Closed(1, kMaxInstances));
  if (spec.kind_case() == dolsim::v1::ExperimentSpec::KIND_NOT_SET) {
    // "foraging: missing; a spec needs its task (allowed: foraging, sanet)": the first kind named
    // as the field, every kind as allowed.
    std::vector<std::string> names;
    for (const tasks::TaskModel* m : tasks::AllModels()) names.emplace_back(m->name());
    errors.Add(absl::StrCat(names.front(), ": missing; a spec needs its task (allowed: ",
                            absl::StrJoin(names, ", "), ")"));
    return;
  }
  tasks::ModelFor(spec).Validate(errors, spec, factor_cells);
}

// Whether the field at `chain` is set in `kind` (every message on the way set too).
bool IsSet(const Message& kind, const FactorField& field) {
  const Message* m = &kind;
  for (size_t i = 0; i + 1 < field.chain.size(); ++i) {
    if (!m->GetReflection()->HasField(*m, field.chain[i])) return false;
    m = &m->GetReflection()->GetMessage(*m, field.chain[i]);
  }
  return m->GetReflection()->HasField(*m, &field.field());
}

// The factors' paths and values: each path an optional scalar override field, once, not set in
// the overrides too; each value of the field's type, once. True when they are all well-formed (so
// that the spec can be expanded into its combinations).
bool CheckFactorShapes(Errors& errors, const dolsim::v1::ExperimentSpec& spec) {
  const size_t before = errors.size();
  if (spec.factors_size() > kMaxFactors) {
    errors.Add(absl::StrCat("factors: ", spec.factors_size(), " factors; allowed at most ",
                            kMaxFactors));
    return false;
  }
  const tasks::TaskModel& model = tasks::ModelFor(spec);
  const Message& kind = model.KindMessage(spec);
  const std::string kind_name(model.name());
  std::vector<std::string> paths;
  for (int i = 0; i < spec.factors_size(); ++i) {
    const dolsim::v1::Factor& factor = spec.factors(i);
    const std::string at = absl::StrCat("factors[", i, "]");
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, factor.path());
    if (!field.ok()) {
      errors.Add(absl::StrCat(at, ".path: ", field.status().message()));
      continue;
    }
    bool duplicate = false;
    for (size_t j = 0; j < paths.size(); ++j) {
      if (paths[j] == field->path) {
        errors.Add(absl::StrCat(at, ".path: ", field->path, " duplicates factors[", j, "].path"));
        duplicate = true;
      }
    }
    paths.push_back(field->path);
    if (duplicate) continue;
    if (IsSet(kind, *field)) {
      errors.Add(absl::StrCat(at, ".path: ", kind_name, ".", field->path,
                              " is also set in the spec; give its levels here only"));
    }
    if (factor.values().empty()) {
      errors.Add(absl::StrCat(at, ".values: empty; give 1 to ", kMaxFactorValues, " levels of ",
                              kind_name, ".", field->path));
      continue;
    }
    if (factor.values_size() > kMaxFactorValues) {
      errors.Add(absl::StrCat(at, ".values: ", factor.values_size(),
                              " levels; allowed at most ", kMaxFactorValues));
      continue;
    }
    std::vector<std::string> texts;
    for (int j = 0; j < factor.values_size(); ++j) {
      absl::StatusOr<LevelValue> level = CheckLevelType(*field, factor.values(j));
      if (!level.ok()) {
        errors.Add(absl::StrCat(at, ".values[", j, "]: ", level.status().message()));
        texts.emplace_back();
        continue;
      }
      // Each level within the field's declared range (params.h), named by its own index
      // whatever the other factors: "factors[1].values[0]: foraging.radio.rangeM: -3 is out of
      // range; allowed (0, 100000]".
      const FieldDescriptor::CppType type = field->field().cpp_type();
      if (type == FieldDescriptor::CPPTYPE_DOUBLE || type == FieldDescriptor::CPPTYPE_INT32) {
        if (const std::optional<ParamInfo> param = ParamOf(field->field())) {
          CheckRange(errors, absl::StrCat(at, ".values[", j, "]: ", kind_name, ".", field->path),
                     level->number, param->range);
        }
      }
      for (size_t k = 0; k < texts.size(); ++k) {
        if (texts[k] == level->text) {
          errors.Add(absl::StrCat(at, ".values[", j, "]: ", level->text, " duplicates ", at,
                                  ".values[", k, "]"));
          break;
        }
      }
      texts.push_back(level->text);
    }
  }
  if (errors.size() == before && FactorCells(spec) > kMaxFactorCells) {
    std::vector<std::string> sizes;
    for (const dolsim::v1::Factor& f : spec.factors()) sizes.push_back(absl::StrCat(f.values_size()));
    errors.Add(absl::StrCat("factors: ", absl::StrJoin(sizes, " x "), " = ",
                            FactorCells(spec), " combinations of levels; allowed at most ",
                            kMaxFactorCells));
  }
  return errors.size() == before;
}

// Validates the spec at every combination of factor levels. An error every combination has does
// not come from a factor and is listed as it is; another is listed once, behind the first
// combination that has it: "factors[0].values[2] (delta 0.2): ..." with one factor,
// "factors at pMin=0.01, pMax=0.02: ..." with more.
void ValidateFactored(Errors& errors, const dolsim::v1::ExperimentSpec& spec) {
  const std::vector<std::vector<int>> combinations = FactorCombinations(spec);
  const double cells = static_cast<double>(combinations.size());
  struct Seen {
    size_t count = 0;
    size_t first = 0;
  };
  std::vector<std::string> order;
  std::map<std::string, Seen> seen;
  for (size_t c = 0; c < combinations.size(); ++c) {
    Errors at;
    ValidateUnfactored(at, SpecAtLevels(spec, combinations[c]), cells);
    for (const std::string& e : at.list()) {
      auto [it, inserted] = seen.try_emplace(e, Seen{0, c});
      if (inserted) order.push_back(e);
      ++it->second.count;
    }
  }
  for (const std::string& e : order) {
    const Seen& s = seen[e];
    if (s.count == combinations.size()) {
      errors.Add(e);
      continue;
    }
    const std::vector<int>& levels = combinations[s.first];
    if (spec.factors_size() == 1) {
      errors.Add(absl::StrCat("factors[0].values[", levels[0], "]: ", e));
    } else {
      errors.Add(absl::StrCat("factors at ", FactorLevelsLabel(FactorLevelsAt(spec, levels)),
                              ": ", e));
    }
  }
}

}  // namespace

absl::Status ValidateSpec(const dolsim::v1::ExperimentSpec& spec) {
  Errors errors;
  if (spec.factors_size() == 0 || spec.kind_case() == dolsim::v1::ExperimentSpec::KIND_NOT_SET) {
    ValidateUnfactored(errors, spec, 1);
  } else if (!CheckFactorShapes(errors, spec)) {
    // The rest of the spec, without the factors: their paths or values cannot be applied.
    dolsim::v1::ExperimentSpec unfactored = spec;
    unfactored.clear_factors();
    ValidateUnfactored(errors, unfactored, 1);
  } else {
    ValidateFactored(errors, spec);
  }
  return errors.ToStatus();
}

}  // namespace dolsim::spec
