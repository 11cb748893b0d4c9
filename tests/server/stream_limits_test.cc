// Loopback tests of what one client can make the server hold: a call whose
// client stops reading keeps its memory reservation while its result waits
// and is cancelled after the server's max write stall, a connection gets
// no more concurrent streams than the server's cap, and the call of a peer
// that stops answering is cancelled by the server's keepalive.
#include <atomic>
#include <chrono>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "blendseg/v1/blendseg.grpc.pb.h"
#include "client.h"
#include "pipeline/segment.h"
#include "server/counting_proxy.h"
#include "server/memory_guard.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/loopback.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::RequestsSeries;
using ::blendseg::testing::SampleOf;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::_;

using Clock = std::chrono::steady_clock;

constexpr char kReservedSeries[] = "blendseg_memory_reserved_bytes";

ServerConfig LoopbackConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.metrics_listen = "127.0.0.1:0";
  config.shutdown_grace = std::chrono::milliseconds(2000);
  return config;
}

std::unique_ptr<BlendSegServer> StartServer(const ServerConfig& config, SegmentRunner runner) {
  absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
      BlendSegServer::Start(config, std::move(runner));
  EXPECT_THAT(server, IsOk());
  return server.ok() ? *std::move(server) : nullptr;
}

std::unique_ptr<client::Client> Connect(int port) {
  absl::StatusOr<std::unique_ptr<client::Client>> c =
      ::blendseg::testing::ConnectTo(absl::StrCat("127.0.0.1:", port));
  EXPECT_THAT(c, IsOk());
  return c.ok() ? *std::move(c) : nullptr;
}

// ---------------------------------------------------------------------------
// A client that never reads.

// 49,152 faces with curvature asked for: a result part of ~450 KB, far more
// than the 64 KiB window of a client without BDP probing.
constexpr int kBigCubeN = 64;

v1::SegmentRequest BigRequest() {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(kBigCubeN));
  request.mutable_content()->set_face_curvature(true);
  return request;
}

// ReturnCountingRunner runs the real pipeline and counts the calls that
// returned.
SegmentRunner ReturnCountingRunner(std::shared_ptr<std::atomic<int>> returned) {
  return [returned](const Mesh& mesh, const SegmentOptions& options,
                    const SegmentOutputs& outputs, const MeshLimits& limits,
                    const RunContext& context) {
    absl::StatusOr<SegmentResult> result = RunSegmentation(mesh, options, outputs, limits, context);
    returned->fetch_add(1);
    return result;
  };
}

TEST(WriteStallTest, ClientThatNeverReadsHoldsItsReservationUntilTheStallLimitCancelsIt) {
  constexpr auto kStall = std::chrono::milliseconds(1500);
  const Mesh cube = MakeSubdividedCube(kBigCubeN);
  const uint64_t job_bytes = EstimateJobBytes(JobSize{cube.num_faces(), cube.num_vertices()});
  ServerConfig config = LoopbackConfig();
  config.workers = 1;
  config.max_write_stall = kStall;
  // One job fits, two do not.
  config.max_memory_bytes = job_bytes + job_bytes / 2;
  auto returned = std::make_shared<std::atomic<int>>(0);
  std::unique_ptr<BlendSegServer> server = StartServer(config, ReturnCountingRunner(returned));
  ASSERT_NE(server, nullptr);
  const int metrics = server->metrics_port();
  const v1::SegmentRequest request = BigRequest();

  // The client's window stays at 64 KiB and it never calls Read.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 65536);
  args.SetMaxReceiveMessageSize(-1);
  std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
      grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", server->port()),
                                grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext stalled_context;
  stalled_context.set_deadline(std::chrono::system_clock::now() + 3 * kWaitLimit);
  std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> stalled =
      stub->Segment(&stalled_context, request);

  ASSERT_TRUE(PollUntil([&] { return returned->load() == 1; }));
  const Clock::time_point job_returned = Clock::now();
  // The job has posted its result (well under the stall limit), which waits
  // for the client: the reservation is still held, and a second job that
  // would not fit beside it is refused.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(SampleOf(metrics, kReservedSeries), static_cast<double>(job_bytes));
  std::unique_ptr<client::Client> reader = Connect(server->port());
  ASSERT_NE(reader, nullptr);
  EXPECT_THAT(reader->Segment(request), StatusIs(absl::StatusCode::kResourceExhausted, _));
  EXPECT_EQ(returned->load(), 1);

  // After the stall limit the call is cancelled and its reservation freed.
  ASSERT_TRUE(PollUntil([&] { return SampleOf(metrics, kReservedSeries) == 0; }));
  const double freed_after_ms =
      std::chrono::duration<double, std::milli>(Clock::now() - job_returned).count();
  EXPECT_GE(freed_after_ms, 0.9 * kStall.count());
  EXPECT_LT(freed_after_ms, kStall.count() + 3000);
  EXPECT_TRUE(PollUntil(
      [&] { return SampleOf(metrics, RequestsSeries("Segment", "CANCELLED")) == 1; }));
  std::printf("reservation freed %.0f ms after the job returned (stall limit %lld ms)\n",
              freed_after_ms, static_cast<long long>(kStall.count()));

  // The client that stalled finds its call cancelled.
  v1::SegmentResponse response;
  while (stalled->Read(&response)) {
  }
  EXPECT_EQ(stalled->Finish().error_code(), grpc::StatusCode::CANCELLED);

  // And the next call is served.
  EXPECT_THAT(reader->Segment(request), IsOk());
  EXPECT_EQ(SampleOf(metrics, RequestsSeries("Segment", "OK")), 1);
}

TEST(WriteStallTest, ReadingClientIsNotCancelledByTheStallLimit) {
  ServerConfig config = LoopbackConfig();
  config.workers = 1;
  config.max_write_stall = std::chrono::milliseconds(200);
  auto returned = std::make_shared<std::atomic<int>>(0);
  std::unique_ptr<BlendSegServer> server = StartServer(config, ReturnCountingRunner(returned));
  ASSERT_NE(server, nullptr);
  std::unique_ptr<client::Client> c = Connect(server->port());
  ASSERT_NE(c, nullptr);
  // Several MB of parts over a 4 MiB part size: many writes, each taken at
  // once by a reading client.
  for (int i = 0; i < 2; ++i) EXPECT_THAT(c->Segment(BigRequest()), IsOk());
}

TEST(WriteStallTest, NegativeLimitIsInvalidArgument) {
  ServerConfig config = LoopbackConfig();
  config.max_write_stall = std::chrono::milliseconds(-1);
  EXPECT_THAT(BlendSegServer::Start(config),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("max_write_stall")));
}

// ---------------------------------------------------------------------------
// Concurrent streams per connection.

// HoldingRunner counts the calls that started, holds each until Release()
// (or its cancellation, which it counts), then runs the real pipeline.
struct HoldingRunner {
  std::shared_ptr<std::atomic<int>> started = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<int>> cancelled = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<bool>> released = std::make_shared<std::atomic<bool>>(false);

  SegmentRunner runner() const {
    return [started = started, cancelled = cancelled, released = released](
               const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
               const MeshLimits& limits, const RunContext& context) {
      started->fetch_add(1);
      while (!released->load() && !context.cancel->IsCancelled()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      if (context.cancel->IsCancelled()) cancelled->fetch_add(1);
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }
};

TEST(ConcurrentStreamsTest, StreamsAboveTheCapWaitOnTheClientUntilOneEnds) {
  ServerConfig config = LoopbackConfig();
  config.workers = 3;
  config.max_concurrent_streams = 2;
  HoldingRunner holding;
  std::unique_ptr<BlendSegServer> server = StartServer(config, holding.runner());
  ASSERT_NE(server, nullptr);
  std::unique_ptr<client::Client> c = Connect(server->port());  // one connection
  ASSERT_NE(c, nullptr);
  ASSERT_THAT(c->CheckHealth(), IsOk());
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));

  std::vector<std::future<absl::Status>> calls;
  for (int i = 0; i < 3; ++i) {
    calls.push_back(std::async(std::launch::async, [&c, &request] {
      return c->Segment(request).status();
    }));
  }
  ASSERT_TRUE(PollUntil([&] { return holding.started->load() == 2; }));
  // A worker is free, but the third stream is not opened while two are.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(holding.started->load(), 2);
  EXPECT_EQ(SampleOf(server->metrics_port(), "blendseg_jobs_running"), 2);

  holding.released->store(true);
  for (std::future<absl::Status>& call : calls) {
    ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
    EXPECT_THAT(call.get(), IsOk());
  }
  EXPECT_EQ(holding.started->load(), 3);
}

// ---------------------------------------------------------------------------
// A peer that is gone without closing its connection.

TEST(KeepaliveTest, CallOfAPeerThatStopsAnsweringIsCancelledAfterTheKeepaliveTimeout) {
  constexpr auto kKeepalive = std::chrono::milliseconds(400);
  ServerConfig config = LoopbackConfig();
  config.workers = 1;
  config.keepalive_time = kKeepalive;
  config.keepalive_timeout = kKeepalive;
  HoldingRunner holding;
  std::unique_ptr<BlendSegServer> server = StartServer(config, holding.runner());
  ASSERT_NE(server, nullptr);
  blendseg::testing::CountingProxy proxy(server->port());
  ASSERT_GT(proxy.port(), 0);
  // The client keeps quiet (no client keepalive): only the server can find
  // out that it is gone.
  std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", proxy.port()),
                          grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + 3 * kWaitLimit);
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
  std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> reader =
      stub->Segment(&context, request);
  ASSERT_TRUE(PollUntil([&] { return holding.started->load() == 1; }));
  // Several keepalive rounds are answered while the job is held...
  std::this_thread::sleep_for(4 * kKeepalive);
  EXPECT_EQ(holding.cancelled->load(), 0);
  // ...then the peer is gone: the next ping goes unanswered and the server
  // closes the connection, which cancels the call and frees the worker.
  proxy.Freeze();
  const Clock::time_point frozen = Clock::now();
  ASSERT_TRUE(PollUntil([&] { return holding.cancelled->load() == 1; }));
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - frozen).count();
  EXPECT_LT(ms, 2 * (kKeepalive + kKeepalive).count() + 2000);
  std::printf("call of the frozen peer cancelled %.0f ms after the freeze (keepalive %lld + "
              "%lld ms)\n",
              ms, static_cast<long long>(kKeepalive.count()),
              static_cast<long long>(kKeepalive.count()));
  context.TryCancel();
}

TEST(ConcurrentStreamsTest, CapBelowOneIsInvalidArgument) {
  ServerConfig config = LoopbackConfig();
  config.max_concurrent_streams = 0;
  EXPECT_THAT(BlendSegServer::Start(config),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       ::testing::HasSubstr("max_concurrent_streams")));
}

}  // namespace
}  // namespace blendseg::server
