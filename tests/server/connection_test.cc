// Connection management over loopback: --max-connection-age-ms sends a
// GOAWAY that makes clients reconnect (and so re-resolve and rebalance),
// without cutting the calls in flight unless a grace period is set; and the
// client's round_robin policy spreads calls over every address of a target.
#include <atomic>
#include <chrono>
#include <future>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "pipeline/segment.h"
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
using ::testing::_;

ServerConfig LoopbackConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 1;
  config.max_queue = 2;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  return config;
}

v1::SegmentRequest CubeRequest() {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(2));
  return request;
}

// HeldRunner reports that it started, then holds its call until released
// (or cancelled, polling the token as a stage does), then runs the real
// pipeline.
struct HeldRunner {
  Notification started;
  Notification release;

  SegmentRunner runner() {
    return [this](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                  const MeshLimits& limits,
                  const RunContext& context) -> absl::StatusOr<SegmentResult> {
      started.Notify();
      const auto give_up = std::chrono::steady_clock::now() + kWaitLimit;
      while (!release.WaitFor(std::chrono::milliseconds(2))) {
        if (absl::Status s = context.Check(Stage::kRepair); !s.ok()) return s;
        if (std::chrono::steady_clock::now() >= give_up) {
          return absl::InternalError("the test never released the call");
        }
      }
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }
};

// WaitUntilNotReady blocks until `channel` leaves READY (the server's
// GOAWAY arrived); false after kWaitLimit.
bool WaitUntilNotReady(grpc::Channel& channel) {
  const auto deadline = std::chrono::system_clock::now() + kWaitLimit;
  grpc_connectivity_state state = channel.GetState(false);
  while (state == GRPC_CHANNEL_READY) {
    if (!channel.WaitForStateChange(state, deadline)) return false;
    state = channel.GetState(false);
  }
  return true;
}

class ConnectionAgeTest : public ::testing::Test {
 protected:
  void Start(const ServerConfig& config, SegmentRunner runner = nullptr) {
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, std::move(runner));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    channel_ = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                   grpc::InsecureChannelCredentials());
    stub_ = v1::BlendSegService::NewStub(channel_);
  }

  grpc::Status GetServerInfo() {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    v1::GetServerInfoResponse response;
    return stub_->GetServerInfo(&context, v1::GetServerInfoRequest(), &response);
  }

  // Segment runs a whole Segment stream and returns its status.
  grpc::Status Segment() {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> reader =
        stub_->Segment(&context, CubeRequest());
    v1::SegmentResponse response;
    while (reader->Read(&response)) {
    }
    return reader->Finish();
  }

  HeldRunner held_;  // declared before server_, so that it outlives the server's jobs
  std::unique_ptr<BlendSegServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::BlendSegService::Stub> stub_;
};

TEST_F(ConnectionAgeTest, OldConnectionIsClosedAndTheClientReconnects) {
  ServerConfig config = LoopbackConfig();
  config.max_connection_age = std::chrono::milliseconds(300);
  ASSERT_NO_FATAL_FAILURE(Start(config));
  ASSERT_TRUE(GetServerInfo().ok());
  ASSERT_EQ(channel_->GetState(false), GRPC_CHANNEL_READY);
  // Without the age limit an idle loopback connection stays READY for
  // good; with it the server's GOAWAY ends it within ~330 ms.
  EXPECT_TRUE(WaitUntilNotReady(*channel_));
  EXPECT_TRUE(GetServerInfo().ok());
  EXPECT_EQ(channel_->GetState(false), GRPC_CHANNEL_READY);
}

TEST_F(ConnectionAgeTest, CallInFlightOutlivesTheAgeWithoutAGracePeriod) {
  ServerConfig config = LoopbackConfig();
  config.max_connection_age = std::chrono::milliseconds(200);
  ASSERT_NO_FATAL_FAILURE(Start(config, held_.runner()));
  std::future<grpc::Status> call = std::async(std::launch::async, [this] { return Segment(); });
  ASSERT_TRUE(held_.started.WaitFor());
  // The GOAWAY came while the call runs; the call still ends normally.
  EXPECT_TRUE(WaitUntilNotReady(*channel_));
  held_.release.Notify();
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  const grpc::Status status = call.get();
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST_F(ConnectionAgeTest, GracePeriodBoundsTheCallsInFlight) {
  ServerConfig config = LoopbackConfig();
  config.max_connection_age = std::chrono::milliseconds(200);
  config.max_connection_age_grace = std::chrono::milliseconds(100);
  ASSERT_NO_FATAL_FAILURE(Start(config, held_.runner()));
  // Never released: only the grace period can end this call.
  std::future<grpc::Status> call = std::async(std::launch::async, [this] { return Segment(); });
  ASSERT_TRUE(held_.started.WaitFor());
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_EQ(call.get().error_code(), grpc::StatusCode::UNAVAILABLE);
  held_.release.Notify();
}

TEST(ConnectionAgeConfigTest, OutOfRangeValuesAreInvalidArgument) {
  ServerConfig negative = LoopbackConfig();
  negative.max_connection_age = std::chrono::milliseconds(-1);
  EXPECT_THAT(BlendSegServer::Start(negative),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       ::testing::HasSubstr("max_connection_age")));
  ServerConfig huge_grace = LoopbackConfig();
  huge_grace.max_connection_age = std::chrono::milliseconds(1000);
  huge_grace.max_connection_age_grace = std::chrono::milliseconds(int64_t{1} << 40);
  EXPECT_THAT(BlendSegServer::Start(huge_grace),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       ::testing::HasSubstr("max_connection_age_grace")));
}

// ---------------------------------------------------------------------------
// Client-side load balancing.

// CountingRunner runs the real pipeline and counts the calls of one server.
SegmentRunner CountingRunner(std::shared_ptr<std::atomic<int>> calls) {
  return [calls](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                 const MeshLimits& limits, const RunContext& context) {
    calls->fetch_add(1);
    return RunSegmentation(mesh, options, outputs, limits, context);
  };
}

class LoadBalancingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (int i = 0; i < 2; ++i) {
      calls_[i] = std::make_shared<std::atomic<int>>(0);
      absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
          BlendSegServer::Start(LoopbackConfig(), CountingRunner(calls_[i]));
      ASSERT_THAT(server, IsOk());
      servers_[i] = *std::move(server);
    }
  }

  // Both servers as one target of two addresses.
  std::string BothServers() const {
    return absl::StrCat("ipv4:127.0.0.1:", servers_[0]->port(), ",127.0.0.1:",
                        servers_[1]->port());
  }

  std::unique_ptr<client::Client> Connect(const std::string& target, const std::string& lb) {
    client::ConnectionOptions options;
    options.target = target;
    options.lb_policy = lb;
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    EXPECT_THAT(c, IsOk());
    return c.ok() ? *std::move(c) : nullptr;
  }

  std::shared_ptr<std::atomic<int>> calls_[2];
  std::unique_ptr<BlendSegServer> servers_[2];
};

TEST_F(LoadBalancingTest, RoundRobinSpreadsCallsOverEveryAddress) {
  std::unique_ptr<client::Client> c = Connect(BothServers(), "round_robin");
  ASSERT_NE(c, nullptr);
  // round_robin picks among the connected addresses; the second may connect
  // a moment after the first, so go on until both served (bounded).
  int sent = 0;
  while ((calls_[0]->load() == 0 || calls_[1]->load() == 0) && sent < 100) {
    ASSERT_THAT(c->Segment(CubeRequest()), IsOk());
    ++sent;
  }
  EXPECT_GT(calls_[0]->load(), 0);
  EXPECT_GT(calls_[1]->load(), 0);
  // Once both are connected the calls alternate.
  const int before[2] = {calls_[0]->load(), calls_[1]->load()};
  for (int i = 0; i < 6; ++i) ASSERT_THAT(c->Segment(CubeRequest()), IsOk());
  EXPECT_EQ(calls_[0]->load() - before[0], 3);
  EXPECT_EQ(calls_[1]->load() - before[1], 3);
}

TEST_F(LoadBalancingTest, PickFirstSendsEveryCallToOneAddress) {
  std::unique_ptr<client::Client> c = Connect(BothServers(), "pick_first");
  ASSERT_NE(c, nullptr);
  for (int i = 0; i < 6; ++i) ASSERT_THAT(c->Segment(CubeRequest()), IsOk());
  EXPECT_EQ(calls_[0]->load() + calls_[1]->load(), 6);
  EXPECT_TRUE(calls_[0]->load() == 0 || calls_[1]->load() == 0);
}

TEST_F(LoadBalancingTest, DnsTargetWithRoundRobinReachesTheServer) {
  std::unique_ptr<client::Client> c =
      Connect(absl::StrCat("dns:///localhost:", servers_[0]->port()), "round_robin");
  ASSERT_NE(c, nullptr);
  EXPECT_THAT(c->Segment(CubeRequest()), IsOk());
  EXPECT_EQ(calls_[0]->load(), 1);
}

}  // namespace
}  // namespace blendseg::server
