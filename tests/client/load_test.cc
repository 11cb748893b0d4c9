// Tests of `blendseg load` against an in-process server on 127.0.0.1:0 with
// 2 workers and a queue of 8: a burst of 40 calls is accepted or refused and
// never answered wrongly, differing results are caught, cancelled and timed
// out calls leave the server serving; plus the CLI and the statistics.
#include "load_command.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <sstream>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "cli.h"
#include "client/json_value.h"
#include "client/test_meshes.h"
#include "mesh/mesh_io.h"
#include "server/server.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using ::blendseg::testing::ParseJsonFile;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;

constexpr int kWorkers = 2;
constexpr int kMaxQueue = 8;

std::unique_ptr<server::BlendSegServer> StartServer(server::SegmentRunner runner = nullptr) {
  server::ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = kWorkers;
  config.max_queue = kMaxQueue;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s =
      server::BlendSegServer::Start(config, std::move(runner));
  EXPECT_THAT(s, IsOk());
  return s.ok() ? *std::move(s) : nullptr;
}

// SlowRunner is GeometricRunner after `delay`, or the cancellation status as
// soon as the call is cancelled; `cancelled` counts the latter.
server::SegmentRunner SlowRunner(std::chrono::milliseconds delay, std::atomic<int>* cancelled) {
  return [delay, cancelled](const Mesh& mesh, const SegmentOptions& options,
                            const SegmentOutputs& outputs, const MeshLimits& limits,
                            const RunContext& context) -> absl::StatusOr<SegmentResult> {
    const auto done = std::chrono::steady_clock::now() + delay;
    while (std::chrono::steady_clock::now() < done) {
      if (absl::Status s = context.Check(Stage::kCurvature); !s.ok()) {
        ++*cancelled;
        return s;
      }
      // The runner has no cancellation callback to wait on; poll it.
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return testing::GeometricRunner(mesh, options, outputs, limits, context);
  };
}

class LoadTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("blendseg_load_", getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    RoundedBoxSpec spec;
    spec.edge_length = 4.0;
    ASSERT_THAT(WriteMeshFile(Path("box.ply"), MakeRoundedBox(spec).mesh), IsOk());
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  LoadOptions Options(const server::BlendSegServer& s, int clients) const {
    LoadOptions o;
    o.input = Path("box.ply");
    o.connection.target = absl::StrCat("127.0.0.1:", s.port());
    o.connection.timeout = std::chrono::milliseconds(60'000);
    o.clients = clients;
    o.recovery_limit = std::chrono::milliseconds(10'000);
    return o;
  }

  std::filesystem::path dir_;
};

// The real pipeline under a burst larger than workers + queue: every call is
// either accepted or refused at once, every accepted result equals the lone
// reference run, and the server serves afterwards.
TEST_F(LoadTest, BurstIsAcceptedOrRefusedAndAcceptedResultsEqualTheReference) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  absl::StatusOr<LoadReport> r = RunLoad(Options(*server, 40), nullptr);
  ASSERT_THAT(r, IsOk());
  EXPECT_GT(r->reference_patches, 0u);
  EXPECT_EQ(r->total_calls, 40);
  EXPECT_EQ(r->accepted + r->exhausted, 40);
  for (const auto& [code, count] : r->by_code) {
    EXPECT_TRUE(code == absl::StatusCode::kOk || code == absl::StatusCode::kResourceExhausted)
        << absl::StatusCodeToString(code) << " x" << count << ": " << r->first_message[code];
  }
  EXPECT_EQ(r->unexpected, 0);
  // Whatever the timing, the first workers + queue calls to arrive find room.
  EXPECT_GE(r->accepted, kWorkers + kMaxQueue);
  EXPECT_EQ(r->accepted_latency.count, static_cast<size_t>(r->accepted));
  EXPECT_EQ(r->mismatches, 0) << r->first_mismatch;
  EXPECT_THAT(r->health_after, IsOk());
  EXPECT_THAT(r->segment_after, IsOk());
  EXPECT_TRUE(r->Passed());
}

// A server whose every second result differs: the load counts each one and
// fails, and the check after the load (a differing call too) fails.
TEST_F(LoadTest, DifferingResultsAreCountedAndFailTheRun) {
  std::atomic<int> calls{0};
  auto server = StartServer([&calls](const Mesh& mesh, const SegmentOptions& options,
                                     const SegmentOutputs& outputs, const MeshLimits& limits,
                                     const RunContext& context) -> absl::StatusOr<SegmentResult> {
    absl::StatusOr<SegmentResult> r =
        testing::GeometricRunner(mesh, options, outputs, limits, context);
    if (r.ok() && calls++ % 2 == 1) r->face_patch[7] = (r->face_patch[7] + 1) % 12;
    return r;
  });
  ASSERT_NE(server, nullptr);
  LoadOptions o = Options(*server, 2);
  o.requests_per_client = 2;  // 4 calls after the reference, no refusals
  absl::StatusOr<LoadReport> r = RunLoad(o, nullptr);
  ASSERT_THAT(r, IsOk());
  EXPECT_EQ(r->accepted, 4);
  EXPECT_EQ(r->mismatches, 2);  // calls 1 and 3; the reference was call 0
  EXPECT_THAT(r->first_mismatch, HasSubstr("face 7 is in patch"));
  // Call 5.
  EXPECT_THAT(r->segment_after,
              testing::StatusIs(absl::StatusCode::kInternal, HasSubstr("face 7")));
  EXPECT_FALSE(r->Passed());
}

// Codes that no mode explains (here INTERNAL) fail the run, and are counted
// with their message.
TEST_F(LoadTest, UnexpectedCodesFailTheRun) {
  std::atomic<int> calls{0};
  auto server = StartServer([&calls](const Mesh& mesh, const SegmentOptions& options,
                                     const SegmentOutputs& outputs, const MeshLimits& limits,
                                     const RunContext& context) -> absl::StatusOr<SegmentResult> {
    const int call = calls++;
    if (call == 1 || call == 2) return absl::InternalError("broken on purpose");
    return testing::GeometricRunner(mesh, options, outputs, limits, context);
  });
  ASSERT_NE(server, nullptr);
  absl::StatusOr<LoadReport> r = RunLoad(Options(*server, 2), nullptr);
  ASSERT_THAT(r, IsOk());
  EXPECT_THAT(r->by_code, ElementsAre(Pair(absl::StatusCode::kInternal, 2)));
  EXPECT_EQ(r->unexpected, 2);
  EXPECT_THAT(r->first_message[absl::StatusCode::kInternal], HasSubstr("broken on purpose"));
  EXPECT_THAT(r->segment_after, IsOk());  // call 3
  EXPECT_FALSE(r->Passed());
}

// Every call cancelled after 100 ms of a 1.5 s job: CANCELLED, reaching the
// running jobs, and the server then answers health and a normal Segment.
TEST_F(LoadTest, CancelledCallsLeaveTheServerServing) {
  std::atomic<int> cancelled{0};
  auto server = StartServer(SlowRunner(std::chrono::milliseconds(1500), &cancelled));
  ASSERT_NE(server, nullptr);
  LoadOptions o = Options(*server, kWorkers + 1);
  o.cancel_after = std::chrono::milliseconds(100);
  absl::StatusOr<LoadReport> r = RunLoad(o, nullptr);
  ASSERT_THAT(r, IsOk());
  EXPECT_THAT(r->by_code, ElementsAre(Pair(absl::StatusCode::kCancelled, kWorkers + 1)));
  EXPECT_EQ(r->unexpected, 0);
  EXPECT_GE(cancelled.load(), kWorkers);  // the running jobs saw it
  EXPECT_THAT(r->health_after, IsOk());
  EXPECT_THAT(r->segment_after, IsOk());
  EXPECT_TRUE(r->Passed());
}

// The same with a 100 ms deadline per call: DEADLINE_EXCEEDED, expected in
// this mode. A reference run that fails is an error, not a report.
TEST_F(LoadTest, DeadlinesLeaveTheServerServing) {
  std::atomic<int> cancelled{0};
  auto server = StartServer(SlowRunner(std::chrono::milliseconds(1500), &cancelled));
  ASSERT_NE(server, nullptr);
  LoadOptions o = Options(*server, kWorkers);
  o.deadline = std::chrono::milliseconds(100);
  absl::StatusOr<LoadReport> r = RunLoad(o, nullptr);
  ASSERT_THAT(r, IsOk());
  EXPECT_THAT(r->by_code, ElementsAre(Pair(absl::StatusCode::kDeadlineExceeded, kWorkers)));
  EXPECT_EQ(r->unexpected, 0);
  EXPECT_THAT(r->segment_after, IsOk());
  EXPECT_TRUE(r->Passed());
  EXPECT_GE(cancelled.load(), 1);

  o.deadline.reset();
  o.connection.timeout = std::chrono::milliseconds(100);  // the reference's deadline
  absl::StatusOr<LoadReport> reference_fails = RunLoad(o, nullptr);
  EXPECT_THAT(reference_fails, testing::StatusIs(absl::StatusCode::kDeadlineExceeded,
                                                 HasSubstr("reference run")));
}

TEST_F(LoadTest, CliPrintsTheReportAndSavesJson) {
  auto server = StartServer(testing::GeometricRunner);
  ASSERT_NE(server, nullptr);
  const std::string target = absl::StrCat("127.0.0.1:", server->port());
  std::ostringstream out, err;
  ASSERT_EQ(RunCli({"load", Path("box.ply"), "--server", target, "--clients", "3",
                    "--requests-per-client", "2", "--json", Path("load.json")},
                   CliStreams{out, err, false}),
            kExitOk)
      << out.str() << err.str();
  EXPECT_THAT(out.str(), HasSubstr("3 clients x 2 requests = 6 calls"));
  EXPECT_THAT(out.str(), HasSubstr("  OK                   6"));
  EXPECT_THAT(out.str(), HasSubstr("accepted latency ms    p50 "));
  EXPECT_THAT(out.str(), HasSubstr("result mismatches      0"));
  EXPECT_TRUE(absl::EndsWith(out.str(), "PASS\nwrote " + Path("load.json") + "\n")) << out.str();
  EXPECT_THAT(err.str(), HasSubstr("load: reference run"));

  absl::StatusOr<JsonValue> doc = ParseJsonFile(Path("load.json"));
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["total_calls"].number, 6);
  EXPECT_EQ((*doc)["status_counts"]["OK"].number, 6);
  EXPECT_EQ((*doc)["accepted_latency_ms"]["count"].number, 6);
  EXPECT_EQ((*doc)["mismatches"].number, 0);
  EXPECT_EQ((*doc)["segment_after"].string, "OK");
  EXPECT_TRUE((*doc)["passed"].boolean);
}

TEST(LoadCliTest, UsageErrorsExitTwo) {
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"load", "x.ply", "--requests-per-client", "1"},
           {"load", "x.ply", "--clients", "0", "--requests-per-client", "1"},
           {"load", "x.ply", "--clients", "2", "--requests-per-client", "1", "--deadline-ms",
            "-5"},
           {"load", "--clients", "2", "--requests-per-client", "1"}}) {
    std::ostringstream out, err;
    EXPECT_EQ(RunCli(args, CliStreams{out, err, false}), kExitUsage) << args.size();
    EXPECT_THAT(err.str(), HasSubstr("error: "));
  }
}

TEST(LatencyStatsTest, NearestRankPercentiles) {
  std::vector<double> ms;
  for (int i = 100; i >= 1; --i) ms.push_back(i);
  const LatencyStats s = LatencyStatsOf(ms);
  EXPECT_EQ(s.count, 100u);
  EXPECT_EQ(s.p50_ms, 50);
  EXPECT_EQ(s.p90_ms, 90);
  EXPECT_EQ(s.p99_ms, 99);
  EXPECT_EQ(s.max_ms, 100);
  const LatencyStats one = LatencyStatsOf({7});
  EXPECT_EQ(one.p50_ms, 7);
  EXPECT_EQ(one.p99_ms, 7);
  EXPECT_EQ(LatencyStatsOf({}).count, 0u);
}

TEST(DescribeDifferenceTest, NamesTheFirstDifference) {
  SegmentReply a;
  a.face_patch = {0, 0, 1};
  a.patches.resize(2);
  a.patches[0].set_id(0);
  a.patches[0].set_patch_class(v1::PATCH_CLASS_PLANE);
  a.patches[1].set_id(1);
  a.patches[1].set_patch_class(v1::PATCH_CLASS_CYLINDER);
  EXPECT_EQ(DescribeDifference(a, a), "");

  SegmentReply b = a;
  b.face_patch[2] = 0;
  EXPECT_EQ(DescribeDifference(a, b), "face 2 is in patch 0, in the reference in 1");
  b = a;
  b.face_patch.pop_back();
  EXPECT_THAT(DescribeDifference(a, b), HasSubstr("2 entries"));
  b = a;
  b.patches[1].set_patch_class(v1::PATCH_CLASS_BLEND);
  EXPECT_THAT(DescribeDifference(a, b), HasSubstr("patch entry 1"));
  b = a;
  b.patches.pop_back();
  EXPECT_THAT(DescribeDifference(a, b), HasSubstr("1 patches"));
}

}  // namespace
}  // namespace blendseg::client
