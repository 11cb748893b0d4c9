// server.h: the blendseg gRPC server as a library, so that blendseg-server's
// main() and the integration tests start exactly the same thing.
#ifndef BLENDSEG_SERVER_SERVER_H_
#define BLENDSEG_SERVER_SERVER_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "pipeline/segment.h"

namespace blendseg::server {

// TlsConfig holds PEM contents, not paths: blendseg-server reads the files
// its flags name once at start, and the server itself opens no file.
struct TlsConfig {
  // Server certificate chain and private key; both empty = plaintext.
  std::string cert_chain_pem;
  std::string private_key_pem;
  // CA bundle for client certificates; non-empty = mutual TLS: every client
  // must present a certificate that chains to it (needs cert and key).
  std::string client_ca_pem;

  bool enabled() const { return !cert_chain_pem.empty() || !private_key_pem.empty(); }
};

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
  // Most vertices accepted (a Draco stream's declared point count is
  // checked before it is decoded); 0 = 3 x max_faces.
  uint64_t max_vertices = 0;
  // On Shutdown, how long in-flight jobs may run before they are cancelled.
  std::chrono::milliseconds shutdown_grace{10'000};
  // Longest a Segment or Edit call may take, counted from its arrival
  // (queueing included), so that a client that sets no deadline cannot hold
  // a worker forever: a call's deadline is the earlier of its client's and
  // this; past it the call ends DEADLINE_EXCEEDED saying so. Must be > 0.
  double max_job_seconds = 600;

  TlsConfig tls;
  // Accepted bearer tokens; empty = no authentication. When set, every
  // call must send "authorization: Bearer <token>" (UNAUTHENTICATED
  // otherwise, decided on its headers before its request is read: auth.h,
  // TokenCheckingCredentials); grpc.health.v1 and reflection stay open.
  std::vector<std::string> auth_tokens;

  // Connections older than this get a GOAWAY, so that clients re-resolve
  // and spread over the backends that exist now; 0 = no limit. gRPC adds
  // +-10% jitter.
  std::chrono::milliseconds max_connection_age{0};
  // After that GOAWAY, how long calls in flight may take before the
  // connection is closed under them; nullopt = as long as they need.
  std::optional<std::chrono::milliseconds> max_connection_age_grace;

  // Memory budget of the Segment and Edit jobs, in bytes: a job whose
  // estimated peak memory (server/memory_guard.h) does not fit beside the
  // queued and running jobs is refused with RESOURCE_EXHAUSTED, and a job
  // whose allocations pass that estimate while it runs is stopped with
  // RESOURCE_EXHAUSTED (when blendseg-server's allocation tracking is
  // linked in). 0 = no limit. (blendseg-server defaults it from the cgroup
  // memory limit, else from the physical memory.)
  uint64_t max_memory_bytes = 0;

  // Streams one client connection may have open at once (HTTP/2
  // SETTINGS_MAX_CONCURRENT_STREAMS); a client queues the calls beyond it
  // until a stream ends. Bounds what one connection can make the server
  // hold; >= 1.
  int max_concurrent_streams = 32;
  // The server pings every connection every keepalive_time, calls or not,
  // and closes it when no answer comes within keepalive_timeout, so that
  // the calls of a peer that is gone (host down, network cut: no FIN ever
  // comes) end and free what they hold. Clients may ping as often as every
  // keepalive_min_client_ping without being sent GOAWAY too_many_pings.
  std::chrono::milliseconds keepalive_time{60'000};
  std::chrono::milliseconds keepalive_timeout{20'000};
  std::chrono::milliseconds keepalive_min_client_ping{10'000};
  // A Segment or Edit call whose write has waited this long for the client
  // to take it (a full flow-control window: the client stopped reading) is
  // cancelled, so that it cannot hold its memory reservation and its
  // stream forever; 0 = no limit. gRPC reports a write done only once all
  // of it is sent, so one result part (up to 4 MiB) must get through within
  // it: 30 s needs a client that takes at least ~1.1 Mbit/s.
  std::chrono::milliseconds max_write_stall{30'000};

  // HOST:PORT of the Prometheus endpoint (http://HOST:PORT/metrics); empty
  // = none. Port 0 picks a free port (see BlendSegServer::metrics_port()).
  std::string metrics_listen;
};

// SegmentRunner runs the pipeline for one job on a worker thread. The default
// is blendseg::RunSegmentation; tests inject runners that block or fail on
// purpose (all runners must honour context.cancel).
using SegmentRunner = std::function<absl::StatusOr<SegmentResult>(
    const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
    const MeshLimits& limits, const RunContext& context)>;

class BlendSegServer {
 public:
  // Start builds and starts the server (health SERVING, reflection on) and
  // its metrics endpoint, if configured. INVALID_ARGUMENT for a bad config,
  // UNAVAILABLE if it cannot bind either address.
  static absl::StatusOr<std::unique_ptr<BlendSegServer>> Start(const ServerConfig& config,
                                                              SegmentRunner runner = nullptr);
  ~BlendSegServer();  // Shutdown() if still running

  // The port actually bound (useful with port 0).
  int port() const;
  // The metrics endpoint's port; 0 without config.metrics_listen.
  int metrics_port() const;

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
