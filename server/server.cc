#include "server/server.h"

#include <algorithm>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <utility>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_cat.h"
#include "server/auth.h"
#include "server/job_pool.h"
#include "server/memory_guard.h"
#include "server/metrics.h"
#include "server/service.h"

namespace blendseg::server {
namespace {

// Messages below this cannot carry a useful result part.
constexpr int64_t kMinMessageBytes = 64 << 10;
// A year: a call's deadline is computed as arrival + max_job_seconds.
constexpr double kMaxJobSeconds = 365.0 * 24 * 3600;

absl::Status ValidateConfig(const ServerConfig& config) {
  if (config.listen.empty()) return absl::InvalidArgumentError("listen address is empty");
  if (config.workers < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("workers must be >= 0 (0 = number of cores), got ", config.workers));
  }
  if (config.max_queue < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_queue must be >= 0, got ", config.max_queue));
  }
  if (config.max_message_bytes < kMinMessageBytes ||
      config.max_message_bytes > std::numeric_limits<int>::max()) {
    return absl::InvalidArgumentError(absl::StrCat("max_message_bytes must be in ",
                                                   kMinMessageBytes, "..",
                                                   std::numeric_limits<int>::max(), ", got ",
                                                   config.max_message_bytes));
  }
  if (config.max_faces == 0) return absl::InvalidArgumentError("max_faces must be >= 1, got 0");
  if (!(config.max_job_seconds > 0) || config.max_job_seconds > kMaxJobSeconds) {
    return absl::InvalidArgumentError(absl::StrCat("max_job_seconds must be in (0, ",
                                                   kMaxJobSeconds, "], got ",
                                                   config.max_job_seconds));
  }
  if (config.shutdown_grace.count() < 0) {
    return absl::InvalidArgumentError(absl::StrCat("shutdown_grace must be >= 0 ms, got ",
                                                   config.shutdown_grace.count()));
  }
  const TlsConfig& tls = config.tls;
  if (tls.cert_chain_pem.empty() != tls.private_key_pem.empty()) {
    return absl::InvalidArgumentError(
        "TLS needs both a certificate chain and a private key, or neither");
  }
  if (!tls.client_ca_pem.empty() && !tls.enabled()) {
    return absl::InvalidArgumentError(
        "a client CA (mutual TLS) needs a server certificate and key as well");
  }
  for (size_t i = 0; i < config.auth_tokens.size(); ++i) {
    if (!IsValidToken(config.auth_tokens[i])) {
      return absl::InvalidArgumentError(absl::StrCat(
          "auth token ", i + 1, " is empty or has a character outside visible ASCII"));
    }
  }
  constexpr int64_t kMaxChannelArgMs = std::numeric_limits<int>::max();
  if (config.max_connection_age.count() < 0 ||
      config.max_connection_age.count() > kMaxChannelArgMs) {
    return absl::InvalidArgumentError(absl::StrCat("max_connection_age must be in 0..",
                                                   kMaxChannelArgMs, " ms, got ",
                                                   config.max_connection_age.count()));
  }
  if (config.max_connection_age_grace.has_value() &&
      (config.max_connection_age_grace->count() < 0 ||
       config.max_connection_age_grace->count() > kMaxChannelArgMs)) {
    return absl::InvalidArgumentError(absl::StrCat("max_connection_age_grace must be in 0..",
                                                   kMaxChannelArgMs, " ms, got ",
                                                   config.max_connection_age_grace->count()));
  }
  if (config.max_concurrent_streams < 1) {
    return absl::InvalidArgumentError(absl::StrCat("max_concurrent_streams must be >= 1, got ",
                                                   config.max_concurrent_streams));
  }
  for (const auto& [name, value] :
       {std::pair<const char*, std::chrono::milliseconds>{"keepalive_time", config.keepalive_time},
        {"keepalive_timeout", config.keepalive_timeout},
        {"keepalive_min_client_ping", config.keepalive_min_client_ping}}) {
    if (value.count() < 1 || value.count() > kMaxChannelArgMs) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, " must be in 1..", kMaxChannelArgMs, " ms, got ", value.count()));
    }
  }
  if (config.max_write_stall.count() < 0) {
    return absl::InvalidArgumentError(absl::StrCat("max_write_stall must be >= 0 ms, got ",
                                                   config.max_write_stall.count()));
  }
  return absl::OkStatus();
}

// MethodName is the method of a :path ("/pkg.Service/Method" -> "Method").
std::string_view MethodName(std::string_view path) {
  const size_t slash = path.rfind('/');
  return slash == std::string_view::npos ? path : path.substr(slash + 1);
}

// ServerCredentialsFor: with tokens, credentials whose processor refuses a
// call without a token before its request is read (auth.h); those calls
// get the request log line and metrics that the service gives the others.
std::shared_ptr<grpc::ServerCredentials> ServerCredentialsFor(
    const ServerConfig& config, std::shared_ptr<ServerMetrics> metrics) {
  const TlsConfig& tls = config.tls;
  if (!config.auth_tokens.empty()) {
    TransportSecurity security;
    security.cert_chain_pem = tls.cert_chain_pem;
    security.private_key_pem = tls.private_key_pem;
    security.client_ca_pem = tls.client_ca_pem;
    auto on_refused = [metrics](std::string_view path, const absl::Status& status) {
      const std::string_view rpc = MethodName(path);
      spdlog::info("rpc={} status={} (refused on its headers) msg=\"{}\"", rpc,
                   absl::StatusCodeToString(status.code()), std::string(status.message()));
      metrics->RecordRequest(rpc, status.code(), 0.0);
    };
    return TokenCheckingCredentials(
        security, std::make_shared<TokenAuthenticator>(config.auth_tokens), on_refused);
  }
  if (!tls.enabled()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions options(
      tls.client_ca_pem.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  options.pem_root_certs = tls.client_ca_pem;
  options.pem_key_cert_pairs.push_back({tls.private_key_pem, tls.cert_chain_pem});
  return grpc::SslServerCredentials(options);
}

// AddKeepaliveArguments makes the server ping idle connections and close
// those whose peer does not answer, and accept the clients' own pings.
void AddKeepaliveArguments(const ServerConfig& config, grpc::ServerBuilder* builder) {
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS,
                              static_cast<int>(config.keepalive_time.count()));
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                              static_cast<int>(config.keepalive_timeout.count()));
  // Also when no call is open: an idle connection to a dead peer is closed.
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  // Clients that ping (client keepalive) are not sent GOAWAY too_many_pings
  // unless they ping more often than this.
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                              static_cast<int>(config.keepalive_min_client_ping.count()));
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
}

const char* SecurityName(const ServerConfig& config) {
  if (!config.tls.enabled()) return "plaintext";
  return config.tls.client_ca_pem.empty() ? "TLS" : "mutual TLS";
}

}  // namespace

struct BlendSegServer::Impl {
  ServerConfig config;
  // Declaration order is destruction order reversed: the metrics endpoint
  // goes first (its scrapes read the pool), then the gRPC server, the
  // service it calls, the pool the service uses, and the metrics and memory
  // guard they use.
  std::unique_ptr<MemoryGuard> memory;
  std::shared_ptr<ServerMetrics> metrics;
  std::unique_ptr<JobPool> pool;
  std::unique_ptr<BlendSegServiceImpl> service;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<MetricsEndpoint> metrics_endpoint;
  int port = 0;

  std::once_flag shutdown_once;
  std::mutex mu;
  std::condition_variable done_cv;
  bool done = false;

  void DoShutdown();
};

void BlendSegServer::Impl::DoShutdown() {
  spdlog::info("shutting down: refusing new work; {} jobs running, {} queued", pool->running(),
               pool->queued());
  service->StopAccepting();
  if (grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService()) {
    health->Shutdown();
  }
  const auto grace_end = std::chrono::steady_clock::now() + config.shutdown_grace;
  if (!pool->WaitIdle(grace_end)) {
    spdlog::warn("shutdown grace period of {} ms is over: cancelling {} running and {} queued jobs",
                 config.shutdown_grace.count(), pool->running(), pool->queued());
  }
  pool->Shutdown();
  // Every job is done or dropped, so every call has its final status; give
  // the streams what is left of the grace period (at least a second) to
  // deliver it before gRPC cancels them.
  const auto drain = std::max<std::chrono::steady_clock::duration>(
      grace_end - std::chrono::steady_clock::now(), std::chrono::seconds(1));
  server->Shutdown(std::chrono::system_clock::now() +
                   std::chrono::duration_cast<std::chrono::system_clock::duration>(drain));
  server->Wait();
  spdlog::info("server stopped");
  {
    std::lock_guard<std::mutex> lock(mu);
    done = true;
  }
  done_cv.notify_all();
}

absl::StatusOr<std::unique_ptr<BlendSegServer>> BlendSegServer::Start(const ServerConfig& config,
                                                                      SegmentRunner runner) {
  if (absl::Status status = ValidateConfig(config); !status.ok()) return status;
  if (!runner) runner = RunSegmentation;

  auto impl = std::make_unique<Impl>();
  impl->config = config;
  const int workers =
      config.workers > 0 ? config.workers
                         : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  impl->pool = std::make_unique<JobPool>(workers, config.max_queue);
  JobPool* const pool = impl->pool.get();
  impl->memory = std::make_unique<MemoryGuard>(config.max_memory_bytes);
  MemoryGuard* const memory = impl->memory.get();
  impl->metrics = std::make_shared<ServerMetrics>([pool, memory] {
    ServerLoad load;
    load.jobs_queued = pool->queued();
    load.jobs_running = pool->running();
    load.memory_reserved_bytes = memory->reserved();
    load.memory_budget_bytes = memory->budget();
    return load;
  });
  impl->service = std::make_unique<BlendSegServiceImpl>(config, pool, std::move(runner),
                                                        impl->metrics.get(), memory);
  if (!config.metrics_listen.empty()) {
    absl::StatusOr<std::unique_ptr<MetricsEndpoint>> endpoint =
        MetricsEndpoint::Start(config.metrics_listen, impl->metrics);
    if (!endpoint.ok()) {
      impl->pool->Shutdown();
      return endpoint.status();
    }
    impl->metrics_endpoint = *std::move(endpoint);
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, ServerCredentialsFor(config, impl->metrics),
                           &impl->port);
  builder.RegisterService(impl->service.get());
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, config.max_concurrent_streams);
  AddKeepaliveArguments(config, &builder);
  if (config.max_connection_age.count() > 0) {
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS,
                               static_cast<int>(config.max_connection_age.count()));
    if (config.max_connection_age_grace.has_value()) {
      builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS,
                                 static_cast<int>(config.max_connection_age_grace->count()));
    }
  }
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    if (impl->server != nullptr) impl->server->Shutdown();
    impl->pool->Shutdown();
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", config.listen,
        config.tls.enabled()
            ? ", or the TLS certificate and key are not a valid, matching PEM pair (see the log)"
            : ""));
  }
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus("", true);
    health->SetServingStatus(v1::BlendSegService::service_full_name(), true);
  }
  spdlog::info(
      "blendseg-server {} listening on port {} ({}, {}; {} workers, queue {}, max {} faces, "
      "memory budget {})",
      ServerVersion(), impl->port, SecurityName(config),
      config.auth_tokens.empty() ? "no authentication"
                                 : absl::StrCat(config.auth_tokens.size(), " bearer tokens"),
      workers, config.max_queue, config.max_faces,
      config.max_memory_bytes > 0 ? FormatBytes(config.max_memory_bytes) : std::string("off"));
  return std::unique_ptr<BlendSegServer>(new BlendSegServer(std::move(impl)));
}

BlendSegServer::BlendSegServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

BlendSegServer::~BlendSegServer() {
  if (impl_ != nullptr) Shutdown();
}

int BlendSegServer::port() const { return impl_->port; }

int BlendSegServer::metrics_port() const {
  return impl_->metrics_endpoint != nullptr ? impl_->metrics_endpoint->port() : 0;
}

void BlendSegServer::Shutdown() {
  std::call_once(impl_->shutdown_once, [this] { impl_->DoShutdown(); });
}

void BlendSegServer::Wait() {
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->done_cv.wait(lock, [this] { return impl_->done; });
}

}  // namespace blendseg::server
