#include "dolsim/service/request_parse_errors.h"

#include <mutex>
#include <string>
#include <string_view>

#include "google/protobuf/stubs/logging.h"

namespace dolsim::service {
namespace {

// The field named by protobuf's last "invalid UTF-8 when parsing" report on this thread.
thread_local std::string last_invalid_utf8_field;

google::protobuf::LogHandler* previous_handler = nullptr;

void CatchUtf8Reports(google::protobuf::LogLevel level, const char* filename, int line,
                      const std::string& message) {
  constexpr std::string_view kPrefix = "String field '";
  constexpr std::string_view kSuffix = "' contains invalid UTF-8 data when parsing";
  const size_t start = message.find(kPrefix);
  const size_t end = message.find(kSuffix);
  if (start != std::string::npos && end != std::string::npos && end > start) {
    last_invalid_utf8_field = message.substr(start + kPrefix.size(), end - start - kPrefix.size());
    return;  // answered to the client instead
  }
  if (previous_handler != nullptr) previous_handler(level, filename, line, message);
}

class RequestParseErrorInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit RequestParseErrorInterceptor(grpc::experimental::ServerRpcInfo* info)
      : method_(info->method() != nullptr ? info->method() : "") {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_MESSAGE) &&
        methods->GetRecvMessage() == nullptr) {
      failed_ = true;
      field_ = std::move(last_invalid_utf8_field);
      last_invalid_utf8_field.clear();
    }
    if (failed_ && methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status sent = methods->GetSendStatus();
      if (sent.error_code() == grpc::StatusCode::INTERNAL) {
        methods->ModifySendStatus(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, Message()));
      }
    }
    methods->Proceed();
  }

 private:
  std::string Message() const {
    if (!field_.empty()) {
      return "request: field " + field_ +
             " is not valid UTF-8 (proto3 string fields hold UTF-8; send bytes fields for raw "
             "bytes)";
    }
    return "request: not a valid request message of " + method_ +
           " (protobuf could not parse its bytes)";
  }

  std::string method_;
  bool failed_ = false;
  std::string field_;
};

}  // namespace

RequestParseErrorInterceptorFactory::RequestParseErrorInterceptorFactory() {
  static std::once_flag once;
  std::call_once(once, [] { previous_handler = google::protobuf::SetLogHandler(&CatchUtf8Reports); });
}

grpc::experimental::Interceptor* RequestParseErrorInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new RequestParseErrorInterceptor(info);
}

}  // namespace dolsim::service
