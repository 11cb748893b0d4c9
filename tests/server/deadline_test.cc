// How the server classifies a call whose client deadline passed, for
// deadlines above a second: BlendSegServer started in-process on 127.0.0.1:0
// (one worker, a metrics endpoint), driven by the reference client, with a
// runner that holds every job until its call is cancelled.
//
// gRPC sends a call's deadline as the time left (grpc-timeout), and its C
// core rounds that up to three significant figures of milliseconds: 1.502 s
// left arrives as 1.51 s, 3.002 s as 3.01 s. The client's own deadline timer
// then ends the call ~8 ms before the server's copy of the deadline passes, and
// the server learns of it as a plain cancellation. These cases check that
// such a call is still recorded DEADLINE_EXCEEDED (requests_total and
// cancellations_total), whether its job was running or still queued, and
// that a client that cancels shortly before its deadline is still recorded
// CANCELLED.
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <ostream>
#include <string>
#include <thread>
#include <utility>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "pipeline/segment.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::CancellationsSeries;
using ::blendseg::testing::HttpGet;
using ::blendseg::testing::HttpResponse;
using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::ParseSamples;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::_;

using SysClock = std::chrono::system_clock;

enum class Rpc { kSegment, kEdit };

const char* RpcName(Rpc rpc) { return rpc == Rpc::kSegment ? "Segment" : "Edit"; }

// HoldingRunner holds every job until its call is cancelled or the server's
// deadline passes (then returns the token's status), and counts the jobs
// that started. The token has no notification: it is polled, as a stage
// polls it.
class HoldingRunner {
 public:
  SegmentRunner runner() {
    return [this](const Mesh&, const SegmentOptions&, const SegmentOutputs&, const MeshLimits&,
                  const RunContext& context) -> absl::StatusOr<SegmentResult> {
      {
        std::lock_guard<std::mutex> lock(mu_);
        ++started_;
        cv_.notify_all();
      }
      const auto give_up = std::chrono::steady_clock::now() + kWaitLimit;
      while (std::chrono::steady_clock::now() < give_up) {
        if (absl::Status s = context.Check(Stage::kRepair); !s.ok()) return s;
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      return absl::InternalError("the test never cancelled the job");
    };
  }

  // WaitStarted waits (bounded) until `n` jobs have started.
  bool WaitStarted(int n) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, kWaitLimit, [this, n] { return started_ >= n; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int started_ = 0;
};

std::string RequestsSeries(Rpc rpc, const char* code) {
  return ::blendseg::testing::RequestsSeries(RpcName(rpc), code);
}

class DeadlineClassificationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.metrics_listen = "127.0.0.1:0";
    config.workers = 1;
    config.max_queue = 2;
    config.shutdown_grace = std::chrono::milliseconds(2000);
    config.max_job_seconds = max_job_seconds_;
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, holding_.runner());
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    client::ConnectionOptions options;
    options.target = absl::StrCat("127.0.0.1:", server_->port());
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    ASSERT_THAT(c, IsOk());
    client_ = *std::move(c);
    ASSERT_THAT(client_->CheckHealth(), IsOk());  // the connection is up before any timing
    before_ = Scrape();
  }

  std::map<std::string, double> Scrape() const {
    absl::StatusOr<HttpResponse> response = HttpGet(server_->metrics_port(), "/metrics");
    if (!response.ok() || response->status != 200) return {};
    return ParseSamples(response->body);
  }

  // How much `series` grew since SetUp.
  double Delta(const std::string& series) const {
    const std::map<std::string, double> now = Scrape();
    const auto at = [](const std::map<std::string, double>& samples, const std::string& name) {
      const auto it = samples.find(name);
      return it == samples.end() ? 0.0 : it->second;
    };
    return at(now, series) - at(before_, series);
  }

  // WaitRecorded waits (bounded) until the server has recorded `n` calls of
  // `rpc` that ended CANCELLED or DEADLINE_EXCEEDED.
  bool WaitRecorded(Rpc rpc, int n) const {
    return PollUntil([&] {
      return Delta(RequestsSeries(rpc, "CANCELLED")) +
                 Delta(RequestsSeries(rpc, "DEADLINE_EXCEEDED")) ==
             n;
    });
  }

  // Call runs one call of `rpc` with `context` (its deadline set by the
  // caller) on a cube and returns its status.
  absl::Status Call(Rpc rpc, grpc::ClientContext* context) {
    if (rpc == Rpc::kSegment) {
      v1::SegmentRequest request;
      *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(2));
      return client_->SegmentWithContext(context, request).status();
    }
    v1::EditRequest request;
    *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(2));
    request.mutable_scale_radius()->set_scale(1.2);
    return client_->EditWithContext(context, request).status();
  }

  std::future<absl::Status> CallAsync(Rpc rpc, grpc::ClientContext* context) {
    return std::async(std::launch::async, [this, rpc, context] { return Call(rpc, context); });
  }

  double max_job_seconds_ = 600;  // ServerConfig::max_job_seconds
  HoldingRunner holding_;  // outlives server_'s jobs
  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<client::Client> client_;
  std::map<std::string, double> before_;
};

struct DeadlineCase {
  Rpc rpc;
  int budget_ms;
};

void PrintTo(const DeadlineCase& c, std::ostream* out) {
  *out << RpcName(c.rpc) << "_" << c.budget_ms << "ms";
}

class RunningJobDeadlineTest : public DeadlineClassificationTest,
                               public ::testing::WithParamInterface<DeadlineCase> {};

TEST_P(RunningJobDeadlineTest, IsRecordedDeadlineExceeded) {
  const DeadlineCase c = GetParam();
  grpc::ClientContext context;
  const SysClock::time_point sent = SysClock::now();
  context.set_deadline(sent + std::chrono::milliseconds(c.budget_ms));
  std::future<absl::Status> call = CallAsync(c.rpc, &context);
  ASSERT_TRUE(holding_.WaitStarted(1));
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(call.get(), StatusIs(absl::StatusCode::kDeadlineExceeded, _));
  EXPECT_GE(SysClock::now() - sent, std::chrono::milliseconds(c.budget_ms));

  ASSERT_TRUE(WaitRecorded(c.rpc, 1)) << "the server never recorded the call";
  EXPECT_EQ(Delta(RequestsSeries(c.rpc, "DEADLINE_EXCEEDED")), 1);
  EXPECT_EQ(Delta(RequestsSeries(c.rpc, "CANCELLED")), 0);
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), 1);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")), 0);
}

// 999 ms is sent as it is (whole milliseconds below a second). The others
// are 2 ms past a 10 ms step, so that whatever the milliseconds between
// setting the deadline and sending the call, gRPC sends 1.51 s and 3.01 s:
// the client's deadline passes ~8 ms before the server's.
INSTANTIATE_TEST_SUITE_P(Budgets, RunningJobDeadlineTest,
                         ::testing::Values(DeadlineCase{Rpc::kSegment, 999},
                                           DeadlineCase{Rpc::kSegment, 1502},
                                           DeadlineCase{Rpc::kSegment, 3002},
                                           DeadlineCase{Rpc::kEdit, 1502}),
                         [](const ::testing::TestParamInfo<DeadlineCase>& info) {
                           return absl::StrCat(RpcName(info.param.rpc), "_",
                                               info.param.budget_ms, "ms");
                         });

TEST_F(DeadlineClassificationTest, QueuedJobWhoseClientDeadlinePassedIsDeadlineExceeded) {
  // The first call holds the only worker; the second waits behind it.
  grpc::ClientContext holder;
  holder.set_deadline(SysClock::now() + kWaitLimit);
  std::future<absl::Status> held = CallAsync(Rpc::kSegment, &holder);
  ASSERT_TRUE(holding_.WaitStarted(1));
  grpc::ClientContext queued;
  queued.set_deadline(SysClock::now() + std::chrono::milliseconds(1502));
  EXPECT_THAT(Call(Rpc::kSegment, &queued), StatusIs(absl::StatusCode::kDeadlineExceeded, _));

  // Free the worker at once, before the server's copy of the deadline
  // passes: the queued job is then dropped as a cancelled one.
  holder.TryCancel();
  ASSERT_EQ(held.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(held.get(), StatusIs(absl::StatusCode::kCancelled, _));

  ASSERT_TRUE(WaitRecorded(Rpc::kSegment, 2)) << "the server never recorded both calls";
  EXPECT_EQ(Delta(RequestsSeries(Rpc::kSegment, "CANCELLED")), 1);
  EXPECT_EQ(Delta(RequestsSeries(Rpc::kSegment, "DEADLINE_EXCEEDED")), 1);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")), 1);
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), 1);
}

TEST_F(DeadlineClassificationTest, CancelShortlyBeforeTheDeadlineStaysCancelled) {
  grpc::ClientContext context;
  const SysClock::time_point sent = SysClock::now();
  context.set_deadline(sent + std::chrono::milliseconds(3000));
  std::future<absl::Status> call = CallAsync(Rpc::kSegment, &context);
  ASSERT_TRUE(holding_.WaitStarted(1));
  // 200 ms before the deadline: well outside the 30 ms that gRPC's rounding
  // of a 3 s timeout can account for. The scenario needs the cancel at that
  // time, so this wait is on the clock.
  std::this_thread::sleep_until(sent + std::chrono::milliseconds(2800));
  context.TryCancel();
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(call.get(), StatusIs(absl::StatusCode::kCancelled, _));

  ASSERT_TRUE(WaitRecorded(Rpc::kSegment, 1)) << "the server never recorded the call";
  EXPECT_EQ(Delta(RequestsSeries(Rpc::kSegment, "CANCELLED")), 1);
  EXPECT_EQ(Delta(RequestsSeries(Rpc::kSegment, "DEADLINE_EXCEEDED")), 0);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")), 1);
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), 0);
}

// The server's own limit: with max_job_seconds = 1, calls whose client set
// no deadline end DEADLINE_EXCEEDED about a second after they arrived,
// running or queued, and the message names the limit.
class MaxJobTimeTest : public DeadlineClassificationTest {
 protected:
  MaxJobTimeTest() { max_job_seconds_ = 1; }
};

// How late after the limit a call may end: the holding runner polls every
// millisecond; the rest is the trip back and a loaded machine.
constexpr auto kMaxJobSlack = std::chrono::milliseconds(500);

TEST_F(MaxJobTimeTest, ACallWithoutDeadlineEndsDeadlineExceededAtTheLimit) {
  for (Rpc rpc : {Rpc::kSegment, Rpc::kEdit}) {
    SCOPED_TRACE(RpcName(rpc));
    grpc::ClientContext context;  // no deadline
    const SysClock::time_point sent = SysClock::now();
    const absl::Status status = Call(rpc, &context);
    const auto took = SysClock::now() - sent;
    EXPECT_THAT(status, StatusIs(absl::StatusCode::kDeadlineExceeded,
                                 ::testing::HasSubstr("the server's maximum job time (1 s) passed")));
    EXPECT_GE(took, std::chrono::milliseconds(1000));
    EXPECT_LE(took, std::chrono::milliseconds(1000) + kMaxJobSlack);
    ASSERT_TRUE(WaitRecorded(rpc, 1)) << "the server never recorded the call";
    EXPECT_EQ(Delta(RequestsSeries(rpc, "DEADLINE_EXCEEDED")), 1);
  }
  EXPECT_EQ(Delta(CancellationsSeries("deadline_exceeded")), 2);
  EXPECT_EQ(Delta(CancellationsSeries("cancelled")), 0);
}

TEST_F(MaxJobTimeTest, AQueuedCallEndsAtTheLimitToo) {
  // The first call holds the only worker until its limit; the second, sent
  // 300 ms later, waits behind it and reaches its own limit 300 ms after.
  grpc::ClientContext first, second;  // no deadlines
  const SysClock::time_point sent = SysClock::now();
  std::future<absl::Status> held = CallAsync(Rpc::kSegment, &first);
  ASSERT_TRUE(holding_.WaitStarted(1));
  std::this_thread::sleep_until(sent + std::chrono::milliseconds(300));
  const absl::Status queued = Call(Rpc::kSegment, &second);
  const auto took = SysClock::now() - sent;
  EXPECT_THAT(queued, StatusIs(absl::StatusCode::kDeadlineExceeded,
                               ::testing::HasSubstr("maximum job time (1 s) passed")));
  EXPECT_GE(took, std::chrono::milliseconds(1300));
  EXPECT_LE(took, std::chrono::milliseconds(1300) + kMaxJobSlack);
  ASSERT_EQ(held.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(held.get(), StatusIs(absl::StatusCode::kDeadlineExceeded,
                                   ::testing::HasSubstr("maximum job time (1 s) passed")));
  ASSERT_TRUE(WaitRecorded(Rpc::kSegment, 2)) << "the server never recorded both calls";
  EXPECT_EQ(Delta(RequestsSeries(Rpc::kSegment, "DEADLINE_EXCEEDED")), 2);
}

TEST_F(MaxJobTimeTest, AnEarlierClientDeadlineStaysTheClients) {
  grpc::ClientContext context;
  context.set_deadline(SysClock::now() + std::chrono::milliseconds(502));
  const absl::Status status = Call(Rpc::kSegment, &context);
  EXPECT_THAT(status, StatusIs(absl::StatusCode::kDeadlineExceeded, _));
  EXPECT_THAT(std::string(status.message()), ::testing::Not(::testing::HasSubstr("maximum")));
}

TEST_F(MaxJobTimeTest, GetServerInfoReportsTheLimit) {
  absl::StatusOr<v1::GetServerInfoResponse> info = client_->GetServerInfo();
  ASSERT_THAT(info, IsOk());
  EXPECT_EQ(info->limits().max_job_seconds(), 1);
  // The other limits a client may plan with: the vertex limit defaults to 3x
  // the face limit.
  EXPECT_EQ(info->limits().max_vertices(), 3 * info->limits().max_faces());
}

TEST(MaxJobTimeConfigTest, ANonPositiveLimitIsRefused) {
  for (double seconds : {0.0, -1.0, std::nan("")}) {
    ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.max_job_seconds = seconds;
    EXPECT_THAT(BlendSegServer::Start(config),
                StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("max_job_seconds")));
  }
}

}  // namespace
}  // namespace blendseg::server
