#include "dolsim/spec/strict_json.h"

#include <rapidjson/error/en.h>
#include <rapidjson/memorystream.h>
#include <rapidjson/reader.h>

#include <string>
#include <unordered_set>
#include <vector>

#include "absl/strings/str_cat.h"
#include "google/protobuf/stubs/common.h"

namespace dolsim::spec {
namespace {

// The SAX handler: RapidJSON checks the syntax; this checks keys, depth and array lengths.
// Returning false stops the parse (kParseErrorTermination) with our own message.
class LimitHandler : public rapidjson::BaseReaderHandler<rapidjson::UTF8<>, LimitHandler> {
 public:
  LimitHandler(const JsonLimits& limits, const rapidjson::MemoryStream& in)
      : limits_(limits), in_(in) {}

  bool Default() { return Value(); }
  bool StartObject() { return Value() && Push(true); }
  bool StartArray() { return Value() && Push(false); }
  bool EndObject(rapidjson::SizeType) { return Pop(); }
  bool EndArray(rapidjson::SizeType) { return Pop(); }
  bool String(const char* str, rapidjson::SizeType length, bool) {
    if (!google::protobuf::internal::IsStructurallyValidUTF8(str, static_cast<int>(length))) {
      return Fail("a string escapes a lone surrogate (not valid UTF-8)");
    }
    return Value();
  }
  bool Key(const char* str, rapidjson::SizeType length, bool) {
    if (!google::protobuf::internal::IsStructurallyValidUTF8(str, static_cast<int>(length))) {
      return Fail("a key escapes a lone surrogate (not valid UTF-8)");
    }
    if (!frames_.back().keys.emplace(str, length).second) {
      // The stream is just past the key's closing quote; point at its opening one.
      const size_t end = in_.Tell();
      error_offset_ = end >= length + 2 ? end - length - 2 : end;
      error_ = absl::StrCat("duplicate key \"", std::string(str, length), "\"");
      return false;
    }
    return true;
  }

  const std::string& error() const { return error_; }
  size_t error_offset() const { return error_offset_; }

 private:
  struct Frame {
    bool object;
    size_t elements = 0;
    std::unordered_set<std::string> keys;
  };

  bool Fail(std::string message) {
    error_offset_ = in_.Tell();
    error_ = std::move(message);
    return false;
  }
  // A value inside an array counts against the array's length.
  bool Value() {
    if (frames_.empty() || frames_.back().object) return true;
    if (++frames_.back().elements > limits_.max_array_elements) {
      return Fail(absl::StrCat("array longer than ", limits_.max_array_elements, " elements"));
    }
    return true;
  }
  bool Push(bool object) {
    if (static_cast<int>(frames_.size()) >= limits_.max_depth) {
      return Fail(absl::StrCat("nested deeper than ", limits_.max_depth, " levels"));
    }
    frames_.push_back(Frame{object, 0, {}});
    return true;
  }
  bool Pop() {
    frames_.pop_back();
    return true;
  }

  const JsonLimits& limits_;
  const rapidjson::MemoryStream& in_;
  std::vector<Frame> frames_;
  std::string error_;
  size_t error_offset_ = 0;
};

// The byte at `offset` and the last non-blank byte before it, for clearer messages on the usual
// mistakes than RapidJSON's generic ones.
std::string Explain(std::string_view json, size_t offset, rapidjson::ParseErrorCode code) {
  const char at = offset < json.size() ? json[offset] : '\0';
  size_t before = offset;
  while (before > 0 && (json[before - 1] == ' ' || json[before - 1] == '\t' ||
                        json[before - 1] == '\n' || json[before - 1] == '\r')) {
    --before;
  }
  const char prev = before > 0 ? json[before - 1] : '\0';
  if ((code == rapidjson::kParseErrorObjectMissName || code == rapidjson::kParseErrorValueInvalid) &&
      prev == ',' && (at == '}' || at == ']')) {
    return "trailing comma";
  }
  if (at == '\'') return "single quotes; strings and keys need double quotes";
  if (code == rapidjson::kParseErrorObjectMissName) return "object keys must be double-quoted strings";
  if (code == rapidjson::kParseErrorStringInvalidEncoding) return "invalid UTF-8";
  if (offset >= json.size()) {
    return code == rapidjson::kParseErrorDocumentEmpty ? "empty document" : "the document ends early";
  }
  std::string text = rapidjson::GetParseError_En(code);
  if (!text.empty() && text.back() == '.') text.pop_back();
  if (!text.empty()) text[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(text[0])));
  return text;
}

std::string Position(std::string_view json, size_t offset) {
  if (offset > json.size()) offset = json.size();
  size_t line = 1;
  size_t line_start = 0;
  for (size_t i = 0; i < offset; ++i) {
    if (json[i] == '\n') {
      ++line;
      line_start = i + 1;
    }
  }
  return absl::StrCat("line ", line, ", column ", offset - line_start + 1, " (byte ", offset, ")");
}

}  // namespace

absl::Status CheckStrictJson(std::string_view json, const JsonLimits& limits) {
  rapidjson::MemoryStream in(json.data(), json.size());
  LimitHandler handler(limits, in);
  rapidjson::Reader reader;
  // Iterative: no recursion, whatever the nesting; the handler stops it at max_depth anyway.
  constexpr unsigned kFlags = rapidjson::kParseValidateEncodingFlag | rapidjson::kParseIterativeFlag;
  const rapidjson::ParseResult result = reader.Parse<kFlags>(in, handler);
  if (result) {
    // MemoryStream reads '\0' at the end: a NUL inside the text would pass for the end.
    if (in.Tell() < json.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("JSON at ", Position(json, in.Tell()), ": unexpected byte after the value"));
    }
    return absl::OkStatus();
  }
  if (result.Code() == rapidjson::kParseErrorTermination && !handler.error().empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "JSON at ", Position(json, handler.error_offset()), ": ", handler.error()));
  }
  return absl::InvalidArgumentError(absl::StrCat("JSON at ", Position(json, result.Offset()), ": ",
                                                 Explain(json, result.Offset(), result.Code())));
}

}  // namespace dolsim::spec
