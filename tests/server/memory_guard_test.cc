// The memory guard: the estimate, byte-size flags, the cgroup limit (on a
// fake cgroup tree), the default budget (on a fake /proc/meminfo),
// reservation accounting (unit), and BlendSegServer on 127.0.0.1:0 with a
// budget of a few jobs' estimates, so that admission, refusal and release
// can be seen over loopback with small meshes; and the enforced limit: a
// job whose allocations pass its reservation (this binary links
// server/allocation_tracking.cc, as blendseg-server does) fails alone, as
// does the bracket_cad sharpen edit that once took the server down, and a
// Draco stream that declares too much is refused before it is decoded.
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <list>
#include <memory>
#include <string>
#include <thread>
#include <utility>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "common/memory_account.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh_io.h"
#include "pipeline/segment.h"
#include "server/memory_guard.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::IsOkAndHolds;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::Notification;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::SampleOf;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::_;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Optional;

constexpr uint64_t kMiB = uint64_t{1} << 20;

// ---------------------------------------------------------------------------
// Estimate and flags.

TEST(EstimateJobBytesTest, BasePlusBytesPerFaceSaturating) {
  EXPECT_EQ(EstimateJobBytes(0), kJobBaseBytes);
  EXPECT_EQ(EstimateJobBytes(1'000'000), kJobBaseBytes + 1'000'000 * kJobBytesPerFace);
  EXPECT_EQ(EstimateJobBytes(~uint64_t{0}), ~uint64_t{0});
  // The measured 1M-face peak of a RawMesh request (410,060 KiB) is below
  // the estimate.
  EXPECT_GT(EstimateJobBytes(995'328), uint64_t{410'060} * 1024);
}

TEST(ParseByteSizeTest, PlainNumbersAndBinarySuffixes) {
  EXPECT_THAT(ParseByteSize("0"), Optional(uint64_t{0}));
  EXPECT_THAT(ParseByteSize("4096"), Optional(uint64_t{4096}));
  EXPECT_THAT(ParseByteSize("64K"), Optional(uint64_t{64} << 10));
  EXPECT_THAT(ParseByteSize("64KiB"), Optional(uint64_t{64} << 10));
  EXPECT_THAT(ParseByteSize("512m"), Optional(uint64_t{512} << 20));
  EXPECT_THAT(ParseByteSize("512MB"), Optional(uint64_t{512} << 20));
  EXPECT_THAT(ParseByteSize("2G"), Optional(uint64_t{2} << 30));
  EXPECT_THAT(ParseByteSize("1.5G"), Optional(uint64_t{3} << 29));
  EXPECT_THAT(ParseByteSize("3T"), Optional(uint64_t{3} << 40));
}

TEST(ParseByteSizeTest, RefusesGarbageAndOverflow) {
  for (const char* bad : {"", "G", "2Q", "-1", "1.2.3", "2iB", "2 G", "0x10", "20000000T",
                          "1e3"}) {
    EXPECT_EQ(ParseByteSize(bad), std::nullopt) << bad;
  }
}

class CgroupTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = std::filesystem::temp_directory_path() /
            absl::StrCat("blendseg_cgroup_", ::getpid(), "_",
                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(root_);
    std::filesystem::create_directories(root_);
  }
  void TearDown() override { std::filesystem::remove_all(root_); }
  void Write(const std::string& relative, const std::string& content) {
    const std::filesystem::path path = root_ / relative;
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path) << content;
  }
  std::optional<uint64_t> Limit() {
    return CgroupMemoryLimit((root_ / "fs").string(), (root_ / "self_cgroup").string());
  }
  std::filesystem::path root_;
};

TEST_F(CgroupTest, V2LimitOfTheProcessCgroup) {
  Write("self_cgroup", "0::/kubepods/pod1/c1\n");
  Write("fs/memory.max", "max\n");
  Write("fs/kubepods/pod1/c1/memory.max", "1073741824\n");
  EXPECT_THAT(Limit(), Optional(uint64_t{1} << 30));
}

TEST_F(CgroupTest, V2RootInsideACgroupNamespace) {
  Write("self_cgroup", "0::/\n");
  Write("fs/memory.max", "536870912\n");
  EXPECT_THAT(Limit(), Optional(uint64_t{512} << 20));
  Write("fs/memory.max", "max\n");
  EXPECT_EQ(Limit(), std::nullopt);
}

TEST_F(CgroupTest, V1LimitAndItsUnlimitedValue) {
  Write("self_cgroup", "4:memory:/x\n0::/\n");
  Write("fs/memory/memory.limit_in_bytes", "2147483648\n");
  EXPECT_THAT(Limit(), Optional(uint64_t{2} << 30));
  Write("fs/memory/memory.limit_in_bytes", "9223372036854771712\n");
  EXPECT_EQ(Limit(), std::nullopt);
}

TEST_F(CgroupTest, NoCgroupFilesMeansNoLimit) { EXPECT_EQ(Limit(), std::nullopt); }

TEST(DefaultMemoryBudgetTest, EightyPercentOfTheLimitElseHalfThePhysicalMemory) {
  EXPECT_EQ(DefaultMemoryBudget(std::nullopt), 0u);
  EXPECT_EQ(DefaultMemoryBudget(uint64_t{1000} * kMiB), uint64_t{800} * kMiB);
  EXPECT_EQ(DefaultMemoryBudget(uint64_t{1000} * kMiB, uint64_t{4000} * kMiB),
            uint64_t{800} * kMiB);
  // A limit beyond the machine counts as the machine.
  EXPECT_EQ(DefaultMemoryBudget(uint64_t{8000} * kMiB, uint64_t{4000} * kMiB),
            uint64_t{3200} * kMiB);
  EXPECT_EQ(DefaultMemoryBudget(std::nullopt, uint64_t{4000} * kMiB), uint64_t{2000} * kMiB);
}

TEST_F(CgroupTest, PhysicalMemoryIsMemTotalOfMeminfo) {
  Write("meminfo",
        "MemTotal:       16314676 kB\nMemFree:         1000000 kB\nMemAvailable:    9000000 kB\n");
  EXPECT_THAT(PhysicalMemory((root_ / "meminfo").string()), Optional(uint64_t{16314676} * 1024));
  // Without a cgroup limit, blendseg-server's default is half of it.
  EXPECT_EQ(DefaultMemoryBudget(Limit(), PhysicalMemory((root_ / "meminfo").string())),
            uint64_t{16314676} * 512);
  Write("meminfo", "MemFree: 12 kB\n");
  EXPECT_EQ(PhysicalMemory((root_ / "meminfo").string()), std::nullopt);
  Write("meminfo", "MemTotal: lots\n");
  EXPECT_EQ(PhysicalMemory((root_ / "meminfo").string()), std::nullopt);
  EXPECT_EQ(PhysicalMemory((root_ / "missing").string()), std::nullopt);
}

// ---------------------------------------------------------------------------
// Reservations.

TEST(MemoryGuardTest, ReservationsAddUpAndAreReleasedOnDestruction) {
  MemoryGuard guard(EstimateJobBytes(1000) * 2);
  {
    absl::StatusOr<MemoryGuard::Reservation> a = guard.Reserve(1000);
    ASSERT_THAT(a, IsOk());
    absl::StatusOr<MemoryGuard::Reservation> b = guard.Reserve(1000);
    ASSERT_THAT(b, IsOk());
    EXPECT_EQ(guard.reserved(), 2 * EstimateJobBytes(1000));
    EXPECT_EQ(guard.reservations(), 2u);
    EXPECT_THAT(guard.Reserve(1),
                StatusIs(absl::StatusCode::kResourceExhausted,
                         AllOf(HasSubstr("a mesh of 1 faces needs an estimated "),
                               HasSubstr(absl::StrCat("(", EstimateJobBytes(1), " bytes)")),
                               HasSubstr(absl::StrCat("(", 2 * EstimateJobBytes(1000),
                                                      " bytes) memory budget")),
                               HasSubstr("reserved by 2 queued or running jobs"))));
    b->Release();
    b->Release();  // idempotent
    EXPECT_EQ(guard.reserved(), EstimateJobBytes(1000));
    EXPECT_THAT(guard.Reserve(1), IsOk());  // and released at once again
  }
  EXPECT_EQ(guard.reserved(), 0u);
  EXPECT_EQ(guard.reservations(), 0u);
}

TEST(MemoryGuardTest, JobLargerThanTheWholeBudgetIsRefusedEvenWhenIdle) {
  MemoryGuard guard(EstimateJobBytes(1000));
  EXPECT_THAT(guard.Reserve(1001),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       HasSubstr("more than the whole memory budget of ")));
  EXPECT_THAT(guard.Reserve(1000), IsOk());
  EXPECT_EQ(guard.reserved(), 0u);
}

TEST(MemoryGuardTest, ResizeGrowsOnlyWhenItFitsAndShrinksAlways) {
  MemoryGuard guard(EstimateJobBytes(0) + EstimateJobBytes(1000));
  absl::StatusOr<MemoryGuard::Reservation> other = guard.Reserve(0);
  ASSERT_THAT(other, IsOk());
  absl::StatusOr<MemoryGuard::Reservation> job = guard.Reserve(0);
  ASSERT_THAT(job, IsOk());
  EXPECT_THAT(job->Resize(2000), StatusIs(absl::StatusCode::kResourceExhausted,
                                          HasSubstr("a mesh of 2000 faces")));
  EXPECT_EQ(job->bytes(), EstimateJobBytes(0));  // unchanged
  other->Release();
  EXPECT_THAT(job->Resize(1000), IsOk());
  EXPECT_EQ(guard.reserved(), EstimateJobBytes(1000));
  EXPECT_THAT(job->Resize(10), IsOk());
  EXPECT_EQ(guard.reserved(), EstimateJobBytes(10));
  MemoryGuard::Reservation moved = *std::move(job);
  EXPECT_FALSE(job->held());
  EXPECT_EQ(moved.bytes(), EstimateJobBytes(10));
  moved = MemoryGuard::Reservation();
  EXPECT_EQ(guard.reserved(), 0u);
  EXPECT_THAT(moved.Resize(1), StatusIs(absl::StatusCode::kFailedPrecondition, _));
}

TEST(MemoryGuardTest, ZeroBudgetAdmitsEverythingButStillCounts) {
  MemoryGuard guard(0);
  absl::StatusOr<MemoryGuard::Reservation> huge = guard.Reserve(1'000'000'000);
  ASSERT_THAT(huge, IsOk());
  EXPECT_EQ(guard.reserved(), EstimateJobBytes(1'000'000'000));
}

// ---------------------------------------------------------------------------
// Over loopback.

constexpr int kCubeN = 3;
constexpr uint64_t kCubeFaces = 12 * kCubeN * kCubeN;
constexpr uint64_t kCubeVertices = 6 * kCubeN * kCubeN + 2;
// What a raw cube Segment job reserves.
const uint64_t kCubeJobBytes = EstimateJobBytes(JobSize{kCubeFaces, kCubeVertices});

v1::SegmentRequest RawCube() {
  v1::SegmentRequest request;
  *request.mutable_mesh() = ToRawMesh(MakeSubdividedCube(kCubeN));
  return request;
}

// HoldingRunner counts its calls; while Hold() is in force it holds every
// call until Release() or the call's cancellation, and it can fail on
// purpose. A mesh of Hog(faces) faces makes it report the curvature stage
// and allocate (and touch) 1 MiB blocks without ever checking the token,
// up to 256 MiB: only the memory limit can stop it.
class HoldingRunner {
 public:
  SegmentRunner runner() {
    return [this](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                  const MeshLimits& limits,
                  const RunContext& context) -> absl::StatusOr<SegmentResult> {
      if (mesh.num_faces() == hog_faces_.load()) return Hog(context);
      calls_.fetch_add(1);
      started_.Notify();
      if (fail_.load()) return absl::InternalError("failing on purpose");
      if (hold_.load()) {
        const auto give_up = std::chrono::steady_clock::now() + kWaitLimit;
        while (!release_.WaitFor(std::chrono::milliseconds(2))) {
          if (absl::Status s = context.Check(Stage::kRepair); !s.ok()) return s;
          if (std::chrono::steady_clock::now() >= give_up) {
            return absl::InternalError("the test never released the call");
          }
        }
      }
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }
  void Hold() { hold_.store(true); }
  void Fail() { fail_.store(true); }
  void Hog(uint64_t faces) { hog_faces_.store(faces); }
  bool WaitStarted() const { return started_.WaitFor(); }
  void Release() { release_.Notify(); }
  int calls() const { return calls_.load(); }

 private:
  static absl::StatusOr<SegmentResult> Hog(const RunContext& context) {
    context.Report(Stage::kCurvature, 0.0);
    std::list<std::vector<char>> blocks;
    for (int i = 0; i < 256; ++i) blocks.emplace_back(size_t{1} << 20, static_cast<char>(i));
    return absl::InternalError("allocated 256 MiB and nothing stopped it");
  }

  std::atomic<bool> hold_{false};
  std::atomic<bool> fail_{false};
  std::atomic<uint64_t> hog_faces_{0};
  std::atomic<int> calls_{0};
  Notification started_;
  Notification release_;
};

class MemoryGuardServerTest : public ::testing::Test {
 protected:
  void Start(uint64_t budget, int workers = 1, int max_queue = 4) {
    ServerConfig config;
    config.listen = "127.0.0.1:0";
    config.metrics_listen = "127.0.0.1:0";
    config.workers = workers;
    config.max_queue = max_queue;
    config.max_memory_bytes = budget;
    config.shutdown_grace = std::chrono::milliseconds(2000);
    ASSERT_NO_FATAL_FAILURE(StartWithConfig(config));
  }

  // StartWithConfig starts a server with `config` and the holding runner,
  // and connects client_ to it.
  void StartWithConfig(const ServerConfig& config) {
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
  }

  double Metric(const std::string& series) const {
    return SampleOf(server_->metrics_port(), series);
  }
  double Reserved() const { return Metric("blendseg_memory_reserved_bytes"); }

  std::future<absl::StatusOr<client::SegmentReply>> SegmentAsync(v1::SegmentRequest request) {
    return std::async(std::launch::async, [this, request = std::move(request)] {
      return client_->Segment(request);
    });
  }

  HoldingRunner holding_;  // outlives server_'s jobs
  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<client::Client> client_;
};

TEST_F(MemoryGuardServerTest, SecondJobThatDoesNotFitIsRefusedUntilTheFirstEnds) {
  // Room for one cube job and a half.
  const uint64_t budget = kCubeJobBytes * 3 / 2;
  ASSERT_NO_FATAL_FAILURE(Start(budget));
  EXPECT_EQ(Metric("blendseg_memory_budget_bytes"), static_cast<double>(budget));
  holding_.Hold();
  auto first = SegmentAsync(RawCube());
  ASSERT_TRUE(holding_.WaitStarted());
  EXPECT_EQ(Reserved(), static_cast<double>(kCubeJobBytes));

  EXPECT_THAT(client_->Segment(RawCube()),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       AllOf(HasSubstr(absl::StrCat("a mesh of ", kCubeFaces,
                                                    " faces needs an estimated ")),
                             HasSubstr(absl::StrCat("(", budget, " bytes) memory budget")),
                             HasSubstr("reserved by 1 queued or running jobs"))));
  EXPECT_EQ(Metric("blendseg_rejections_total{reason=\"memory\"}"), 1);
  EXPECT_EQ(holding_.calls(), 1);

  holding_.Release();
  ASSERT_EQ(first.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(first.get(), IsOk());
  // Released on success: the next job fits again.
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  EXPECT_THAT(client_->Segment(RawCube()), IsOk());
  EXPECT_EQ(Reserved(), 0);
}

TEST_F(MemoryGuardServerTest, QueuedJobsCountAgainstTheBudget) {
  // Two cube jobs fit, a third does not; one worker, so the second waits.
  const uint64_t budget = kCubeJobBytes * 5 / 2;
  ASSERT_NO_FATAL_FAILURE(Start(budget, /*workers=*/1, /*max_queue=*/4));
  holding_.Hold();
  auto running = SegmentAsync(RawCube());
  ASSERT_TRUE(holding_.WaitStarted());
  auto queued = SegmentAsync(RawCube());
  ASSERT_TRUE(PollUntil([this] { return Metric("blendseg_jobs_queued") == 1; }));
  EXPECT_EQ(Reserved(), static_cast<double>(2 * kCubeJobBytes));
  // The queue has room; the memory budget does not.
  EXPECT_THAT(client_->Segment(RawCube()),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       HasSubstr("reserved by 2 queued or running jobs")));
  holding_.Release();
  ASSERT_EQ(running.wait_for(kWaitLimit), std::future_status::ready);
  ASSERT_EQ(queued.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(running.get(), IsOk());
  EXPECT_THAT(queued.get(), IsOk());
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
}

TEST_F(MemoryGuardServerTest, JobLargerThanTheWholeBudgetIsRefusedOnAnIdleServer) {
  ASSERT_NO_FATAL_FAILURE(Start(EstimateJobBytes(kCubeFaces - 1)));
  EXPECT_THAT(client_->Segment(RawCube()),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       HasSubstr("more than the whole memory budget of ")));
  EXPECT_EQ(holding_.calls(), 0);
  EXPECT_EQ(Reserved(), 0);
}

TEST_F(MemoryGuardServerTest, CancelledJobReleasesItsReservation) {
  ASSERT_NO_FATAL_FAILURE(Start(kCubeJobBytes * 3 / 2));
  holding_.Hold();
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  auto call = std::async(std::launch::async,
                         [&] { return client_->SegmentWithContext(&context, RawCube()); });
  ASSERT_TRUE(holding_.WaitStarted());
  EXPECT_GT(Reserved(), 0);
  context.TryCancel();
  ASSERT_EQ(call.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(call.get(), StatusIs(absl::StatusCode::kCancelled, _));
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  holding_.Release();
  EXPECT_THAT(client_->Segment(RawCube()), IsOk());
}

TEST_F(MemoryGuardServerTest, FailedJobReleasesItsReservation) {
  ASSERT_NO_FATAL_FAILURE(Start(kCubeJobBytes * 3 / 2));
  holding_.Fail();
  EXPECT_THAT(client_->Segment(RawCube()),
              StatusIs(absl::StatusCode::kInternal, HasSubstr("on purpose")));
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  EXPECT_EQ(Metric("blendseg_rejections_total{reason=\"memory\"}"), 0);
}

TEST_F(MemoryGuardServerTest, DracoMeshIsCheckedOnceDecodedBeforeThePipelineRuns) {
  // 4800 faces: the base estimate fits, the full one does not.
  const Mesh mesh = MakeSubdividedCube(20);
  ASSERT_NO_FATAL_FAILURE(Start(EstimateJobBytes(mesh.num_faces() / 2)));
  absl::StatusOr<std::string> draco = EncodeDraco(mesh, DracoEncodeOptions{});
  ASSERT_THAT(draco, IsOk());
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(*draco);
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       AllOf(HasSubstr(absl::StrCat("a mesh of ", mesh.num_faces(), " faces")),
                             HasSubstr("more than the whole memory budget"))));
  EXPECT_EQ(holding_.calls(), 0);
  EXPECT_EQ(Metric("blendseg_rejections_total{reason=\"memory\"}"), 1);
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  // A small Draco mesh fits and runs.
  absl::StatusOr<std::string> small = EncodeDraco(MakeSubdividedCube(2), DracoEncodeOptions{});
  ASSERT_THAT(small, IsOk());
  request.mutable_mesh()->set_draco(*small);
  EXPECT_THAT(client_->Segment(request), IsOk());
  EXPECT_EQ(holding_.calls(), 1);
}

// ---------------------------------------------------------------------------
// The enforced limit.

// MaxSampler records the most MemoryAccount::AccountedBytes() (the sum of
// every running job's accounted bytes, in this process) was while it runs.
class MaxSampler {
 public:
  MaxSampler()
      : thread_([this] {
          while (!stop_.load()) {
            const uint64_t now = MemoryAccount::AccountedBytes();
            if (now > max_.load()) max_.store(now);
            std::this_thread::sleep_for(std::chrono::microseconds(200));
          }
        }) {}
  ~MaxSampler() { Stop(); }
  uint64_t Stop() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
    return max_.load();
  }

 private:
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> max_{0};
  std::thread thread_;
};

TEST_F(MemoryGuardServerTest, JobPastItsReservationFailsAloneNamingTheStage) {
  // Two workers; room for the hog's reservation and a cube job.
  const Mesh hog_mesh = MakeSubdividedCube(4);
  const uint64_t hog_bytes =
      EstimateJobBytes(JobSize{hog_mesh.num_faces(), hog_mesh.num_vertices()});
  const uint64_t budget = hog_bytes + kCubeJobBytes * 3 / 2;
  ASSERT_NO_FATAL_FAILURE(Start(budget, /*workers=*/2));
  holding_.Hog(hog_mesh.num_faces());
  holding_.Hold();
  auto other = SegmentAsync(RawCube());
  ASSERT_TRUE(holding_.WaitStarted());

  MaxSampler sampler;
  v1::SegmentRequest hog;
  *hog.mutable_mesh() = ToRawMesh(hog_mesh);
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THAT(client_->Segment(hog),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       AllOf(HasSubstr(absl::StrCat("job passed its memory reservation of ",
                                                    FormatBytes(hog_bytes))),
                             HasSubstr("in stage curvature"))));
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
  EXPECT_THAT(client_->CheckHealth(), IsOk());

  // The other job runs on and succeeds; the jobs never held more than the
  // budget between them.
  holding_.Release();
  ASSERT_EQ(other.wait_for(kWaitLimit), std::future_status::ready);
  EXPECT_THAT(other.get(), IsOk());
  EXPECT_LE(sampler.Stop(), budget);
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  EXPECT_THAT(client_->Segment(RawCube()), IsOk());
}

// bracket_cad --sharpen grew to 24 GB in the edit stage until the kernel
// killed the server (a crease of parallel planes placed zone vertices 5e6
// units away). The edit is made now (EditBlendsTest.SharpenOnARawCadBracket
// StaysOnThePart); whatever becomes of it, it must cost its own call only:
// done, refused, or stopped at its reservation, in bounded time and memory.
TEST_F(MemoryGuardServerTest, RunawayBracketSharpenEditFailsInBoundedTime) {
  absl::StatusOr<Mesh> bracket =
      ReadMeshFile(std::string(BLENDSEG_SHARED_DIR) + "/data/gt/bracket_cad.ply");
  ASSERT_THAT(bracket, IsOk());
  ASSERT_NO_FATAL_FAILURE(Start(uint64_t{1} << 30));
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(*bracket);
  request.mutable_sharpen();
  MaxSampler sampler;
  const auto start = std::chrono::steady_clock::now();
  const absl::StatusOr<client::EditReply> reply = client_->Edit(request);
  if (!reply.ok() && reply.status().code() != absl::StatusCode::kFailedPrecondition) {
    EXPECT_THAT(reply, StatusIs(absl::StatusCode::kResourceExhausted,
                                AllOf(HasSubstr("job passed its memory reservation of "),
                                      HasSubstr("in stage edit"))));
  }
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(30));
  // The edit stage may grow its reservation for the zone it is about to
  // remesh (RunContext::reserve_faces), never past the budget.
  EXPECT_LE(sampler.Stop(), uint64_t{1} << 30);
  EXPECT_THAT(client_->CheckHealth(), IsOk());
  EXPECT_TRUE(PollUntil([this] { return Reserved() == 0; }));
  EXPECT_THAT(client_->Segment(RawCube()), IsOk());
}

// The Draco bytes of `mesh` (sequential) with the declared face count, or
// the point count, replaced by `count`.
std::string ForgedDraco(const Mesh& mesh, bool faces, uint64_t count) {
  absl::StatusOr<std::string> bytes = EncodeDraco(mesh, DracoEncodeOptions{});
  if (!bytes.ok()) return {};
  auto varint = [](uint64_t v) {
    std::string out;
    do {
      const uint8_t low = v & 0x7f;
      v >>= 7;
      out.push_back(static_cast<char>(v != 0 ? (low | 0x80) : low));
    } while (v != 0);
    return out;
  };
  auto read_varint = [&](size_t* pos) {
    uint64_t v = 0;
    for (int shift = 0;; shift += 7) {
      const uint8_t b = static_cast<uint8_t>((*bytes)[(*pos)++]);
      v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
  };
  // "DRACO", version 2.2, type, method, 2 flag bytes, then (sequential)
  // the face and point counts.
  size_t pos = 11;
  const uint64_t declared_faces = read_varint(&pos);
  const uint64_t declared_points = read_varint(&pos);
  if (declared_faces != mesh.num_faces()) return {};
  return bytes->substr(0, 11) + varint(faces ? count : declared_faces) +
         varint(faces ? declared_points : count) + bytes->substr(pos);
}

TEST_F(MemoryGuardServerTest, DracoHeaderBeyondTheLimitsIsRefusedBeforeDecoding) {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.metrics_listen = "127.0.0.1:0";
  config.max_faces = 1000;
  config.max_vertices = 600;
  config.max_memory_bytes = uint64_t{1} << 30;
  ASSERT_NO_FATAL_FAILURE(StartWithConfig(config));

  const Mesh mesh = MakeSubdividedCube(4);  // 192 faces, 98 vertices
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(ForgedDraco(mesh, /*faces=*/true, 2'000'000));
  ASSERT_FALSE(request.mesh().draco().empty());
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("mesh has 2000000 faces, more than the limit of 1000 (as its "
                                 "Draco header declares")));
  request.mutable_mesh()->set_draco(ForgedDraco(mesh, /*faces=*/false, 3'000'000));
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("mesh has 3000000 vertices, more than the limit of 600 (as its "
                                 "Draco header declares")));
  EXPECT_EQ(Metric("blendseg_rejections_total{reason=\"too_large\"}"), 2);
  EXPECT_EQ(holding_.calls(), 0);
  // A raw mesh over the vertex limit is refused on admission.
  Mesh loose = mesh;
  loose.positions.resize(601, Eigen::Vector3d::Zero());
  v1::SegmentRequest raw;
  *raw.mutable_mesh() = ToRawMesh(loose);
  EXPECT_THAT(client_->Segment(raw),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("mesh has 601 vertices, more than the limit of 600")));
  // The honest stream still runs.
  request.mutable_mesh()->set_draco(ForgedDraco(mesh, /*faces=*/true, mesh.num_faces()));
  EXPECT_THAT(client_->Segment(request), IsOk());
  EXPECT_EQ(holding_.calls(), 1);
}

TEST_F(MemoryGuardServerTest, DracoHeaderIsReservedBeforeDecoding) {
  // Room for a cube job but not for the 400,000 faces the stream claims.
  ASSERT_NO_FATAL_FAILURE(Start(EstimateJobBytes(100'000)));
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(ForgedDraco(MakeSubdividedCube(4), /*faces=*/true, 400'000));
  ASSERT_FALSE(request.mesh().draco().empty());
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       AllOf(HasSubstr("a mesh of 400000 faces needs an estimated "),
                             HasSubstr("more than the whole memory budget"))));
  EXPECT_EQ(Metric("blendseg_rejections_total{reason=\"memory\"}"), 1);
  EXPECT_EQ(holding_.calls(), 0);
}

}  // namespace
}  // namespace blendseg::server
