// TLS material of dolsimd (--tls-cert, --tls-key, --tls-client-ca): PEM files read and checked
// with OpenSSL at start-up, so that a wrong file is a clear error naming the flag and the path
// rather than a failed handshake later. gRPC takes the PEM text (grpc::SslServerCredentials); the
// HTTPS front takes an OpenSSL context made from the same files.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"

struct ssl_ctx_st;  // OpenSSL's SSL_CTX

namespace dolsim::auth {

struct TlsServerFiles {
  std::string cert_path;       // --tls-cert: the certificate chain, PEM (leaf first)
  std::string key_path;        // --tls-key: its private key, PEM
  std::string client_ca_path;  // --tls-client-ca: CAs of client certificates (mTLS); "" = none
};

struct TlsServerMaterial {
  std::string cert_pem;
  std::string key_pem;
  std::string client_ca_pem;  // "" without mTLS
};

// A server context (TLS 1.2 or later) with the certificate and key, and with --tls-client-ca
// clients must present a certificate signed by one of those CAs. InvalidArgument naming the flag,
// the path and OpenSSL's reason: unreadable file, not PEM, key not matching the certificate.
absl::StatusOr<std::shared_ptr<ssl_ctx_st>> NewServerSslContext(const TlsServerFiles& files);

// The files' text, after NewServerSslContext accepted them.
absl::StatusOr<TlsServerMaterial> LoadServerTls(const TlsServerFiles& files);

// A whole file's text; InvalidArgument naming `flag` and the path when it cannot be read.
absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& flag);

}  // namespace dolsim::auth
