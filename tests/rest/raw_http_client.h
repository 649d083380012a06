// A minimal blocking HTTP/1.1 client for the gateway tests: one request per connection
// (Connection: close), the response read to EOF, chunked bodies decoded. Independent of
// cpp-httplib, so the tests need neither its library nor its build defines.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace dolsim::rest::test_http {

struct HttpResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // names lower-cased
  std::string body;
  // False when a chunked body ended without its last chunk (the server cut it off).
  bool complete = true;

  std::string Header(const std::string& lower_name) const {
    auto it = headers.find(lower_name);
    return it == headers.end() ? "" : it->second;
  }
};

struct HttpRequest {
  std::string method = "GET";
  std::string target = "/";
  std::string body;
  std::string content_type = "application/json";
  bool content_length = true;  // false: send no Content-Length (and no body)
  std::string host = "127.0.0.1";                           // "" sends no Host header
  std::vector<std::pair<std::string, std::string>> headers = {};  // extra header lines
};

namespace internal {

inline bool DecodeChunked(const std::string& raw, std::string* out) {
  size_t pos = 0;
  while (true) {
    const size_t eol = raw.find("\r\n", pos);
    if (eol == std::string::npos) return false;
    const size_t size = std::strtoul(raw.substr(pos, eol - pos).c_str(), nullptr, 16);
    pos = eol + 2;
    if (size == 0) return true;
    if (pos + size + 2 > raw.size()) {
      out->append(raw, pos, std::string::npos);
      return false;
    }
    out->append(raw, pos, size);
    pos += size + 2;
  }
}

}  // namespace internal

// A TCP connection to 127.0.0.1:port with a receive timeout; -1 on failure.
inline int ConnectLoopback(int port, int receive_timeout_s) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return -1;
  }
  timeval timeout{receive_timeout_s, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  return fd;
}

// nullopt if the connection fails or no status line arrives. `on_data` (optional) sees the raw
// bytes as they arrive; returning false stops reading.
inline std::optional<HttpResponse> Fetch(
    int port, const HttpRequest& request,
    const std::function<bool(const std::string&)>& on_data = nullptr) {
  const int fd = ConnectLoopback(port, 10);
  if (fd < 0) return std::nullopt;
  std::string wire = request.method + " " + request.target + " HTTP/1.1\r\n";
  if (!request.host.empty()) wire += "Host: " + request.host + "\r\n";
  wire += "Connection: close\r\n";
  for (const auto& [name, value] : request.headers) wire += name + ": " + value + "\r\n";
  if (request.content_length) {
    if (!request.content_type.empty()) wire += "Content-Type: " + request.content_type + "\r\n";
    wire += "Content-Length: " + std::to_string(request.body.size()) + "\r\n";
  }
  wire += "\r\n";
  if (request.content_length) wire += request.body;
  for (size_t sent = 0; sent < wire.size();) {
    const ssize_t n = send(fd, wire.data() + sent, wire.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server may answer (413) before reading everything
    sent += static_cast<size_t>(n);
  }
  std::string raw;
  char buf[65536];
  while (true) {
    const ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    raw.append(buf, static_cast<size_t>(n));
    if (on_data && !on_data(raw)) break;
  }
  close(fd);

  const size_t head_end = raw.find("\r\n\r\n");
  if (raw.compare(0, 9, "HTTP/1.1 ") != 0 || head_end == std::string::npos) return std::nullopt;
  HttpResponse r;
  r.status = std::atoi(raw.c_str() + 9);
  size_t pos = raw.find("\r\n") + 2;
  while (pos < head_end) {
    const size_t eol = raw.find("\r\n", pos);
    const std::string line = raw.substr(pos, eol - pos);
    const size_t colon = line.find(':');
    if (colon != std::string::npos) {
      std::string name = line.substr(0, colon);
      std::transform(name.begin(), name.end(), name.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      size_t v = colon + 1;
      while (v < line.size() && line[v] == ' ') ++v;
      r.headers[name] = line.substr(v);
    }
    pos = eol + 2;
  }
  const std::string payload = raw.substr(head_end + 4);
  if (r.Header("transfer-encoding") == "chunked") {
    r.complete = internal::DecodeChunked(payload, &r.body);
  } else {
    r.body = payload;
  }
  return r;
}

// A client bound to one port, with httplib-like shorthands.
class RawHttpClient {
 public:
  explicit RawHttpClient(int port) : port_(port) {}

  std::optional<HttpResponse> Get(const std::string& target) const {
    return Fetch(port_, {"GET", target, "", "", true});
  }
  std::optional<HttpResponse> Post(const std::string& target, const std::string& body,
                                   const std::string& content_type) const {
    return Fetch(port_, {"POST", target, body, content_type, true});
  }
  // A POST without Content-Length, as `curl -X POST URL` sends.
  std::optional<HttpResponse> PostBare(const std::string& target) const {
    return Fetch(port_, {"POST", target, "", "", false});
  }
  std::optional<HttpResponse> Send(const std::string& method, const std::string& target) const {
    return Fetch(port_, {method, target, "", "", true});
  }

 private:
  int port_;
};

}  // namespace dolsim::rest::test_http
