// Faults between client and server: a server that shuts down while a job
// runs answers UNAVAILABLE (not CANCELLED), and the client retries the
// stateless call with backoff until a restarted server on the same port
// answers; without a server the retries stop after max_attempts.
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "client/test_meshes.h"
#include "mesh/draco_codec.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;

v1::SegmentRequest RequestFor(const Mesh& mesh) {
  v1::SegmentRequest request;
  absl::StatusOr<std::string> draco = EncodeDraco(mesh);
  EXPECT_THAT(draco, IsOk());
  request.mutable_mesh()->set_draco(draco.ok() ? *draco : "");
  return request;
}

absl::StatusOr<std::unique_ptr<server::BlendSegServer>> StartOn(const std::string& listen,
                                                               server::SegmentRunner runner) {
  server::ServerConfig config;
  config.listen = listen;
  config.workers = 1;
  config.shutdown_grace = std::chrono::milliseconds(0);
  return server::BlendSegServer::Start(config, std::move(runner));
}

struct Retry {
  absl::StatusCode code;
  int attempt;
};

ConnectionOptions Options(int port, int max_attempts, std::vector<Retry>* retries,
                          std::mutex* mu) {
  ConnectionOptions options;
  options.target = absl::StrCat("127.0.0.1:", port);
  options.timeout = std::chrono::seconds(20);
  options.retry.max_attempts = max_attempts;
  options.retry.initial_backoff = std::chrono::milliseconds(20);
  options.retry.max_backoff = std::chrono::milliseconds(200);
  options.on_retry = [retries, mu](const absl::Status& s, int attempt, std::chrono::milliseconds) {
    std::lock_guard<std::mutex> lock(*mu);
    retries->push_back({s.code(), attempt});
  };
  return options;
}

TEST(ClientRetryTest, ACallCutByAServerRestartIsRetriedAndAnswered) {
  size_t first_box_faces = 0;
  const Mesh mesh = testing::TwoBoxes(5.0, &first_box_faces);
  // The first server's job runs until the shutdown cancels it.
  blendseg::testing::Notification job_started;
  auto blocking = [&](const Mesh&, const SegmentOptions&, const SegmentOutputs&,
                      const MeshLimits&, const RunContext& context) -> absl::StatusOr<SegmentResult> {
    job_started.Notify();
    while (true) {
      if (absl::Status s = context.Check(Stage::kCurvature); !s.ok()) return s;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));  // a job's work
    }
  };
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> first = StartOn("127.0.0.1:0", blocking);
  ASSERT_THAT(first, IsOk());
  const int port = (*first)->port();

  std::mutex mu;
  std::vector<Retry> retries;
  absl::StatusOr<std::unique_ptr<Client>> client =
      Client::Connect(Options(port, /*max_attempts=*/50, &retries, &mu));
  ASSERT_THAT(client, IsOk());
  absl::StatusOr<SegmentReply> reply;
  std::thread caller([&] { reply = (*client)->Segment(RequestFor(mesh)); });

  ASSERT_TRUE(job_started.WaitFor());
  (*first)->Shutdown();
  first->reset();
  // The restarted server (same port) answers with the geometric labels.
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> second =
      StartOn(absl::StrCat("127.0.0.1:", port), testing::GeometricRunner);
  ASSERT_THAT(second, IsOk());
  caller.join();

  ASSERT_THAT(reply, IsOk());
  ASSERT_EQ(reply->face_patch.size(), mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    EXPECT_EQ(reply->face_patch[f],
              static_cast<uint32_t>(testing::GeometricLabel(mesh, static_cast<int32_t>(f))));
  }
  std::lock_guard<std::mutex> lock(mu);
  ASSERT_FALSE(retries.empty());
  for (const Retry& r : retries) EXPECT_EQ(r.code, absl::StatusCode::kUnavailable);
  EXPECT_EQ(retries.front().attempt, 1);
}

TEST(ClientRetryTest, WithoutAServerRetriesStopAfterMaxAttempts) {
  int port = 0;
  {
    // A port that was just free: start and stop a server on it.
    absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s =
        StartOn("127.0.0.1:0", testing::GeometricRunner);
    ASSERT_THAT(s, IsOk());
    port = (*s)->port();
  }
  size_t first_box_faces = 0;
  const Mesh mesh = testing::TwoBoxes(5.0, &first_box_faces);
  std::mutex mu;
  std::vector<Retry> retries;
  absl::StatusOr<std::unique_ptr<Client>> client =
      Client::Connect(Options(port, /*max_attempts=*/3, &retries, &mu));
  ASSERT_THAT(client, IsOk());
  const absl::StatusOr<SegmentReply> reply = (*client)->Segment(RequestFor(mesh));
  EXPECT_EQ(reply.status().code(), absl::StatusCode::kUnavailable);
  std::lock_guard<std::mutex> lock(mu);
  ASSERT_EQ(retries.size(), 2u);
  EXPECT_EQ(retries[0].attempt, 1);
  EXPECT_EQ(retries[1].attempt, 2);
}

TEST(ClientRetryTest, OtherErrorsAreNotRetried) {
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s =
      StartOn("127.0.0.1:0", testing::GeometricRunner);
  ASSERT_THAT(s, IsOk());
  std::mutex mu;
  std::vector<Retry> retries;
  absl::StatusOr<std::unique_ptr<Client>> client =
      Client::Connect(Options((*s)->port(), /*max_attempts=*/5, &retries, &mu));
  ASSERT_THAT(client, IsOk());
  v1::SegmentRequest bad;
  bad.mutable_mesh()->set_draco("not draco");
  EXPECT_EQ((*client)->Segment(bad).status().code(), absl::StatusCode::kInvalidArgument);
  std::lock_guard<std::mutex> lock(mu);
  EXPECT_TRUE(retries.empty());
}

}  // namespace
}  // namespace blendseg::client
