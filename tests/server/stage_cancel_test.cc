// A client that gives up in every stage of a job: BlendSegServer started
// in-process on 127.0.0.1:0 with the real pipeline and one worker, driven by
// the reference client's connection library (client/client.h). For every
// stage a Segment job reports progress for, and every stage of an Edit job
// (decode, the input's segmentation, edit, the edited mesh's segmentation,
// encode):
//   CancelInStageTest    the client cancels the call (TryCancel) when the
//                        stage's first progress event arrives;
//   DeadlineInStageTest  the call's deadline passes in the middle of the
//                        stage;
// and in both the worker must be free again within 100 ms, the server stay
// up and the metrics count the call as cancelled / past its deadline (also
// when the client's deadline passed first: see DeadlineInStageTest).
//
// "The worker is free" is observed, not inferred: with one worker, a probe
// call (a Segment of a small cube) waits in the queue behind the job under
// test, sent before the cancel or the deadline. The worker posts the probe's
// first progress event (STAGE_DECODE, fraction 0) the moment it takes the
// probe's job, which it can only do once the job under test has returned and
// been completed. The time from the client's TryCancel (or the deadline) to
// the arrival of that event is the worker-free latency: an upper bound of the
// time the job kept the worker, since it adds the cancel's trip to the server
// and the event's trip back (loopback). It is also exactly what a client
// waiting in the queue sees.
//
// Every wait is bounded (kWaitLimit, and every call has a deadline). The
// cases of a suite share one server and one warm-up run per RPC (when each
// stage starts and how long it runs), so tests/server/CMakeLists.txt
// registers the binary as one ctest test rather than one process per case.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client.h"
#include "common/stage.h"
#include "pipeline/segment.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::CancellationsSeries;
using ::blendseg::testing::HttpGet;
using ::blendseg::testing::HttpResponse;
using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::Notification;
using ::blendseg::testing::ParseSamples;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;

using Clock = std::chrono::steady_clock;

double MsBetween(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

// The bound under test: how long a job may keep its worker after its call was
// cancelled or its deadline passed.
constexpr double kWorkerFreeBoundMs = 100;

// A deadline is placed in the middle of its stage, half the stage's measured
// duration from either end. Below this duration the run-to-run jitter of when
// the stage starts (tens of milliseconds on a loaded 2-core machine) makes
// hitting it unreliable, and the case is skipped with the duration printed.
constexpr double kMinDeadlineStageMs = 50;
// A deadline that missed its stage (the job ran slower or faster than in the
// warm-up) is retried after measuring the stage again on the same server.
// Every attempt checks the worker-free bound wherever its deadline passed;
// a case none of whose attempts hit its stage (the machine's load changes
// the pace from run to run) is skipped, saying so.
constexpr int kDeadlineAttempts = 4;

// The server's copy of a call's deadline falls after the client's, by the
// rounding of grpc-timeout (gRPC sends whole milliseconds below 1 s, three
// significant figures above: every call of these cases with a budget over
// 1 s) and the request's transit. The client's own deadline then ends the
// call first, and the server sees a cancellation before its deadline; it
// must still record the call DEADLINE_EXCEEDED (tests/server/deadline_test
// checks that on its own).

// ---------------------------------------------------------------------------
// Stages.

enum class Rpc { kSegment, kEdit };

const char* RpcName(Rpc rpc) { return rpc == Rpc::kSegment ? "Segment" : "Edit"; }

// StagePoint is one stage run of a job. An Edit job runs the segmentation
// stages twice; the second time (the edited mesh) its progress messages start
// with "edited mesh" (server/service.cc).
struct StagePoint {
  Rpc rpc = Rpc::kSegment;
  v1::Stage stage = v1::STAGE_UNSPECIFIED;
  bool edited = false;

  bool operator==(const StagePoint& o) const {
    return rpc == o.rpc && stage == o.stage && edited == o.edited;
  }
  bool operator!=(const StagePoint& o) const { return !(*this == o); }
};

std::string PointName(const StagePoint& point) {
  // blendseg::Stage numbers are blendseg.v1.Stage's (common/stage.h).
  const std::string stage(StageName(static_cast<Stage>(static_cast<int>(point.stage))));
  return absl::StrCat(RpcName(point.rpc), point.edited ? "_edited_" : "_", stage);
}

void PrintTo(const StagePoint& point, std::ostream* out) { *out << PointName(point); }

StagePoint PointOf(Rpc rpc, const v1::Progress& progress) {
  return {rpc, progress.stage(),
          rpc == Rpc::kEdit && absl::StartsWith(progress.message(), "edited mesh")};
}

// The stages RunSegmentation reports, in order (pipeline/segment.cc).
constexpr v1::Stage kSegmentationStages[] = {
    v1::STAGE_REPAIR,      v1::STAGE_CURVATURE,           v1::STAGE_INITIAL_LABELLING,
    v1::STAGE_SUPERFACETS, v1::STAGE_SUPERFACET_LABELLING, v1::STAGE_PATCHES,
    v1::STAGE_FITTING,     v1::STAGE_BLEND_FITTING};

// Every stage run a job of `rpc` reports, in order (server/service.cc).
// TheTestedStagesAreEveryStageAJobReports checks this list against real
// jobs, so that a stage added to the pipeline is not silently left untested.
std::vector<StagePoint> StagePoints(Rpc rpc) {
  std::vector<StagePoint> points = {{rpc, v1::STAGE_DECODE, false}};
  for (v1::Stage stage : kSegmentationStages) points.push_back({rpc, stage, false});
  if (rpc == Rpc::kEdit) {
    points.push_back({rpc, v1::STAGE_EDIT, false});
    for (v1::Stage stage : kSegmentationStages) points.push_back({rpc, stage, true});
    points.push_back({rpc, v1::STAGE_ENCODE, false});
  }
  return points;
}

std::vector<StagePoint> AllStagePoints() {
  std::vector<StagePoint> points = StagePoints(Rpc::kSegment);
  const std::vector<StagePoint> edit = StagePoints(Rpc::kEdit);
  points.insert(points.end(), edit.begin(), edit.end());
  return points;
}


// KnownGap is why a job may keep its worker past the bound while it runs
// `point`'s stage, or empty. Such a case measures and prints its latency as
// every other one, but when it is over the bound it is skipped, naming the
// gap, instead of failing. Remove an entry once its stage checks often
// enough.
std::string KnownGap(const StagePoint& /*point*/) {
  // No stage has one at present.
  return {};
}

// StageWatch follows one call's progress relative to one stage run: seen
// once its first event arrived, past once its last one (fraction 1) or a
// later stage's did.
class StageWatch {
 public:
  explicit StageWatch(StagePoint point) : point_(point) {}

  void Observe(const v1::Progress& progress) {
    if (PointOf(point_.rpc, progress) == point_) {
      seen_ = true;
      if (progress.fraction() >= 1.0) past_ = true;
    } else if (seen_) {
      past_ = true;
    }
  }
  bool seen() const { return seen_; }
  bool past() const { return past_; }

 private:
  const StagePoint point_;
  bool seen_ = false;
  bool past_ = false;
};

// ---------------------------------------------------------------------------
// Meshes and requests.

// The Segment job's mesh: a rounded box of about 138k faces, generated (no
// dependency on ../shared). On the idle 2-core reference machine its stages
// take repair ~70 ms, curvature ~90, initial labelling ~260, superfacets
// ~150, superfacet labelling ~15, patches ~1100, fitting ~20, blend fitting
// ~30.
const v1::SegmentRequest& SegmentJobRequest() {
  static const v1::SegmentRequest* const request = [] {
    RoundedBoxSpec spec;
    spec.size = Eigen::Vector3d(50, 40, 30);
    spec.radius = 6;
    spec.edge_length = 0.35;
    auto* out = new v1::SegmentRequest();
    *out->mutable_mesh() = ToRawMesh(MakeRoundedBox(spec).mesh);
    return out;
  }();
  return *request;
}

// The Edit job's mesh: the 17k-face rounded box of edit_service_test, every
// blend scaled by 1.2. An Edit job runs the whole segmentation twice plus the
// edit, and the cases of its later stages each pay for everything before
// them; this size keeps the test within its minute. Its segmentation stages
// are the Segment job's code, which the Segment cases run on the large mesh;
// here they show that the Edit job hands the call's cancellation to each of
// them (patches, ~350 ms, and edit, ~300 ms, still run long).
const v1::EditRequest& EditJobRequest() {
  static const v1::EditRequest* const request = [] {
    RoundedBoxSpec spec;
    spec.size = Eigen::Vector3d(50, 40, 30);
    spec.radius = 6;
    spec.edge_length = 1;
    auto* out = new v1::EditRequest();
    *out->mutable_mesh() = ToRawMesh(MakeRoundedBox(spec).mesh);
    out->mutable_scale_radius()->set_scale(1.2);
    return out;
  }();
  return *request;
}

// The probe's (and the gate's) mesh: segmented in milliseconds.
const v1::SegmentRequest& SmallRequest() {
  static const v1::SegmentRequest* const request = [] {
    auto* out = new v1::SegmentRequest();
    *out->mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
    return out;
  }();
  return *request;
}

// ---------------------------------------------------------------------------
// Calls.

struct Received {
  Clock::time_point at;
  v1::Progress progress;
};

// JobCall runs one Segment or Edit call of the job under test on its own
// thread, with a deadline. `on_event` is called on that thread for each
// progress event as it arrives, with the call's context (so it can cancel the
// call without a thread hop).
class JobCall {
 public:
  using OnEvent = std::function<void(const Received& event, grpc::ClientContext* context)>;

  JobCall(client::Client* client, Rpc rpc, Clock::time_point deadline, OnEvent on_event)
      : on_event_(std::move(on_event)) {
    // gRPC takes system_clock deadlines.
    context_.set_deadline(std::chrono::system_clock::now() +
                          std::chrono::duration_cast<std::chrono::system_clock::duration>(
                              deadline - Clock::now()));
    sent_ = Clock::now();
    done_ = std::async(std::launch::async, [this, client, rpc] {
      const client::ProgressHandler handler = [this](const v1::Progress& progress) {
        const Received event{Clock::now(), progress};
        {
          std::lock_guard<std::mutex> lock(mu_);
          events_.push_back(event);
        }
        if (on_event_) on_event_(event, &context_);
      };
      if (rpc == Rpc::kSegment) {
        return client->SegmentWithContext(&context_, SegmentJobRequest(), handler).status();
      }
      return client->EditWithContext(&context_, EditJobRequest(), handler).status();
    });
  }
  JobCall(const JobCall&) = delete;
  JobCall& operator=(const JobCall&) = delete;
  ~JobCall() {
    // Never leave the thread running into a destroyed context.
    if (done_.valid() && done_.wait_for(kWaitLimit) != std::future_status::ready) {
      context_.TryCancel();
    }
  }

  // The call's final status; UNKNOWN when it did not end within kWaitLimit.
  absl::Status Wait() {
    if (!status_.has_value()) {
      if (done_.wait_for(kWaitLimit) != std::future_status::ready) {
        return absl::UnknownError("the call did not end");
      }
      status_ = done_.get();
    }
    return *status_;
  }

  Clock::time_point sent() const { return sent_; }
  std::vector<Received> events() const {
    std::lock_guard<std::mutex> lock(mu_);
    return events_;
  }

 private:
  const OnEvent on_event_;
  grpc::ClientContext context_;
  Clock::time_point sent_;
  mutable std::mutex mu_;
  std::vector<Received> events_;
  std::future<absl::Status> done_;
  std::optional<absl::Status> status_;
};

// Probe is a Segment of the small cube whose first progress event marks the
// moment the worker took its job (see the comment at the top).
class Probe {
 public:
  explicit Probe(client::Client* client) {
    done_ = std::async(std::launch::async, [this, client] {
      return client
          ->Segment(SmallRequest(),
                    [this](const v1::Progress&) {
                      if (first_event_.HasBeenNotified()) return;
                      first_event_at_ = Clock::now();
                      first_event_.Notify();
                    })
          .status();
    });
  }
  Probe(const Probe&) = delete;
  Probe& operator=(const Probe&) = delete;
  ~Probe() {
    if (done_.valid()) done_.wait_for(kWaitLimit);
  }

  // When its first progress event arrived; nullopt if none within kWaitLimit.
  std::optional<Clock::time_point> FirstEventAt() const {
    if (!first_event_.WaitFor()) return std::nullopt;
    return first_event_at_;  // written before Notify, read after it
  }

  absl::Status Wait() {
    if (!done_.valid()) return absl::FailedPreconditionError("waited for twice");
    if (done_.wait_for(kWaitLimit) != std::future_status::ready) {
      return absl::UnknownError("the probe did not end");
    }
    return done_.get();
  }

 private:
  Notification first_event_;
  Clock::time_point first_event_at_;
  std::future<absl::Status> done_;
};

// Gate is a SegmentRunner that runs the real pipeline, except that once
// armed, its next call (the gate job) holds the only worker until Open() or
// until its call is cancelled. It lets the job under test and then the probe
// queue up, in that order, before the job starts, even for a stage as early
// as decode.
class Gate {
 public:
  Gate() : state_(std::make_shared<State>()) {}

  SegmentRunner runner() const {
    std::shared_ptr<State> state = state_;
    return [state](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                   const MeshLimits& limits,
                   const RunContext& context) -> absl::StatusOr<SegmentResult> {
      std::unique_lock<std::mutex> lock(state->mu);
      if (state->armed) {
        state->armed = false;
        state->holding = true;
        state->cv.notify_all();
        const Clock::time_point give_up = Clock::now() + kWaitLimit;
        while (!state->open) {
          if (context.cancel != nullptr && context.cancel->IsCancelled()) {
            state->holding = false;
            return context.Check(Stage::kRepair);
          }
          if (Clock::now() >= give_up) {
            state->holding = false;
            return absl::InternalError("the test never opened the gate");
          }
          // The cancel token has no notification; poll it as a stage does.
          state->cv.wait_for(lock, std::chrono::milliseconds(2));
        }
        state->holding = false;
      }
      lock.unlock();
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }

  // Arm makes the next runner call hold.
  void Arm() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->armed = true;
    state_->open = false;
  }

  bool WaitHolding() const {
    std::unique_lock<std::mutex> lock(state_->mu);
    return state_->cv.wait_for(lock, kWaitLimit, [this] { return state_->holding; });
  }

  void Open() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->open = true;
    state_->cv.notify_all();
  }

  // Disarm lets every call through, the one holding (if any) too.
  void Disarm() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->armed = false;
    state_->open = true;
    state_->cv.notify_all();
  }

 private:
  struct State {
    std::mutex mu;
    std::condition_variable cv;
    bool armed = false;
    bool holding = false;
    bool open = false;
  };
  std::shared_ptr<State> state_;
};

// ---------------------------------------------------------------------------
// Stage timings.

// StageSpan is when one stage run starts and how long it runs.
struct StageSpan {
  StagePoint point;
  // From sending the call to the stage's start: what a deadline set at the
  // call is measured against. The job's first event (decode starting) puts
  // the job's start on the client's clock; the stage's start is its
  // elapsed_ms after that (server clock), which a progress event that
  // waited behind an earlier write does not delay.
  double start_ms = 0;
  // elapsed_ms of the stage's last event minus its first's.
  double duration_ms = 0;
};

// SpansOf turns a call's events into its stage runs, in report order.
std::vector<StageSpan> SpansOf(Rpc rpc, Clock::time_point sent,
                               const std::vector<Received>& events) {
  std::vector<StageSpan> spans;
  if (events.empty()) return spans;
  const double job_start_ms =
      MsBetween(sent, events.front().at) - events.front().progress.elapsed_ms();
  double first_elapsed = 0;
  for (const Received& event : events) {
    const StagePoint point = PointOf(rpc, event.progress);
    if (spans.empty() || spans.back().point != point) {
      first_elapsed = event.progress.elapsed_ms();
      spans.push_back({point, job_start_ms + first_elapsed, 0});
    }
    spans.back().duration_ms = event.progress.elapsed_ms() - first_elapsed;
  }
  return spans;
}

std::optional<StageSpan> FindSpan(const std::vector<StageSpan>& spans, const StagePoint& point) {
  for (const StageSpan& span : spans) {
    if (span.point == point) return span;
  }
  return std::nullopt;
}

ServerConfig OneWorkerConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 1;
  config.max_queue = 2;  // the gate's, then the job under test and the probe
  config.shutdown_grace = std::chrono::milliseconds(5000);
  return config;
}

std::unique_ptr<client::Client> ConnectTo(const BlendSegServer& server) {
  client::ConnectionOptions options;
  options.target = absl::StrCat("127.0.0.1:", server.port());
  options.timeout = kWaitLimit;
  absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
  return c.ok() ? *std::move(c) : nullptr;
}

// WarmUp is a whole job of `rpc` on its own idle server: its status and
// stage runs. Measured once per test process; every deadline case of the RPC
// places its deadline from it.
struct WarmUp {
  absl::Status status;
  std::vector<StageSpan> spans;
};

WarmUp MeasureWarmUp(Rpc rpc) {
  WarmUp out;
  absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
      BlendSegServer::Start(OneWorkerConfig());
  if (!server.ok()) {
    out.status = server.status();
    return out;
  }
  std::unique_ptr<client::Client> c = ConnectTo(**server);
  if (c == nullptr) {
    out.status = absl::InternalError("cannot create a client");
    return out;
  }
  // The process's first job runs slower than later ones (its memory is
  // fresh from the system): time the second.
  for (int run = 0; run < 2 && out.status.ok(); ++run) {
    JobCall call(c.get(), rpc, Clock::now() + kWaitLimit, nullptr);
    out.status = call.Wait();
    out.spans = SpansOf(rpc, call.sent(), call.events());
  }
  return out;
}

const WarmUp& WarmUpOf(Rpc rpc) {
  if (rpc == Rpc::kSegment) {
    static const WarmUp* const segment = new WarmUp(MeasureWarmUp(Rpc::kSegment));
    return *segment;
  }
  static const WarmUp* const edit = new WarmUp(MeasureWarmUp(Rpc::kEdit));
  return *edit;
}

// ---------------------------------------------------------------------------
// Fixture.

// Counters is one scrape of the metrics endpoint; absent series read 0.
class Counters {
 public:
  static Counters Scrape(int port) {
    Counters out;
    absl::StatusOr<HttpResponse> response = HttpGet(port, "/metrics");
    if (response.ok() && response->status == 200) out.samples_ = ParseSamples(response->body);
    out.ok_ = response.ok() && response->status == 200;
    return out;
  }

  bool ok() const { return ok_; }
  double Get(const std::string& series) const {
    const auto it = samples_.find(series);
    return it == samples_.end() ? 0 : it->second;
  }
  // Segment and Edit calls recorded, whatever their code.
  double JobCalls() const {
    double total = 0;
    for (const auto& [series, value] : samples_) {
      if (absl::StartsWith(series, "blendseg_requests_total{") &&
          (absl::StrContains(series, "rpc=\"Segment\"") ||
           absl::StrContains(series, "rpc=\"Edit\""))) {
        total += value;
      }
    }
    return total;
  }

 private:
  bool ok_ = false;
  std::map<std::string, double> samples_;
};

std::string RequestsSeries(Rpc rpc, const char* code) {
  return ::blendseg::testing::RequestsSeries(RpcName(rpc), code);
}

// The server every case of a suite shares (see the comment at the top).
struct SharedServer {
  Gate gate;
  std::unique_ptr<BlendSegServer> server;
  std::unique_ptr<client::Client> client;
  int calls_sent = 0;  // Segment and Edit calls, for Counters::JobCalls
};

class StageTest : public ::testing::TestWithParam<StagePoint> {
 protected:
  static void SetUpTestSuite() {
    shared_ = new SharedServer();
    ServerConfig config = OneWorkerConfig();
    config.metrics_listen = "127.0.0.1:0";  // jobs_queued tells when a call waits
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, shared_->gate.runner());
    if (!server.ok()) return;  // SetUp reports it
    shared_->server = *std::move(server);
    shared_->client = ConnectTo(*shared_->server);
  }

  static void TearDownTestSuite() {
    delete shared_;
    shared_ = nullptr;
  }

  // SetUp waits until the previous case's calls are all recorded and the
  // worker is idle, then takes the counters every check here is relative to.
  void SetUp() override {
    ASSERT_NE(shared_->server, nullptr) << "the server did not start";
    ASSERT_NE(shared_->client, nullptr);
    ASSERT_THAT(client().CheckHealth(), IsOk());
    ASSERT_TRUE(WaitAllRecorded()) << "the previous case left a call unfinished";
    before_ = Scrape();
  }

  // A case that failed half-way must not leave the gate holding the worker.
  void TearDown() override { gate().Disarm(); }

  // WaitAllRecorded waits (bounded) until the server has recorded every
  // Segment and Edit call sent so far (it does when it finishes one, after
  // its job returned) and the worker is idle.
  bool WaitAllRecorded() const {
    return PollUntil([this] {
      const Counters now = Scrape();
      return now.ok() && now.JobCalls() == shared_->calls_sent &&
             now.Get("blendseg_jobs_running") == 0 && now.Get("blendseg_jobs_queued") == 0;
    });
  }

  client::Client& client() const { return *shared_->client; }
  Gate& gate() const { return shared_->gate; }
  Counters Scrape() const { return Counters::Scrape(shared_->server->metrics_port()); }
  // How much `series` grew since SetUp.
  double Delta(const std::string& series) const {
    return Scrape().Get(series) - before_.Get(series);
  }

  std::unique_ptr<JobCall> SendJob(Clock::time_point deadline, JobCall::OnEvent on_event) {
    ++shared_->calls_sent;
    return std::make_unique<JobCall>(&client(), GetParam().rpc, deadline, std::move(on_event));
  }
  std::unique_ptr<Probe> SendProbe() {
    ++shared_->calls_sent;
    return std::make_unique<Probe>(&client());
  }
  std::future<absl::Status> SendGateCall() {
    ++shared_->calls_sent;
    client::Client* c = &client();
    return std::async(std::launch::async, [c] { return c->Segment(SmallRequest()).status(); });
  }

  // WaitQueued waits (bounded) until `n` jobs wait for the worker.
  bool WaitQueued(int n) const {
    return PollUntil([this, n] { return Scrape().Get("blendseg_jobs_queued") == n; });
  }

  // ExpectServerUp checks that the server is SERVING and that no job still
  // holds the worker.
  void ExpectServerUp() const {
    EXPECT_THAT(client().CheckHealth(), IsOk());
    EXPECT_TRUE(PollUntil([this] { return Scrape().Get("blendseg_jobs_running") == 0; }));
  }

  // ExpectWorkerFree prints one worker-free latency (for the README's
  // table), records it in the test's XML output and checks it against the
  // bound. `where` is the stage the job was in when it was told to stop; one
  // with a KnownGap skips the case instead of failing it.
  void ExpectWorkerFree(const char* what, double ms, const StagePoint& where) {
    const StagePoint point = GetParam();
    std::printf("[ worker free ] %-8s %-34s %7.1f ms%s\n", what, PointName(point).c_str(), ms,
                where == point ? "" : absl::StrCat(" (in ", PointName(where), ")").c_str());
    RecordProperty(absl::StrCat(what, "_worker_free_ms"), absl::StrCat(ms));
    if (ms <= kWorkerFreeBoundMs) return;
    if (const std::string gap = KnownGap(where); !gap.empty()) {
      GTEST_SKIP() << "known gap: the job kept the worker " << ms << " ms after the " << what
                   << " in " << PointName(where) << ": " << gap;
    }
    ADD_FAILURE() << "the job kept the worker " << ms << " ms after the " << what << " in "
                  << PointName(where) << " (bound " << kWorkerFreeBoundMs << " ms)";
  }

  static SharedServer* shared_;
  Counters before_;
};

SharedServer* StageTest::shared_ = nullptr;

std::string ParamName(const ::testing::TestParamInfo<StagePoint>& info) {
  return PointName(info.param);
}

// ---------------------------------------------------------------------------
// The list of stages.

TEST(StageCoverageTest, TheTestedStagesAreEveryStageAJobReports) {
  for (Rpc rpc : {Rpc::kSegment, Rpc::kEdit}) {
    SCOPED_TRACE(RpcName(rpc));
    const WarmUp& warm_up = WarmUpOf(rpc);
    ASSERT_THAT(warm_up.status, IsOk());
    std::vector<std::string> reported;
    for (const StageSpan& span : warm_up.spans) reported.push_back(PointName(span.point));
    std::vector<std::string> tested;
    for (const StagePoint& point : StagePoints(rpc)) tested.push_back(PointName(point));
    EXPECT_EQ(reported, tested);
    for (const StageSpan& span : warm_up.spans) {
      std::printf("[ warm-up     ] %-34s starts %7.1f ms, runs %7.1f ms\n",
                  PointName(span.point).c_str(), span.start_ms, span.duration_ms);
    }
  }
}

// ---------------------------------------------------------------------------
// The client cancels.

class CancelInStageTest : public StageTest {};

TEST_P(CancelInStageTest, FreesTheWorkerWithin100Ms) {
  const StagePoint point = GetParam();

  // The gate job holds the worker while the job and then the probe queue.
  gate().Arm();
  std::future<absl::Status> gate_call = SendGateCall();
  ASSERT_TRUE(gate().WaitHolding());

  struct CancelAt {
    Notification done;
    Clock::time_point at;  // written before done.Notify()
  };
  auto cancel = std::make_shared<CancelAt>();
  std::unique_ptr<JobCall> job = SendJob(
      Clock::now() + kWaitLimit,
      [point, cancel](const Received& event, grpc::ClientContext* context) {
        if (cancel->done.HasBeenNotified() || PointOf(point.rpc, event.progress) != point) return;
        cancel->at = Clock::now();
        context->TryCancel();
        cancel->done.Notify();
      });
  ASSERT_TRUE(WaitQueued(1));
  std::unique_ptr<Probe> probe = SendProbe();
  ASSERT_TRUE(WaitQueued(2));
  gate().Open();
  ASSERT_EQ(gate_call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(gate_call.get(), IsOk());

  const absl::Status status = job->Wait();
  ASSERT_TRUE(cancel->done.HasBeenNotified())
      << "the job ended (" << status << ") without reporting " << PointName(point);
  EXPECT_THAT(status, StatusIs(absl::StatusCode::kCancelled, ::testing::_));

  const std::optional<Clock::time_point> free_at = probe->FirstEventAt();
  ASSERT_TRUE(free_at.has_value()) << "the worker never took the next job";
  ExpectWorkerFree("cancel", MsBetween(cancel->at, *free_at), point);
  EXPECT_THAT(probe->Wait(), IsOk());

  ASSERT_NO_FATAL_FAILURE(ExpectServerUp());
  // The gate and the probe are Segment calls that succeed.
  const int other_ok = point.rpc == Rpc::kSegment ? 2 : 0;
  const std::string cancelled = RequestsSeries(point.rpc, "CANCELLED");
  const std::string ok = RequestsSeries(point.rpc, "OK");
  ASSERT_TRUE(PollUntil([&] { return Delta(cancelled) == 1 || Delta(ok) == other_ok + 1; }))
      << "the server never recorded the call";
  // A job may finish before the cancel reaches the server when what is left
  // of it is short (an edit's last segmentation stages and encode run a few
  // ms on a small mesh): the server then completes the call OK and counts it
  // so. The worker was free within the bound either way (checked above).
  if (Delta(ok) == other_ok + 1) {
    std::printf("[ note        ] %s: the job finished before the cancel reached the server\n",
                PointName(point).c_str());
    return;
  }
  EXPECT_EQ(Delta(cancelled), 1);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")), 1);
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), 0);
}

INSTANTIATE_TEST_SUITE_P(EveryStage, CancelInStageTest, ::testing::ValuesIn(AllStagePoints()),
                         ParamName);

// ---------------------------------------------------------------------------
// The deadline passes.

class DeadlineInStageTest : public StageTest {
 protected:
  // MeasureStage runs the job on the idle worker until `point` is over,
  // cancels it there, and returns the stage's span.
  std::optional<StageSpan> MeasureStage(const StagePoint& point) {
    auto watch = std::make_shared<StageWatch>(point);
    std::unique_ptr<JobCall> job =
        SendJob(Clock::now() + kWaitLimit, [watch](const Received& event, grpc::ClientContext* c) {
          const bool was_past = watch->past();
          watch->Observe(event.progress);
          if (!was_past && watch->past()) c->TryCancel();
        });
    const absl::Status status = job->Wait();
    EXPECT_TRUE(status.ok() || absl::IsCancelled(status)) << status;
    // The next call must find the worker idle, as the warm-up did.
    EXPECT_TRUE(PollUntil([this] { return Scrape().Get("blendseg_jobs_running") == 0; }));
    return FindSpan(SpansOf(point.rpc, job->sent(), job->events()), point);
  }

  struct DeadlineRun {
    bool expired = false;  // the call ended DEADLINE_EXCEEDED
    bool landed = false;   // ... while the stage ran, as far as the client saw
  };

  // RunWithDeadline runs the job with its deadline `budget_ms` after sending
  // it, the probe queued behind it, and checks the outcome.
  DeadlineRun RunWithDeadline(double budget_ms) {
    const StagePoint point = GetParam();
    auto started = std::make_shared<Notification>();
    const Clock::time_point deadline =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double, std::milli>(budget_ms));
    std::unique_ptr<JobCall> job =
        SendJob(deadline, [started](const Received&, grpc::ClientContext*) {
          if (!started->HasBeenNotified()) started->Notify();
        });
    // The job runs on the idle worker: queue the probe behind it. A probe
    // queued only after the deadline would overstate the latency, never
    // understate it.
    EXPECT_TRUE(started->WaitFor());
    std::unique_ptr<Probe> probe = SendProbe();
    EXPECT_TRUE(WaitQueued(1));
    const absl::Status status = job->Wait();
    const std::optional<Clock::time_point> free_at = probe->FirstEventAt();
    EXPECT_THAT(probe->Wait(), IsOk());

    // Where the job was when the deadline passed, as far as the client saw.
    StageWatch watch(point);
    std::optional<StagePoint> where;
    double fraction = 0;
    for (const Received& event : job->events()) {
      if (event.at >= deadline) break;
      watch.Observe(event.progress);
      where = PointOf(point.rpc, event.progress);
      fraction = event.progress.fraction();
    }
    DeadlineRun run;
    // An OK job ran faster than measured and finished first: a miss.
    if (!status.ok()) {
      EXPECT_THAT(status, StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
      run.expired = absl::IsDeadlineExceeded(status);
      EXPECT_TRUE(free_at.has_value()) << "the worker never took the next job";
      if (run.expired && free_at.has_value()) {
        ExpectWorkerFree("deadline", MsBetween(deadline, *free_at), where.value_or(point));
      }
    }
    run.landed = run.expired && watch.seen() && !watch.past();
    if (!run.landed) {
      std::printf("[ missed      ] %s: deadline %.0f ms after sending (%s) passed in %s at %.2f\n",
                  PointName(point).c_str(), budget_ms, status.ok() ? "job done first" : "expired",
                  where ? PointName(*where).c_str() : "no stage", fraction);
    }
    return run;
  }
};

TEST_P(DeadlineInStageTest, IsDeadlineExceededAndFreesTheWorkerWithin100Ms) {
  const StagePoint point = GetParam();
  const WarmUp& warm_up = WarmUpOf(point.rpc);
  ASSERT_THAT(warm_up.status, IsOk());
  std::optional<StageSpan> span = FindSpan(warm_up.spans, point);
  ASSERT_TRUE(span.has_value()) << "the warm-up job never reported " << PointName(point);
  auto too_short = [](const StageSpan& s) {
    return ::testing::Message() << PointName(s.point) << " ran " << s.duration_ms
                                << " ms, too short to place a deadline inside it reliably (needs "
                                << kMinDeadlineStageMs << " ms)";
  };
  if (span->duration_ms < kMinDeadlineStageMs) GTEST_SKIP() << too_short(*span);

  int expired = 0;
  int measured = 0;  // MeasureStage calls, which cancel their job
  bool landed = false;
  for (int attempt = 0; attempt < kDeadlineAttempts && !landed; ++attempt) {
    if (attempt > 0) {
      // The job ran at another pace than in the warm-up: measure again here.
      ++measured;
      span = MeasureStage(point);
      ASSERT_TRUE(span.has_value()) << "the job never reported " << PointName(point);
      if (span->duration_ms < kMinDeadlineStageMs) GTEST_SKIP() << too_short(*span);
    }
    const double budget_ms = std::round(span->start_ms + span->duration_ms / 2);
    const DeadlineRun run = RunWithDeadline(budget_ms);
    expired += run.expired;
    landed = run.landed;
    if (HasFailure() || IsSkipped()) break;
  }
  if (IsSkipped() || HasFailure()) return;

  ASSERT_NO_FATAL_FAILURE(ExpectServerUp());
  ASSERT_TRUE(WaitAllRecorded());
  // Every call that expired is recorded so, never as cancelled (see the
  // top); only the MeasureStage calls cancel.
  EXPECT_EQ(Delta(RequestsSeries(point.rpc, "DEADLINE_EXCEEDED")), expired);
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), expired);
  EXPECT_LE(Delta(RequestsSeries(point.rpc, "CANCELLED")), measured);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")),
            Delta(RequestsSeries(point.rpc, "CANCELLED")));
  if (!landed) {
    GTEST_SKIP() << "none of " << kDeadlineAttempts << " deadlines passed while "
                 << PointName(point) << " ran (the job's pace changed from run to run)";
  }
}

INSTANTIATE_TEST_SUITE_P(EveryStage, DeadlineInStageTest, ::testing::ValuesIn(AllStagePoints()),
                         ParamName);

}  // namespace
}  // namespace blendseg::server
