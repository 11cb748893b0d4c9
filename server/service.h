// service.h: the blendseg.v1.BlendSegService implementation on gRPC's
// callback API. Requests are checked on the gRPC thread (O(1) checks only),
// then queued on a JobPool; decoding and the pipeline run on its workers and
// stream back through a ServerWriteReactor.
#ifndef BLENDSEG_SERVER_SERVICE_H_
#define BLENDSEG_SERVER_SERVICE_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "blendseg/v1/blendseg.grpc.pb.h"
#include "server/auth.h"
#include "server/job_pool.h"
#include "server/memory_guard.h"
#include "server/metrics.h"
#include "server/server.h"
#include "server/write_watchdog.h"

namespace blendseg::server {

// The version GetServerInfo reports (PROJECT_VERSION at build time).
const char* ServerVersion();

class BlendSegServiceImpl final : public v1::BlendSegService::CallbackService {
 public:
  // `pool` must outlive the service and be shut down before it is
  // destroyed; `runner` must be callable (BlendSegServer passes
  // blendseg::RunSegmentation by default). `config` supplies the limits.
  // `metrics` and `memory` (not null) must outlive the service.
  BlendSegServiceImpl(const ServerConfig& config, JobPool* pool, SegmentRunner runner,
                      ServerMetrics* metrics, MemoryGuard* memory);

  // Every RPC first checks the bearer token when config.auth_tokens is set
  // (UNAUTHENTICATED). BlendSegServer's listening credentials make the same
  // check earlier, when the call's headers arrive and before gRPC reads its
  // request (TokenCheckingCredentials, server/auth.h: gRPC 1.51 runs that
  // processor on plaintext ports as well as TLS ones, and it sees the
  // call's :path, so health and reflection stay open); this one is for a
  // service registered without them.

  // Segment checks the request (mesh present, raw lengths, face and vertex
  // limits, options, memory estimate), queues a job and streams Progress events and
  // the result parts. Codes: UNAUTHENTICATED, INVALID_ARGUMENT,
  // RESOURCE_EXHAUSTED (queue full, the memory estimate does not fit the
  // budget, or the running job passed it: "job passed its memory
  // reservation of X in stage Y"), INVALID_ARGUMENT also for a Draco header
  // that declares more faces or points than the limits (before decoding),
  // UNAVAILABLE (shutting down), CANCELLED / DEADLINE_EXCEEDED,
  // INTERNAL for a pipeline failure.
  grpc::ServerWriteReactor<v1::SegmentResponse>* Segment(
      grpc::CallbackServerContext* context, const v1::SegmentRequest* request) override;

  // Edit makes Segment's checks plus the operation's and the edit options'
  // (INVALID_ARGUMENT naming the field), queues a job on the same pool,
  // under the same queue limit, memory guard, deadline and cancellation, and
  // streams Progress events and the result parts (EditResultPart: summary,
  // the edited mesh as Draco chunks, its segmentation). The job does what
  // blendseg::RunEdit does, with both segmentations run by the service's
  // runner. Codes: Segment's, plus NOT_FOUND (unknown patch id) and
  // FAILED_PRECONDITION (an edit that cannot be made) from the editing
  // stage; no result part is sent for a call that fails.
  grpc::ServerWriteReactor<v1::EditResponse>* Edit(grpc::CallbackServerContext* context,
                                                   const v1::EditRequest* request) override;

  // GetServerInfo reports the version, the limits, every default option and
  // the pipeline's stages in order.
  grpc::ServerUnaryReactor* GetServerInfo(grpc::CallbackServerContext* context,
                                          const v1::GetServerInfoRequest* request,
                                          v1::GetServerInfoResponse* response) override;

  // StopAccepting makes every later Segment and Edit call fail with UNAVAILABLE
  // "server is shutting down". Thread-safe, idempotent.
  void StopAccepting() { accepting_.store(false); }

  // NextRequestId numbers requests for the logs (1, 2, ...).
  uint64_t NextRequestId() { return next_request_id_.fetch_add(1); }

 private:
  template <typename Response>
  friend class StreamReactor;
  friend class StreamJobs;

  // Authorize checks the call's bearer token (OK when auth is off).
  absl::Status Authorize(const grpc::CallbackServerContext& context) const;

  // RecordFinished writes the request's log line and records its metrics
  // (`faces` count as processed when the call succeeded).
  void RecordFinished(uint64_t id, const char* rpc, const std::string& peer,
                      const absl::Status& status, uint64_t faces, double ms,
                      const std::vector<StageTiming>& timings);

  const ServerConfig config_;
  const std::optional<TokenAuthenticator> authenticator_;
  JobPool* const pool_;
  const SegmentRunner runner_;
  ServerMetrics* const metrics_;
  MemoryGuard* const memory_;
  // Cancels the calls whose write waits longer than config.max_write_stall.
  WriteWatchdog write_watchdog_;
  const MeshLimits mesh_limits_;  // config's face and vertex limits
  const size_t max_part_bytes_;
  std::atomic<bool> accepting_{true};
  std::atomic<uint64_t> next_request_id_{1};
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_SERVICE_H_
