#include "http_front.h"
#include "elastic_pool.h"

#include <fcntl.h>
#include <netdb.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <limits>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <vector>

#include "dolsim/common/strings.h"

namespace dolsim::rest {

// One HTTPS connection: its SSL object (on the connection's fd, which is non-blocking) and the
// decrypted bytes the lobby read ahead and no request consumed yet. Used by one thread at a
// time: the lobby while the connection waits, then the worker serving its request.
struct TlsSession {
  explicit TlsSession(SSL* s) : ssl(s) {}
  ~TlsSession() { SSL_free(ssl); }  // the fd is not the BIO's to close (SSL_set_fd: BIO_NOCLOSE)
  TlsSession(const TlsSession&) = delete;
  TlsSession& operator=(const TlsSession&) = delete;
  bool Buffered() const { return !pending.empty() || SSL_pending(ssl) > 0; }
  SSL* const ssl;
  bool handshaken = false;
  std::string pending;
};

namespace {

using Clock = std::chrono::steady_clock;

// The lobby peeks at most this much: a header block must fit (else 431), and a body that fits
// with it is waited for in the lobby too.
constexpr size_t kPeekBytes = 64 * 1024;

void CloseSocket(int fd) {
  shutdown(fd, SHUT_RDWR);
  close(fd);
}

// Closes a connection: TLS's close_notify first (best effort, the fd is non-blocking), then the
// socket. The session is freed by its last owner.
void CloseConnection(int fd, TlsSession* tls) {
  if (tls != nullptr && tls->handshaken) (void)SSL_shutdown(tls->ssl);
  CloseSocket(fd);
}

// A last word before closing (best effort, never blocks).
void SendAndClose(int fd, std::string_view response, TlsSession* tls) {
  if (tls == nullptr) {
    (void)send(fd, response.data(), response.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  } else if (tls->handshaken) {
    (void)SSL_write(tls->ssl, response.data(), static_cast<int>(response.size()));
  }
  CloseConnection(fd, tls);
}

constexpr std::string_view k408 =
    "HTTP/1.1 408 Request Timeout\r\nConnection: close\r\nContent-Type: application/json\r\n"
    "Content-Length: 80\r\n\r\n"
    "{\"code\":4,\"status\":\"DEADLINE_EXCEEDED\",\"message\":\"request header not received\"}";
constexpr std::string_view k431 =
    "HTTP/1.1 431 Request Header Fields Too Large\r\nConnection: close\r\n"
    "Content-Type: application/json\r\nContent-Length: 79\r\n\r\n"
    "{\"code\":3,\"status\":\"INVALID_ARGUMENT\",\"message\":\"request header over 64 kB\"}";

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// How a request is framed, from its header block (request line and header lines, CRLF ends).
struct Framing {
  bool known = true;        // false: chunked or unparsable; the body's end is cpp-httplib's call
  size_t content_length = 0;
};

Framing ParseFraming(std::string_view head) {
  Framing f;
  bool have_length = false;
  size_t pos = head.find("\r\n");  // skip the request line
  while (pos != std::string_view::npos && pos + 2 < head.size()) {
    const size_t start = pos + 2;
    const size_t end = head.find("\r\n", start);
    const std::string_view line = head.substr(start, end == std::string_view::npos ? end : end - start);
    pos = end;
    const size_t colon = line.find(':');
    if (colon == std::string_view::npos) continue;
    const std::string_view name = Trim(line.substr(0, colon));
    const std::string_view value = Trim(line.substr(colon + 1));
    if (EqualsIgnoreCase(name, "Transfer-Encoding")) {
      f.known = false;
    } else if (EqualsIgnoreCase(name, "Content-Length")) {
      size_t n = 0;
      auto [p, ec] = std::from_chars(value.data(), value.data() + value.size(), n);
      if (ec != std::errc() || p != value.data() + value.size() || value.empty() ||
          (have_length && n != f.content_length)) {
        f.known = false;
      }
      have_length = true;
      f.content_length = n;
    }
  }
  return f;
}

// A Stream over one request's bytes: reads stop at `limit` (the next pipelined request stays in
// the socket for the lobby), and every read waits at most until the request's deadline.
class RequestStream final : public httplib::Stream {
 public:
  RequestStream(int fd, size_t limit, Clock::time_point deadline, std::chrono::microseconds read_timeout,
                std::chrono::microseconds write_timeout, TlsSession* tls)
      : fd_(fd), limit_(limit), deadline_(deadline), read_timeout_(read_timeout),
        write_timeout_(write_timeout), tls_(tls) {}

  bool is_readable() const override {
    return begin_ < end_ || (tls_ != nullptr && tls_->Buffered()) || WaitFor(POLLIN, ReadWait());
  }
  bool is_writable() const override { return WaitFor(POLLOUT, write_timeout_); }

  ssize_t read(char* ptr, size_t size) override {
    if (consumed_ >= limit_) return 0;
    size = std::min(size, limit_ - consumed_);
    if (begin_ == end_) {
      const size_t want = std::min(sizeof buf_, limit_ - consumed_);
      ssize_t n = Recv(buf_, want);
      if (n <= 0) return n;
      begin_ = 0;
      end_ = static_cast<size_t>(n);
    }
    const size_t n = std::min(size, end_ - begin_);
    std::memcpy(ptr, buf_ + begin_, n);
    begin_ += n;
    consumed_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (tls_ != nullptr) return TlsWrite(ptr, size);
    for (int attempt = 0; attempt < 2; ++attempt) {
      const ssize_t n = send(fd_, ptr, size, MSG_DONTWAIT | MSG_NOSIGNAL);
      if (n >= 0) return n;
      if (errno == EINTR) continue;
      if ((errno != EAGAIN && errno != EWOULDBLOCK) || !WaitFor(POLLOUT, write_timeout_)) break;
    }
    return -1;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    Address(&getpeername, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    Address(&getsockname, ip, port);
  }
  socket_t socket() const override { return fd_; }

  // True when exactly the request's bytes were read (the connection can serve another).
  bool consumed_all() const { return consumed_ == limit_ && begin_ == end_; }

 private:
  std::chrono::microseconds ReadWait() const {
    const auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline_ - Clock::now());
    return std::max(std::chrono::microseconds(0), std::min(left, read_timeout_));
  }
  bool WaitFor(short events, std::chrono::microseconds timeout) const {
    pollfd p{fd_, events, 0};
    const int ms = static_cast<int>((timeout.count() + 999) / 1000);
    int r;
    do {
      r = poll(&p, 1, ms);
    } while (r < 0 && errno == EINTR);
    return r > 0 && (p.revents & (events | POLLHUP | POLLERR)) != 0;
  }
  ssize_t Recv(char* into, size_t want) {
    if (tls_ != nullptr) return TlsRecv(into, want);
    for (;;) {
      const ssize_t n = recv(fd_, into, want, MSG_DONTWAIT);
      if (n >= 0) return n;
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK) return -1;
      if (Clock::now() >= deadline_ || !WaitFor(POLLIN, ReadWait())) return -1;
    }
  }
  // TLS: the lobby's read-ahead first, then SSL_read, waiting for the socket until the deadline.
  ssize_t TlsRecv(char* into, size_t want) {
    if (!tls_->pending.empty()) {
      const size_t n = std::min(want, tls_->pending.size());
      std::memcpy(into, tls_->pending.data(), n);
      tls_->pending.erase(0, n);
      return static_cast<ssize_t>(n);
    }
    for (;;) {
      ERR_clear_error();
      const int n = SSL_read(tls_->ssl, into, static_cast<int>(std::min<size_t>(want, 1 << 30)));
      if (n > 0) return n;
      const int e = SSL_get_error(tls_->ssl, n);
      if (e == SSL_ERROR_ZERO_RETURN) return 0;
      short wait = 0;
      if (e == SSL_ERROR_WANT_READ) wait = POLLIN;
      if (e == SSL_ERROR_WANT_WRITE) wait = POLLOUT;
      if (wait == 0 || Clock::now() >= deadline_ || !WaitFor(wait, ReadWait())) return -1;
    }
  }
  ssize_t TlsWrite(const char* ptr, size_t size) {
    for (int attempt = 0; attempt < 3; ++attempt) {
      ERR_clear_error();
      const int n = SSL_write(tls_->ssl, ptr, static_cast<int>(std::min<size_t>(size, 1 << 30)));
      if (n > 0) return n;
      const int e = SSL_get_error(tls_->ssl, n);
      short wait = 0;
      if (e == SSL_ERROR_WANT_WRITE) wait = POLLOUT;
      if (e == SSL_ERROR_WANT_READ) wait = POLLIN;
      if (wait == 0 || !WaitFor(wait, write_timeout_)) break;
    }
    return -1;
  }

  using NameFn = int (*)(int, sockaddr*, socklen_t*);
  void Address(NameFn fn, std::string& ip, int& port) const {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    if (fn(fd_, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
    char host[NI_MAXHOST];
    char serv[NI_MAXSERV];
    if (getnameinfo(reinterpret_cast<sockaddr*>(&addr), len, host, sizeof host, serv, sizeof serv,
                    NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(serv);
    }
  }

  const int fd_;
  const size_t limit_;
  const Clock::time_point deadline_;
  const std::chrono::microseconds read_timeout_;
  const std::chrono::microseconds write_timeout_;
  TlsSession* const tls_;
  char buf_[4096];
  size_t begin_ = 0, end_ = 0;
  size_t consumed_ = 0;
};

}  // namespace

// The waiting connections, watched by one epoll thread (edge-triggered, MSG_PEEK).
class FrontServer::Lobby {
 public:
  Lobby(FrontServer* server, httplib::TaskQueue* pool)
      : server_(server), pool_(pool), peek_(kPeekBytes) {
    epfd_ = epoll_create1(EPOLL_CLOEXEC);
    wake_ = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = wake_;
    epoll_ctl(epfd_, EPOLL_CTL_ADD, wake_, &ev);
    thread_ = std::thread([this] { Loop(); });
  }
  ~Lobby() {
    Stop();
    close(wake_);
    close(epfd_);
  }

  // A connection that waits for its next request: fresh (accepted) or idle (after a request).
  void Add(int fd, int served, bool idle, std::shared_ptr<TlsSession> tls) {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopped_) {
      CloseConnection(fd, tls.get());
      return;
    }
    if (conns_.size() >= server_->options_.max_waiting) {
      auto oldest = std::min_element(conns_.begin(), conns_.end(), [](const auto& a, const auto& b) {
        return a.second.entered < b.second.entered;
      });
      Drop(oldest->first, "");
    }
    const Clock::time_point now = Clock::now();
    Conn c;
    c.entered = now;
    c.deadline = now + (idle ? server_->options_.idle_timeout : server_->options_.header_timeout);
    c.served = served;
    c.idle = idle;
    c.tls = tls;
    conns_.emplace(fd, c);
    epoll_event ev{};
    // TLS: also writable, for a handshake that had to wait to write.
    ev.events = EPOLLIN | EPOLLRDHUP | EPOLLET | (tls != nullptr ? EPOLLOUT : 0u);
    ev.data.fd = fd;
    if (epoll_ctl(epfd_, EPOLL_CTL_ADD, fd, &ev) != 0) {
      conns_.erase(fd);
      CloseConnection(fd, tls.get());
      return;
    }
    // Bytes OpenSSL already decrypted raise no epoll event: look at them now.
    if (tls != nullptr && tls->Buffered()) Check(fd);
  }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopped_) return;
      stopped_ = true;
    }
    const uint64_t one = 1;
    (void)!::write(wake_, &one, sizeof one);
    if (thread_.joinable()) thread_.join();
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [fd, c] : conns_) CloseConnection(fd, c.tls.get());
    conns_.clear();
  }

 private:
  struct Conn {
    Clock::time_point entered;
    Clock::time_point deadline;
    int served = 0;
    bool idle = false;  // no byte of the next request yet
    std::shared_ptr<TlsSession> tls;  // HTTPS
  };

  // GUARDED_BY(mu_)
  void Drop(int fd, std::string_view last_word) {
    epoll_ctl(epfd_, EPOLL_CTL_DEL, fd, nullptr);
    std::shared_ptr<TlsSession> tls;
    if (auto it = conns_.find(fd); it != conns_.end()) tls = std::move(it->second.tls);
    conns_.erase(fd);
    if (last_word.empty()) {
      CloseConnection(fd, tls.get());
    } else {
      SendAndClose(fd, last_word, tls.get());
    }
  }

  // GUARDED_BY(mu_). TLS: the handshake, then every decrypted byte available (up to the peek
  // size) into the session's buffer. False when the connection was dropped.
  bool TlsProgress(int fd, TlsSession& t) {
    if (!t.handshaken) {
      ERR_clear_error();
      const int r = SSL_accept(t.ssl);
      if (r != 1) {
        const int e = SSL_get_error(t.ssl, r);
        if (e == SSL_ERROR_WANT_READ || e == SSL_ERROR_WANT_WRITE) return true;
        Drop(fd, "");  // no certificate with mTLS, not TLS at all, ...
        return false;
      }
      t.handshaken = true;
    }
    while (t.pending.size() < kPeekBytes) {
      char buf[16 * 1024];
      const int want = static_cast<int>(std::min(sizeof buf, kPeekBytes - t.pending.size()));
      ERR_clear_error();
      const int n = SSL_read(t.ssl, buf, want);
      if (n > 0) {
        t.pending.append(buf, static_cast<size_t>(n));
        continue;
      }
      const int e = SSL_get_error(t.ssl, n);
      if (e == SSL_ERROR_WANT_READ || e == SSL_ERROR_WANT_WRITE) break;
      Drop(fd, "");  // closed by the client, or a TLS error
      return false;
    }
    return true;
  }

  void Loop() {
    std::vector<epoll_event> events(256);
    Clock::time_point last_sweep = Clock::now();
    for (;;) {
      const int n = epoll_wait(epfd_, events.data(), static_cast<int>(events.size()), 50);
      std::lock_guard<std::mutex> lock(mu_);
      if (stopped_) return;
      for (int i = 0; i < n; ++i) {
        if (events[i].data.fd != wake_) Check(events[i].data.fd);
      }
      const Clock::time_point now = Clock::now();
      if (now - last_sweep >= std::chrono::milliseconds(50)) {
        last_sweep = now;
        std::vector<std::pair<int, bool>> expired;
        for (const auto& [fd, c] : conns_) {
          if (now >= c.deadline) expired.emplace_back(fd, c.idle);
        }
        for (const auto& [fd, idle] : expired) Drop(fd, idle ? "" : k408);
      }
    }
  }

  // GUARDED_BY(mu_). New bytes (or EOF) on a waiting connection.
  void Check(int fd) {
    auto it = conns_.find(fd);
    if (it == conns_.end()) return;
    Conn& c = it->second;
    std::string_view bytes;
    if (c.tls != nullptr) {
      TlsSession& t = *c.tls;
      const bool was_handshaken = t.handshaken;
      if (!TlsProgress(fd, t)) return;
      if (t.pending.empty()) {
        // A finished handshake starts the wait for the request (an idle connection's clock).
        if (!was_handshaken && t.handshaken) {
          c.deadline = Clock::now() + server_->options_.header_timeout;
        }
        return;
      }
      bytes = t.pending;
    } else {
      ssize_t n;
      do {
        n = recv(fd, peek_.data(), peek_.size(), MSG_PEEK | MSG_DONTWAIT);
      } while (n < 0 && errno == EINTR);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
      if (n <= 0) {  // closed by the client, or an error
        Drop(fd, "");
        return;
      }
      bytes = std::string_view(peek_.data(), static_cast<size_t>(n));
    }
    const size_t n = bytes.size();
    if (c.idle) {
      c.idle = false;
      c.deadline = Clock::now() + server_->options_.header_timeout;
    }
    const size_t head_end = bytes.find("\r\n\r\n");
    if (head_end == std::string_view::npos) {
      if (n >= peek_.size()) Drop(fd, k431);
      return;
    }
    const size_t header_bytes = head_end + 4;
    const Framing framing = ParseFraming(bytes.substr(0, header_bytes));
    size_t request_bytes = 0;  // unknown
    if (framing.known) {
      request_bytes = header_bytes + framing.content_length;
      // A body that fits the peek is waited for here, so that a slow body holds no thread.
      if (request_bytes <= peek_.size() && n < request_bytes) return;
    }
    const int served = c.served;
    std::shared_ptr<TlsSession> tls = std::move(c.tls);
    epoll_ctl(epfd_, EPOLL_CTL_DEL, fd, nullptr);
    conns_.erase(it);
    FrontServer* server = server_;
    pool_->enqueue([server, fd, served, request_bytes, tls] {
      server->ServeOne(fd, served, request_bytes, tls);
    });
  }

  FrontServer* const server_;
  httplib::TaskQueue* const pool_;
  std::vector<char> peek_;  // the lobby thread's
  int epfd_ = -1;
  int wake_ = -1;
  std::thread thread_;
  std::mutex mu_;
  std::unordered_map<int, Conn> conns_;  // GUARDED_BY(mu_)
  bool stopped_ = false;                 // GUARDED_BY(mu_)
};

// cpp-httplib's task queue for one listen loop: runs each accepted socket's task at once on the
// listener thread (process_and_close_socket hands it to the lobby), and owns the lobby and the
// worker threads.
class FrontServer::Queue final : public httplib::TaskQueue {
 public:
  explicit Queue(FrontServer* server)
      : server_(server),
        pool_(static_cast<size_t>(std::max(1, server->options_.threads)),
              static_cast<size_t>(std::max(1, server->options_.keep_threads)),
              server->options_.idle_thread_exit),
        lobby_(server, &pool_) {
    server_->lobby_ = &lobby_;
  }
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override {
    lobby_.Stop();     // no new requests; waiting connections closed
    pool_.shutdown();  // requests in progress end (their connections close)
    server_->lobby_ = nullptr;
  }

 private:
  FrontServer* const server_;
  ElasticPool pool_;
  Lobby lobby_;
};

FrontServer::FrontServer(const FrontOptions& options) : options_(options) {
  new_task_queue = [this] { return new Queue(this); };
}

FrontServer::~FrontServer() = default;

void FrontServer::RaiseListenBacklog() {
  const socket_t sock = svr_sock_;
  if (sock != INVALID_SOCKET) ::listen(sock, SOMAXCONN);  // Linux updates a listening socket's backlog
}

bool FrontServer::process_and_close_socket(socket_t sock) {
  if (lobby_ == nullptr) {
    CloseSocket(sock);
    return false;
  }
  std::shared_ptr<TlsSession> tls;
  if (options_.ssl_ctx != nullptr) {
    SSL* ssl = SSL_new(options_.ssl_ctx.get());
    const int flags = fcntl(sock, F_GETFL);
    if (ssl == nullptr || flags < 0 || fcntl(sock, F_SETFL, flags | O_NONBLOCK) != 0 ||
        SSL_set_fd(ssl, sock) != 1) {
      SSL_free(ssl);
      CloseSocket(sock);
      return false;
    }
    SSL_set_mode(ssl, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
    SSL_set_accept_state(ssl);
    tls = std::make_shared<TlsSession>(ssl);
  }
  lobby_->Add(sock, 0, /*idle=*/false, std::move(tls));
  return true;
}

void FrontServer::ServeOne(int fd, int served, size_t request_bytes,
                           std::shared_ptr<TlsSession> tls) {
  const auto read_timeout = std::chrono::seconds(read_timeout_sec_) +
                            std::chrono::microseconds(read_timeout_usec_);
  const auto write_timeout = std::chrono::seconds(write_timeout_sec_) +
                             std::chrono::microseconds(write_timeout_usec_);
  const bool known = request_bytes != 0;
  RequestStream stream(fd, known ? request_bytes : std::numeric_limits<size_t>::max(),
                       Clock::now() + options_.header_timeout, read_timeout, write_timeout,
                       tls.get());
  const bool last = !known || served + 1 >= options_.max_requests_per_connection ||
                    svr_sock_ == INVALID_SOCKET;
  bool connection_closed = false;
  const bool ok = process_request(stream, last, connection_closed, nullptr);
  Lobby* lobby = lobby_;
  if (ok && !last && !connection_closed && stream.consumed_all() && lobby != nullptr) {
    lobby->Add(fd, served + 1, /*idle=*/true, std::move(tls));
  } else {
    CloseConnection(fd, tls.get());
  }
}

}  // namespace dolsim::rest
