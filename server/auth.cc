#include "server/auth.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <memory>
#include <system_error>
#include <utility>

#include <sys/stat.h>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace blendseg::server {
namespace {

// Credential files are small; anything larger is the wrong file.
constexpr long kMaxCredentialFileBytes = 1 << 20;

constexpr std::string_view kAuthorizationKey = "authorization";
constexpr std::string_view kBearerScheme = "bearer";

absl::Status ErrnoStatus(int error, const std::string& path) {
  const std::string message = absl::StrCat("cannot read ", path, ": ", std::strerror(error));
  switch (error) {
    case ENOENT:
    case ENOTDIR: return absl::NotFoundError(message);
    case EACCES:
    case EPERM: return absl::PermissionDeniedError(message);
    default: return absl::InvalidArgumentError(message);
  }
}

bool IsVisibleAscii(std::string_view text) {
  for (const char c : text) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::string> ReadCredentialFile(const std::string& path) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) return ErrnoStatus(errno, path);
  if (!S_ISREG(info.st_mode)) {
    return absl::InvalidArgumentError(absl::StrCat("cannot read ", path, ": not a regular file"));
  }
  if (info.st_size > kMaxCredentialFileBytes) {
    return absl::InvalidArgumentError(absl::StrCat("cannot read ", path, ": ", info.st_size,
                                                   " bytes, more than a credential file holds (",
                                                   kMaxCredentialFileBytes, ")"));
  }
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (file == nullptr) return ErrnoStatus(errno, path);
  std::string content;
  char buffer[4096];
  size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) {
    content.append(buffer, n);
    if (content.size() > static_cast<size_t>(kMaxCredentialFileBytes)) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot read ", path, ": more than ", kMaxCredentialFileBytes, " bytes"));
    }
  }
  if (std::ferror(file.get())) return ErrnoStatus(errno, path);
  if (content.empty()) return absl::InvalidArgumentError(absl::StrCat(path, " is empty"));
  return content;
}

absl::StatusOr<std::vector<std::string>> ParseTokens(std::string_view text) {
  std::vector<std::string> tokens;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(absl::string_view(text.data(), text.size()), '\n')) {
    ++line_number;
    const absl::string_view token = absl::StripAsciiWhitespace(line);
    if (token.empty()) continue;
    if (!IsVisibleAscii(std::string_view(token.data(), token.size()))) {
      return absl::InvalidArgumentError(
          absl::StrCat("token on line ", line_number,
                       " has a space or a character outside visible ASCII"));
    }
    tokens.emplace_back(token);
  }
  if (tokens.empty()) return absl::InvalidArgumentError("the token file holds no token");
  return tokens;
}

bool IsValidToken(std::string_view token) { return !token.empty() && IsVisibleAscii(token); }

bool ConstantTimeEquals(std::string_view presented, std::string_view expected) {
  // Walk `presented` whole and fold every difference (and the length
  // mismatch) into one value, so that neither the position of the first
  // difference nor the expected length shows in the time taken.
  unsigned char diff = presented.size() == expected.size() ? 0 : 1;
  const size_t expected_size = expected.size();
  for (size_t i = 0; i < presented.size(); ++i) {
    const unsigned char want =
        expected_size == 0 ? 0 : static_cast<unsigned char>(expected[i % expected_size]);
    diff |= static_cast<unsigned char>(static_cast<unsigned char>(presented[i]) ^ want);
  }
  return diff == 0;
}

TokenAuthenticator::TokenAuthenticator(std::vector<std::string> tokens)
    : tokens_(std::move(tokens)) {}

absl::Status TokenAuthenticator::Check(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata) const {
  const grpc::string_ref key(kAuthorizationKey.data(), kAuthorizationKey.size());
  const auto [begin, end] = metadata.equal_range(key);
  if (begin == end) return CheckValue(std::nullopt);
  if (std::next(begin) != end) {
    return absl::UnauthenticatedError("more than one authorization metadata entry");
  }
  return CheckValue(std::string_view(begin->second.data(), begin->second.size()));
}

absl::Status TokenAuthenticator::CheckValue(std::optional<std::string_view> authorization) const {
  if (!authorization.has_value()) {
    return absl::UnauthenticatedError(
        "missing credentials: send metadata 'authorization: Bearer <token>'");
  }
  const std::string_view value = *authorization;
  const size_t space = value.find(' ');
  if (space == std::string_view::npos ||
      !absl::EqualsIgnoreCase(absl::string_view(value.data(), space),
                              absl::string_view(kBearerScheme.data(), kBearerScheme.size()))) {
    return absl::UnauthenticatedError(
        "authorization metadata is not a bearer token: expected 'Bearer <token>'");
  }
  std::string_view token = value.substr(space + 1);
  while (!token.empty() && token.front() == ' ') token.remove_prefix(1);
  bool accepted = false;
  for (const std::string& candidate : tokens_) {
    // No early exit: every token is compared whatever matched before.
    accepted |= ConstantTimeEquals(token, candidate);
  }
  if (!accepted) return absl::UnauthenticatedError("the bearer token is not accepted");
  return absl::OkStatus();
}

}  // namespace blendseg::server
