// The gateway's connection handling on top of cpp-httplib 0.11 (Debian 12), which gives every
// accepted connection a thread of its pool until the connection closes: 128 connections that
// send one header line every few seconds (slowloris), or idle keep-alive clients, held every
// thread and /healthz went unanswered. Here a connection holds no thread until a whole request
// has arrived:
// - Accepted and keep-alive connections wait in a lobby (one epoll thread) that peeks at their
//   bytes without reading them. When the header block is complete (and a body of up to 64 kB with
//   it) the connection goes to a worker thread, which lets cpp-httplib parse and answer exactly
//   that one request, then hands the connection back to the lobby for the next.
// - A connection whose header is not complete within header_timeout is answered 408 and closed;
//   an idle keep-alive connection is closed after idle_timeout; a header over 64 kB is 431. A
//   body that did not fit the peek must arrive within header_timeout once a worker reads it.
// - At most max_waiting connections wait; a new one beyond that closes the oldest waiting one.
// - HTTPS (FrontOptions::ssl_ctx): the lobby terminates TLS itself, because peeking at
//   encrypted bytes tells nothing. A connection's handshake and its request bytes are read in the
//   lobby with non-blocking OpenSSL calls into the connection's own buffer (at most 64 kB, as the
//   peek), so a slow TLS client holds no thread either; the worker then reads the rest of the
//   request and writes the answer through the same SSL object. cpp-httplib's own SSLServer is not
//   used: it gives each connection a thread for its whole life, which is what the lobby avoids.
#pragma once

#include <httplib.h>

#include <chrono>
#include <cstddef>
#include <memory>

struct ssl_ctx_st;  // OpenSSL's SSL_CTX

namespace dolsim::rest {

struct TlsSession;  // http_front.cc: one connection's SSL object and the bytes read ahead

struct FrontOptions {
  std::chrono::milliseconds header_timeout{10'000};
  std::chrono::milliseconds idle_timeout{5'000};
  size_t max_waiting = 1024;
  int threads = 64;  // at most; started on demand (elastic_pool.h)
  // Worker threads idle this long end, down to keep_threads (so that their malloc caches go back).
  int keep_threads = 2;
  std::chrono::milliseconds idle_thread_exit{3'000};
  int max_requests_per_connection = 1000;
  std::shared_ptr<ssl_ctx_st> ssl_ctx;  // HTTPS when set (auth/tls.h: NewServerSslContext)
};

class FrontServer : public httplib::Server {
 public:
  explicit FrontServer(const FrontOptions& options);
  ~FrontServer() override;
  FrontServer(const FrontServer&) = delete;
  FrontServer& operator=(const FrontServer&) = delete;

  // cpp-httplib listens with a backlog of 5 (compiled into Debian's library): a burst of
  // connections then waits a second for SYN retransmits. Call after binding.
  void RaiseListenBacklog();

  class Lobby;  // http_front.cc

 private:
  class Queue;
  friend class Lobby;

  // cpp-httplib's listener thread calls this (through Queue, at once) for each accepted socket.
  bool process_and_close_socket(socket_t sock) override;
  // On a worker: one request of `fd`, whose first `request_bytes` bytes are the request (0: not
  // known, the connection closes after it); then back to the lobby or closed.
  void ServeOne(int fd, int served, size_t request_bytes, std::shared_ptr<TlsSession> tls);

  const FrontOptions options_;
  Lobby* lobby_ = nullptr;  // owned by the Queue of the running listen loop
};

}  // namespace dolsim::rest
