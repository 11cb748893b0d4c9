// auth.h: bearer-token authentication of calls, and reading the credential
// files (PEM, tokens) that blendseg-server's flags name. Files are read once,
// at start, from flags only: no request can make the server open a file.
#ifndef BLENDSEG_SERVER_AUTH_H_
#define BLENDSEG_SERVER_AUTH_H_

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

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

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_AUTH_H_
