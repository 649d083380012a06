#include "path_template.h"

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace dolsim::rest {
namespace {

absl::Status Invalid(std::string_view text, std::string_view problem) {
  return absl::InvalidArgumentError(
      absl::StrCat("path template \"", std::string(text), "\": ", std::string(problem)));
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool IsFieldPath(std::string_view s) {
  if (s.empty() || s.front() == '.' || s.back() == '.') return false;
  for (char c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.';
    if (!ok) return false;
  }
  return s.find("..") == std::string_view::npos;
}

}  // namespace

std::string PercentDecode(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '%' && i + 2 < text.size()) {
      const int hi = HexValue(text[i + 1]);
      const int lo = HexValue(text[i + 2]);
      if (hi >= 0 && lo >= 0) {
        out += static_cast<char>(hi * 16 + lo);
        i += 2;
        continue;
      }
    }
    out += text[i];
  }
  return out;
}

absl::StatusOr<PathTemplate> PathTemplate::Parse(std::string_view text) {
  PathTemplate t;
  t.text_ = std::string(text);
  if (text.empty() || text.front() != '/') return Invalid(text, "must start with '/'");
  size_t pos = 1;
  bool in_variable = false;
  Variable variable;
  // One segment per iteration; '/' separates, '}' closes a variable, ':' at top level starts
  // the verb.
  while (true) {
    if (pos < text.size() && text[pos] == '{') {
      if (in_variable) return Invalid(text, "nested variable");
      const size_t close = text.find('}', pos);
      if (close == std::string_view::npos) return Invalid(text, "unclosed '{'");
      const std::string_view inner = text.substr(pos + 1, close - pos - 1);
      const size_t eq = inner.find('=');
      variable = Variable{std::string(inner.substr(0, eq)), t.segments_.size(), 0};
      if (!IsFieldPath(variable.field_path)) {
        return Invalid(text, absl::StrCat("bad field path \"", variable.field_path, "\""));
      }
      if (eq == std::string_view::npos) {
        t.segments_.push_back({Kind::kWildcard, ""});
        variable.end = t.segments_.size();
        t.variables_.push_back(variable);
        pos = close + 1;
      } else {
        in_variable = true;
        pos += 1 + eq + 1;  // parse the variable's sub-segments below
        continue;
      }
    } else {
      size_t end = pos;
      while (end < text.size() && text[end] != '/' && text[end] != '}' &&
             !(text[end] == ':' && !in_variable) && text[end] != '{') {
        ++end;
      }
      const std::string_view seg = text.substr(pos, end - pos);
      if (seg.empty()) return Invalid(text, "empty segment");
      if (seg == "*") {
        t.segments_.push_back({Kind::kWildcard, ""});
      } else if (seg == "**") {
        t.segments_.push_back({Kind::kDoubleWildcard, ""});
      } else if (seg.find('*') != std::string_view::npos) {
        return Invalid(text, absl::StrCat("bad segment \"", std::string(seg), "\""));
      } else {
        t.segments_.push_back({Kind::kLiteral, std::string(seg)});
      }
      pos = end;
      if (in_variable && pos < text.size() && text[pos] == '}') {
        in_variable = false;
        variable.end = t.segments_.size();
        t.variables_.push_back(variable);
        ++pos;
      }
    }
    if (pos == text.size()) break;
    if (text[pos] == '/') {
      ++pos;
      continue;
    }
    if (text[pos] == ':' && !in_variable) {
      t.verb_ = std::string(text.substr(pos + 1));
      if (t.verb_.empty() || t.verb_.find_first_of("/{}:*") != std::string::npos) {
        return Invalid(text, "bad verb");
      }
      break;
    }
    return Invalid(text, absl::StrCat("unexpected '", std::string(1, text[pos]), "'"));
  }
  if (in_variable) return Invalid(text, "unclosed '{'");
  for (size_t i = 0; i < t.segments_.size(); ++i) {
    if (t.segments_[i].kind == Kind::kDoubleWildcard && i + 1 != t.segments_.size()) {
      return Invalid(text, "'**' must be the last segment");
    }
  }
  return t;
}

bool PathTemplate::Match(const std::vector<std::string>& segments, PathBindings* bindings) const {
  const bool open_end = !segments_.empty() && segments_.back().kind == Kind::kDoubleWildcard;
  const size_t fixed = open_end ? segments_.size() - 1 : segments_.size();
  if (open_end ? segments.size() < fixed : segments.size() != fixed) return false;
  for (size_t i = 0; i < fixed; ++i) {
    const Segment& s = segments_[i];
    if (s.kind == Kind::kLiteral ? segments[i] != s.literal : segments[i].empty()) return false;
  }
  for (const Variable& v : variables_) {
    const size_t end = v.end == segments_.size() && open_end ? segments.size() : v.end;
    std::string value;
    for (size_t i = v.begin; i < end; ++i) {
      if (i > v.begin) value += '/';
      value += segments[i];
    }
    if (value.empty()) return false;
    bindings->emplace_back(v.field_path, std::move(value));
  }
  return true;
}

bool SplitRequestPath(std::string_view path, std::vector<std::string>* segments,
                      std::vector<std::string>* segments_without_verb, std::string* verb) {
  segments->clear();
  segments_without_verb->clear();
  verb->clear();
  if (path.empty() || path.front() != '/') return false;
  std::vector<std::string_view> raw;
  size_t start = 1;
  while (true) {
    const size_t slash = path.find('/', start);
    raw.push_back(path.substr(start, slash == std::string_view::npos ? slash : slash - start));
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  for (std::string_view r : raw) segments->push_back(PercentDecode(r));
  // The verb is split off the raw text: an encoded "%3A" belongs to the value, not the verb.
  const size_t colon = raw.back().rfind(':');
  if (colon != std::string_view::npos) {
    *verb = PercentDecode(raw.back().substr(colon + 1));
    *segments_without_verb = *segments;
    segments_without_verb->back() = PercentDecode(raw.back().substr(0, colon));
  }
  return true;
}

}  // namespace dolsim::rest
