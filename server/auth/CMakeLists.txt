# dolsim_auth: bearer tokens (the --auth-tokens file, SHA-256 hashes, roles) and TLS material
# (PEM files checked with OpenSSL). Shared by dolsimd and the CLI (`dolsim admin hash-token`).
add_library(dolsim_auth STATIC tokens.cc tls.cc)
target_include_directories(dolsim_auth PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_auth
  PUBLIC absl::status absl::statusor
  PRIVATE OpenSSL::SSL OpenSSL::Crypto absl::strings dolsim_common dolsim_warnings)
