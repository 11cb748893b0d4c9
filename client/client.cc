#include "client.h"

#include <algorithm>
#include <chrono>
#include <functional>
#include <random>
#include <thread>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace blendseg::client {
namespace {

using Clock = std::chrono::steady_clock;

// Deadlines this far away count as "no deadline set" (an unset
// ClientContext deadline reads as system_clock::time_point::max()).
constexpr auto kNoDeadline = std::chrono::hours(24 * 365 * 100);

bool HasDeadline(const grpc::ClientContext& context) {
  return context.deadline() - std::chrono::system_clock::now() < kNoDeadline;
}

void SetDeadline(grpc::ClientContext* context, std::chrono::milliseconds timeout) {
  context->set_deadline(std::chrono::system_clock::now() + timeout);
}

bool IsVisibleAscii(const std::string& text) {
  for (const char c : text) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

const char* ServingStatusName(grpc::health::v1::HealthCheckResponse::ServingStatus status) {
  switch (status) {
    case grpc::health::v1::HealthCheckResponse::UNKNOWN: return "UNKNOWN";
    case grpc::health::v1::HealthCheckResponse::SERVING: return "SERVING";
    case grpc::health::v1::HealthCheckResponse::NOT_SERVING: return "NOT_SERVING";
    case grpc::health::v1::HealthCheckResponse::SERVICE_UNKNOWN: return "SERVICE_UNKNOWN";
    default: return "an unknown state";
  }
}

// Reassembly keeps the running state of a Segment stream's result parts.
class Reassembly {
 public:
  explicit Reassembly(const v1::ResultContent& content)
      : want_face_patch_(!content.has_face_patch() || content.face_patch()),
        want_patches_(!content.has_patches() || content.patches()),
        want_initial_class_(content.has_face_initial_class() && content.face_initial_class()),
        want_curvature_(content.has_face_curvature() && content.face_curvature()) {}

  // Add appends one part; INTERNAL when it does not continue the previous
  // ones.
  absl::Status Add(v1::SegmentResultPart* part, SegmentReply* reply) {
    const int index = parts_++;
    if (index == 0 && !part->has_summary()) {
      return absl::InternalError("the first result part has no summary");
    }
    if (index > 0 && part->has_summary()) {
      return absl::InternalError(absl::StrCat("result part ", index, " repeats the summary"));
    }
    if (part->has_summary()) reply->summary = std::move(*part->mutable_summary());

    for (v1::Patch& patch : *part->mutable_patches()) reply->patches.push_back(std::move(patch));

    // Every non-empty per-face array of a part covers the same faces.
    const size_t sizes[] = {static_cast<size_t>(part->face_patch_size()),
                            static_cast<size_t>(part->face_initial_class_size()),
                            static_cast<size_t>(part->face_k1_size()),
                            static_cast<size_t>(part->face_k2_size())};
    size_t faces = 0;
    for (size_t size : sizes) {
      if (size == 0) continue;
      if (faces != 0 && size != faces) {
        return absl::InternalError(absl::StrCat("result part ", index,
                                                " has per-face arrays of different lengths"));
      }
      faces = size;
    }
    if (faces == 0) return absl::OkStatus();
    if (part->face_offset() != faces_received_) {
      return absl::InternalError(absl::StrCat("result part ", index, " starts at face ",
                                              part->face_offset(), " but ", faces_received_,
                                              " faces were received before it"));
    }
    faces_received_ += faces;
    reply->face_patch.insert(reply->face_patch.end(), part->face_patch().begin(),
                             part->face_patch().end());
    reply->face_initial_class.insert(reply->face_initial_class.end(),
                                     part->face_initial_class().begin(),
                                     part->face_initial_class().end());
    reply->face_k1.insert(reply->face_k1.end(), part->face_k1().begin(), part->face_k1().end());
    reply->face_k2.insert(reply->face_k2.end(), part->face_k2().begin(), part->face_k2().end());
    return absl::OkStatus();
  }

  // Check verifies the totals against the summary once the stream ended.
  absl::Status Check(const SegmentReply& reply) const {
    if (parts_ == 0) return absl::InternalError("the stream ended without a result");
    const uint64_t faces = reply.summary.face_count();
    auto check = [faces](bool wanted, size_t got, const char* name) -> absl::Status {
      const uint64_t expected = wanted ? faces : 0;
      if (got != expected) {
        return absl::InternalError(absl::StrCat("result has ", got, " ", name, " entries, expected ",
                                                expected));
      }
      return absl::OkStatus();
    };
    if (absl::Status s = check(want_face_patch_, reply.face_patch.size(), "face_patch"); !s.ok()) {
      return s;
    }
    if (absl::Status s = check(want_initial_class_, reply.face_initial_class.size(),
                               "face_initial_class");
        !s.ok()) {
      return s;
    }
    if (absl::Status s = check(want_curvature_, reply.face_k1.size(), "face_k1"); !s.ok()) return s;
    if (absl::Status s = check(want_curvature_, reply.face_k2.size(), "face_k2"); !s.ok()) return s;
    const uint64_t patches = want_patches_ ? reply.summary.patch_count() : 0;
    if (reply.patches.size() != patches) {
      return absl::InternalError(absl::StrCat("result has ", reply.patches.size(),
                                              " patches, expected ", patches));
    }
    return absl::OkStatus();
  }

 private:
  const bool want_face_patch_;
  const bool want_patches_;
  const bool want_initial_class_;
  const bool want_curvature_;
  int parts_ = 0;
  uint64_t faces_received_ = 0;
};

// EditReassembly keeps the running state of an Edit stream's result parts:
// the summary, then the Draco chunks in order, then the segmentation pieces.
class EditReassembly {
 public:
  // Add appends one part; INTERNAL when it does not continue the previous
  // ones.
  absl::Status Add(v1::EditResultPart* part, EditReply* reply) {
    const int index = parts_++;
    if (index == 0) {
      if (!part->has_summary()) {
        return absl::InternalError("the first edit result part has no summary");
      }
      if (part->draco_size() == 0) {
        return absl::InternalError("the first edit result part declares no Draco bytes");
      }
      draco_size_ = part->draco_size();
      reply->summary = std::move(*part->mutable_summary());
    } else if (part->has_summary()) {
      return absl::InternalError(absl::StrCat("edit result part ", index, " repeats the summary"));
    }
    if (!part->draco_chunk().empty()) {
      if (part->draco_offset() != reply->draco.size()) {
        return absl::InternalError(absl::StrCat("edit result part ", index,
                                                " has Draco bytes from offset ",
                                                part->draco_offset(), " but ", reply->draco.size(),
                                                " bytes were received before it"));
      }
      if (part->draco_chunk().size() > draco_size_ - reply->draco.size()) {
        return absl::InternalError(absl::StrCat("edit result part ", index,
                                                " carries Draco bytes past the declared ",
                                                draco_size_));
      }
      reply->draco += part->draco_chunk();
    }
    if (part->has_segmentation()) {
      if (reply->draco.size() != draco_size_) {
        return absl::InternalError(absl::StrCat("edit result part ", index,
                                                " starts the segmentation after ",
                                                reply->draco.size(), " of ", draco_size_,
                                                " Draco bytes"));
      }
      return segmentation_.Add(part->mutable_segmentation(), &reply->segmentation);
    }
    return absl::OkStatus();
  }

  // Check verifies the totals once the stream ended.
  absl::Status Check(const EditReply& reply) const {
    if (parts_ == 0) return absl::InternalError("the stream ended without a result");
    if (reply.draco.size() != draco_size_) {
      return absl::InternalError(absl::StrCat("the edited mesh has ", reply.draco.size(),
                                              " Draco bytes, expected ", draco_size_));
    }
    if (absl::Status s = segmentation_.Check(reply.segmentation); !s.ok()) return s;
    if (reply.segmentation.summary.face_count() != reply.summary.face_count()) {
      return absl::InternalError(absl::StrCat(
          "the segmentation covers ", reply.segmentation.summary.face_count(),
          " faces but the edited mesh has ", reply.summary.face_count()));
    }
    return absl::OkStatus();
  }

 private:
  // The segmentation's content is the API default: face patches and patches.
  Reassembly segmentation_{v1::ResultContent()};
  int parts_ = 0;
  uint64_t draco_size_ = 0;
};

// CallWithRetries runs `attempt` with a fresh context (deadline =
// options.timeout) until it succeeds, fails with a code other than
// UNAVAILABLE, or options.retry.max_attempts ran out, waiting between
// attempts as the retry policy says.
template <typename Reply>
absl::StatusOr<Reply> CallWithRetries(
    const ConnectionOptions& options,
    const std::function<absl::StatusOr<Reply>(grpc::ClientContext*)>& attempt) {
  const ConnectionOptions::RetryPolicy& retry = options.retry;
  std::mt19937 jitter_source(std::random_device{}());
  std::uniform_real_distribution<double> jitter(0.8, 1.2);
  double backoff_ms = static_cast<double>(retry.initial_backoff.count());
  for (int n = 1;; ++n) {
    grpc::ClientContext context;
    SetDeadline(&context, options.timeout);
    absl::StatusOr<Reply> reply = attempt(&context);
    if (reply.ok() || !absl::IsUnavailable(reply.status()) || n >= retry.max_attempts) {
      return reply;
    }
    const auto wait = std::chrono::milliseconds(static_cast<int64_t>(
        std::min(backoff_ms, static_cast<double>(retry.max_backoff.count())) *
        jitter(jitter_source)));
    if (options.on_retry) options.on_retry(reply.status(), n, wait);
    std::this_thread::sleep_for(wait);
    backoff_ms *= retry.multiplier;
  }
}

}  // namespace

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(static_cast<int>(status.error_code())),
                      status.error_message());
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ConnectionOptions& options) {
  if (options.target.empty()) return absl::InvalidArgumentError("target is empty");
  if (options.timeout.count() <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("timeout must be > 0 ms, got ", options.timeout.count()));
  }
  if (options.max_message_bytes <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_message_bytes must be > 0, got ", options.max_message_bytes));
  }
  const TlsOptions& tls = options.tls;
  if (tls.cert_chain_pem.empty() != tls.private_key_pem.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its private key, and a key its certificate");
  }
  if (!tls.enabled && (!tls.root_certs_pem.empty() || !tls.cert_chain_pem.empty() ||
                       !tls.server_name_override.empty())) {
    return absl::InvalidArgumentError("TLS settings are given but TLS is off");
  }
  if (!options.auth_token.empty() && !IsVisibleAscii(options.auth_token)) {
    return absl::InvalidArgumentError(
        "the auth token has a space or a character outside visible ASCII");
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  if (!options.lb_policy.empty()) args.SetLoadBalancingPolicyName(options.lb_policy);
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (tls.enabled) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = tls.root_certs_pem;  // empty = gRPC's default (system) roots
    ssl.pem_cert_chain = tls.cert_chain_pem;
    ssl.pem_private_key = tls.private_key_pem;
    credentials = grpc::SslCredentials(ssl);
    if (!tls.server_name_override.empty()) {
      args.SetSslTargetNameOverride(tls.server_name_override);
    }
  } else {
    credentials = grpc::InsecureChannelCredentials();
  }
  std::shared_ptr<grpc::Channel> channel =
      grpc::CreateCustomChannel(options.target, credentials, args);
  if (channel == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot create a channel to ", options.target));
  }
  return std::unique_ptr<Client>(new Client(options, std::move(channel)));
}

Client::Client(ConnectionOptions options, std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stub_(v1::BlendSegService::NewStub(channel_)) {}

void Client::AddCredentials(grpc::ClientContext* context) const {
  // Plain metadata rather than grpc::AccessTokenCredentials: gRPC refuses
  // call credentials on plaintext channels, and a server behind a
  // TLS-terminating proxy still needs the token.
  if (!options_.auth_token.empty()) {
    context->AddMetadata("authorization", absl::StrCat("Bearer ", options_.auth_token));
  }
}

// ReadResultStream reads a server stream of progress events and result
// parts to its end (so that Finish reports the server's status), handing
// progress to on_progress and result parts to the reassembly.
template <typename Response, typename Reassembler, typename Reply>
absl::Status ReadResultStream(grpc::ClientReader<Response>* reader, Reassembler* reassembly,
                              Reply* reply, const ProgressHandler& on_progress) {
  absl::Status stream_status;
  Response response;
  while (reader->Read(&response)) {
    if (response.has_progress()) {
      if (on_progress) on_progress(response.progress());
      reply->progress.push_back(std::move(*response.mutable_progress()));
    } else if (response.has_result() && stream_status.ok()) {
      stream_status = reassembly->Add(response.mutable_result(), reply);
    }
    response.Clear();
  }
  const grpc::Status status = reader->Finish();
  if (!status.ok()) return FromGrpcStatus(status);
  if (!stream_status.ok()) return stream_status;
  return reassembly->Check(*reply);
}

absl::StatusOr<SegmentReply> Client::Segment(const v1::SegmentRequest& request,
                                             const ProgressHandler& on_progress) {
  return CallWithRetries<SegmentReply>(options_, [&](grpc::ClientContext* context) {
    return SegmentWithContext(context, request, on_progress);
  });
}

absl::StatusOr<SegmentReply> Client::SegmentWithContext(grpc::ClientContext* context,
                                                        const v1::SegmentRequest& request,
                                                        const ProgressHandler& on_progress) {
  if (!HasDeadline(*context)) SetDeadline(context, options_.timeout);
  AddCredentials(context);
  const Clock::time_point start = Clock::now();
  std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> reader =
      stub_->Segment(context, request);
  SegmentReply reply;
  Reassembly reassembly(request.content());
  if (absl::Status s = ReadResultStream<v1::SegmentResponse>(reader.get(), &reassembly, &reply,
                                                             on_progress);
      !s.ok()) {
    return s;
  }
  reply.wall_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  return reply;
}

absl::StatusOr<EditReply> Client::Edit(const v1::EditRequest& request,
                                       const ProgressHandler& on_progress) {
  return CallWithRetries<EditReply>(options_, [&](grpc::ClientContext* context) {
    return EditWithContext(context, request, on_progress);
  });
}

absl::StatusOr<EditReply> Client::EditWithContext(grpc::ClientContext* context,
                                                  const v1::EditRequest& request,
                                                  const ProgressHandler& on_progress) {
  if (!HasDeadline(*context)) SetDeadline(context, options_.timeout);
  AddCredentials(context);
  const Clock::time_point start = Clock::now();
  std::unique_ptr<grpc::ClientReader<v1::EditResponse>> reader = stub_->Edit(context, request);
  EditReply reply;
  EditReassembly reassembly;
  if (absl::Status s = ReadResultStream<v1::EditResponse>(reader.get(), &reassembly, &reply,
                                                          on_progress);
      !s.ok()) {
    return s;
  }
  reply.wall_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  reply.segmentation.wall_ms = reply.wall_ms;
  return reply;
}

absl::StatusOr<v1::GetServerInfoResponse> Client::GetServerInfo() {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout);
  AddCredentials(&context);
  v1::GetServerInfoResponse response;
  const grpc::Status status =
      stub_->GetServerInfo(&context, v1::GetServerInfoRequest(), &response);
  if (!status.ok()) return FromGrpcStatus(status);
  return response;
}

absl::Status Client::CheckHealth(const std::string& service) {
  std::unique_ptr<grpc::health::v1::Health::Stub> health =
      grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout);
  AddCredentials(&context);  // not needed by blendseg-server, maybe by a proxy in front
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = health->Check(&context, request, &response);
  if (!status.ok()) return FromGrpcStatus(status);
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return absl::UnavailableError(absl::StrCat("health of service \"", service, "\" is ",
                                               ServingStatusName(response.status())));
  }
  return absl::OkStatus();
}

}  // namespace blendseg::client
