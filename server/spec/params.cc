#include "dolsim/spec/params.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>

#include "absl/strings/str_cat.h"
#include "adapter_binders.h"
#include "dolsim/v1/param.pb.h"

namespace dolsim::spec {

std::string FormatNumber(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (v == std::trunc(v) && std::abs(v) < 1e15) return absl::StrCat(static_cast<int64_t>(v));
  char buf[32];
  const auto result = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, result.ptr);
}

std::string Range::ToString() const {
  return absl::StrCat(lo_open ? "(" : "[", FormatNumber(lo), ", ", FormatNumber(hi),
                      hi_open ? ")" : "]");
}

std::optional<ParamInfo> ParamOf(const google::protobuf::FieldDescriptor& field) {
  if (!field.options().HasExtension(dolsim::v1::param)) return std::nullopt;
  const dolsim::v1::ParamOptions& p = field.options().GetExtension(dolsim::v1::param);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  ParamInfo info;
  info.unit = p.unit();
  info.range = Range{p.has_min() ? p.min() : -kInf, p.has_max() ? p.max() : kInf, p.min_open(),
                     p.max_open()};
  if (p.has_default_value()) info.default_value = p.default_value();
  info.default_note = p.default_note();
  return info;
}

std::string AllowedRange(const google::protobuf::FieldDescriptor& field) {
  const std::optional<ParamInfo> info = ParamOf(field);
  if (!info) return "";
  return info->unit.empty() ? info->range.ToString()
                            : absl::StrCat(info->range.ToString(), " ", info->unit);
}

std::vector<EngineDefault> EngineDefaults() {
  std::vector<EngineDefault> out;
  AppendForagingDefaults(out);
  AppendSanetDefaults(out);
  return out;
}

}  // namespace dolsim::spec
