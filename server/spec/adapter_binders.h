// The two binders of the adapters' field lines (DOLSIM_APPLY in foraging_adapter.cc and
// sanet_adapter.cc): each line hands a binder the overrides message, the field's name, whether
// the spec sets it, its value and the engine struct's member.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "dolsim/spec/params.h"
#include "google/protobuf/descriptor.h"

namespace dolsim::spec {

// Copies a set field into the engine's member (the adapter proper).
struct Apply {
  template <typename Message, typename Value, typename Member>
  void operator()(const Message&, std::string_view, bool set, const Value& value,
                  Member& member) const {
    if (set) member = value;
  }
};

// Reads the engine's member (its default when the struct is default-made) for every field line.
struct CollectDefaults {
  std::vector<EngineDefault>& out;
  std::string context;
  template <typename Message, typename Value, typename Member>
  void operator()(const Message& message, std::string_view name, bool, const Value&,
                  Member& member) const {
    out.push_back({message.GetDescriptor()->FindFieldByName(std::string(name)),
                   static_cast<double>(member), context});
  }
};

void AppendForagingDefaults(std::vector<EngineDefault>& out);
void AppendSanetDefaults(std::vector<EngineDefault>& out);

}  // namespace dolsim::spec
