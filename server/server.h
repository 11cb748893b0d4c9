// server.h: the blendseg gRPC server as a library, so that blendseg-server's
// main() and the integration tests start exactly the same thing.
#ifndef BLENDSEG_SERVER_SERVER_H_
#define BLENDSEG_SERVER_SERVER_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "pipeline/segment.h"

namespace blendseg::server {

struct ServerConfig {
  // HOST:PORT to listen on; port 0 picks a free port (see
  // BlendSegServer::port()).
  std::string listen = "127.0.0.1:50051";
  // Worker threads that run jobs; 0 = number of cores.
  int workers = 0;
  // Jobs that may wait for a worker; one more is refused with
  // RESOURCE_EXHAUSTED at once.
  int max_queue = 16;
  // Largest request/response message. Default 256 MiB.
  int64_t max_message_bytes = 256LL << 20;
  // Largest mesh accepted.
  uint64_t max_faces = 5'000'000;
  // On Shutdown, how long in-flight jobs may run before they are cancelled.
  std::chrono::milliseconds shutdown_grace{10'000};
};

// SegmentRunner runs the pipeline for one job on a worker thread. The default
// is blendseg::RunSegmentation; tests inject runners that block or fail on
// purpose (all runners must honour context.cancel).
using SegmentRunner = std::function<absl::StatusOr<SegmentResult>(
    const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
    const MeshLimits& limits, const RunContext& context)>;

class BlendSegServer {
 public:
  // Start builds and starts the server (health SERVING, reflection on).
  // INVALID_ARGUMENT for a bad config, UNAVAILABLE if it cannot bind.
  static absl::StatusOr<std::unique_ptr<BlendSegServer>> Start(const ServerConfig& config,
                                                              SegmentRunner runner = nullptr);
  ~BlendSegServer();  // Shutdown() if still running

  // The port actually bound (useful with port 0).
  int port() const;

  // Shutdown stops taking work (new calls get UNAVAILABLE), sets health to
  // NOT_SERVING, lets in-flight jobs finish within config.shutdown_grace,
  // then cancels what remains and joins the workers. Idempotent.
  void Shutdown();

  // Wait blocks until Shutdown() has completed.
  void Wait();

  // Implementation detail, public for the .cc's helpers.
  struct Impl;

 private:
  explicit BlendSegServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_SERVER_H_
