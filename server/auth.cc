#include "server/auth.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <memory>
#include <system_error>
#include <utility>

#include <sys/stat.h>

#include <grpc/grpc.h>
#include <grpc/grpc_security.h>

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

// The state of the C auth-metadata processor.
struct ProcessorState {
  std::shared_ptr<const TokenAuthenticator> authenticator;
  RefusedCallback on_refused;
};

std::string_view View(const grpc_slice& slice) {
  return std::string_view(reinterpret_cast<const char*>(GRPC_SLICE_START_PTR(slice)),
                          GRPC_SLICE_LENGTH(slice));
}

// CheckCallMetadata is the token check on a call's headers: its :path
// (stored in `path`) and its authorization entries.
absl::Status CheckCallMetadata(const TokenAuthenticator& authenticator, const grpc_metadata* md,
                               size_t num_md, std::optional<std::string_view>& path) {
  std::optional<std::string_view> authorization;
  int authorization_entries = 0;
  for (size_t i = 0; i < num_md; ++i) {
    const std::string_view key = View(md[i].key);
    if (key == ":path") path = View(md[i].value);
    if (key == kAuthorizationKey) {
      ++authorization_entries;
      authorization = View(md[i].value);
    }
  }
  if (path.has_value() && IsOpenMethod(*path)) return absl::OkStatus();
  if (authorization_entries > 1) {
    return absl::UnauthenticatedError("more than one authorization metadata entry");
  }
  return authenticator.CheckValue(authorization);
}

// ProcessMetadata is the processor's entry point. It answers at once (the
// check is a few comparisons), which gRPC allows from inside `process`.
void ProcessMetadata(void* state, grpc_auth_context* /*context*/, const grpc_metadata* md,
                     size_t num_md, grpc_process_auth_metadata_done_cb done, void* user_data) {
  const ProcessorState& processor = *static_cast<ProcessorState*>(state);
  std::optional<std::string_view> path;
  const absl::Status status = CheckCallMetadata(*processor.authenticator, md, num_md, path);
  if (!status.ok() && processor.on_refused) processor.on_refused(path.value_or(""), status);
  // Nothing is consumed: the service checks the token again (the same
  // answer), so that it is safe without these credentials too.
  const std::string message(status.message());
  done(user_data, nullptr, 0, nullptr, 0,
       status.ok() ? GRPC_STATUS_OK : GRPC_STATUS_UNAUTHENTICATED,
       status.ok() ? nullptr : message.c_str());
}

void DestroyProcessor(void* state) { delete static_cast<ProcessorState*>(state); }

// CCredentials are listening credentials built from gRPC's C credentials,
// which take a processor on plaintext ports as well as TLS ones.
class CCredentials final : public grpc::ServerCredentials {
 public:
  CCredentials(grpc_server_credentials* credentials, bool insecure)
      : credentials_(credentials), insecure_(insecure) {}
  ~CCredentials() override { grpc_server_credentials_release(credentials_); }

  void SetAuthMetadataProcessor(
      const std::shared_ptr<grpc::AuthMetadataProcessor>& /*processor*/) override {}

 private:
  int AddPortToServer(const std::string& addr, grpc_server* server) override {
    return grpc_server_add_http2_port(server, addr.c_str(), credentials_);
  }
  bool IsInsecure() const override { return insecure_; }

  grpc_server_credentials* const credentials_;
  const bool insecure_;
};

constexpr std::string_view kOpenServices[] = {
    "/grpc.health.v1.Health/",
    "/grpc.reflection.v1alpha.ServerReflection/",
    "/grpc.reflection.v1.ServerReflection/",
};

}  // namespace

bool IsOpenMethod(std::string_view path) {
  for (const std::string_view prefix : kOpenServices) {
    if (path.size() > prefix.size() && path.substr(0, prefix.size()) == prefix) return true;
  }
  return false;
}

std::shared_ptr<grpc::ServerCredentials> TokenCheckingCredentials(
    const TransportSecurity& security, std::shared_ptr<const TokenAuthenticator> authenticator,
    RefusedCallback on_refused) {
  grpc_init();  // the C credentials need gRPC initialised; CCredentials keeps it so
  const bool insecure = security.cert_chain_pem.empty();
  grpc_server_credentials* credentials = nullptr;
  if (insecure) {
    credentials = grpc_insecure_server_credentials_create();
  } else {
    grpc_ssl_pem_key_cert_pair pair{security.private_key_pem.c_str(),
                                    security.cert_chain_pem.c_str()};
    credentials = grpc_ssl_server_credentials_create_ex(
        security.client_ca_pem.empty() ? nullptr : security.client_ca_pem.c_str(), &pair, 1,
        security.client_ca_pem.empty()
            ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
            : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY,
        nullptr);
  }
  grpc_auth_metadata_processor processor{};
  processor.process = &ProcessMetadata;
  processor.destroy = &DestroyProcessor;
  processor.state = new ProcessorState{std::move(authenticator), std::move(on_refused)};
  grpc_server_credentials_set_auth_metadata_processor(credentials, processor);
  auto result = std::make_shared<CCredentials>(credentials, insecure);
  grpc_shutdown();
  return result;
}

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
