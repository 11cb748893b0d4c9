// client.h: the reference client's connection to a blendseg server. The CLI
// (main.cc) and the integration tests both drive the server through it.
#ifndef BLENDSEG_CLIENT_CLIENT_H_
#define BLENDSEG_CLIENT_CLIENT_H_

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.grpc.pb.h"

namespace blendseg::client {

// TlsOptions are PEM contents, not paths (the CLI reads the files).
struct TlsOptions {
  // Use TLS. Without root_certs_pem the server is verified against the
  // system's CA roots.
  bool enabled = false;
  // CA bundle that the server's certificate must chain to.
  std::string root_certs_pem;
  // Client certificate chain and private key, for servers that require
  // mutual TLS; both or neither.
  std::string cert_chain_pem;
  std::string private_key_pem;
  // Name to verify the server's certificate against instead of the
  // target's host (e.g. when connecting by IP address).
  std::string server_name_override;
};

struct ConnectionOptions {
  // gRPC target, e.g. "127.0.0.1:50051" or "dns:///blendseg:50051".
  std::string target = "127.0.0.1:50051";
  // Deadline of every call. Default 600 s.
  std::chrono::milliseconds timeout{600'000};
  // Largest message the client accepts. Default 256 MiB.
  int max_message_bytes = 256 << 20;
  // Load-balancing policy ("" = gRPC default pick_first, or "round_robin").
  std::string lb_policy;
  TlsOptions tls;
  // Sent as "authorization: Bearer <token>" with every call; empty = none.
  // Visible ASCII only.
  std::string auth_token;
  // Segment() and Edit() retry a call that ends UNAVAILABLE (server down, restarting
  // or draining: the service is stateless, so the whole call is repeated),
  // waiting initial_backoff, then multiplier times longer each time up to
  // max_backoff, each wait with +-20 % jitter. gRPC's own retries cannot do
  // this once the stream has delivered a progress event. The library
  // default is no retry; the CLI retries 3 times (--retries).
  struct RetryPolicy {
    int max_attempts = 1;  // 1 = no retry
    std::chrono::milliseconds initial_backoff{250};
    std::chrono::milliseconds max_backoff{4000};
    double multiplier = 2.0;
  } retry;
  // Called before each retry's wait (attempt = the attempt that failed, 1..).
  std::function<void(const absl::Status& status, int attempt, std::chrono::milliseconds wait)>
      on_retry;
};

// SegmentReply is a whole Segment result, reassembled from its parts.
struct SegmentReply {
  v1::SegmentSummary summary;
  std::vector<v1::Patch> patches;
  std::vector<uint32_t> face_patch;          // summary.face_count entries
  std::vector<uint32_t> face_initial_class;  // when requested
  std::vector<float> face_k1, face_k2;       // when requested
  std::vector<v1::Progress> progress;        // every progress event, in order
  double wall_ms = 0;                        // as the client saw it
};

// EditReply is a whole Edit result, reassembled from its parts.
struct EditReply {
  v1::EditSummary summary;
  std::string draco;          // the edited mesh, Draco-encoded (all draco_size bytes)
  SegmentReply segmentation;  // of the edited mesh, in its face order (no progress)
  std::vector<v1::Progress> progress;  // every progress event, in order
  double wall_ms = 0;                  // as the client saw it
};

using ProgressHandler = std::function<void(const v1::Progress&)>;

class Client {
 public:
  // Connect creates a channel (it does not wait for the server to be up).
  // INVALID_ARGUMENT for inconsistent options (a client certificate without
  // its key, TLS settings with TLS off, a token that metadata cannot carry).
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const ConnectionOptions& options);

  // Segment sends `request`, calls `on_progress` for each progress event as
  // it arrives, and returns the reassembled result; UNAVAILABLE is retried
  // as options().retry says (progress restarts with each attempt). A non-OK gRPC status is
  // returned as the absl::Status with the same code and message. A stream
  // whose parts do not add up (missing summary, wrong face count, overlapping
  // offsets) is INTERNAL.
  absl::StatusOr<SegmentReply> Segment(const v1::SegmentRequest& request,
                                       const ProgressHandler& on_progress = nullptr);

  // SegmentWithContext is Segment with a caller-owned context, so that a
  // test or a signal handler can TryCancel() it from another thread. The
  // context's deadline is the caller's to set; the call's credentials are
  // added to it here.
  absl::StatusOr<SegmentReply> SegmentWithContext(grpc::ClientContext* context,
                                                  const v1::SegmentRequest& request,
                                                  const ProgressHandler& on_progress = nullptr);

  // Edit sends `request` and returns the reassembled result, with progress
  // and retries as Segment. A stream whose parts do not add up (no summary
  // first, Draco chunks out of order or short of draco_size, a segmentation
  // that does not match the summary's face count) is INTERNAL.
  absl::StatusOr<EditReply> Edit(const v1::EditRequest& request,
                                 const ProgressHandler& on_progress = nullptr);

  // EditWithContext is Edit with a caller-owned context, as
  // SegmentWithContext.
  absl::StatusOr<EditReply> EditWithContext(grpc::ClientContext* context,
                                            const v1::EditRequest& request,
                                            const ProgressHandler& on_progress = nullptr);

  absl::StatusOr<v1::GetServerInfoResponse> GetServerInfo();

  // CheckHealth asks grpc.health.v1 for `service` ("" = the whole server)
  // and returns OK only when it is SERVING; UNAVAILABLE with the reported
  // state otherwise.
  absl::Status CheckHealth(const std::string& service = "");

  const ConnectionOptions& options() const { return options_; }

 private:
  Client(ConnectionOptions options, std::shared_ptr<grpc::Channel> channel);
  // AddCredentials attaches the bearer token, if any, to a call.
  void AddCredentials(grpc::ClientContext* context) const;

  ConnectionOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::BlendSegService::Stub> stub_;
};

// FromGrpcStatus maps a grpc::Status to the absl::Status with the same code
// and message.
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_CLIENT_H_
