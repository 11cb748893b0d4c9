// blendseg-server: the blendseg gRPC service.
//
// Usage: blendseg-server [--listen HOST:PORT] [--workers N] [--max-queue N]
//          [--max-message-bytes N] [--max-faces N] [--max-vertices N]
//          [--max-memory BYTES] [--max-job-seconds N]
//          [--shutdown-grace-ms N]
//          [--max-connection-age-ms N [--max-connection-age-grace-ms N]]
//          [--max-concurrent-streams N] [--keepalive-time-ms N]
//          [--keepalive-timeout-ms N] [--max-write-stall-ms N]
//          [--tls-cert FILE --tls-key FILE [--tls-client-ca FILE]]
//          [--auth-token-file FILE] [--metrics-listen HOST:PORT]
//          [--log-level LEVEL]
// On start it prints "blendseg-server listening on HOST:PORT" to stdout (the
// port actually bound, useful with port 0), then, with --metrics-listen,
// "blendseg-server metrics on HOST:PORT" (Prometheus text at /metrics).
// Logs go to stderr. SIGTERM or SIGINT shut it down gracefully (exit 0).
// Bad flags exit 2, a server that cannot start (including a credential file
// it cannot read) exits 1.
// Credential files are read here, once; the server opens no file after
// that, and no request field names one. Without --max-memory the memory
// budget is 80% of the cgroup memory limit (v2 memory.max or v1
// memory.limit_in_bytes), or half of the physical memory (MemTotal) when
// there is none.
#include <pthread.h>
#include <signal.h>

#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "server/auth.h"
#include "server/memory_guard.h"
#include "server/server.h"

namespace {

constexpr char kUsage[] =
    "Usage: blendseg-server [flags]\n"
    "\n"
    "Serves blendseg.v1.BlendSegService (plus grpc.health.v1 and server reflection).\n"
    "\n"
    "Flags (--flag VALUE or --flag=VALUE):\n"
    "  --listen HOST:PORT         address to listen on; port 0 picks a free port\n"
    "                             (default 127.0.0.1:50051)\n"
    "  --workers N                worker threads that run jobs; 0 = number of cores\n"
    "                             (default 0)\n"
    "  --max-queue N              jobs that may wait for a worker (default 16)\n"
    "  --max-message-bytes N      largest request/response message (default 268435456)\n"
    "  --max-faces N              largest mesh accepted, in faces (default 5000000)\n"
    "  --max-vertices N           most vertices accepted (a Draco stream's declared\n"
    "                             count is checked before decoding; default 3 x\n"
    "                             --max-faces)\n"
    "  --max-memory BYTES         memory budget of the jobs: a request whose estimated\n"
    "                             peak memory (~480 bytes/face + 4 MiB, an edit ~3x)\n"
    "                             does not fit beside the queued and running jobs\n"
    "                             gets RESOURCE_EXHAUSTED, and so does a job whose\n"
    "                             allocations pass its estimate while it runs.\n"
    "                             Suffixes K, M, G, T (powers of 1024), e.g. 6G;\n"
    "                             0 = no limit. Default: 80% of the cgroup memory\n"
    "                             limit if there is one, else half of MemTotal\n"
    "  --max-job-seconds N        longest a Segment or Edit call may take from its\n"
    "                             arrival (queueing included), whatever deadline the\n"
    "                             client set (or none): then DEADLINE_EXCEEDED\n"
    "                             (default 600)\n"
    "  --shutdown-grace-ms N      on SIGTERM/SIGINT, how long running jobs may finish\n"
    "                             before they are cancelled (default 10000)\n"
    "  --max-connection-age-ms N  send clients a GOAWAY once a connection is N ms old\n"
    "                             (+-10% jitter), so that they re-resolve and spread\n"
    "                             over the backends that exist now; 0 = never (default 0)\n"
    "  --max-connection-age-grace-ms N\n"
    "                             after that GOAWAY, how long calls in flight may still\n"
    "                             take before the connection is closed (default: as long\n"
    "                             as they need)\n"
    "  --max-concurrent-streams N calls one connection may have open at once; the\n"
    "                             client queues the rest (default 32)\n"
    "  --keepalive-time-ms N      ping every connection every N ms (default 60000)...\n"
    "  --keepalive-timeout-ms N   ...and close it when no answer comes within this\n"
    "                             (default 20000), ending the calls of a dead peer\n"
    "  --max-write-stall-ms N     cancel a Segment/Edit call whose result waited this\n"
    "                             long for the client to read it, freeing its memory;\n"
    "                             0 = never (default 30000)\n"
    "\n"
    "Security (files are read once, at start):\n"
    "  --tls-cert FILE --tls-key FILE\n"
    "                             serve TLS with this PEM certificate chain and key\n"
    "                             (both or neither; default plaintext)\n"
    "  --tls-client-ca FILE       mutual TLS: require a client certificate that chains\n"
    "                             to this PEM CA bundle (needs --tls-cert/--tls-key)\n"
    "  --auth-token-file FILE     accepted bearer tokens, one per line; every\n"
    "                             blendseg.v1 call must send 'authorization: Bearer\n"
    "                             <token>' (else UNAUTHENTICATED, checked on the call's\n"
    "                             headers, before its request is read). grpc.health.v1\n"
    "                             and reflection stay open for probes and tools\n"
    "\n"
    "Observability:\n"
    "  --metrics-listen HOST:PORT Prometheus metrics at http://HOST:PORT/metrics; port 0\n"
    "                             picks a free port (default: no metrics endpoint)\n"
    "\n"
    "Other:\n"
    "  --log-level LEVEL          trace, debug, info, warn, error, critical or off\n"
    "                             (default info)\n"
    "  --help                     print this help and exit\n";

struct Flags {
  blendseg::server::ServerConfig config;
  bool max_memory_set = false;  // else derived from the cgroup limit
  // Credential files, read by LoadCredentials after parsing.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  std::string auth_token_file;
  spdlog::level::level_enum log_level = spdlog::level::info;
  bool help = false;
};

// ParseInt parses all of `text` as a base-10 integer in [min, max].
template <typename T>
std::optional<T> ParseInt(std::string_view text, T min, T max) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || value < min || value > max) return std::nullopt;
  return value;
}

std::optional<spdlog::level::level_enum> ParseLevel(std::string_view text) {
  static constexpr std::pair<std::string_view, spdlog::level::level_enum> kLevels[] = {
      {"trace", spdlog::level::trace}, {"debug", spdlog::level::debug},
      {"info", spdlog::level::info},   {"warn", spdlog::level::warn},
      {"error", spdlog::level::err},   {"critical", spdlog::level::critical},
      {"off", spdlog::level::off}};
  for (const auto& [name, level] : kLevels) {
    if (text == name) return level;
  }
  return std::nullopt;
}

// ParseFlags fills `flags` from argv; on a bad flag it writes the reason to
// `error` and returns false.
bool ParseFlags(int argc, char** argv, Flags* flags, std::string* error) {
  for (int i = 1; i < argc; ++i) {
    std::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      flags->help = true;
      continue;
    }
    if (arg.substr(0, 2) != "--") {
      *error = "unexpected argument '" + std::string(arg) + "'";
      return false;
    }
    std::string_view name = arg.substr(2);
    std::string_view value;
    bool has_value = false;
    if (const size_t eq = name.find('='); eq != std::string_view::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    auto take_value = [&]() -> bool {
      if (has_value) return true;
      if (i + 1 >= argc) {
        *error = "flag --" + std::string(name) + " needs a value";
        return false;
      }
      value = argv[++i];
      has_value = true;
      return true;
    };
    auto bad_value = [&](const char* expected) {
      *error = "bad value '" + std::string(value) + "' for --" + std::string(name) + ": expected " +
               expected;
      return false;
    };
    blendseg::server::ServerConfig& config = flags->config;
    if (name == "listen") {
      if (!take_value()) return false;
      if (value.empty() || value.rfind(':') == std::string_view::npos) {
        return bad_value("HOST:PORT");
      }
      config.listen = std::string(value);
    } else if (name == "workers") {
      if (!take_value()) return false;
      const auto v = ParseInt<int>(value, 0, 4096);
      if (!v) return bad_value("an integer in 0..4096");
      config.workers = *v;
    } else if (name == "max-queue") {
      if (!take_value()) return false;
      const auto v = ParseInt<int>(value, 0, 1'000'000);
      if (!v) return bad_value("an integer in 0..1000000");
      config.max_queue = *v;
    } else if (name == "max-message-bytes") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 65536, 2147483647);
      if (!v) return bad_value("an integer in 65536..2147483647");
      config.max_message_bytes = *v;
    } else if (name == "max-faces") {
      if (!take_value()) return false;
      const auto v = ParseInt<uint64_t>(value, 1, 2147483647);
      if (!v) return bad_value("an integer in 1..2147483647");
      config.max_faces = *v;
    } else if (name == "max-vertices") {
      if (!take_value()) return false;
      const auto v = ParseInt<uint64_t>(value, 1, 2147483647);
      if (!v) return bad_value("an integer in 1..2147483647");
      config.max_vertices = *v;
    } else if (name == "max-memory") {
      if (!take_value()) return false;
      const auto v = blendseg::server::ParseByteSize(value);
      if (!v) return bad_value("a byte count such as 6442450944, 6G or 512M (0 = no limit)");
      config.max_memory_bytes = *v;
      flags->max_memory_set = true;
    } else if (name == "max-job-seconds") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 1, 31'536'000);
      if (!v) return bad_value("an integer in 1..31536000");
      config.max_job_seconds = static_cast<double>(*v);
    } else if (name == "shutdown-grace-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 0, 86'400'000);
      if (!v) return bad_value("an integer in 0..86400000");
      config.shutdown_grace = std::chrono::milliseconds(*v);
    } else if (name == "metrics-listen") {
      if (!take_value()) return false;
      if (value.empty() || value.rfind(':') == std::string_view::npos) {
        return bad_value("HOST:PORT");
      }
      config.metrics_listen = std::string(value);
    } else if (name == "max-connection-age-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 0, 2147483647);
      if (!v) return bad_value("an integer in 0..2147483647");
      config.max_connection_age = std::chrono::milliseconds(*v);
    } else if (name == "max-connection-age-grace-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 0, 2147483647);
      if (!v) return bad_value("an integer in 0..2147483647");
      config.max_connection_age_grace = std::chrono::milliseconds(*v);
    } else if (name == "max-concurrent-streams") {
      if (!take_value()) return false;
      const auto v = ParseInt<int>(value, 1, 1'000'000);
      if (!v) return bad_value("an integer in 1..1000000");
      config.max_concurrent_streams = *v;
    } else if (name == "keepalive-time-ms" || name == "keepalive-timeout-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 1, 2147483647);
      if (!v) return bad_value("an integer in 1..2147483647");
      (name == "keepalive-time-ms" ? config.keepalive_time : config.keepalive_timeout) =
          std::chrono::milliseconds(*v);
    } else if (name == "max-write-stall-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 0, 86'400'000);
      if (!v) return bad_value("an integer in 0..86400000");
      config.max_write_stall = std::chrono::milliseconds(*v);
    } else if (name == "tls-cert" || name == "tls-key" || name == "tls-client-ca" ||
               name == "auth-token-file") {
      if (!take_value()) return false;
      if (value.empty()) return bad_value("a FILE");
      std::string* file = name == "tls-cert"        ? &flags->tls_cert_file
                          : name == "tls-key"       ? &flags->tls_key_file
                          : name == "tls-client-ca" ? &flags->tls_client_ca_file
                                                    : &flags->auth_token_file;
      *file = std::string(value);
    } else if (name == "log-level") {
      if (!take_value()) return false;
      const auto level = ParseLevel(value);
      if (!level) return bad_value("trace, debug, info, warn, error, critical or off");
      flags->log_level = *level;
    } else {
      *error = "unknown flag --" + std::string(name);
      return false;
    }
  }
  if (flags->tls_cert_file.empty() != flags->tls_key_file.empty()) {
    *error = "--tls-cert and --tls-key go together";
    return false;
  }
  if (!flags->tls_client_ca_file.empty() && flags->tls_cert_file.empty()) {
    *error = "--tls-client-ca needs --tls-cert and --tls-key";
    return false;
  }
  if (flags->config.max_connection_age_grace.has_value() &&
      flags->config.max_connection_age.count() == 0) {
    *error = "--max-connection-age-grace-ms needs --max-connection-age-ms";
    return false;
  }
  return true;
}

// LoadCredentials reads the files the security flags name into the config.
absl::Status LoadCredentials(Flags* flags) {
  using blendseg::server::ReadCredentialFile;
  blendseg::server::TlsConfig& tls = flags->config.tls;
  const std::pair<const std::string*, std::string*> pem_files[] = {
      {&flags->tls_cert_file, &tls.cert_chain_pem},
      {&flags->tls_key_file, &tls.private_key_pem},
      {&flags->tls_client_ca_file, &tls.client_ca_pem}};
  for (const auto& [path, pem] : pem_files) {
    if (path->empty()) continue;
    absl::StatusOr<std::string> content = ReadCredentialFile(*path);
    if (!content.ok()) return content.status();
    *pem = *std::move(content);
  }
  if (!flags->auth_token_file.empty()) {
    absl::StatusOr<std::string> content = ReadCredentialFile(flags->auth_token_file);
    if (!content.ok()) return content.status();
    absl::StatusOr<std::vector<std::string>> tokens = blendseg::server::ParseTokens(*content);
    if (!tokens.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(flags->auth_token_file, ": ", tokens.status().message()));
    }
    flags->config.auth_tokens = *std::move(tokens);
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  // Block the shutdown signals before any thread starts, so that every
  // thread inherits the mask and only sigwait() below receives them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  if (pthread_sigmask(SIG_BLOCK, &signals, nullptr) != 0) {
    std::fprintf(stderr, "blendseg-server: cannot block signals\n");
    return 1;
  }

  Flags flags;
  std::string error;
  if (!ParseFlags(argc, argv, &flags, &error)) {
    std::fprintf(stderr, "blendseg-server: %s\n\n%s", error.c_str(), kUsage);
    return 2;
  }
  if (flags.help) {
    std::fputs(kUsage, stdout);
    return 0;
  }

  spdlog::set_default_logger(spdlog::stderr_color_mt("blendseg-server"));
  spdlog::set_level(flags.log_level);

  if (absl::Status status = LoadCredentials(&flags); !status.ok()) {
    std::fprintf(stderr, "blendseg-server: %s\n", std::string(status.message()).c_str());
    return 1;
  }
  if (!flags.max_memory_set) {
    using blendseg::server::FormatBytes;
    const std::optional<uint64_t> limit = blendseg::server::CgroupMemoryLimit();
    const std::optional<uint64_t> physical = blendseg::server::PhysicalMemory();
    flags.config.max_memory_bytes = blendseg::server::DefaultMemoryBudget(limit, physical);
    if (limit.has_value()) {
      spdlog::info("memory budget {} = 80% of the cgroup memory limit {}",
                   FormatBytes(flags.config.max_memory_bytes), FormatBytes(*limit));
    } else if (physical.has_value()) {
      spdlog::info("memory budget {} = half of the physical memory {} (no cgroup limit)",
                   FormatBytes(flags.config.max_memory_bytes), FormatBytes(*physical));
    } else {
      spdlog::warn("no memory budget: neither a cgroup limit nor MemTotal could be read");
    }
  }

  auto server = blendseg::server::BlendSegServer::Start(flags.config);
  if (!server.ok()) {
    spdlog::critical("cannot start: {}", server.status().ToString());
    std::fprintf(stderr, "blendseg-server: %s\n", server.status().ToString().c_str());
    return 1;
  }
  const std::string& listen = flags.config.listen;
  const std::string host = listen.substr(0, listen.rfind(':'));
  std::printf("blendseg-server listening on %s:%d\n", host.c_str(), (*server)->port());
  if (!flags.config.metrics_listen.empty()) {
    const std::string& metrics = flags.config.metrics_listen;
    std::printf("blendseg-server metrics on %s:%d\n", metrics.substr(0, metrics.rfind(':')).c_str(),
                (*server)->metrics_port());
  }
  std::fflush(stdout);

  int received = 0;
  if (sigwait(&signals, &received) != 0) {
    spdlog::error("sigwait failed; shutting down");
  } else {
    spdlog::info("received {}; shutting down", received == SIGTERM ? "SIGTERM" : "SIGINT");
  }
  (*server)->Shutdown();
  return 0;
}
