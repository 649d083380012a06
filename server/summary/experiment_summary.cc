#include "dolsim/summary/experiment_summary.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/type_resolver_util.h>

#include <memory>
#include <string>

namespace dolsim::summary {

std::string SummaryToJson(const dolsim::v1::ExperimentSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  // Deterministic serialization sorts map keys (median_entropy by time): the same summary always
  // prints the same text, whatever the map's hash order.
  std::string binary;
  {
    google::protobuf::io::StringOutputStream stream(&binary);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    summary.SerializeToCodedStream(&coded);
  }
  std::unique_ptr<google::protobuf::util::TypeResolver> resolver(
      google::protobuf::util::NewTypeResolverForDescriptorPool(
          "type.googleapis.com", google::protobuf::DescriptorPool::generated_pool()));
  std::string out;
  (void)google::protobuf::util::BinaryToJsonString(
      resolver.get(), "type.googleapis.com/" + summary.GetDescriptor()->full_name(), binary, &out,
      options);
  return out;
}

}  // namespace dolsim::summary
