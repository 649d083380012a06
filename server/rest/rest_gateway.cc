// The gateway: cpp-httplib accepts HTTP/1.1, the route table (from google.api.http) picks the
// gRPC method, the binder builds its request message, and one generic gRPC call answers it.
// cpp-httplib's <httplib.h> pulls in <resolv.h>, whose `_res` macro breaks Eigen: no Eigen here.
#include "dolsim/rest/rest_gateway.h"

#include <httplib.h>
#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <grpcpp/client_context.h>
#include <grpcpp/generic/generic_stub.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/export/archive_writer.h"
#include "dolsim/export/experiment_export.h"
#include "dolsim/v1/service.pb.h"
#include "generic_call.h"
#include "http_front.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/dynamic_message.h"
#include "google/protobuf/unknown_field_set.h"
#include "google/protobuf/util/json_util.h"
#include "http_status.h"
#include "request_binder.h"
#include "route_table.h"
#include "static_assets.h"

namespace dolsim::rest {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::MethodDescriptor;

constexpr auto kUnaryDeadline = std::chrono::seconds(60);
// Watching a long experiment is one long call; trace streams are long answers.
constexpr auto kStreamDeadline = std::chrono::hours(6);
constexpr auto kHealthDeadline = std::chrono::seconds(5);
constexpr char kJsonType[] = "application/json";
constexpr char kNdjsonType[] = "application/x-ndjson";

const char* const kServices[] = {"ExperimentService", "TraceService", "AnalysisService"};

std::string GrpcMethodPath(const MethodDescriptor& m) {
  return absl::StrCat("/", m.service()->full_name(), "/", m.name());
}

void SetError(httplib::Response& res, grpc::StatusCode code, std::string_view message) {
  res.status = HttpStatusFor(code);
  // RFC 6750: a 401 names the scheme the server wants.
  if (code == grpc::StatusCode::UNAUTHENTICATED) res.set_header("WWW-Authenticate", "Bearer");
  res.set_content(ErrorJson(code, message), kJsonType);
}

// Responses print every field, zeros included, so REST clients need not know proto3 defaults.
bool ToJson(const Message& m, std::string* out) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  out->clear();
  return google::protobuf::util::MessageToJsonString(m, out, options).ok();
}

// "host:port", "[v6]:port".
bool ParseListenAddr(const std::string& addr, std::string* host, int* port) {
  const size_t colon = addr.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  *host = addr.substr(0, colon);
  if (host->size() >= 2 && host->front() == '[' && host->back() == ']') {
    *host = host->substr(1, host->size() - 2);
  }
  const std::string p = addr.substr(colon + 1);
  if (p.empty() || p.size() > 5 || p.find_first_not_of("0123456789") != std::string::npos) {
    return false;
  }
  *port = std::stoi(p);
  return *port <= 65535;
}

// The single bytes field of a streamed message type that is a file in chunks (ExportTraceChunk's
// `csv`), or null.
const FieldDescriptor* RawBytesField(const google::protobuf::Descriptor& type) {
  if (type.field_count() != 1) return nullptr;
  const FieldDescriptor* f = type.field(0);
  return f->type() == FieldDescriptor::TYPE_BYTES && !f->is_repeated() ? f : nullptr;
}

// The single repeated message field of a streamed message type (PlTraceChunk's `points`), or null.
const FieldDescriptor* RepeatedMessageField(const google::protobuf::Descriptor& type) {
  const FieldDescriptor* found = nullptr;
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor* f = type.field(i);
    if (!f->is_repeated()) continue;
    if (found != nullptr || f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE || f->is_map()) {
      return nullptr;
    }
    found = f;
  }
  return found;
}

enum class StreamFormat { kNdjson, kJson, kRaw };

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// "example.org:8080" -> "example.org", "[::1]:8080" -> "::1"; lower case.
std::string HostName(std::string_view authority) {
  if (!authority.empty() && authority.front() == '[') {
    const size_t close = authority.find(']');
    return Lower(authority.substr(1, close == std::string_view::npos ? close : close - 1));
  }
  return Lower(authority.substr(0, authority.find(':')));
}

// The host of an Origin ("http://localhost:8080" -> "localhost"); "" for "null" or no scheme.
std::string OriginHost(std::string_view origin) {
  const size_t scheme = origin.find("://");
  if (scheme == std::string_view::npos) return "";
  std::string_view rest = origin.substr(scheme + 3);
  rest = rest.substr(0, rest.find('/'));
  return HostName(rest);
}

bool IsMutation(const std::string& method) {
  return method == "POST" || method == "PUT" || method == "PATCH" || method == "DELETE";
}

// "application/json", "application/json; charset=utf-8" (any case).
bool IsJsonContentType(std::string_view value) {
  const std::string type = Lower(value.substr(0, value.find(';')));
  const size_t end = type.find_last_not_of(" \t");
  return type.substr(0, end == std::string::npos ? 0 : end + 1) == kJsonType;
}

}  // namespace

class RestGateway::Impl {
 public:
  Impl(std::shared_ptr<grpc::Channel> channel, RouteTable routes, const RestGatewayOptions& options,
       std::shared_ptr<ssl_ctx_st> ssl_ctx)
      : options_(options),
        channel_(channel),
        stub_(std::move(channel)),
        routes_(std::move(routes)),
        http_(FrontOptions{.header_timeout = options.header_timeout,
                           .idle_timeout = options.idle_timeout,
                           .max_waiting = options.max_waiting_connections,
                           .threads = options.threads,
                           .ssl_ctx = std::move(ssl_ctx)}) {
    allowed_hosts_ = {"localhost", "127.0.0.1", "::1"};
    for (const std::string& h : options.allowed_hosts) allowed_hosts_.insert(HostName(h));
  }

  absl::Status Listen(const std::string& listen_addr);
  void Shutdown();
  int port() const { return port_; }

 private:
  // A client context registered for cancellation at shutdown; null once shutting down.
  class TrackedContext {
   public:
    TrackedContext(Impl* impl, std::unique_ptr<grpc::ClientContext> ctx)
        : impl_(impl), ctx_(std::move(ctx)) {}
    ~TrackedContext() {
      std::lock_guard<std::mutex> lock(impl_->mu_);
      impl_->in_flight_.erase(ctx_.get());
    }
    grpc::ClientContext* get() { return ctx_.get(); }

   private:
    Impl* impl_;
    std::unique_ptr<grpc::ClientContext> ctx_;
  };

  // A server-streaming call that outlives the handler: the response body streams from it.
  struct Stream {
    explicit Stream(std::atomic<int>& open) : open_streams(open) { ++open_streams; }
    ~Stream() { --open_streams; }
    Stream(const Stream&) = delete;
    Stream& operator=(const Stream&) = delete;
    std::atomic<int>& open_streams;  // Impl's count; Impl outlives every response
    std::unique_ptr<TrackedContext> context;
    std::optional<ServerStreamCall> call;
  };
  std::atomic<int> open_streams_{0};

  std::unique_ptr<TrackedContext> NewContext(std::chrono::seconds deadline,
                                             const httplib::Request& req);
  // The same from the request's address and Authorization header.
  std::unique_ptr<TrackedContext> NewContext(std::chrono::seconds deadline,
                                             const std::string& remote_addr,
                                             const std::optional<std::string>& authorization);
  void Handle(const httplib::Request& req, httplib::Response& res);
  bool HostAllowed(const std::string& host) const {
    return allowed_hosts_.count("*") != 0 || allowed_hosts_.count(host) != 0;
  }
  // Host, Origin and Content-Type; false when `res` holds the refusal. Sets the CORS headers of
  // an allowed Origin.
  bool Admit(const httplib::Request& req, httplib::Response& res);
  void HandlePreflight(const httplib::Request& req, httplib::Response& res);
  void HandleHealth(const httplib::Request& req, httplib::Response& res);
  void HandleUnary(const Route& route, const std::string& request, const httplib::Request& req,
                   httplib::Response& res);
  // ?format=json: the chunks as one JSON object, as if merged (repeated fields concatenate, the
  // last set scalar wins), written chunk by chunk so that memory stays at one chunk.
  static void StreamMergedJson(std::shared_ptr<Stream> stream, const Message* prototype,
                               std::string first, httplib::Response& res);
  void HandleStream(const Route& route, StreamFormat format, const std::string& request,
                    const httplib::Request& req, httplib::Response& res);
  // GET /v1/experiments/{id}:export: the files of `dolsim export` as a zip or a tar.
  void HandleExport(const std::string& id, const QueryParams& query, const httplib::Request& req,
                    httplib::Response& res);

  // Constant after construction (port_ and listener_: after Listen()).
  const RestGatewayOptions options_;
  std::set<std::string> allowed_hosts_;  // lower case, without port
  std::shared_ptr<grpc::Channel> channel_;  // the export's typed stubs
  grpc::GenericStub stub_;  // thread-safe
  const RouteTable routes_;
  FrontServer http_;
  int port_ = 0;
  std::thread listener_;
  std::atomic<bool> listen_returned_{false};

  std::mutex mu_;
  std::set<grpc::ClientContext*> in_flight_;  // GUARDED_BY(mu_)
  bool shutting_down_ = false;                // GUARDED_BY(mu_)
};

std::unique_ptr<RestGateway::Impl::TrackedContext> RestGateway::Impl::NewContext(
    std::chrono::seconds deadline, const httplib::Request& req) {
  return NewContext(deadline, req.remote_addr,
                    req.has_header("Authorization")
                        ? std::optional(req.get_header_value("Authorization"))
                        : std::nullopt);
}

std::unique_ptr<RestGateway::Impl::TrackedContext> RestGateway::Impl::NewContext(
    std::chrono::seconds deadline, const std::string& remote_addr,
    const std::optional<std::string>& authorization) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + deadline);
  ctx->AddMetadata("x-forwarded-for", remote_addr);
  // The bearer token, for the services' check (dolsimd --auth-tokens). gRPC metadata values are
  // printable ASCII: anything else is passed as a value the check refuses (401), never dropped.
  if (authorization) {
    const std::string& value = *authorization;
    const bool printable = std::all_of(value.begin(), value.end(), [](char c) {
      return static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f;
    });
    ctx->AddMetadata("authorization", printable ? value : "invalid");
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return nullptr;
  in_flight_.insert(ctx.get());
  return std::make_unique<TrackedContext>(this, std::move(ctx));
}

absl::Status RestGateway::Impl::Listen(const std::string& listen_addr) {
  std::string host;
  int port = 0;
  if (!ParseListenAddr(listen_addr, &host, &port)) {
    return absl::InvalidArgumentError(
        absl::StrCat("http listen address \"", listen_addr, "\" is not host:port"));
  }
  http_.set_payload_max_length(options_.max_body_bytes);
  http_.set_tcp_nodelay(true);
  // cpp-httplib's default is SO_REUSEPORT, with which a second server binds the same port and
  // takes part of the connections. SO_REUSEADDR only: a taken port is an error.
  http_.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  const httplib::Server::Handler handler = [this](const httplib::Request& req,
                                                  httplib::Response& res) { Handle(req, res); };
  const std::string any = ".*";
  http_.Get(any, handler).Post(any, handler).Put(any, handler).Patch(any, handler);
  http_.Delete(any, handler).Options(any, handler);
  // cpp-httplib answers 400 to a POST without Content-Length (`curl -X POST URL`); a request
  // that announces no body is complete already, so it is served before routing.
  http_.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    // Before any body is read: Host, Origin, Content-Type.
    if (!Admit(req, res)) return httplib::Server::HandlerResponse::Handled;
    const bool may_have_body = req.method == "POST" || req.method == "PUT" ||
                               req.method == "PATCH" || req.method == "DELETE";
    if (!may_have_body || req.has_header("Content-Length") ||
        req.has_header("Transfer-Encoding")) {
      return httplib::Server::HandlerResponse::Unhandled;
    }
    Handle(req, res);
    return httplib::Server::HandlerResponse::Handled;
  });
  // Errors cpp-httplib answers itself (413, 400 for a malformed request, ...) get a JSON body too.
  const size_t max_body = options_.max_body_bytes;
  const httplib::Server::HandlerWithResponse on_error = [max_body](const httplib::Request& req,
                                                                  httplib::Response& res) {
    if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    if (res.status == 404) {  // a method no route uses (OPTIONS, ...)
      res.set_content(ErrorJson(grpc::StatusCode::NOT_FOUND,
                                absl::StrCat("no route for ", req.method, " ", req.path)),
                      kJsonType);
    } else {
      const grpc::StatusCode code = res.status < 500 ? grpc::StatusCode::INVALID_ARGUMENT
                                                     : grpc::StatusCode::INTERNAL;
      const std::string message =
          res.status == 413 ? absl::StrCat("request body over ", max_body, " bytes")
                            : absl::StrCat("HTTP ", res.status);
      res.set_content(ErrorJson(code, message), kJsonType);
    }
    return httplib::Server::HandlerResponse::Handled;
  };
  http_.set_error_handler(on_error);
  http_.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string what = "unknown exception";
        try {
          std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        SetError(res, grpc::StatusCode::INTERNAL, what);
      });

  if (port == 0) {
    port_ = http_.bind_to_any_port(host);
    if (port_ < 0) port_ = 0;
  } else if (http_.bind_to_port(host, port)) {
    port_ = port;
  }
  if (port_ != 0) http_.RaiseListenBacklog();
  if (port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", listen_addr,
                                               " (address in use, or not an address here)"));
  }
  listener_ = std::thread([this] {
    http_.listen_after_bind();
    listen_returned_ = true;
  });
  // stop() is a no-op before the loop runs, so Shutdown() could not end it: wait for it.
  while (!http_.is_running() && !listen_returned_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (listen_returned_) {
    listener_.join();
    return absl::InternalError(absl::StrCat("http server on ", listen_addr, " failed to start"));
  }
  return absl::OkStatus();
}

void RestGateway::Impl::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutting_down_) return;
    shutting_down_ = true;
    for (grpc::ClientContext* ctx : in_flight_) ctx->TryCancel();
  }
  http_.stop();
  if (listener_.joinable()) listener_.join();  // joins the HTTP threads too
}

bool RestGateway::Impl::Admit(const httplib::Request& req, httplib::Response& res) {
  // Host: a page on evil.example whose name resolves to 127.0.0.1 (DNS rebinding) sends its own
  // name. HTTP/1.1 requires the header.
  const std::string host = HostName(req.get_header_value("Host"));
  if (!HostAllowed(host)) {
    SetError(res, grpc::StatusCode::PERMISSION_DENIED,
             host.empty() ? std::string("a Host header is required")
                          : absl::StrCat("Host \"", host,
                                         "\" is not allowed; dolsimd --http-allowed-host adds it"));
    return false;
  }
  // Origin: browsers send it on cross-origin requests and on every POST.
  if (req.has_header("Origin")) {
    const std::string origin = req.get_header_value("Origin");
    const std::string origin_host = OriginHost(origin);
    if (origin_host.empty() || !HostAllowed(origin_host)) {
      SetError(res, grpc::StatusCode::PERMISSION_DENIED,
               absl::StrCat("Origin \"", origin,
                            "\" is not allowed; dolsimd --http-allowed-host adds its host"));
      return false;
    }
    res.set_header("Access-Control-Allow-Origin", origin);
    res.set_header("Vary", "Origin");
  }
  // Mutations take JSON only: text/plain, form and multipart bodies are what a page may send
  // cross-origin without a preflight.
  if (IsMutation(req.method)) {
    const bool has_type = req.has_header("Content-Type");
    // Called before the body is read: its framing says whether there is one.
    const std::string length = req.get_header_value("Content-Length");
    const bool has_body =
        (!length.empty() && length != "0") || req.has_header("Transfer-Encoding");
    if ((has_type && !IsJsonContentType(req.get_header_value("Content-Type"))) ||
        (!has_type && has_body)) {
      SetError(res, grpc::StatusCode::INVALID_ARGUMENT,
               absl::StrCat(req.method, " bodies must be Content-Type: application/json; got ",
                            has_type ? absl::StrCat("\"", req.get_header_value("Content-Type"), "\"")
                                     : std::string("none")));
      res.status = 415;
      return false;
    }
  }
  return true;
}

void RestGateway::Impl::HandlePreflight(const httplib::Request& req, httplib::Response& res) {
  // Admit() has checked Host and an Origin, and set Access-Control-Allow-Origin for it.
  const std::string method = req.get_header_value("Access-Control-Request-Method");
  if (!req.has_header("Origin") || method.empty()) {
    res.set_header("Allow", "GET, HEAD, POST, PUT, PATCH, DELETE, OPTIONS");
    res.status = 204;
    return;
  }
  res.set_header("Access-Control-Allow-Methods", "GET, HEAD, POST, PUT, PATCH, DELETE");
  res.set_header("Access-Control-Allow-Headers", "Content-Type, Authorization");
  res.set_header("Access-Control-Max-Age", "600");
  res.status = 204;
}

void RestGateway::Impl::Handle(const httplib::Request& req, httplib::Response& res) {
  // Admit() ran in the pre-routing handler.
  if (req.method == "OPTIONS") {
    HandlePreflight(req, res);
    return;
  }
  const size_t question = req.target.find('?');
  const std::string path = req.target.substr(0, question);
  if (path == "/healthz") {
    if (req.method == "GET" || req.method == "HEAD") {
      HandleHealth(req, res);
    } else {
      res.set_header("Allow", "GET");
      res.status = 405;
      res.set_content(ErrorJson(grpc::StatusCode::UNIMPLEMENTED,
                                absl::StrCat(req.method, " is not allowed on /healthz")),
                      kJsonType);
    }
    return;
  }
  if (ServeDashboard(req, path, res)) return;  // "/", "/ui/..." (static_assets.h)
  // Not a gRPC method: an archive of several calls' answers (experiment_export.h).
  static constexpr std::string_view kExperiments = "/v1/experiments/";
  static constexpr std::string_view kExport = ":export";
  if (path.size() > kExperiments.size() + kExport.size() && path.starts_with(kExperiments) &&
      path.ends_with(kExport) &&
      path.find('/', kExperiments.size()) == std::string::npos) {
    if (req.method != "GET" && req.method != "HEAD") {
      res.set_header("Allow", "GET");
      res.status = 405;
      res.set_content(ErrorJson(grpc::StatusCode::UNIMPLEMENTED,
                                absl::StrCat(req.method, " is not allowed on ", path,
                                             "; allowed: GET")),
                      kJsonType);
      return;
    }
    HandleExport(path.substr(kExperiments.size(),
                             path.size() - kExperiments.size() - kExport.size()),
                 question == std::string::npos
                     ? QueryParams()
                     : ParseQueryString(std::string_view(req.target).substr(question + 1)),
                 req, res);
    return;
  }
  RouteMatch match;
  std::string allowed;
  switch (routes_.Match(req.method, path, &match, &allowed)) {
    case RouteTable::Outcome::kNotFound:
      SetError(res, grpc::StatusCode::NOT_FOUND,
               absl::StrCat("no route for ", req.method, " ", path));
      return;
    case RouteTable::Outcome::kMethodNotAllowed:
      res.set_header("Allow", allowed);
      res.status = 405;
      res.set_content(ErrorJson(grpc::StatusCode::UNIMPLEMENTED,
                                absl::StrCat(req.method, " is not allowed on ", path,
                                             "; allowed: ", allowed)),
                      kJsonType);
      return;
    case RouteTable::Outcome::kMatched:
      break;
  }
  const Route& route = *match.route;
  const MethodDescriptor& method = *route.method;
  if (method.client_streaming()) {
    SetError(res, grpc::StatusCode::UNIMPLEMENTED,
             absl::StrCat(method.full_name(), " streams requests; not available over REST"));
    return;
  }

  // From the URL only: cpp-httplib also puts a form-encoded body into req.params, and `curl -d`
  // labels a JSON body that way.
  QueryParams query = question == std::string::npos
                          ? QueryParams()
                          : ParseQueryString(std::string_view(req.target).substr(question + 1));
  StreamFormat format = StreamFormat::kNdjson;
  if (method.server_streaming()) {
    const bool raw = RawBytesField(*method.output_type()) != nullptr;
    if (raw) format = StreamFormat::kRaw;
    // `format` is the gateway's own parameter unless the request has a field of that name.
    auto it = query.find("format");
    if (it != query.end() && method.input_type()->FindFieldByName("format") == nullptr) {
      const std::string value = it->second;
      query.erase(it);
      if (value == "json") {
        format = StreamFormat::kJson;
      } else if (value == "ndjson") {
        format = StreamFormat::kNdjson;
      } else if (raw && (value == "csv" || value == "raw")) {
        format = StreamFormat::kRaw;
      } else {
        SetError(res, grpc::StatusCode::INVALID_ARGUMENT,
                 absl::StrCat("query parameter \"format\": \"", value,
                              "\" is not one of json, ndjson", raw ? ", csv" : ""));
        return;
      }
    }
  }

  std::unique_ptr<Message> request(google::protobuf::MessageFactory::generated_factory()
                                       ->GetPrototype(method.input_type())
                                       ->New());
  if (absl::Status s = BindRequest(route.body, req.body, query, match.bindings, request.get());
      !s.ok()) {
    SetError(res, grpc::StatusCode::INVALID_ARGUMENT, std::string(s.message()));
    return;
  }
  // The gRPC server takes messages up to the same size as bodies; a body's binary encoding can be
  // larger than its JSON (packed doubles), and that too is 413, not gRPC's RESOURCE_EXHAUSTED.
  if (request->ByteSizeLong() > options_.max_body_bytes) {
    SetError(res, grpc::StatusCode::INVALID_ARGUMENT,
             absl::StrCat("request over ", options_.max_body_bytes, " bytes once encoded"));
    res.status = 413;
    return;
  }
  std::string bytes;
  request->SerializeToString(&bytes);
  if (method.server_streaming()) {
    HandleStream(route, format, bytes, req, res);
  } else {
    HandleUnary(route, bytes, req, res);
  }
}

void RestGateway::Impl::HandleUnary(const Route& route, const std::string& request,
                                    const httplib::Request& req, httplib::Response& res) {
  std::unique_ptr<TrackedContext> ctx = NewContext(kUnaryDeadline, req);
  if (ctx == nullptr) {
    SetError(res, grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
    return;
  }
  std::string reply;
  const grpc::Status status =
      UnaryCall(stub_, ctx->get(), GrpcMethodPath(*route.method), request, &reply);
  if (!status.ok()) {
    SetError(res, status.error_code(), status.error_message());
    return;
  }
  const MethodDescriptor& method = *route.method;
  std::unique_ptr<Message> response(google::protobuf::MessageFactory::generated_factory()
                                        ->GetPrototype(method.output_type())
                                        ->New());
  std::string json;
  bool printed = response->ParseFromString(reply);
  if (printed) {
    const Message* shown = response.get();
    if (!route.response_body.empty()) {
      shown = &response->GetReflection()->GetMessage(
          *response, method.output_type()->FindFieldByName(route.response_body));
    }
    printed = ToJson(*shown, &json);
  }
  if (!printed) {
    SetError(res, grpc::StatusCode::INTERNAL,
             absl::StrCat("cannot convert the ", method.output_type()->full_name(), " response"));
    return;
  }
  res.status = 200;
  res.set_content(json, kJsonType);
}

void RestGateway::Impl::StreamMergedJson(std::shared_ptr<Stream> stream, const Message* prototype,
                                         std::string first, httplib::Response& res) {
  // The array of the one repeated message field (PlTraceChunk's points) is written element by
  // element; everything else is merged into `tail` and printed at the end. Types with another
  // shape have no chunked JSON form here: they are refused rather than half supported.
  const FieldDescriptor* repeated = RepeatedMessageField(*prototype->GetDescriptor());
  if (repeated == nullptr) {
    stream->call->Cancel();
    SetError(res, grpc::StatusCode::UNIMPLEMENTED,
             absl::StrCat(prototype->GetDescriptor()->full_name(),
                          " has no merged JSON form; use format=ndjson"));
    return;
  }
  res.status = 200;
  res.set_chunked_content_provider(
      kJsonType, [stream, prototype, repeated, pending = std::move(first)](
                     size_t, httplib::DataSink& sink) mutable {
        std::unique_ptr<Message> chunk(prototype->New());
        std::unique_ptr<Message> tail(prototype->New());
        std::string bytes = std::move(pending);
        std::string out = absl::StrCat("{\"", repeated->json_name(), "\":[");
        std::string element;
        bool first_element = true;
        bool ok = true;
        do {
          if (!chunk->ParseFromString(bytes)) {
            ok = false;
            break;
          }
          const google::protobuf::Reflection* r = chunk->GetReflection();
          const int n = r->FieldSize(*chunk, repeated);
          for (int i = 0; i < n && ok; ++i) {
            ok = ToJson(r->GetRepeatedMessage(*chunk, repeated, i), &element);
            if (!first_element) out += ',';
            first_element = false;
            out += element;
          }
          r->ClearField(chunk.get(), repeated);
          tail->MergeFrom(*chunk);
          if (!ok || !sink.write(out.data(), out.size())) {
            ok = false;
            break;
          }
          out.clear();
        } while (stream->call->Read(&bytes));
        if (!ok) {
          stream->call->Cancel();
          return false;
        }
        // Too late for an HTTP status: a failed call cuts the body off (no last chunk), so a
        // truncated answer cannot pass as a complete document.
        if (!stream->call->Finish().ok() || !ToJson(*tail, &element)) return false;
        // element is {..., "<repeated>":[], ...}: drop the empty array, keep the other fields.
        const std::string empty = absl::StrCat("\"", repeated->json_name(), "\":[]");
        const size_t at = element.find(empty);
        if (at != std::string::npos) {
          size_t from = at;
          size_t to = at + empty.size();
          if (element[to] == ',') {
            ++to;
          } else if (element[from - 1] == ',') {
            --from;
          }
          element.erase(from, to - from);
        }
        out = "]";
        if (element.size() > 2) absl::StrAppend(&out, ",", element.substr(1));
        else out += '}';
        sink.write(out.data(), out.size());
        sink.done();
        return true;
      });
}

void RestGateway::Impl::HandleStream(const Route& route, StreamFormat format,
                                     const std::string& request, const httplib::Request& req,
                                     httplib::Response& res) {
  if (open_streams_.load() >= options_.max_open_streams) {
    SetError(res, grpc::StatusCode::RESOURCE_EXHAUSTED,
             absl::StrCat(options_.max_open_streams, " REST streams are open; close one or use gRPC"));
    return;
  }
  auto stream = std::make_shared<Stream>(open_streams_);
  stream->context = NewContext(kStreamDeadline, req);
  if (stream->context == nullptr) {
    SetError(res, grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
    return;
  }
  const MethodDescriptor& method = *route.method;
  stream->call.emplace(stub_, stream->context->get(), GrpcMethodPath(method), request);
  const Message* prototype =
      google::protobuf::MessageFactory::generated_factory()->GetPrototype(method.output_type());

  // The HTTP status goes out before the body: wait for the first message, so that a call that
  // fails at once (unknown id) still answers with its own code.
  std::string first;
  if (!stream->call->Read(&first)) {
    const grpc::Status status = stream->call->Finish();
    if (!status.ok()) {
      SetError(res, status.error_code(), status.error_message());
    } else if (format == StreamFormat::kJson) {
      std::string json;
      ToJson(*prototype, &json);
      res.status = 200;
      res.set_content(json, kJsonType);
    } else {
      res.status = 200;
      res.set_content("", format == StreamFormat::kRaw ? "text/csv" : kNdjsonType);
    }
    return;
  }
  if (format == StreamFormat::kJson) {
    StreamMergedJson(std::move(stream), prototype, std::move(first), res);
    return;
  }
  const FieldDescriptor* raw_field = RawBytesField(*method.output_type());
  // One message as what goes on the wire: a JSON line, or the chunk's raw bytes.
  auto render = [format, prototype, raw_field](const std::string& bytes, std::string* out) {
    std::unique_ptr<Message> m(prototype->New());
    if (!m->ParseFromString(bytes)) return false;
    if (format == StreamFormat::kRaw) {
      *out = m->GetReflection()->GetString(*m, raw_field);
      return true;
    }
    if (!ToJson(*m, out)) return false;
    *out += '\n';
    return true;
  };
  const std::string content_type =
      format != StreamFormat::kRaw      ? kNdjsonType
      : raw_field->name() == "csv"      ? "text/csv"
                                        : "application/octet-stream";
  res.status = 200;
  res.set_chunked_content_provider(
      content_type,
      [stream, format, render, pending = std::move(first)](size_t,
                                                           httplib::DataSink& sink) mutable {
        std::string bytes = std::move(pending);
        std::string out;
        bool rendered = true;
        do {
          if (!(rendered = render(bytes, &out))) {
            stream->call->Cancel();
            break;
          }
          if (!out.empty() && !sink.write(out.data(), out.size())) {
            stream->call->Cancel();  // the HTTP client went away
            return false;
          }
        } while (stream->call->Read(&bytes));
        grpc::Status status = stream->call->Finish();
        if (!rendered) {
          status = grpc::Status(grpc::StatusCode::INTERNAL, "cannot convert a streamed message");
        }
        if (!status.ok()) {
          // Too late for an HTTP status. NDJSON ends with an error line; a raw file is cut off
          // (the connection closes without the last chunk) so it cannot pass as complete.
          if (format == StreamFormat::kRaw) return false;
          const std::string line = absl::StrCat(
              "{\"error\":", ErrorJson(status.error_code(), status.error_message()), "}\n");
          sink.write(line.data(), line.size());
        }
        sink.done();
        return true;
      });
}

void RestGateway::Impl::HandleExport(const std::string& id, const QueryParams& query,
                                     const httplib::Request& req, httplib::Response& res) {
  // ?format=zip|tar, else the Accept header (application/zip, application/x-tar), else zip.
  exports::ArchiveFormat format = exports::ArchiveFormat::kZip;
  const std::string accept = Lower(req.get_header_value("Accept"));
  if (accept.find("application/x-tar") != std::string::npos &&
      accept.find("application/zip") == std::string::npos) {
    format = exports::ArchiveFormat::kTar;
  }
  for (const auto& [name, value] : query) {
    if (name != "format") {
      SetError(res, grpc::StatusCode::INVALID_ARGUMENT,
               absl::StrCat("query parameter \"", name, "\": unknown; the export takes format"));
      return;
    }
    if (value == "zip") {
      format = exports::ArchiveFormat::kZip;
    } else if (value == "tar") {
      format = exports::ArchiveFormat::kTar;
    } else {
      SetError(res, grpc::StatusCode::INVALID_ARGUMENT,
               absl::StrCat("query parameter \"format\": \"", value, "\" is not one of zip, tar"));
      return;
    }
  }
  // The id as GetExperiment's path variable: the same message for a malformed one.
  dolsim::v1::GetExperimentRequest get;
  if (absl::Status s = BindRequest("", "", {}, {{"id", id}}, &get); !s.ok()) {
    SetError(res, grpc::StatusCode::INVALID_ARGUMENT, std::string(s.message()));
    return;
  }
  if (open_streams_.load() >= options_.max_open_streams) {
    SetError(res, grpc::StatusCode::RESOURCE_EXHAUSTED,
             absl::StrCat(options_.max_open_streams, " REST streams are open; close one or use gRPC"));
    return;
  }
  // Every call of the export carries the request's credentials and address, and is cancelled
  // at shutdown like any other (a TrackedContext, kept alive by the shared_ptr).
  const std::string remote = req.remote_addr;
  const std::optional<std::string> authorization =
      req.has_header("Authorization") ? std::optional(req.get_header_value("Authorization"))
                                      : std::nullopt;
  const exports::ContextFactory context =
      [this, remote, authorization](std::chrono::seconds timeout) {
        std::shared_ptr<TrackedContext> tracked = NewContext(timeout, remote, authorization);
        if (tracked == nullptr) {  // shutting down: a call that fails at once
          auto dead = std::make_shared<grpc::ClientContext>();
          dead->set_deadline(std::chrono::system_clock::now());
          return dead;
        }
        return std::shared_ptr<grpc::ClientContext>(tracked, tracked->get());
      };
  // Read before the status line, so that an unknown id is 404, a refused caller 401/403.
  auto data = std::make_shared<exports::ExportData>();
  if (grpc::Status s = exports::FetchExport(*channel_, get.id(), context, data.get()); !s.ok()) {
    SetError(res, s.error_code(), s.error_message());
    return;
  }
  const bool zip = format == exports::ArchiveFormat::kZip;
  const std::string directory = absl::StrCat("experiment-", get.id());
  res.status = 200;
  res.set_header("Content-Disposition",
                 absl::StrCat("attachment; filename=\"", directory, zip ? ".zip" : ".tar", "\""));
  if (req.method == "HEAD") {
    res.set_header("Content-Type", zip ? "application/zip" : "application/x-tar");
    return;
  }
  auto stream = std::make_shared<Stream>(open_streams_);
  res.set_chunked_content_provider(
      zip ? "application/zip" : "application/x-tar",
      [this, stream, data, context, format, directory](size_t, httplib::DataSink& sink) {
        exports::ArchiveWriter archive(format, directory, [&sink](const char* bytes, size_t n) {
          return sink.write(bytes, n);
        });
        // Too late for an HTTP status: a failed export cuts the body off (no last chunk), so a
        // truncated archive cannot pass as complete.
        if (!exports::WriteExport(*channel_, *data, context, archive).ok() || !archive.Finish()) {
          return false;
        }
        sink.done();
        return true;
      });
}

void RestGateway::Impl::HandleHealth(const httplib::Request& req, httplib::Response& res) {
  std::unique_ptr<TrackedContext> ctx = NewContext(kHealthDeadline, req);
  if (ctx == nullptr) {
    res.status = 503;
    res.set_content("{\"status\":\"NOT_SERVING\",\"message\":\"shutting down\"}", kJsonType);
    return;
  }
  // grpc.health.v1.HealthCheckRequest{service: ""} is the empty message; the response's field 1
  // is the ServingStatus enum (SERVING = 1). Hand-decoded: Debian ships no health.proto.
  std::string reply;
  const grpc::Status status =
      UnaryCall(stub_, ctx->get(), "/grpc.health.v1.Health/Check", "", &reply);
  if (!status.ok()) {
    res.status = 503;
    res.set_content(
        absl::StrCat("{\"status\":\"NOT_SERVING\",\"message\":",
                     JsonQuote(absl::StrCat("health check failed: ",
                                            StatusCodeName(status.error_code()), ": ",
                                            status.error_message())),
                     "}"),
        kJsonType);
    return;
  }
  int64_t serving = 0;
  google::protobuf::UnknownFieldSet fields;
  if (fields.ParseFromString(reply)) {
    for (int i = 0; i < fields.field_count(); ++i) {
      const google::protobuf::UnknownField& f = fields.field(i);
      if (f.number() == 1 && f.type() == google::protobuf::UnknownField::TYPE_VARINT) {
        serving = static_cast<int64_t>(f.varint());
      }
    }
  }
  static const char* const kNames[] = {"UNKNOWN", "SERVING", "NOT_SERVING", "SERVICE_UNKNOWN"};
  const char* name = serving >= 0 && serving < 4 ? kNames[serving] : "UNKNOWN";
  res.status = serving == 1 ? 200 : 503;
  res.set_content(absl::StrCat("{\"status\":", JsonQuote(name), "}"), kJsonType);
}

absl::StatusOr<std::unique_ptr<RestGateway>> RestGateway::Start(
    std::shared_ptr<grpc::Channel> channel, const std::string& listen_addr,
    const RestGatewayOptions& options) {
  if (channel == nullptr) return absl::InvalidArgumentError("RestGateway needs a channel");
  // The descriptors of the generated code; naming a message links service.pb.cc in.
  // Services of every file (service.proto, analysis_service.proto) are in the generated pool
  // once the binary links their generated code.
  const std::string package = dolsim::v1::Experiment::descriptor()->file()->package();
  std::vector<const google::protobuf::ServiceDescriptor*> services;
  for (const char* name : kServices) {
    const google::protobuf::ServiceDescriptor* s =
        google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
            absl::StrCat(package, ".", name));
    if (s == nullptr) {
      return absl::InternalError(absl::StrCat("service ", package, ".", name, " not linked in"));
    }
    services.push_back(s);
  }
  ASSIGN_OR_RETURN(RouteTable routes, RouteTable::FromServices(services));
  if (options.threads < 2 || options.max_open_streams < 0 ||
      options.max_open_streams >= options.threads) {
    return absl::InvalidArgumentError("RestGateway needs max_open_streams < threads");
  }
  std::shared_ptr<ssl_ctx_st> ssl_ctx;
  if (options.tls) {
    ASSIGN_OR_RETURN(std::shared_ptr<ssl_ctx_st> ctx, auth::NewServerSslContext(*options.tls));
    ssl_ctx = std::move(ctx);
  }
  auto impl = std::make_unique<Impl>(std::move(channel), std::move(routes), options,
                                     std::move(ssl_ctx));
  RETURN_IF_ERROR(impl->Listen(listen_addr));
  return std::unique_ptr<RestGateway>(new RestGateway(std::move(impl)));
}

RestGateway::RestGateway(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

RestGateway::~RestGateway() { Shutdown(); }

int RestGateway::port() const { return impl_->port(); }

void RestGateway::Shutdown() { impl_->Shutdown(); }

}  // namespace dolsim::rest
