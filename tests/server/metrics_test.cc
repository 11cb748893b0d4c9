// The Prometheus endpoint over loopback HTTP: BlendSegServer started with
// metrics_listen 127.0.0.1:0, driven by the reference client, and scraped
// with a plain HTTP/1.0 GET after real calls.
#include <chrono>
#include <future>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <utility>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "pipeline/segment.h"
#include "server/metrics.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::HttpGet;
using ::blendseg::testing::HttpResponse;
using ::blendseg::testing::IsOk;
using ::blendseg::testing::ParseSamples;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::Notification;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::_;
using ::testing::HasSubstr;

v1::SegmentRequest CubeRequest(int n = 3) {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(n));
  return request;
}

// HoldingRunner holds every call until Release() (or its cancellation),
// then runs the real pipeline. Counts the calls that started.
class HoldingRunner {
 public:
  SegmentRunner runner() {
    return [this](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                  const MeshLimits& limits,
                  const RunContext& context) -> absl::StatusOr<SegmentResult> {
      started_.fetch_add(1);
      first_started_.Notify();
      const auto give_up = std::chrono::steady_clock::now() + kWaitLimit;
      while (!release_.WaitFor(std::chrono::milliseconds(2))) {
        if (absl::Status s = context.Check(Stage::kRepair); !s.ok()) return s;
        if (std::chrono::steady_clock::now() >= give_up) {
          return absl::InternalError("the test never released the call");
        }
      }
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }
  bool WaitFirstStarted() const { return first_started_.WaitFor(); }
  void Release() { release_.Notify(); }
  int started() const { return started_.load(); }

 private:
  std::atomic<int> started_{0};
  Notification first_started_;
  Notification release_;
};

ServerConfig MetricsConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.metrics_listen = "127.0.0.1:0";
  config.workers = 1;
  config.max_queue = 1;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  return config;
}

class MetricsTest : public ::testing::Test {
 protected:
  void Start(const ServerConfig& config, SegmentRunner runner = nullptr) {
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, std::move(runner));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    ASSERT_GT(server_->metrics_port(), 0);
    client::ConnectionOptions options;
    options.target = absl::StrCat("127.0.0.1:", server_->port());
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    ASSERT_THAT(c, IsOk());
    client_ = *std::move(c);
  }

  // Scrape returns /metrics as samples (empty on failure, after a test
  // failure).
  std::map<std::string, double> Scrape() {
    absl::StatusOr<HttpResponse> response = HttpGet(server_->metrics_port(), "/metrics");
    EXPECT_THAT(response, IsOk());
    if (!response.ok()) return {};
    EXPECT_EQ(response->status, 200);
    return ParseSamples(response->body);
  }

  // Value of one series, -1 when absent.
  double Sample(const std::string& series) {
    const std::map<std::string, double> samples = Scrape();
    const auto it = samples.find(series);
    return it == samples.end() ? -1 : it->second;
  }

  HoldingRunner holding_;  // outlives server_'s jobs
  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<client::Client> client_;
};

TEST_F(MetricsTest, RealSegmentMovesRequestFaceAndStageMetrics) {
  ASSERT_NO_FATAL_FAILURE(Start(MetricsConfig()));
  const std::map<std::string, double> before = Scrape();
  EXPECT_EQ(before.count("blendseg_requests_total{code=\"OK\",rpc=\"Segment\"}"), 0u);
  EXPECT_EQ(before.at("blendseg_faces_processed_total"), 0);
  EXPECT_EQ(before.at("blendseg_rejections_total{reason=\"queue_full\"}"), 0);

  ASSERT_THAT(client_->Segment(CubeRequest(3)), IsOk());
  ASSERT_THAT(client_->Segment(CubeRequest(2)), IsOk());
  ASSERT_THAT(client_->GetServerInfo(), IsOk());

  const std::map<std::string, double> after = Scrape();
  EXPECT_EQ(after.at("blendseg_requests_total{code=\"OK\",rpc=\"Segment\"}"), 2);
  EXPECT_EQ(after.at("blendseg_requests_total{code=\"OK\",rpc=\"GetServerInfo\"}"), 1);
  EXPECT_EQ(after.at("blendseg_faces_processed_total"), 108 + 48);
  EXPECT_EQ(after.at("blendseg_request_duration_seconds_count{rpc=\"Segment\"}"), 2);
  EXPECT_GT(after.at("blendseg_request_duration_seconds_sum{rpc=\"Segment\"}"), 0);
  for (const char* stage : {"decode", "repair", "curvature", "initial_labelling", "superfacets",
                            "superfacet_labelling", "patches", "fitting"}) {
    const std::string series = absl::StrCat("blendseg_stage_duration_seconds_count{stage=\"",
                                            stage, "\"}");
    ASSERT_EQ(after.count(series), 1u) << series;
    EXPECT_EQ(after.at(series), 2) << series;
  }
  // Every observation falls in some bucket: +Inf counts them all.
  EXPECT_EQ(after.at("blendseg_stage_duration_seconds_bucket{stage=\"curvature\",le=\"+Inf\"}"),
            2);
  EXPECT_EQ(after.at("blendseg_jobs_queued"), 0);
  // A worker leaves the running list just after the call's last message.
  EXPECT_TRUE(PollUntil([this] { return Sample("blendseg_jobs_running") == 0; }));
}

TEST_F(MetricsTest, GaugesShowTheQueueAndAFullQueueCountsAsARejection) {
  ASSERT_NO_FATAL_FAILURE(Start(MetricsConfig(), holding_.runner()));
  // One job holds the only worker, a second waits in the queue of one.
  std::future<absl::StatusOr<client::SegmentReply>> running =
      std::async(std::launch::async, [this] { return client_->Segment(CubeRequest()); });
  ASSERT_TRUE(holding_.WaitFirstStarted());
  std::future<absl::StatusOr<client::SegmentReply>> queued =
      std::async(std::launch::async, [this] { return client_->Segment(CubeRequest()); });
  ASSERT_TRUE(PollUntil([this] { return Sample("blendseg_jobs_queued") == 1; }));
  EXPECT_EQ(Sample("blendseg_jobs_running"), 1);

  EXPECT_THAT(client_->Segment(CubeRequest()),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("queue full")));
  std::map<std::string, double> samples = Scrape();
  EXPECT_EQ(samples.at("blendseg_rejections_total{reason=\"queue_full\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"RESOURCE_EXHAUSTED\",rpc=\"Segment\"}"), 1);

  holding_.Release();
  ASSERT_EQ(running.wait_for(kWaitLimit), std::future_status::ready);
  ASSERT_EQ(queued.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(running.get(), IsOk());
  EXPECT_THAT(queued.get(), IsOk());
  // A worker leaves the running list just after the call's last message.
  EXPECT_TRUE(PollUntil([this] { return Sample("blendseg_jobs_running") == 0; }));
  samples = Scrape();
  EXPECT_EQ(samples.at("blendseg_jobs_queued"), 0);
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"OK\",rpc=\"Segment\"}"), 2);
}

TEST_F(MetricsTest, TooManyFacesCountsAsTooLarge) {
  ServerConfig config = MetricsConfig();
  config.max_faces = 100;
  ASSERT_NO_FATAL_FAILURE(Start(config));
  EXPECT_THAT(client_->Segment(CubeRequest(3)),  // 108 faces
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("more than the limit")));
  const std::map<std::string, double> samples = Scrape();
  EXPECT_EQ(samples.at("blendseg_rejections_total{reason=\"too_large\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"INVALID_ARGUMENT\",rpc=\"Segment\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_faces_processed_total"), 0);
}

TEST_F(MetricsTest, CancellationsAndDeadlinesAreCountedByReason) {
  ASSERT_NO_FATAL_FAILURE(Start(MetricsConfig(), holding_.runner()));
  grpc::ClientContext cancelled;
  cancelled.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<absl::StatusOr<client::SegmentReply>> call = std::async(
      std::launch::async, [&] { return client_->SegmentWithContext(&cancelled, CubeRequest()); });
  ASSERT_TRUE(holding_.WaitFirstStarted());
  cancelled.TryCancel();
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(call.get(), StatusIs(absl::StatusCode::kCancelled, _));
  // The server records the call once its job has stopped.
  EXPECT_TRUE(PollUntil(
      [this] { return Sample("blendseg_cancellations_total{reason=\"cancelled\"}") == 1; }));

  grpc::ClientContext late;
  late.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  EXPECT_THAT(client_->SegmentWithContext(&late, CubeRequest()),
              StatusIs(absl::StatusCode::kDeadlineExceeded, _));
  EXPECT_TRUE(PollUntil([this] {
    return Sample("blendseg_cancellations_total{reason=\"deadline_exceeded\"}") == 1;
  }));
  const std::map<std::string, double> samples = Scrape();
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"CANCELLED\",rpc=\"Segment\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"DEADLINE_EXCEEDED\",rpc=\"Segment\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_cancellations_total{reason=\"cancelled\"}"), 1);
  holding_.Release();
}

// HelpOf maps every family of a scrape to its HELP text.
std::map<std::string, std::string> HelpOf(const std::string& text) {
  std::map<std::string, std::string> help;
  std::istringstream lines(text);
  std::string line;
  const std::string prefix = "# HELP ";
  while (std::getline(lines, line)) {
    if (line.rfind(prefix, 0) != 0) continue;
    const size_t space = line.find(' ', prefix.size());
    if (space == std::string::npos) continue;
    help[line.substr(prefix.size(), space - prefix.size())] = line.substr(space + 1);
  }
  return help;
}

TEST_F(MetricsTest, EditJobsCountInTheGaugesAndRejectionsAndTheHelpSaysSo) {
  ASSERT_NO_FATAL_FAILURE(Start(MetricsConfig(), holding_.runner()));
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(3));
  request.mutable_scale_radius()->set_scale(1.2);
  // One Edit job holds the only worker, a second waits in the queue of one.
  grpc::ClientContext running_context;
  running_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<absl::StatusOr<client::EditReply>> running = std::async(
      std::launch::async, [&] { return client_->EditWithContext(&running_context, request); });
  ASSERT_TRUE(holding_.WaitFirstStarted());
  EXPECT_EQ(Sample("blendseg_jobs_running"), 1);
  grpc::ClientContext queued_context;
  queued_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<absl::StatusOr<client::EditReply>> queued = std::async(
      std::launch::async, [&] { return client_->EditWithContext(&queued_context, request); });
  ASSERT_TRUE(PollUntil([this] { return Sample("blendseg_jobs_queued") == 1; }));

  EXPECT_THAT(client_->Edit(request),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("queue full")));
  absl::StatusOr<HttpResponse> scrape = HttpGet(server_->metrics_port(), "/metrics");
  ASSERT_THAT(scrape, IsOk());
  const std::map<std::string, double> samples = ParseSamples(scrape->body);
  EXPECT_EQ(samples.at("blendseg_jobs_running"), 1);
  EXPECT_EQ(samples.at("blendseg_jobs_queued"), 1);
  EXPECT_EQ(samples.at("blendseg_rejections_total{reason=\"queue_full\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_requests_total{code=\"RESOURCE_EXHAUSTED\",rpc=\"Edit\"}"), 1);
  // What these families count is both RPCs' jobs, and their HELP says so.
  const std::map<std::string, std::string> help = HelpOf(scrape->body);
  for (const char* family :
       {"blendseg_jobs_queued", "blendseg_jobs_running", "blendseg_rejections_total"}) {
    ASSERT_EQ(help.count(family), 1u) << family;
    EXPECT_THAT(help.at(family), HasSubstr("Segment and Edit")) << family;
  }

  running_context.TryCancel();
  queued_context.TryCancel();
  ASSERT_EQ(running.wait_for(kWaitLimit), std::future_status::ready);
  ASSERT_EQ(queued.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(running.get(), StatusIs(absl::StatusCode::kCancelled, _));
  EXPECT_THAT(queued.get(), StatusIs(absl::StatusCode::kCancelled, _));
  EXPECT_TRUE(PollUntil([this] {
    return Sample("blendseg_jobs_running") == 0 && Sample("blendseg_jobs_queued") == 0;
  }));
}

TEST_F(MetricsTest, OnlyMetricsPathIsServed) {
  ASSERT_NO_FATAL_FAILURE(Start(MetricsConfig()));
  absl::StatusOr<HttpResponse> response = HttpGet(server_->metrics_port(), "/other");
  ASSERT_THAT(response, IsOk());
  EXPECT_EQ(response->status, 404);
}

TEST(MetricsEndpointTest, OffByDefault) {
  ServerConfig config = MetricsConfig();
  config.metrics_listen.clear();
  absl::StatusOr<std::unique_ptr<BlendSegServer>> server = BlendSegServer::Start(config);
  ASSERT_THAT(server, IsOk());
  EXPECT_EQ((*server)->metrics_port(), 0);
}

TEST(MetricsEndpointTest, BadOrTakenAddressFailsToStart) {
  ServerConfig bad = MetricsConfig();
  bad.metrics_listen = "no-port";
  EXPECT_THAT(BlendSegServer::Start(bad),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("HOST:PORT")));
  absl::StatusOr<std::unique_ptr<BlendSegServer>> first = BlendSegServer::Start(MetricsConfig());
  ASSERT_THAT(first, IsOk());
  ServerConfig taken = MetricsConfig();
  taken.metrics_listen = absl::StrCat("127.0.0.1:", (*first)->metrics_port());
  EXPECT_THAT(BlendSegServer::Start(taken),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("cannot serve metrics")));
}

TEST(MetricsEndpointTest, StoppingTheServerClosesTheEndpointPromptly) {
  absl::StatusOr<std::unique_ptr<BlendSegServer>> started = BlendSegServer::Start(MetricsConfig());
  ASSERT_THAT(started, IsOk());
  std::unique_ptr<BlendSegServer> server = *std::move(started);
  const int port = server->metrics_port();
  absl::StatusOr<HttpResponse> response = HttpGet(port, "/metrics");
  ASSERT_THAT(response, IsOk());
  EXPECT_EQ(response->status, 200);

  // Shutdown and destruction, as blendseg-server's main() stops it. The
  // bound is generous: the stop measures ~10 ms; unfixed it is ~2 s.
  const auto start = std::chrono::steady_clock::now();
  server->Shutdown();
  server.reset();
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_LT(took, std::chrono::seconds(1))
      << std::chrono::duration<double, std::milli>(took).count() << " ms";
  EXPECT_THAT(HttpGet(port, "/metrics"), StatusIs(absl::StatusCode::kUnavailable, _));
}

TEST(ServerMetricsTest, SerializeHasEveryFamilyFromTheStart) {
  ServerMetrics metrics([] {
    ServerLoad load;
    load.jobs_queued = 3;
    load.memory_budget_bytes = 1024;
    return load;
  });
  metrics.RecordRejection(Rejection::kMemory);
  const std::map<std::string, double> samples = ParseSamples(metrics.Serialize());
  EXPECT_EQ(samples.at("blendseg_jobs_queued"), 3);
  EXPECT_EQ(samples.at("blendseg_memory_budget_bytes"), 1024);
  EXPECT_EQ(samples.at("blendseg_rejections_total{reason=\"memory\"}"), 1);
  EXPECT_EQ(samples.at("blendseg_rejections_total{reason=\"too_large\"}"), 0);
  EXPECT_EQ(samples.at("blendseg_cancellations_total{reason=\"deadline_exceeded\"}"), 0);
  EXPECT_EQ(samples.at("blendseg_faces_processed_total"), 0);
}

}  // namespace
}  // namespace blendseg::server
