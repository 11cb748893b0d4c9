// Options and meshes that make a stage long must not make it deaf:
// BlendSegServer started in-process on 127.0.0.1:0 with the real pipeline
// and one worker, driven by the reference client's connection library. A
// Segment job whose mesh and options make one stage run for minutes (each
// case below) is stopped there, by its deadline or by the client's cancel,
// and the worker must take the next job within 100 ms.
//
// The worker-free latency is observed as in stage_cancel_test: a probe call
// (a Segment of a small cube), queued behind the job before the deadline or
// the cancel, gets its first progress event the moment the worker takes it.
// The time from the deadline (or the TryCancel) to that event bounds the time
// the job kept the worker from above.
//
// Before the curvature gathers polled the token themselves, a neighbourhood
// of the whole part kept the worker for one slice of ParallelFor (1/20 of
// the faces, each gathering the whole mesh): 79 s on boss_plate_250k with
// curvature.neighbourhood_radius = 1e300 and a 3 s deadline, and seconds on
// the fan below with the default radius.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::Notification;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;

using Clock = std::chrono::steady_clock;

constexpr double kWorkerFreeBoundMs = 100;

double MsBetween(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

std::chrono::system_clock::time_point SystemTime(Clock::time_point t) {
  return std::chrono::system_clock::now() +
         std::chrono::duration_cast<std::chrono::system_clock::duration>(t - Clock::now());
}

// A disc of radius 50 triangulated as one fan of `n` slivers around its
// centre, as CAD tessellators triangulate a planar face: the median edge is
// a spoke, so at the default radius (2.5 median edges) every face's
// neighbourhood is the whole fan (O(n^2) gathering: hours for 100k faces).
v1::Mesh Fan(int n) {
  Mesh mesh;
  mesh.positions.emplace_back(0, 0, 0);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    mesh.positions.emplace_back(50 * std::cos(a), 50 * std::sin(a), 0);
  }
  for (int i = 0; i < n; ++i) mesh.faces.push_back({0, 1 + i, 1 + (i + 1) % n});
  return ToRawMesh(mesh);
}

struct OptionCase {
  const char* name;
  v1::Stage stage;  // the stage the mesh and options make long
  std::function<v1::Mesh()> mesh;
  std::function<void(v1::SegmentOptions*)> set;
};

void PrintTo(const OptionCase& c, std::ostream* out) { *out << c.name; }

const OptionCase kCases[] = {
    {"FanOfSliversDefaultRadius", v1::STAGE_CURVATURE, [] { return Fan(100000); },
     [](v1::SegmentOptions*) {}},
    // The largest radius the server takes, on the same fan.
    {"FanOfSliversLargestRadius", v1::STAGE_CURVATURE, [] { return Fan(100000); },
     [](v1::SegmentOptions* o) { o->mutable_curvature()->set_neighbourhood_radius(10); }},
};

class OptionCancelTest : public ::testing::TestWithParam<OptionCase> {
 protected:
  static void SetUpTestSuite() {
    ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.workers = 1;
    config.max_queue = 4;
    config.shutdown_grace = std::chrono::milliseconds(0);
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server = BlendSegServer::Start(config);
    ASSERT_THAT(server, IsOk());
    server_ = server->release();
    client::ConnectionOptions options;
    options.target = absl::StrCat("127.0.0.1:", server_->port());
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    ASSERT_THAT(c, IsOk());
    client_ = c->release();
    ASSERT_THAT(client_->CheckHealth(), IsOk());
  }
  static void TearDownTestSuite() {
    delete client_;
    client_ = nullptr;
    if (server_ != nullptr) server_->Shutdown();
    delete server_;
    server_ = nullptr;
  }

  // A probe call: its first progress event's arrival time is when the
  // worker took it.
  struct Probe {
    grpc::ClientContext context;
    std::mutex mu;
    std::optional<Clock::time_point> first_event;
    std::future<absl::Status> done;
  };
  std::unique_ptr<Probe> SendProbe() {
    auto probe = std::make_unique<Probe>();
    probe->context.set_deadline(SystemTime(Clock::now() + kWaitLimit));
    Probe* p = probe.get();
    probe->done = std::async(std::launch::async, [p] {
      v1::SegmentRequest request;
      *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
      return client_
          ->SegmentWithContext(&p->context, request,
                               [p](const v1::Progress&) {
                                 std::lock_guard<std::mutex> lock(p->mu);
                                 if (!p->first_event) p->first_event = Clock::now();
                               })
          .status();
    });
    return probe;
  }

  // RunJob sends the case's job with `deadline`; `on_stage` is called (on
  // the call's thread) with the call's context at the first progress event
  // of the case's stage. A probe is queued behind the job once it runs.
  // Returns the job's status and the probe's first event time.
  struct Outcome {
    absl::Status status;
    std::optional<Clock::time_point> probe_first_event;
  };
  Outcome RunJob(Clock::time_point deadline,
                 const std::function<void(grpc::ClientContext*)>& on_stage) {
    const OptionCase& c = GetParam();
    v1::SegmentRequest request;
    *request.mutable_mesh() = c.mesh();
    c.set(request.mutable_options());
    grpc::ClientContext context;
    context.set_deadline(SystemTime(deadline));
    Notification running;
    bool stage_seen = false;
    std::future<absl::Status> job = std::async(std::launch::async, [&] {
      return client_
          ->SegmentWithContext(&context, request,
                               [&](const v1::Progress& progress) {
                                 if (!running.HasBeenNotified()) running.Notify();
                                 if (!stage_seen && progress.stage() == c.stage) {
                                   stage_seen = true;
                                   if (on_stage) on_stage(&context);
                                 }
                               })
          .status();
    });
    Outcome out;
    if (!running.WaitFor()) {
      context.TryCancel();
      out.status = absl::UnknownError("the job never started");
      job.wait();
      return out;
    }
    std::unique_ptr<Probe> probe = SendProbe();
    if (job.wait_for(kWaitLimit) != std::future_status::ready) {
      context.TryCancel();
      job.wait();
      out.status = absl::UnknownError("the job did not end");
    } else {
      out.status = job.get();
    }
    EXPECT_THAT(probe->done.get(), IsOk());
    std::lock_guard<std::mutex> lock(probe->mu);
    out.probe_first_event = probe->first_event;
    EXPECT_TRUE(stage_seen) << "the job never reached its long stage";
    return out;
  }

  void ExpectWorkerFree(const char* what, double ms) {
    std::printf("[ worker free ] %-8s %-34s %7.1f ms\n", what, GetParam().name, ms);
    RecordProperty(absl::StrCat(what, "_worker_free_ms"), absl::StrCat(ms));
    EXPECT_LE(ms, kWorkerFreeBoundMs) << "the job kept the worker " << ms << " ms after the "
                                      << what;
  }

  static BlendSegServer* server_;
  static client::Client* client_;
};

BlendSegServer* OptionCancelTest::server_ = nullptr;
client::Client* OptionCancelTest::client_ = nullptr;

TEST_P(OptionCancelTest, DeadlineInTheLongStageFreesTheWorkerWithin100Ms) {
  // Decode and repair of this mesh take well under a second; the long stage
  // runs for minutes.
  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(2500);
  const Outcome outcome = RunJob(deadline, nullptr);
  ASSERT_THAT(outcome.status, StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
  ASSERT_TRUE(outcome.probe_first_event.has_value()) << "the worker never took the next job";
  ExpectWorkerFree("deadline", MsBetween(deadline, *outcome.probe_first_event));
}

TEST_P(OptionCancelTest, CancelInTheLongStageFreesTheWorkerWithin100Ms) {
  // Cancel 300 ms into the stage, once its gathering is under way.
  Clock::time_point cancel_at;
  const Outcome outcome =
      RunJob(Clock::now() + kWaitLimit, [&cancel_at](grpc::ClientContext* context) {
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        cancel_at = Clock::now();
        context->TryCancel();
      });
  ASSERT_THAT(outcome.status, StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  ASSERT_TRUE(outcome.probe_first_event.has_value()) << "the worker never took the next job";
  ExpectWorkerFree("cancel", MsBetween(cancel_at, *outcome.probe_first_event));
}

INSTANTIATE_TEST_SUITE_P(ExtremeOptions, OptionCancelTest, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<OptionCase>& info) {
                           return std::string(info.param.name);
                         });

}  // namespace
}  // namespace blendseg::server
