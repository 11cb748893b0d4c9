#include "server/service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <new>
#include <optional>
#include <string_view>
#include <type_traits>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "common/cancel.h"
#include "common/memory_account.h"
#include "common/stage.h"
#include "common/status_macros.h"
#include "editing/edit_blends.h"
#include "mesh/draco_codec.h"
#include "server/convert.h"

#ifndef BLENDSEG_VERSION
#error "BLENDSEG_VERSION must be defined (server/CMakeLists.txt sets it from PROJECT_VERSION)"
#endif

namespace blendseg::server {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Every stage a job reports progress for, in pipeline order: a Segment job
// runs decode (on the worker) and blendseg::RunSegmentation's stages, decode
// to blend fitting; an Edit job runs those, then edit, the segmentation
// stages again on the edited mesh, then encode.
constexpr Stage kStages[] = {
    Stage::kDecode,      Stage::kRepair,      Stage::kCurvature,
    Stage::kInitialLabelling, Stage::kSuperfacets, Stage::kSuperfacetLabelling,
    Stage::kPatches,     Stage::kFitting,     Stage::kBlendFitting,
    Stage::kEdit,        Stage::kEncode,
};

// gRPC cancels a call whose deadline passed (OnCancel) just as it cancels
// one the client gave up on, and the client's deadline usually passes first:
// the client sends the time left (grpc-timeout), which gRPC's C core rounds
// up to three significant figures of milliseconds (exact below 1 s, then
// 10 ms steps to 10 s, 100 ms steps to 100 s, ...: timeout_encoding.cc), and
// the server counts it from when the request arrived. ClientDeadlineLead is
// how long before the server's copy of the deadline the client's can pass:
// one rounding step, under 1% of `timeout`, and a slack for the request's
// transit (the server counts from its arrival: tens of milliseconds later
// on a loaded machine, which made 2 of 4 expired calls count CANCELLED with
// 10 ms) and gRPC's millisecond clocks. A client that really cancels inside
// that window has ended its call already; only the log and the metrics
// then name the deadline instead.
Clock::duration ClientDeadlineLead(Clock::duration timeout) {
  constexpr auto kSlack = std::chrono::milliseconds(100);
  return std::max<Clock::duration>(std::chrono::milliseconds(1), timeout / 100) + kSlack;
}

// A result part travels inside a SegmentResponse: a one-byte field tag and
// a length varint of at most 5 bytes, which count against
// max_message_bytes too.
constexpr int64_t kResponseEnvelopeBytes = 6;

std::string FormatTimings(const std::vector<StageTiming>& timings) {
  std::string out;
  for (const StageTiming& timing : timings) {
    if (!out.empty()) out += ',';
    out += fmt::format("{}:{:.1f}", StageName(timing.stage), timing.ms);
  }
  return out.empty() ? "-" : out;
}

// LogRequest writes the one info line per request (error level for failures
// of the server itself).
void LogRequest(uint64_t id, const char* rpc, const std::string& peer,
                const absl::Status& status, uint64_t faces, double ms,
                const std::vector<StageTiming>& timings) {
  const std::string code = absl::StatusCodeToString(status.code());
  const bool server_fault = status.code() == absl::StatusCode::kInternal ||
                            status.code() == absl::StatusCode::kUnknown ||
                            status.code() == absl::StatusCode::kDataLoss;
  const spdlog::level::level_enum level = server_fault ? spdlog::level::err : spdlog::level::info;
  if (status.ok()) {
    spdlog::log(level, "req={} rpc={} peer={} status={} faces={} ms={:.1f} stages={}", id, rpc,
                peer, code, faces, ms, FormatTimings(timings));
  } else {
    spdlog::log(level, "req={} rpc={} peer={} status={} faces={} ms={:.1f} stages={} msg=\"{}\"",
                id, rpc, peer, code, faces, ms, FormatTimings(timings),
                std::string(status.message()));
  }
}

// MeshLimitsOf gives the mesh limits of `config`: its face limit, and its
// vertex limit or, unset, three times the face limit.
MeshLimits MeshLimitsOf(const ServerConfig& config) {
  MeshLimits limits;
  limits.max_faces = config.max_faces;
  limits.max_vertices = config.max_vertices > 0 ? config.max_vertices : 3 * config.max_faces;
  return limits;
}

}  // namespace

const char* ServerVersion() { return BLENDSEG_VERSION; }

template <typename Response>
class StreamReactor;

// StreamCall is the state a streaming call's (Segment's or Edit's) job and
// its reactor share. The job holds it through a shared_ptr, so it outlives
// the reactor; `reactor` is cleared in OnDone and every path that would call
// into the reactor checks it under `mu`.
template <typename Response>
struct StreamCall {
  BlendSegServiceImpl* service = nullptr;  // outlives every call and job
  const char* rpc = "";                    // "Segment" or "Edit", for logs and metrics
  std::mutex mu;
  StreamReactor<Response>* reactor = nullptr;  // null once OnDone ran
  std::deque<Response> pending;                // waiting to be written
  Response in_flight;                          // the message of the write in flight
  bool writing = false;                        // a StartWrite is in flight
  bool broken = false;                         // a write failed; nothing more is sent
  bool job_done = false;
  bool finish_started = false;
  absl::Status final_status;

  // The call's context, for the write watchdog's TryCancel; null once
  // OnDone ran. `writes_started` numbers the writes, so that a watchdog
  // report of an earlier write is told from the write in flight.
  grpc::CallbackServerContext* context = nullptr;
  uint64_t writes_started = 0;
  uint64_t write_watch = 0;  // the watchdog's id of the write in flight
  bool stalled = false;      // the watchdog cancelled the call
  // While the watchdog calls TryCancel (outside `mu`), OnDone waits for it
  // (the context must outlive TryCancel), unless OnDone runs inside it.
  bool cancelling = false;
  std::thread::id cancelling_thread;
  std::condition_variable cancel_done;

  CancelToken cancel;
  // Set when the server (shutting down past its grace period), not the
  // client, cancelled the job: the call then ends UNAVAILABLE, which clients
  // retry elsewhere, instead of CANCELLED.
  std::atomic<bool> cancelled_by_server{false};
  // The server's copy of the call's deadline, and the earliest the client's
  // own can pass (ClientDeadlineLead before it): a cancellation gRPC reports
  // from then on is the deadline's.
  Clock::time_point deadline = Clock::time_point::max();
  Clock::time_point client_deadline_from = Clock::time_point::max();
  // When gRPC reported the call cancelled (OnCancel), under `mu`; the job
  // may notice much later.
  std::optional<Clock::time_point> cancelled_at;
  // The job's share of the memory budget, from before it is queued until
  // the call finishes (FinishLocked): the result parts the job made stay in
  // `pending` until the client took them or the call broke. Touched by the
  // thread that owns the job, then, once job_done is set, under `mu`.
  MemoryGuard::Reservation memory;
  // While the job runs: the account its allocations are charged to (limit:
  // the reservation; only the job's thread touches the pointer), and the
  // stage it last reported, for the message of a job that passes it.
  MemoryAccount* account = nullptr;
  std::atomic<Stage> stage{Stage::kDecode};

  // For the request log line.
  uint64_t id = 0;
  std::string peer;
  Clock::time_point received = Clock::now();
  uint64_t faces = 0;
  std::vector<StageTiming> timings;
};

// StreamReactor streams one Segment or Edit call. Its constructor makes the
// O(1) admission checks on the gRPC thread and queues the job. Writes: at
// most one StartWrite in flight, the rest queued in StreamCall::pending;
// StartWrite and Finish are called outside the mutex; Finish once the job is
// done and the queue is drained; `delete this` in OnDone.
template <typename Response>
class StreamReactor final : public grpc::ServerWriteReactor<Response> {
 public:
  using Call = StreamCall<Response>;
  // JobBody runs the admitted job on a worker: decode, pipeline, Post of the
  // result parts.
  using JobBody = std::function<absl::Status(const std::shared_ptr<Call>& call)>;
  // Prepare makes the RPC's own checks (options, operation) on the gRPC
  // thread once the common ones passed, and returns the job to queue.
  using Prepare = std::function<absl::StatusOr<JobBody>()>;

  // `mesh` is the request's mesh, null when the request has none.
  StreamReactor(BlendSegServiceImpl* service, grpc::CallbackServerContext* context,
                const char* rpc, const v1::Mesh* mesh, const Prepare& prepare);

  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

  // Post queues `response` for writing (replacing a waiting progress event of
  // the same stage) and starts a write when none is in flight.
  static void Post(const std::shared_ptr<Call>& call, Response response);

 private:
  // Complete records the job's final status and finishes the call once the
  // queue is drained.
  static void Complete(const std::shared_ptr<Call>& call, absl::Status status);
  // CancelledByDeadline tells whether the call's cancellation came from its
  // deadline: whether gRPC reported it (without a report: now) once the
  // client's deadline may have passed.
  static bool CancelledByDeadline(Call& call);
  // FinishLocked marks the call finishing and returns the status to Finish
  // with; the caller calls Finish outside the mutex.
  static grpc::Status FinishLocked(Call& call);
  // BeginWriteLocked moves the next pending response into `in_flight` and
  // has the write watchdog watch it; the caller then calls StartWrite
  // outside the mutex.
  static void BeginWriteLocked(const std::shared_ptr<Call>& call);
  // CancelStalled is the watchdog's report that write number `write` has
  // waited too long: cancels the call if that write is still in flight.
  static void CancelStalled(const std::shared_ptr<Call>& call, uint64_t write);

  std::shared_ptr<Call> call_;
};

template <typename Response>
StreamReactor<Response>::StreamReactor(BlendSegServiceImpl* service,
                                       grpc::CallbackServerContext* context, const char* rpc,
                                       const v1::Mesh* mesh, const Prepare& prepare)
    : call_(std::make_shared<Call>()) {
  call_->service = service;
  call_->rpc = rpc;
  call_->reactor = this;
  call_->context = context;
  call_->id = service->NextRequestId();
  call_->peer = context->peer();

  const std::chrono::system_clock::time_point deadline = context->deadline();
  if (deadline != std::chrono::system_clock::time_point::max()) {
    const auto remaining = deadline - std::chrono::system_clock::now();
    // Deadlines beyond a year are as good as none (and would overflow).
    if (remaining < std::chrono::hours(24 * 365)) {
      const auto timeout = std::chrono::duration_cast<Clock::duration>(remaining);
      call_->deadline = Clock::now() + timeout;
      call_->client_deadline_from = call_->deadline - ClientDeadlineLead(timeout);
      call_->cancel.SetDeadline(call_->deadline);
    }
  }
  // The server's own limit (ServerConfig::max_job_seconds) when it comes
  // before the client's deadline: the job stops then, and a cancellation
  // gRPC reports from then on counts as the deadline's too.
  const double max_job_seconds = service->config_.max_job_seconds;
  const Clock::time_point job_limit =
      call_->received + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(max_job_seconds));
  const bool limited_by_server = job_limit < call_->deadline;
  if (limited_by_server) {
    call_->deadline = job_limit;
    call_->client_deadline_from = std::min(call_->client_deadline_from, job_limit);
    call_->cancel.SetDeadline(job_limit);
  }
  // max_job_time_status names the server's limit in a deadline it ended.
  auto max_job_time_status = [limited_by_server, job_limit, max_job_seconds](
                                 absl::Status status) {
    if (!limited_by_server || !absl::IsDeadlineExceeded(status) || Clock::now() < job_limit) {
      return status;
    }
    return absl::DeadlineExceededError(absl::StrCat("the server's maximum job time (",
                                                    max_job_seconds, " s) passed: ",
                                                    status.message()));
  };

  const MeshLimits& limits = service->mesh_limits_;
  absl::StatusOr<JobBody> body = absl::UnknownError("unset");
  // The token first: an unauthenticated caller learns nothing else.
  absl::Status status = service->Authorize(*context);
  if (status.ok() && !service->accepting_.load()) {
    status = absl::UnavailableError("server is shutting down");
  }
  if (status.ok() && mesh == nullptr) {
    status = absl::InvalidArgumentError("request has no mesh: set mesh.draco or mesh.raw");
  }
  if (status.ok()) {
    status = CheckMeshRequest(*mesh, limits);
    // A Draco mesh's face count is only known once it is decoded (on the
    // worker, which refuses it there with the same message).
    if (!status.ok() && mesh->has_raw() &&
        static_cast<uint64_t>(mesh->raw().indices_size()) / 3 > limits.max_faces) {
      service->metrics_->RecordRejection(Rejection::kTooLarge);
    }
  }
  if (status.ok() && mesh->has_raw() &&
      static_cast<uint64_t>(mesh->raw().positions_size()) / 3 > limits.max_vertices) {
    status = absl::InvalidArgumentError(absl::StrCat("mesh has ", mesh->raw().positions_size() / 3,
                                                     " vertices, more than the limit of ",
                                                     limits.max_vertices));
    service->metrics_->RecordRejection(Rejection::kTooLarge);
  }
  if (status.ok()) {
    body = prepare();
    status = body.status();
  }
  if (status.ok()) {
    // A Draco mesh reserves the base estimate now and the rest once its
    // header is read (on the worker).
    JobSize size;
    if (mesh->has_raw()) {
      size.faces = static_cast<uint64_t>(mesh->raw().indices_size()) / 3;
      size.vertices = static_cast<uint64_t>(mesh->raw().positions_size()) / 3;
    }
    size.kind = std::is_same_v<Response, v1::EditResponse> ? JobKind::kEdit : JobKind::kSegment;
    absl::StatusOr<MemoryGuard::Reservation> memory = service->memory_->Reserve(size);
    if (memory.ok()) {
      call_->memory = *std::move(memory);
    } else {
      status = memory.status();
      service->metrics_->RecordRejection(Rejection::kMemory);
    }
  }

  if (status.ok()) {
    std::shared_ptr<Call> call = call_;
    JobPool::Job job;
    job.run = [job_body = *std::move(body), call, max_job_time_status] {
      // The job's allocations, here and on the TBB threads that work for
      // it, are charged to an account limited to its reservation (none
      // without a budget): a job that passes it fails alone.
      MemoryAccount account(call->service->memory_->budget() > 0 ? call->memory.bytes() : 0);
      call->account = &account;
      call->cancel.SetMemoryAccount(&account);
      absl::Status result;
      try {
        // The handlers below run outside the account, which may be full.
        ScopedMemoryAccount scope(&account);
        result = job_body(call);
      } catch (const std::bad_alloc&) {
        result = absl::ResourceExhaustedError("out of memory while running the job");
      } catch (const std::exception& e) {
        result = absl::InternalError(absl::StrCat("job failed: ", e.what()));
      }
      // Whatever the stage made of the refused allocation (a bad_alloc, a
      // stage's own error, a check), the job failed for its memory.
      if (!result.ok() && account.exceeded()) {
        result = absl::ResourceExhaustedError(
            absl::StrCat("job passed its memory reservation of ", FormatBytes(account.limit()),
                         " in stage ", std::string(StageName(call->stage.load()))));
      }
      spdlog::debug("req={} memory peak {} of the reservation {}", call->id,
                    FormatBytes(account.peak()), FormatBytes(call->memory.bytes()));
      call->cancel.SetMemoryAccount(nullptr);
      call->account = nullptr;
      if (absl::IsCancelled(result) && call->cancelled_by_server.load()) {
        result = absl::UnavailableError(absl::StrCat(
            "server shut down while the job ran (", result.message(), "); retry"));
      }
      Complete(call, max_job_time_status(std::move(result)));
    };
    job.drop = [call, max_job_time_status](const absl::Status& why) {
      if (why.code() == absl::StatusCode::kCancelled && CancelledByDeadline(*call)) {
        Complete(call, max_job_time_status(absl::DeadlineExceededError(
                           "deadline exceeded while the job waited for a worker")));
      } else {
        Complete(call, why);
      }
    };
    job.is_cancelled = [call] { return call->cancel.IsCancelled(); };
    job.cancel = [call] {
      call->cancelled_by_server.store(true);
      call->cancel.Cancel();
    };
    status = service->pool_->Submit(std::move(job));
    if (status.code() == absl::StatusCode::kUnavailable) {
      status = absl::UnavailableError("server is shutting down");
    }
    if (status.code() == absl::StatusCode::kResourceExhausted) {
      service->metrics_->RecordRejection(Rejection::kQueueFull);
    }
    if (status.ok()) return;
  }
  // Refused before any job ran.
  Complete(call_, std::move(status));
}

template <typename Response>
void StreamReactor<Response>::Post(const std::shared_ptr<Call>& call, Response response) {
  StreamReactor* reactor = nullptr;
  {
    std::lock_guard<std::mutex> lock(call->mu);
    if (call->reactor == nullptr || call->broken || call->finish_started) return;
    std::deque<Response>& pending = call->pending;
    if (response.has_progress() && !pending.empty() && pending.back().has_progress() &&
        pending.back().progress().stage() == response.progress().stage()) {
      pending.back() = std::move(response);
    } else {
      pending.push_back(std::move(response));
    }
    if (!call->writing) {
      BeginWriteLocked(call);
      reactor = call->reactor;
    }
  }
  // The reactor cannot reach OnDone before Finish, and Finish waits for the
  // job (which is the caller here) to complete.
  if (reactor != nullptr) {
    // gRPC's write path must not see a refused allocation.
    ScopedMemoryAccount untracked(nullptr);
    reactor->StartWrite(&call->in_flight);
  }
}

template <typename Response>
void StreamReactor<Response>::BeginWriteLocked(const std::shared_ptr<Call>& call) {
  call->writing = true;
  call->in_flight = std::move(call->pending.front());
  call->pending.pop_front();
  const uint64_t write = ++call->writes_started;
  call->write_watch = call->service->write_watchdog_.Watch(
      [call, write] { CancelStalled(call, write); });
}

template <typename Response>
void StreamReactor<Response>::CancelStalled(const std::shared_ptr<Call>& call, uint64_t write) {
  grpc::CallbackServerContext* context = nullptr;
  {
    std::lock_guard<std::mutex> lock(call->mu);
    if (call->reactor == nullptr || !call->writing || call->writes_started != write) return;
    call->stalled = true;
    call->cancelling = true;
    call->cancelling_thread = std::this_thread::get_id();
    context = call->context;
  }
  spdlog::warn("req={} rpc={} peer={}: a result write waited {} ms for the client to read; "
               "cancelling the call",
               call->id, call->rpc, call->peer, call->service->write_watchdog_.limit().count());
  context->TryCancel();
  {
    std::lock_guard<std::mutex> lock(call->mu);
    call->cancelling = false;
  }
  call->cancel_done.notify_all();
}

template <typename Response>
grpc::Status StreamReactor<Response>::FinishLocked(Call& call) {
  call.finish_started = true;
  // The job is done and nothing is left to send: its memory is free for
  // others, before the client can see the status and send its next call.
  call.memory.Release();
  if (call.stalled) {
    call.final_status = absl::CancelledError(absl::StrCat(
        "the client read nothing for ", call.service->write_watchdog_.limit().count(),
        " ms while a result part waited (server's max write stall); call cancelled"));
  }
  call.service->RecordFinished(call.id, call.rpc, call.peer, call.final_status, call.faces,
                               MsSince(call.received), call.timings);
  return ToGrpcStatus(call.final_status);
}

template <typename Response>
void StreamReactor<Response>::Complete(const std::shared_ptr<Call>& call, absl::Status status) {
  // The memory stays reserved until FinishLocked: parts may still be queued.
  // The log and the metrics tell a deadline from a client that gave up.
  if (status.code() == absl::StatusCode::kCancelled && CancelledByDeadline(*call)) {
    status =
        absl::DeadlineExceededError(absl::StrCat("deadline exceeded (", status.message(), ")"));
  }
  StreamReactor* reactor = nullptr;
  grpc::Status grpc_status;
  {
    std::lock_guard<std::mutex> lock(call->mu);
    call->job_done = true;
    call->final_status = std::move(status);
    // A failed call sends no more progress (nor a partial result).
    if (!call->final_status.ok()) call->pending.clear();
    if (!call->writing && !call->finish_started && call->reactor != nullptr) {
      grpc_status = FinishLocked(*call);
      reactor = call->reactor;
    }
  }
  if (reactor != nullptr) reactor->Finish(grpc_status);
}

template <typename Response>
bool StreamReactor<Response>::CancelledByDeadline(Call& call) {
  std::lock_guard<std::mutex> lock(call.mu);
  return call.cancelled_at.value_or(Clock::now()) >= call.client_deadline_from;
}

template <typename Response>
void StreamReactor<Response>::OnCancel() {
  {
    std::lock_guard<std::mutex> lock(call_->mu);
    call_->cancelled_at = Clock::now();
  }
  call_->cancel.Cancel();
  // A job still waiting for a worker ends now, freeing its queue slot.
  call_->service->pool_->DropCancelled();
}

template <typename Response>
void StreamReactor<Response>::OnWriteDone(bool ok) {
  bool write = false;
  bool finish = false;
  grpc::Status grpc_status;
  {
    std::lock_guard<std::mutex> lock(call_->mu);
    call_->writing = false;
    call_->service->write_watchdog_.Unwatch(call_->write_watch);
    call_->write_watch = 0;
    if (!ok) {
      // The stream is broken (client gone or cancelled); drop what is left
      // and finish once the job has stopped.
      call_->broken = true;
      call_->pending.clear();
    }
    if (!call_->pending.empty()) {
      BeginWriteLocked(call_);
      write = true;
    } else if (call_->job_done && !call_->finish_started) {
      grpc_status = FinishLocked(*call_);
      finish = true;
    }
  }
  if (write) this->StartWrite(&call_->in_flight);
  if (finish) this->Finish(grpc_status);
}

template <typename Response>
void StreamReactor<Response>::OnDone() {
  {
    std::unique_lock<std::mutex> lock(call_->mu);
    call_->cancel_done.wait(lock, [this] {
      return !call_->cancelling || call_->cancelling_thread == std::this_thread::get_id();
    });
    call_->reactor = nullptr;
    call_->context = nullptr;
  }
  delete this;
}

// StreamJobs are the worker-side bodies of the Segment and Edit jobs.
class StreamJobs {
 public:
  using SegmentCall = StreamCall<v1::SegmentResponse>;
  using EditCall = StreamCall<v1::EditResponse>;

  // Segment decodes, runs the pipeline and posts the result parts.
  static absl::Status Segment(BlendSegServiceImpl* service, const v1::SegmentRequest& request,
                              const SegmentOptions& options, const ResultContent& content,
                              const std::shared_ptr<SegmentCall>& call);

  // Edit decodes, segments the mesh, edits it, segments the edited mesh,
  // encodes it, and posts the result parts; nothing is posted unless every
  // step succeeded.
  static absl::Status Edit(BlendSegServiceImpl* service, const v1::EditRequest& request,
                           const SegmentOptions& options, const EditSpec& spec,
                           const EditOptions& edit_options, const std::shared_ptr<EditCall>& call);

 private:
  // JobContext is the run context of a job that started at `start`: the
  // call's cancel token, progress posted as `Response` events.
  template <typename Response>
  static RunContext JobContext(const std::shared_ptr<StreamCall<Response>>& call,
                               Clock::time_point start) {
    RunContext context;
    context.cancel = &call->cancel;
    context.progress = [call, start](Stage stage, double fraction, std::string_view message) {
      call->stage.store(stage, std::memory_order_relaxed);
      Response response;
      v1::Progress* progress = response.mutable_progress();
      progress->set_stage(StageToProto(stage));
      progress->set_fraction(fraction);
      progress->set_message(std::string(message));
      progress->set_elapsed_ms(MsSince(start));
      StreamReactor<Response>::Post(call, std::move(response));
    };
    return context;
  }

  // RecordTimings copies the job's timings so far into the call, for the
  // log line and the metrics of a call that fails later.
  template <typename Response>
  static void RecordTimings(const std::shared_ptr<StreamCall<Response>>& call,
                            const std::vector<StageTiming>& timings) {
    std::lock_guard<std::mutex> lock(call->mu);
    call->timings = timings;
  }

  // GrowReservation grows the call's reservation, and with it the limit of
  // its memory account, to the estimate for `size` if that is larger
  // (RESOURCE_EXHAUSTED when it does not fit).
  template <typename Response>
  static absl::Status GrowReservation(BlendSegServiceImpl* service,
                                      const std::shared_ptr<StreamCall<Response>>& call,
                                      const JobSize& size) {
    if (EstimateJobBytes(size) <= call->memory.bytes()) return absl::OkStatus();
    if (absl::Status s = call->memory.Resize(size); !s.ok()) {
      service->metrics_->RecordRejection(Rejection::kMemory);
      return s;
    }
    if (call->account != nullptr && call->account->limit() > 0) {
      call->account->set_limit(call->memory.bytes());
    }
    return absl::OkStatus();
  }

  template <typename Response>
  static constexpr JobKind KindOf() {
    return std::is_same_v<Response, v1::EditResponse> ? JobKind::kEdit : JobKind::kSegment;
  }

  // DecodeMesh decodes the request's mesh (STAGE_DECODE, appended to
  // `timings`) and records its face count in the call. A Draco stream's
  // declared counts are checked against `limits` (INVALID_ARGUMENT) and
  // reserved (RESOURCE_EXHAUSTED) before Draco allocates for them.
  template <typename Response>
  static absl::StatusOr<Mesh> DecodeMesh(BlendSegServiceImpl* service, const v1::Mesh& request_mesh,
                                         const MeshLimits& limits, const RunContext& context,
                                         const std::shared_ptr<StreamCall<Response>>& call,
                                         std::vector<StageTiming>* timings) {
    StageTimer decode_timer(context, Stage::kDecode, timings);
    if (request_mesh.has_draco()) {
      const std::string& bytes = request_mesh.draco();
      absl::StatusOr<DracoCounts> declared =
          ReadDracoCounts(std::string_view(bytes.data(), bytes.size()));
      if (!declared.ok()) return declared.status();
      if (absl::Status s = CheckDracoCounts(*declared, limits); !s.ok()) {
        service->metrics_->RecordRejection(Rejection::kTooLarge);
        return s;
      }
      BLENDSEG_RETURN_IF_ERROR(GrowReservation(
          service, call, JobSize{declared->faces, declared->points, KindOf<Response>()}));
    }
    absl::StatusOr<Mesh> mesh = MeshFromProto(request_mesh, limits);
    if (!mesh.ok()) return mesh.status();
    {
      std::lock_guard<std::mutex> lock(call->mu);
      call->faces = mesh->num_faces();
    }
    decode_timer.Finish(absl::StrCat(mesh->num_faces(), " faces, ", mesh->num_vertices(),
                                     " vertices"));
    RecordTimings(call, *timings);
    BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kDecode));
    // Draco may decode more points than its header declares (attribute
    // seams).
    BLENDSEG_RETURN_IF_ERROR(GrowReservation(
        service, call, JobSize{mesh->num_faces(), mesh->num_vertices(), KindOf<Response>()}));
    return mesh;
  }

  // Segmentation runs the service's runner on `mesh` and checks that the
  // result has one patch id per face.
  static absl::StatusOr<SegmentResult> Segmentation(BlendSegServiceImpl* service, const Mesh& mesh,
                                                    const SegmentOptions& options,
                                                    const SegmentOutputs& outputs,
                                                    const MeshLimits& limits,
                                                    const RunContext& context) {
    absl::StatusOr<SegmentResult> result =
        service->runner_(mesh, options, outputs, limits, context);
    if (!result.ok()) return result.status();
    if (result->face_patch.size() != mesh.num_faces()) {
      return absl::InternalError(absl::StrCat("pipeline returned ", result->face_patch.size(),
                                              " face patch ids for ", mesh.num_faces(),
                                              " faces"));
    }
    return result;
  }
};

absl::Status StreamJobs::Segment(BlendSegServiceImpl* service, const v1::SegmentRequest& request,
                                 const SegmentOptions& options, const ResultContent& content,
                                 const std::shared_ptr<SegmentCall>& call) {
  const RunContext context = JobContext(call, Clock::now());
  std::vector<StageTiming> timings;
  const MeshLimits& limits = service->mesh_limits_;
  BLENDSEG_ASSIGN_OR_RETURN(Mesh mesh,
                            DecodeMesh(service, request.mesh(), limits, context, call, &timings));

  BLENDSEG_ASSIGN_OR_RETURN(
      SegmentResult result,
      Segmentation(service, mesh, options, OutputsFor(content), limits, context));
  result.timings.insert(result.timings.begin(), timings.begin(), timings.end());
  RecordTimings(call, result.timings);

  BLENDSEG_ASSIGN_OR_RETURN(std::vector<v1::SegmentResultPart> parts,
                            ResultToProto(result, content, service->max_part_bytes_));
  for (v1::SegmentResultPart& part : parts) {
    v1::SegmentResponse response;
    *response.mutable_result() = std::move(part);
    StreamReactor<v1::SegmentResponse>::Post(call, std::move(response));
  }
  return absl::OkStatus();
}

absl::Status StreamJobs::Edit(BlendSegServiceImpl* service, const v1::EditRequest& request,
                              const SegmentOptions& options, const EditSpec& spec,
                              const EditOptions& edit_options,
                              const std::shared_ptr<EditCall>& call) {
  const RunContext context = JobContext(call, Clock::now());
  std::vector<StageTiming> timings;
  const MeshLimits& limits = service->mesh_limits_;
  BLENDSEG_ASSIGN_OR_RETURN(Mesh mesh,
                            DecodeMesh(service, request.mesh(), limits, context, call, &timings));

  // The steps of blendseg::RunEdit (pipeline/edit.h), with both
  // segmentations done by the service's runner, as Segment's are (tests
  // inject runners that hold or fail them).
  BLENDSEG_ASSIGN_OR_RETURN(
      SegmentResult input,
      Segmentation(service, mesh, options, SegmentOutputs{}, limits, context));
  timings.insert(timings.end(), input.timings.begin(), input.timings.end());
  RecordTimings(call, timings);
  for (const RepairAction& action : input.repairs) {
    // Editing keeps every face outside the edit zone as sent, so the face
    // ids of the segmentation must be those of the request.
    if (action.kind != RepairKind::kWeldedVertices) {
      return absl::InvalidArgumentError(
          "editing needs a mesh that needs no repair but welding; this one needed: " +
          action.detail);
    }
  }

  // The edit stage asks for the memory of the mesh it is about to make (a
  // fine edge_length_factor can multiply the zone's faces) before it makes
  // it.
  RunContext edit_context = context;
  edit_context.reserve_faces = [service, call, vertices = mesh.num_vertices()](uint64_t faces) {
    return GrowReservation(service, call, JobSize{faces, vertices, JobKind::kEdit});
  };
  absl::StatusOr<EditResult> edit =
      EditBlends(mesh, input.face_patch, input.patches, spec, edit_options, edit_context);
  if (!edit.ok()) return edit.status();
  timings.insert(timings.end(), edit->timings.begin(), edit->timings.end());
  RecordTimings(call, timings);
  BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kEdit));
  if (call->account != nullptr) {
    spdlog::debug("req={} memory peak {} up to the end of the edit stage ({} faces in, {} out)",
                  call->id, FormatBytes(call->account->peak()), mesh.num_faces(),
                  edit->mesh.num_faces());
  }
  // The edited mesh's segmentation may be the larger job now.
  BLENDSEG_RETURN_IF_ERROR(GrowReservation(
      service, call,
      JobSize{std::max(mesh.num_faces(), edit->mesh.num_faces()),
              std::max(mesh.num_vertices(), edit->mesh.num_vertices()), JobKind::kEdit}));

  // The same stages run again: their messages say which mesh they are on.
  RunContext edited_context = context;
  edited_context.progress = [progress = context.progress](Stage stage, double fraction,
                                                          std::string_view message) {
    progress(stage, fraction,
             message.empty() ? std::string("edited mesh")
                             : absl::StrCat("edited mesh: ", std::string(message)));
  };
  const ResultContent content;  // face patches and patches, as the API says
  BLENDSEG_ASSIGN_OR_RETURN(
      SegmentResult edited,
      Segmentation(service, edit->mesh, options, OutputsFor(content), limits, edited_context));
  timings.insert(timings.end(), edited.timings.begin(), edited.timings.end());
  RecordTimings(call, timings);

  StageTimer encode_timer(context, Stage::kEncode, &timings);
  DracoEncodeOptions encode_options;
  // Sequential keeps the face order the segmentation refers to; no
  // quantisation keeps the untouched vertices where they were.
  encode_options.preserve_order = true;
  encode_options.position_quantization_bits = 0;
  BLENDSEG_ASSIGN_OR_RETURN(std::string draco, EncodeDraco(edit->mesh, encode_options));
  encode_timer.Finish(absl::StrCat(edit->mesh.num_faces(), " faces, ", draco.size(), " bytes"));
  RecordTimings(call, timings);
  BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kEncode));

  BLENDSEG_ASSIGN_OR_RETURN(
      std::vector<v1::EditResultPart> parts,
      EditResultToProto(*edit, timings, draco, edited, content, service->max_part_bytes_));
  for (v1::EditResultPart& part : parts) {
    v1::EditResponse response;
    *response.mutable_result() = std::move(part);
    StreamReactor<v1::EditResponse>::Post(call, std::move(response));
  }
  return absl::OkStatus();
}

BlendSegServiceImpl::BlendSegServiceImpl(const ServerConfig& config, JobPool* pool,
                                         SegmentRunner runner, ServerMetrics* metrics,
                                         MemoryGuard* memory)
    : config_(config),
      authenticator_(config.auth_tokens.empty()
                         ? std::nullopt
                         : std::make_optional<TokenAuthenticator>(config.auth_tokens)),
      pool_(pool),
      runner_(std::move(runner)),
      metrics_(metrics),
      memory_(memory),
      write_watchdog_(config.max_write_stall),
      mesh_limits_(MeshLimitsOf(config)),
      max_part_bytes_(static_cast<size_t>(
          std::min<int64_t>(static_cast<int64_t>(kDefaultMaxPartBytes),
                            config.max_message_bytes - kResponseEnvelopeBytes))) {}

void BlendSegServiceImpl::RecordFinished(uint64_t id, const char* rpc, const std::string& peer,
                                         const absl::Status& status, uint64_t faces, double ms,
                                         const std::vector<StageTiming>& timings) {
  LogRequest(id, rpc, peer, status, faces, ms, timings);
  metrics_->RecordRequest(rpc, status.code(), ms / 1000.0);
  metrics_->RecordStages(timings);
  if (status.ok()) metrics_->RecordFacesProcessed(faces);
}

absl::Status BlendSegServiceImpl::Authorize(const grpc::CallbackServerContext& context) const {
  if (!authenticator_.has_value()) return absl::OkStatus();
  return authenticator_->Check(context.client_metadata());
}

grpc::ServerWriteReactor<v1::SegmentResponse>* BlendSegServiceImpl::Segment(
    grpc::CallbackServerContext* context, const v1::SegmentRequest* request) {
  using Reactor = StreamReactor<v1::SegmentResponse>;
  auto prepare = [this, request]() -> absl::StatusOr<Reactor::JobBody> {
    BLENDSEG_ASSIGN_OR_RETURN(SegmentOptions options, OptionsFromProto(request->options()));
    const ResultContent content = ContentFromProto(request->content());
    // `request` stays valid until OnDone, which waits for the job.
    return [this, request, options = std::move(options), content](
               const std::shared_ptr<StreamCall<v1::SegmentResponse>>& call) {
      return StreamJobs::Segment(this, *request, options, content, call);
    };
  };
  return new Reactor(this, context, "Segment", request->has_mesh() ? &request->mesh() : nullptr,
                     prepare);
}

grpc::ServerWriteReactor<v1::EditResponse>* BlendSegServiceImpl::Edit(
    grpc::CallbackServerContext* context, const v1::EditRequest* request) {
  using Reactor = StreamReactor<v1::EditResponse>;
  auto prepare = [this, request]() -> absl::StatusOr<Reactor::JobBody> {
    BLENDSEG_ASSIGN_OR_RETURN(SegmentOptions options, OptionsFromProto(request->options()));
    BLENDSEG_ASSIGN_OR_RETURN(EditSpec spec, EditSpecFromProto(*request));
    BLENDSEG_ASSIGN_OR_RETURN(EditOptions edit_options,
                              EditOptionsFromProto(request->edit_options()));
    return [this, request, options = std::move(options), spec = std::move(spec), edit_options](
               const std::shared_ptr<StreamCall<v1::EditResponse>>& call) {
      return StreamJobs::Edit(this, *request, options, spec, edit_options, call);
    };
  };
  return new Reactor(this, context, "Edit", request->has_mesh() ? &request->mesh() : nullptr,
                     prepare);
}

grpc::ServerUnaryReactor* BlendSegServiceImpl::GetServerInfo(
    grpc::CallbackServerContext* context, const v1::GetServerInfoRequest* /*request*/,
    v1::GetServerInfoResponse* response) {
  const Clock::time_point start = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (absl::Status status = Authorize(*context); !status.ok()) {
    RecordFinished(NextRequestId(), "GetServerInfo", context->peer(), status, 0, MsSince(start),
                   {});
    reactor->Finish(ToGrpcStatus(status));
    return reactor;
  }
  response->set_version(ServerVersion());
  v1::ServerLimits* limits = response->mutable_limits();
  limits->set_max_message_bytes(static_cast<uint64_t>(config_.max_message_bytes));
  limits->set_max_faces(config_.max_faces);
  limits->set_workers(static_cast<uint32_t>(pool_->workers()));
  limits->set_max_queue(static_cast<uint32_t>(pool_->max_queue()));
  limits->set_max_job_seconds(config_.max_job_seconds);
  limits->set_max_vertices(mesh_limits_.max_vertices);
  limits->set_max_memory_bytes(memory_->budget());
  *response->mutable_default_options() = OptionsToProto(SegmentOptions{});
  for (Stage stage : kStages) response->add_stages(StageToProto(stage));
  RecordFinished(NextRequestId(), "GetServerInfo", context->peer(), absl::OkStatus(), 0,
                 MsSince(start), {});
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace blendseg::server
