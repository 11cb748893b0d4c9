#include "server/server.h"

#include <algorithm>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>
#include <utility>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_cat.h"
#include "server/job_pool.h"
#include "server/service.h"

namespace blendseg::server {
namespace {

// Messages below this cannot carry a useful result part.
constexpr int64_t kMinMessageBytes = 64 << 10;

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
  if (config.shutdown_grace.count() < 0) {
    return absl::InvalidArgumentError(absl::StrCat("shutdown_grace must be >= 0 ms, got ",
                                                   config.shutdown_grace.count()));
  }
  return absl::OkStatus();
}

}  // namespace

struct BlendSegServer::Impl {
  ServerConfig config;
  // Declaration order is destruction order reversed: the gRPC server goes
  // first, then the service it calls, then the pool the service uses.
  std::unique_ptr<JobPool> pool;
  std::unique_ptr<BlendSegServiceImpl> service;
  std::unique_ptr<grpc::Server> server;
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
  impl->service = std::make_unique<BlendSegServiceImpl>(config, impl->pool.get(), std::move(runner));

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, grpc::InsecureServerCredentials(), &impl->port);
  builder.RegisterService(impl->service.get());
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    if (impl->server != nullptr) impl->server->Shutdown();
    impl->pool->Shutdown();
    return absl::UnavailableError(absl::StrCat("cannot listen on ", config.listen));
  }
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus("", true);
    health->SetServingStatus(v1::BlendSegService::service_full_name(), true);
  }
  spdlog::info("blendseg-server {} listening on port {} ({} workers, queue {}, max {} faces)",
               ServerVersion(), impl->port, workers, config.max_queue, config.max_faces);
  return std::unique_ptr<BlendSegServer>(new BlendSegServer(std::move(impl)));
}

BlendSegServer::BlendSegServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

BlendSegServer::~BlendSegServer() {
  if (impl_ != nullptr) Shutdown();
}

int BlendSegServer::port() const { return impl_->port; }

void BlendSegServer::Shutdown() {
  std::call_once(impl_->shutdown_once, [this] { impl_->DoShutdown(); });
}

void BlendSegServer::Wait() {
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->done_cv.wait(lock, [this] { return impl_->done; });
}

}  // namespace blendseg::server
