#include "dolsim/auth/tls.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/ssl.h>

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"

namespace dolsim::auth {
namespace {

// OpenSSL's queued errors as one line (and the queue cleared).
std::string OpenSslErrors() {
  std::string out;
  while (const unsigned long e = ERR_get_error()) {
    char buf[256];
    ERR_error_string_n(e, buf, sizeof buf);
    if (!out.empty()) out += "; ";
    out += buf;
  }
  return out.empty() ? "unknown OpenSSL error" : out;
}

absl::Status Refuse(const std::string& flag, const std::string& path, const std::string& what) {
  return absl::InvalidArgumentError(
      absl::StrCat(flag, " '", path, "': ", what, " (", OpenSslErrors(), ")"));
}

}  // namespace

absl::StatusOr<std::string> ReadPemFile(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat(flag, " '", path, "': cannot be read"));
  std::ostringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  if (s.size() > (1u << 20)) {
    return absl::InvalidArgumentError(absl::StrCat(flag, " '", path, "': over 1 MiB"));
  }
  return s;
}

absl::StatusOr<std::shared_ptr<ssl_ctx_st>> NewServerSslContext(const TlsServerFiles& files) {
  if (files.cert_path.empty() != files.key_path.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together: give both or neither");
  }
  if (files.cert_path.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key are required for TLS");
  }
  ERR_clear_error();
  std::shared_ptr<SSL_CTX> ctx(SSL_CTX_new(TLS_server_method()), SSL_CTX_free);
  if (ctx == nullptr) return absl::InternalError("SSL_CTX_new: " + OpenSslErrors());
  SSL_CTX_set_min_proto_version(ctx.get(), TLS1_2_VERSION);
  // Validate the paths first so that a missing file says so plainly.
  for (const auto& [flag, path] : {std::pair<std::string, std::string>{"--tls-cert", files.cert_path},
                                   {"--tls-key", files.key_path},
                                   {"--tls-client-ca", files.client_ca_path}}) {
    if (path.empty()) continue;
    if (absl::StatusOr<std::string> text = ReadPemFile(path, flag); !text.ok()) return text.status();
  }
  if (SSL_CTX_use_certificate_chain_file(ctx.get(), files.cert_path.c_str()) != 1) {
    return Refuse("--tls-cert", files.cert_path, "not a PEM certificate chain");
  }
  {
    std::unique_ptr<BIO, decltype(&BIO_free)> bio(BIO_new_file(files.key_path.c_str(), "r"),
                                                  BIO_free);
    std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(
        bio != nullptr ? PEM_read_bio_PrivateKey(bio.get(), nullptr, nullptr, nullptr) : nullptr,
        EVP_PKEY_free);
    if (key == nullptr) {
      return Refuse("--tls-key", files.key_path, "not a PEM private key (or one with a passphrase)");
    }
    if (SSL_CTX_use_PrivateKey(ctx.get(), key.get()) != 1) {
      return Refuse("--tls-key", files.key_path,
                    absl::StrCat("does not match the certificate of --tls-cert '", files.cert_path,
                                 "'"));
    }
  }
  if (SSL_CTX_check_private_key(ctx.get()) != 1) {
    return Refuse("--tls-key", files.key_path,
                  absl::StrCat("does not match the certificate of --tls-cert '", files.cert_path,
                               "'"));
  }
  if (!files.client_ca_path.empty()) {
    if (SSL_CTX_load_verify_locations(ctx.get(), files.client_ca_path.c_str(), nullptr) != 1) {
      return Refuse("--tls-client-ca", files.client_ca_path, "not a PEM CA certificate");
    }
    SSL_CTX_set_verify(ctx.get(), SSL_VERIFY_PEER | SSL_VERIFY_FAIL_IF_NO_PEER_CERT, nullptr);
  }
  return ctx;
}

absl::StatusOr<TlsServerMaterial> LoadServerTls(const TlsServerFiles& files) {
  if (absl::StatusOr<std::shared_ptr<ssl_ctx_st>> ctx = NewServerSslContext(files); !ctx.ok()) {
    return ctx.status();
  }
  TlsServerMaterial m;
  ASSIGN_OR_RETURN(std::string cert, ReadPemFile(files.cert_path, "--tls-cert"));
  ASSIGN_OR_RETURN(std::string key, ReadPemFile(files.key_path, "--tls-key"));
  m.cert_pem = std::move(cert);
  m.key_pem = std::move(key);
  if (!files.client_ca_path.empty()) {
    ASSIGN_OR_RETURN(std::string ca, ReadPemFile(files.client_ca_path, "--tls-client-ca"));
    m.client_ca_pem = std::move(ca);
  }
  return m;
}

}  // namespace dolsim::auth
