// auth.h: bearer-token authentication of calls, and reading the credential
// files (PEM, tokens) that blendseg-server's flags name. Files are read once,
// at start, from flags only: no request can make the server open a file.
#ifndef BLENDSEG_SERVER_AUTH_H_
#define BLENDSEG_SERVER_AUTH_H_

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <grpcpp/security/server_credentials.h>
#include <grpcpp/support/string_ref.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace blendseg::server {

// ReadCredentialFile returns the whole content of `path` (a PEM file or a
// token file). NOT_FOUND / PERMISSION_DENIED / INVALID_ARGUMENT (empty file,
// not a regular file) name the path; the content never appears in an error.
absl::StatusOr<std::string> ReadCredentialFile(const std::string& path);

// ParseTokens reads a token file: one token per line, surrounding
// whitespace trimmed, blank lines skipped. A token must be visible ASCII
// (0x21..0x7e), what an "authorization: Bearer <token>" metadata value can
// carry. INVALID_ARGUMENT naming the line for a bad token, or when the file
// holds none.
absl::StatusOr<std::vector<std::string>> ParseTokens(std::string_view text);

// IsValidToken: non-empty visible ASCII (see ParseTokens).
bool IsValidToken(std::string_view token);

// ConstantTimeEquals compares in a time that depends only on the length of
// `presented`, not on where it differs from `expected` or on its length.
bool ConstantTimeEquals(std::string_view presented, std::string_view expected);

// TokenAuthenticator accepts calls whose metadata carries
// "authorization: Bearer <token>" with one of the configured tokens.
class TokenAuthenticator {
 public:
  // `tokens` must not be empty (ParseTokens guarantees it).
  explicit TokenAuthenticator(std::vector<std::string> tokens);

  // Check looks at the call's metadata. UNAUTHENTICATED with a message that
  // says what is wrong (missing, repeated, not a Bearer token, not an
  // accepted token); the presented token is never echoed.
  absl::Status Check(const std::multimap<grpc::string_ref, grpc::string_ref>& metadata) const;

  // CheckValue checks the value of the authorization metadata (nullopt =
  // absent). Compares against every token, so the time does not tell which
  // token (if any) matched.
  absl::Status CheckValue(std::optional<std::string_view> authorization) const;

 private:
  std::vector<std::string> tokens_;
};

// IsOpenMethod tells the methods that need no token: grpc.health.v1 (probes)
// and server reflection. `path` is a call's HTTP/2 :path,
// "/package.Service/Method".
bool IsOpenMethod(std::string_view path);

// TransportSecurity is what TokenCheckingCredentials listens with: PEM
// contents, all empty = plaintext; `client_ca_pem` non-empty = mutual TLS.
struct TransportSecurity {
  std::string cert_chain_pem;
  std::string private_key_pem;
  std::string client_ca_pem;
};

// TokenCheckingCredentials returns listening credentials (plaintext or TLS
// as `security` says) that check every call's bearer token with
// `authenticator` before the call reaches the server: gRPC runs the check
// in its server-auth filter when the call's headers arrive, before it reads
// the request message, and refuses a call without an accepted token
// (UNAUTHENTICATED, `authenticator`'s message) with a RST_STREAM, so an
// unauthenticated caller can make the server buffer no more of its request
// than the HTTP/2 flow-control window. Calls to IsOpenMethod paths pass
// unchecked. This is gRPC's C auth-metadata processor, which gRPC 1.51 runs
// on plaintext ports too (its C++ InsecureServerCredentials() refuses a
// processor, which is why the credentials are built from the C ones here).
// SetAuthMetadataProcessor on the result is ignored: the processor is set.
// `on_refused` (may be empty) is called, on a gRPC thread, with the :path
// and the status of every call refused, since no handler sees those calls.
using RefusedCallback = std::function<void(std::string_view path, const absl::Status& status)>;
std::shared_ptr<grpc::ServerCredentials> TokenCheckingCredentials(
    const TransportSecurity& security, std::shared_ptr<const TokenAuthenticator> authenticator,
    RefusedCallback on_refused = nullptr);

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_AUTH_H_
