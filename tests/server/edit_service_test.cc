// Tests of the Edit RPC: the request conversion (server/convert.h) and the
// whole service started in-process on 127.0.0.1:0, driven through the
// reference client's connection library (client/client.h) and through raw
// streams, with the real pipeline or with injected segmentation runners that
// hold or fail on purpose. Every wait is bounded (kWaitLimit, and every call
// has a deadline).
//
// Tests whose name starts with WorkingEditing run the real editing stage on
// a rounded box of 50 x 40 x 30, r 6, edge 1 (a size the segmentation splits
// into blends with two fitted supports each).
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <future>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "mesh/draco_codec.h"
#include "pipeline/segment.h"
#include "server/convert.h"
#include "server/metrics_scrape.h"
#include "server/server.h"
#include "server/test_support.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::SampleOf;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::HasSubstr;

using Clock = std::chrono::steady_clock;
using EditOutcome = absl::StatusOr<client::EditReply>;

constexpr double kPi = 3.14159265358979323846;

// ---------------------------------------------------------------------------
// Meshes and requests.

// A small closed mesh without blends that the real pipeline segments in
// milliseconds.
const Mesh& CubeMesh() {
  static const Mesh* const mesh = new Mesh(MakeSubdividedCube(3));
  return *mesh;
}

// The rounded box the editing stage edits: 12 edge fillets of radius 6
// between the 6 planes, and 8 corner blends (about 17k faces).
const Mesh& RoundedBox() {
  static const Mesh* const mesh = [] {
    RoundedBoxSpec spec;
    spec.size = Eigen::Vector3d(50, 40, 30);
    spec.radius = 6;
    spec.edge_length = 1;
    return new Mesh(MakeRoundedBox(spec).mesh);
  }();
  return *mesh;
}

v1::EditRequest ScaleRequest(const Mesh& mesh, double scale) {
  v1::EditRequest request;
  *request.mutable_mesh() = ToRawMesh(mesh);
  request.mutable_scale_radius()->set_scale(scale);
  return request;
}

void AddSample(google::protobuf::RepeatedPtrField<v1::RadiusSample>* samples, double t,
               double radius) {
  v1::RadiusSample* sample = samples->Add();
  sample->set_t(t);
  sample->set_radius(radius);
}

// ---------------------------------------------------------------------------
// Runners.

// HoldingRunner is a SegmentRunner whose first call reports progress and then
// waits until Release() or until its call is cancelled (polling
// context.cancel, as the pipeline's stages do); every later call, and a
// released one, runs the real pipeline. It counts the calls that started and
// keeps the status the held call returned.
class HoldingRunner {
 public:
  HoldingRunner() : state_(std::make_shared<State>()) {}

  SegmentRunner runner() const {
    std::shared_ptr<State> state = state_;
    return [state](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                   const MeshLimits& limits,
                   const RunContext& context) -> absl::StatusOr<SegmentResult> {
      bool hold = false;
      {
        std::lock_guard<std::mutex> lock(state->mu);
        hold = state->started++ == 0;
        state->cv.notify_all();
      }
      if (!hold) return RunSegmentation(mesh, options, outputs, limits, context);
      context.Report(Stage::kRepair, 0.0, "held by the test");
      const absl::Status held = Hold(*state, context);
      {
        std::lock_guard<std::mutex> lock(state->mu);
        state->held_status = held;
        state->held_returned = true;
        state->cv.notify_all();
      }
      if (!held.ok()) return held;
      return RunSegmentation(mesh, options, outputs, limits, context);
    };
  }

  void Release() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->released = true;
    state_->cv.notify_all();
  }

  bool WaitStarted(int n) const {
    std::unique_lock<std::mutex> lock(state_->mu);
    return state_->cv.wait_for(lock, kWaitLimit, [&] { return state_->started >= n; });
  }

  // Waits for the held call to return and gives its status.
  absl::Status HeldStatus() const {
    std::unique_lock<std::mutex> lock(state_->mu);
    if (!state_->cv.wait_for(lock, kWaitLimit, [&] { return state_->held_returned; })) {
      return absl::UnknownError("the held call has not returned");
    }
    return state_->held_status;
  }

  int started() const {
    std::lock_guard<std::mutex> lock(state_->mu);
    return state_->started;
  }

 private:
  struct State {
    std::mutex mu;
    std::condition_variable cv;
    int started = 0;
    bool released = false;
    bool held_returned = false;
    absl::Status held_status;
  };

  static absl::Status Hold(State& state, const RunContext& context) {
    const Clock::time_point give_up = Clock::now() + kWaitLimit;
    std::unique_lock<std::mutex> lock(state.mu);
    while (!state.released) {
      if (context.cancel != nullptr && context.cancel->IsCancelled()) {
        return context.Check(Stage::kRepair);
      }
      if (Clock::now() >= give_up) {
        return absl::InternalError("the test never released or cancelled the call");
      }
      // The cancel token has no notification; poll it like a stage does.
      state.cv.wait_for(lock, std::chrono::milliseconds(2));
    }
    return absl::OkStatus();
  }

  std::shared_ptr<State> state_;
};

// CountingRunner runs the real pipeline and counts its calls.
SegmentRunner CountingRunner(std::shared_ptr<std::atomic<int>> calls) {
  return [calls](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                 const MeshLimits& limits, const RunContext& context) {
    calls->fetch_add(1);
    return RunSegmentation(mesh, options, outputs, limits, context);
  };
}

// FailingRunner fails every segmentation with `status`.
SegmentRunner FailingRunner(absl::Status status) {
  return [status](const Mesh&, const SegmentOptions&, const SegmentOutputs&, const MeshLimits&,
                  const RunContext& context) -> absl::StatusOr<SegmentResult> {
    context.Report(Stage::kRepair, 0.0, "about to fail");
    return status;
  };
}

// PlaneRunner segments any mesh into one plane patch.
SegmentRunner PlaneRunner() {
  return [](const Mesh& mesh, const SegmentOptions&, const SegmentOutputs&, const MeshLimits&,
            const RunContext&) -> absl::StatusOr<SegmentResult> {
    SegmentResult result;
    result.face_patch.assign(mesh.num_faces(), 0);
    Patch plane;
    plane.id = 0;
    plane.patch_class = PatchClass::kPlane;
    plane.params = PlaneParams{};
    plane.face_count = static_cast<int64_t>(mesh.num_faces());
    result.patches.push_back(plane);
    result.statistics.input_faces = static_cast<int64_t>(mesh.num_faces());
    result.statistics.input_vertices = static_cast<int64_t>(mesh.num_vertices());
    return result;
  };
}

// ---------------------------------------------------------------------------
// Raw streams, to see the messages themselves.

struct RawEditStream {
  std::vector<v1::EditResponse> responses;
  grpc::Status status;
};

RawEditStream ReadEditStream(const std::string& target, const v1::EditRequest& request) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::unique_ptr<grpc::ClientReader<v1::EditResponse>> reader = stub->Edit(&context, request);
  RawEditStream out;
  v1::EditResponse response;
  while (reader->Read(&response)) out.responses.push_back(std::move(response));
  out.status = reader->Finish();
  return out;
}

int ResultMessages(const RawEditStream& stream) {
  int count = 0;
  for (const v1::EditResponse& response : stream.responses) count += response.has_result();
  return count;
}

// ---------------------------------------------------------------------------
// Fixture.

ServerConfig TestConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.metrics_listen = "127.0.0.1:0";  // jobs_queued tells when a call waits
  config.workers = 1;
  config.max_queue = 2;
  config.shutdown_grace = std::chrono::milliseconds(5000);
  return config;
}

class EditServiceTest : public ::testing::Test {
 protected:
  // Start starts the server and connects a client to it; call it with
  // ASSERT_NO_FATAL_FAILURE.
  void Start(const ServerConfig& config, SegmentRunner runner = nullptr) {
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, std::move(runner));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    target_ = absl::StrCat("127.0.0.1:", server_->port());
    client::ConnectionOptions options;
    options.target = target_;
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    ASSERT_THAT(c, IsOk());
    client_ = *std::move(c);
    ASSERT_THAT(client_->CheckHealth(), IsOk());
  }

  // EditAsync runs an Edit with `context` (owned by the caller, who may
  // cancel it) on another thread.
  std::future<EditOutcome> EditAsync(grpc::ClientContext* context, v1::EditRequest request) {
    client::Client* c = client_.get();
    return std::async(std::launch::async, [c, context, request = std::move(request)] {
      return c->EditWithContext(context, request);
    });
  }

  // ExpectWorkerFree checks that the (single) worker takes a new job: a
  // Segment of the cube completes.
  void ExpectWorkerFree() {
    v1::SegmentRequest request;
    *request.mutable_mesh() = ToRawMesh(CubeMesh());
    const absl::StatusOr<client::SegmentReply> reply = client_->Segment(request);
    ASSERT_THAT(reply, IsOk());
    EXPECT_EQ(reply->face_patch.size(), CubeMesh().num_faces());
  }

  // WaitQueued waits (bounded) until `n` jobs wait for a worker.
  bool WaitQueued(int n) {
    const int port = server_->metrics_port();
    return PollUntil([port, n] { return SampleOf(port, "blendseg_jobs_queued") == n; });
  }

  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<client::Client> client_;
  std::string target_;
};

template <typename T>
bool Ready(const std::future<T>& future) {
  return future.wait_for(kWaitLimit) == std::future_status::ready;
}

// ---------------------------------------------------------------------------
// Conversion.

TEST(EditSpecFromProtoTest, ConvertsEveryOperation) {
  v1::EditRequest request;
  request.mutable_set_radius()->set_radius(2.5);
  request.add_patch_ids(7);
  request.add_patch_ids(3);
  absl::StatusOr<EditSpec> spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->operation, EditOperation::kSetRadius);
  EXPECT_EQ(spec->radius, 2.5);
  EXPECT_EQ(spec->patch_ids, (std::vector<int32_t>{7, 3}));

  request.mutable_scale_radius()->set_scale(0.5);
  spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->operation, EditOperation::kScaleRadius);
  EXPECT_EQ(spec->scale, 0.5);

  AddSample(request.mutable_radius_profile()->mutable_samples(), 0.0, 1.0);
  AddSample(request.mutable_radius_profile()->mutable_samples(), 1.0, 3.0);
  spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->operation, EditOperation::kRadiusProfile);
  ASSERT_EQ(spec->profile.size(), 2u);
  EXPECT_EQ(spec->profile[1].t, 1.0);
  EXPECT_EQ(spec->profile[1].radius, 3.0);

  request.mutable_sharpen();
  spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->operation, EditOperation::kSharpen);

  // add_blends: the default sharp angle, and patch ids ignored.
  request.mutable_add_blends()->set_radius(1.5);
  spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->operation, EditOperation::kAddBlends);
  EXPECT_EQ(spec->radius, 1.5);
  EXPECT_EQ(spec->sharp_angle, EditSpec{}.sharp_angle);
  EXPECT_TRUE(spec->patch_ids.empty());
  request.mutable_add_blends()->set_sharp_angle(1.0);
  spec = EditSpecFromProto(request);
  ASSERT_THAT(spec, IsOk());
  EXPECT_EQ(spec->sharp_angle, 1.0);
}

TEST(EditOptionsFromProtoTest, UnsetFieldsTakeTheLibDefaults) {
  absl::StatusOr<EditOptions> options = EditOptionsFromProto(v1::EditOptions());
  ASSERT_THAT(options, IsOk());
  EXPECT_EQ(options->edge_length_factor, EditOptions{}.edge_length_factor);
  EXPECT_EQ(options->remesh_iterations, EditOptions{}.remesh_iterations);
  v1::EditOptions set;
  set.set_edge_length_factor(2.0);
  set.set_remesh_iterations(0);
  options = EditOptionsFromProto(set);
  ASSERT_THAT(options, IsOk());
  EXPECT_EQ(options->edge_length_factor, 2.0);
  EXPECT_EQ(options->remesh_iterations, 0);
}

// A synthetic edit result of `faces` faces with `blends` edited blends of
// `trajectory_points` points each, and Draco bytes of `draco_bytes` bytes.
struct SyntheticEdit {
  EditResult edit;
  SegmentResult segmentation;
  std::string draco;
  std::vector<StageTiming> timings{{Stage::kDecode, 1.0}, {Stage::kEdit, 2.0}};
};

SyntheticEdit MakeSyntheticEdit(size_t faces, size_t draco_bytes, int blends,
                                int trajectory_points) {
  SyntheticEdit out;
  out.edit.mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  out.edit.mesh.faces.assign(faces, Triangle{0, 1, 2});
  for (int b = 0; b < blends; ++b) {
    EditedBlend blend;
    blend.patch_id = b == 0 ? -1 : b;  // the first one created by add_blends
    blend.old_radius = b;
    blend.new_radius = 2.0 * b;
    blend.supports = {b + 100, b + 200};
    for (int i = 0; i < trajectory_points; ++i) blend.trajectory.emplace_back(i, b, 0.5);
    out.edit.blends.push_back(blend);
  }
  out.edit.statistics.zone_faces_in = 11;
  out.edit.statistics.zone_faces_out = 13;
  out.edit.statistics.kept_vertices = 3;
  out.edit.statistics.min_angle_input = 0.5;
  out.edit.statistics.min_angle_zone = 0.25;
  out.segmentation.face_patch.resize(faces);
  for (size_t f = 0; f < faces; ++f) out.segmentation.face_patch[f] = static_cast<int32_t>(f % 3);
  for (int p = 0; p < 3; ++p) {
    Patch patch;
    patch.id = p;
    patch.patch_class = PatchClass::kFreeform;
    patch.params = FreeformParams{};
    out.segmentation.patches.push_back(patch);
  }
  out.draco.resize(draco_bytes);
  for (size_t i = 0; i < draco_bytes; ++i) out.draco[i] = static_cast<char>(i * 31 % 251);
  return out;
}

TEST(EditResultToProtoTest, SplitsMeshAndSegmentationWithinThePartBudget) {
  const SyntheticEdit input = MakeSyntheticEdit(/*faces=*/5000, /*draco_bytes=*/20000,
                                                /*blends=*/2, /*trajectory_points=*/4);
  constexpr size_t kBudget = 2048;
  absl::StatusOr<std::vector<v1::EditResultPart>> parts = EditResultToProto(
      input.edit, input.timings, input.draco, input.segmentation, ResultContent{}, kBudget);
  ASSERT_THAT(parts, IsOk());
  ASSERT_GT(parts->size(), 10u);

  const v1::EditResultPart& first = parts->front();
  ASSERT_TRUE(first.has_summary());
  EXPECT_EQ(first.draco_size(), input.draco.size());
  const v1::EditSummary& summary = first.summary();
  EXPECT_EQ(summary.face_count(), 5000u);
  EXPECT_EQ(summary.vertex_count(), 3u);
  ASSERT_EQ(summary.blends_size(), 2);
  EXPECT_FALSE(summary.blends(0).has_patch_id());  // created
  EXPECT_EQ(summary.blends(1).patch_id(), 1u);
  EXPECT_EQ(summary.blends(1).new_radius(), 2.0);
  EXPECT_THAT(summary.blends(1).supports(), ::testing::ElementsAre(101u, 201u));
  EXPECT_EQ(summary.blends(1).trajectory_size(), 4);
  EXPECT_EQ(summary.statistics().zone_faces_out(), 13u);
  EXPECT_EQ(summary.statistics().min_angle_zone(), 0.25);
  ASSERT_EQ(summary.timings_size(), 2);
  EXPECT_EQ(summary.timings(1).stage(), v1::STAGE_EDIT);

  // Chunks in order, then the segmentation; every part within the budget.
  std::string draco;
  uint64_t faces = 0;
  bool segmentation_started = false;
  for (size_t i = 0; i < parts->size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "part " << i);
    const v1::EditResultPart& part = (*parts)[i];
    EXPECT_LE(part.ByteSizeLong(), kBudget);
    EXPECT_EQ(part.has_summary(), i == 0);
    if (!part.draco_chunk().empty()) {
      EXPECT_FALSE(segmentation_started);
      EXPECT_EQ(part.draco_offset(), draco.size());
      draco += part.draco_chunk();
    }
    if (part.has_segmentation()) {
      EXPECT_EQ(part.segmentation().has_summary(), !segmentation_started);
      segmentation_started = true;
      if (part.segmentation().face_patch_size() > 0) {
        EXPECT_EQ(part.segmentation().face_offset(), faces);
      }
      faces += static_cast<uint64_t>(part.segmentation().face_patch_size());
    }
  }
  EXPECT_EQ(draco, input.draco);
  EXPECT_EQ(faces, 5000u);
}

TEST(EditResultToProtoTest, ASummaryLargerThanTheBudgetTravelsAlone) {
  const SyntheticEdit input = MakeSyntheticEdit(/*faces=*/10, /*draco_bytes=*/3000,
                                                /*blends=*/5, /*trajectory_points=*/100);
  absl::StatusOr<std::vector<v1::EditResultPart>> parts = EditResultToProto(
      input.edit, input.timings, input.draco, input.segmentation, ResultContent{}, 1030);
  ASSERT_THAT(parts, IsOk());
  ASSERT_GE(parts->size(), 3u);
  EXPECT_TRUE((*parts)[0].has_summary());
  EXPECT_GT((*parts)[0].ByteSizeLong(), 1030u);
  EXPECT_TRUE((*parts)[0].draco_chunk().empty());
  std::string draco;
  for (size_t i = 1; i < parts->size(); ++i) {
    EXPECT_LE((*parts)[i].ByteSizeLong(), 1030u);
    draco += (*parts)[i].draco_chunk();
  }
  EXPECT_EQ(draco, input.draco);
}

TEST(EditResultToProtoTest, RefusesAMismatchedSegmentation) {
  SyntheticEdit input = MakeSyntheticEdit(10, 100, 1, 2);
  input.segmentation.face_patch.pop_back();
  EXPECT_THAT(EditResultToProto(input.edit, input.timings, input.draco, input.segmentation,
                                ResultContent{}),
              StatusIs(absl::StatusCode::kInternal, HasSubstr("9 face patch ids for the 10")));
}

// ---------------------------------------------------------------------------
// Validation over the wire.

struct BadRequest {
  std::string name;
  std::function<void(v1::EditRequest*)> mutate;
  std::string message;  // expected substring
};

TEST_F(EditServiceTest, EveryBadFieldIsRefusedBeforeQueueingWithTheFieldNamed) {
  auto calls = std::make_shared<std::atomic<int>>(0);
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), CountingRunner(calls)));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<BadRequest> cases = {
      {"no mesh", [](v1::EditRequest* r) { r->clear_mesh(); }, "request has no mesh"},
      {"no operation", [](v1::EditRequest* r) { r->clear_operation(); },
       "request has no operation: set one of set_radius, scale_radius"},
      {"negative radius", [](v1::EditRequest* r) { r->mutable_set_radius()->set_radius(-1); },
       "set_radius.radius must be > 0, got -1"},
      {"zero radius", [](v1::EditRequest* r) { r->mutable_set_radius()->set_radius(0); },
       "set_radius.radius must be > 0, got 0"},
      {"NaN radius", [nan](v1::EditRequest* r) { r->mutable_set_radius()->set_radius(nan); },
       "set_radius.radius must be > 0, got nan"},
      {"zero scale", [](v1::EditRequest* r) { r->mutable_scale_radius()->set_scale(0); },
       "scale_radius.scale must be > 0, got 0"},
      {"infinite scale",
       [](v1::EditRequest* r) {
         r->mutable_scale_radius()->set_scale(std::numeric_limits<double>::infinity());
       },
       "scale_radius.scale must be > 0, got inf"},
      {"profile t above 1",
       [](v1::EditRequest* r) {
         auto* s = r->mutable_radius_profile()->mutable_samples();
         AddSample(s, 0.0, 1.0);
         AddSample(s, 1.5, 2.0);
       },
       "radius_profile.samples[1].t must be in [0, 1], got 1.5"},
      {"profile t below 0",
       [](v1::EditRequest* r) {
         auto* s = r->mutable_radius_profile()->mutable_samples();
         AddSample(s, -0.25, 1.0);
         AddSample(s, 1.0, 2.0);
       },
       "radius_profile.samples[0].t must be in [0, 1], got -0.25"},
      {"profile unsorted",
       [](v1::EditRequest* r) {
         auto* s = r->mutable_radius_profile()->mutable_samples();
         AddSample(s, 0.0, 1.0);
         AddSample(s, 0.75, 2.0);
         AddSample(s, 0.5, 2.0);
       },
       "radius_profile.samples[2].t must be greater than radius_profile.samples[1].t"},
      {"profile with one sample",
       [](v1::EditRequest* r) { AddSample(r->mutable_radius_profile()->mutable_samples(), 0, 1); },
       "radius_profile.samples needs at least 2 samples"},
      {"profile radius 0",
       [](v1::EditRequest* r) {
         auto* s = r->mutable_radius_profile()->mutable_samples();
         AddSample(s, 0.0, 0.0);
         AddSample(s, 1.0, 2.0);
       },
       "radius_profile.samples[0].radius must be > 0, got 0"},
      {"add_blends radius 0", [](v1::EditRequest* r) { r->mutable_add_blends()->set_radius(0); },
       "add_blends.radius must be > 0, got 0"},
      {"add_blends sharp angle 0",
       [](v1::EditRequest* r) {
         r->mutable_add_blends()->set_radius(1);
         r->mutable_add_blends()->set_sharp_angle(0);
       },
       "add_blends.sharp_angle must be in (0, pi) radians, got 0"},
      {"add_blends sharp angle pi",
       [](v1::EditRequest* r) {
         r->mutable_add_blends()->set_radius(1);
         r->mutable_add_blends()->set_sharp_angle(kPi);
       },
       "add_blends.sharp_angle must be in (0, pi) radians"},
      {"add_blends sharp angle NaN",
       [nan](v1::EditRequest* r) {
         r->mutable_add_blends()->set_radius(1);
         r->mutable_add_blends()->set_sharp_angle(nan);
       },
       "add_blends.sharp_angle must be in (0, pi) radians, got nan"},
      {"add_blends profile unsorted",
       [](v1::EditRequest* r) {
         AddSample(r->mutable_add_blends()->mutable_profile(), 0.5, 1.0);
         AddSample(r->mutable_add_blends()->mutable_profile(), 0.5, 1.0);
       },
       "add_blends.profile[1].t must be greater than add_blends.profile[0].t"},
      {"repeated patch id",
       [](v1::EditRequest* r) {
         r->add_patch_ids(6);
         r->add_patch_ids(9);
         r->add_patch_ids(6);
       },
       "patch_ids[2] = 6 repeats patch_ids[0]"},
      {"patch id beyond int32",
       [](v1::EditRequest* r) { r->add_patch_ids(std::numeric_limits<uint32_t>::max()); },
       "patch_ids[0] = 4294967295 is out of range"},
      {"edge length factor",
       [](v1::EditRequest* r) { r->mutable_edit_options()->set_edge_length_factor(0.01); },
       "edit_options.edge_length_factor must be a finite number in [0.1, 10], got 0.01"},
      {"remesh iterations",
       [](v1::EditRequest* r) { r->mutable_edit_options()->set_remesh_iterations(-1); },
       "edit_options.remesh_iterations must be an integer in [0, 20], got -1"},
      // 21..50 used to be queued, segmented and only then refused by the
      // editing stage.
      {"remesh iterations above lib's cap",
       [](v1::EditRequest* r) { r->mutable_edit_options()->set_remesh_iterations(30); },
       "edit_options.remesh_iterations must be an integer in [0, 20], got 30"},
      {"infinite edge length factor",
       [](v1::EditRequest* r) {
         r->mutable_edit_options()->set_edge_length_factor(std::numeric_limits<double>::infinity());
       },
       "edit_options.edge_length_factor must be a finite number in [0.1, 10], got inf"},
      {"more patch ids than the limit",
       [](v1::EditRequest* r) {
         for (uint32_t id = 0; id <= 100000; ++id) r->add_patch_ids(id);
       },
       "patch_ids has 100001 ids, more than the limit of 100000"},
      {"profile with equal t (lib used to allow)",
       [](v1::EditRequest* r) {
         auto* s = r->mutable_radius_profile()->mutable_samples();
         AddSample(s, 0.0, 1.0);
         AddSample(s, 0.0, 2.0);
         AddSample(s, 1.0, 2.0);
       },
       "radius_profile.samples[1].t must be greater than radius_profile.samples[0].t"},
      {"segment option",
       [](v1::EditRequest* r) {
         r->mutable_options()->mutable_initial_labelling()->set_sigma1(-1);
       },
       "initial_labelling.sigma1"},
  };
  for (const BadRequest& c : cases) {
    SCOPED_TRACE(c.name);
    v1::EditRequest request = ScaleRequest(CubeMesh(), 2.0);
    c.mutate(&request);
    const RawEditStream stream = ReadEditStream(target_, request);
    EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(stream.status.error_message(), HasSubstr(c.message));
    EXPECT_TRUE(stream.responses.empty()) << "a refused request streams nothing";
  }
  EXPECT_EQ(calls->load(), 0) << "no refused request reached a worker";
  // The client library reports the same status.
  v1::EditRequest request = ScaleRequest(CubeMesh(), -3.0);
  EXPECT_THAT(client_->Edit(request),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("scale_radius.scale must be > 0, got -3")));
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, TheTokenIsCheckedBeforeTheRequest) {
  ServerConfig config = TestConfig();
  config.auth_tokens = {"token"};
  ASSERT_NO_FATAL_FAILURE(Start(config));
  auto edit = [this](const std::string& token) {
    std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
        grpc::CreateChannel(target_, grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    // An empty request: no mesh, no operation.
    std::unique_ptr<grpc::ClientReader<v1::EditResponse>> reader =
        stub->Edit(&context, v1::EditRequest());
    v1::EditResponse response;
    while (reader->Read(&response)) {
    }
    return reader->Finish().error_code();
  };
  EXPECT_EQ(edit(""), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(edit("wrong"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(edit("token"), grpc::StatusCode::INVALID_ARGUMENT);
}

// ---------------------------------------------------------------------------
// Errors of the job.

TEST_F(EditServiceTest, SegmentationErrorsKeepTheirCodeAndMessageAndSendNoResult) {
  const absl::Status errors[] = {
      // The editing stage's honest refusal of a blend end it cannot rebuild.
      absl::UnimplementedError("blend 3 ends on face patch 2; re-triangulating a blend end on a face "
                               "is not reliable yet"),
      absl::InternalError("solver diverged"),
      absl::FailedPreconditionError("not manifold"),
  };
  for (const absl::Status& error : errors) {
    SCOPED_TRACE(error.ToString());
    ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), FailingRunner(error)));
    const RawEditStream stream = ReadEditStream(target_, ScaleRequest(CubeMesh(), 2.0));
    EXPECT_EQ(static_cast<int>(stream.status.error_code()), static_cast<int>(error.code()));
    EXPECT_EQ(stream.status.error_message(), error.message());
    EXPECT_EQ(ResultMessages(stream), 0);
    EXPECT_THAT(client_->Edit(ScaleRequest(CubeMesh(), 2.0)),
                StatusIs(error.code(), HasSubstr(std::string(error.message()))));
    server_->Shutdown();
  }
}

TEST_F(EditServiceTest, APatchThatIsNotABlendIsFailedPreconditionAndUnknownIdsNotFound) {
  // Every face is one plane patch, id 0.
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), PlaneRunner()));
  v1::EditRequest request = ScaleRequest(CubeMesh(), 2.0);
  request.add_patch_ids(0);
  RawEditStream stream = ReadEditStream(target_, request);
  EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << stream.status.error_message();
  EXPECT_THAT(stream.status.error_message(), HasSubstr("patch 0"));
  EXPECT_EQ(ResultMessages(stream), 0);

  request.set_patch_ids(0, 5);
  stream = ReadEditStream(target_, request);
  EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::NOT_FOUND)
      << stream.status.error_message();
  EXPECT_THAT(stream.status.error_message(), HasSubstr("5"));
  EXPECT_EQ(ResultMessages(stream), 0);
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, AMeshThatNeedsMoreThanWeldingIsInvalidArgument) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  Mesh mesh = CubeMesh();
  mesh.faces.push_back(mesh.faces.front());  // a duplicate face, which repair drops
  const RawEditStream stream = ReadEditStream(target_, ScaleRequest(mesh, 2.0));
  EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(stream.status.error_message(), HasSubstr("needs no repair but welding"));
  EXPECT_EQ(ResultMessages(stream), 0);
}

// ---------------------------------------------------------------------------
// Cancellation, deadlines, queue.

TEST_F(EditServiceTest, CancellingARunningEditStopsItAndFreesTheWorker) {
  HoldingRunner holding;
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), holding.runner()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<EditOutcome> edit = EditAsync(&context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(holding.WaitStarted(1));
  context.TryCancel();
  ASSERT_TRUE(Ready(edit));
  EXPECT_THAT(edit.get(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  // The job itself saw the cancellation (it did not run on in the background).
  EXPECT_THAT(holding.HeldStatus(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, AnEditCancelledWhileQueuedNeverRuns) {
  HoldingRunner holding;
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), holding.runner()));
  // The only worker is held by a first Edit.
  grpc::ClientContext first_context;
  first_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<EditOutcome> first = EditAsync(&first_context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(holding.WaitStarted(1));

  grpc::ClientContext queued_context;
  queued_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<EditOutcome> queued = EditAsync(&queued_context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(WaitQueued(1));
  queued_context.TryCancel();
  ASSERT_TRUE(Ready(queued));
  EXPECT_THAT(queued.get(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  // The client's call ends at TryCancel, before the server hears of it; the
  // server drops the queued job once it does.
  ASSERT_TRUE(WaitQueued(0)) << "the cancelled Edit stayed in the queue";

  holding.Release();
  ASSERT_TRUE(Ready(first));
  // The cube has no blend, so the released Edit ends in the editing stage
  // with FAILED_PRECONDITION after one runner call.
  EXPECT_FALSE(first.get().ok());
  EXPECT_EQ(holding.started(), 1) << "the cancelled Edit reached the runner";
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, DeadlineOfARunningEditIsDeadlineExceededAndFreesTheWorker) {
  HoldingRunner holding;
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), holding.runner()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  std::future<EditOutcome> edit = EditAsync(&context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(Ready(edit));
  EXPECT_THAT(edit.get(), StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
  const absl::Status held = holding.HeldStatus();
  EXPECT_TRUE(absl::IsDeadlineExceeded(held) || absl::IsCancelled(held)) << held;
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, DeadlineOfAQueuedEditIsDeadlineExceededAndItNeverRuns) {
  HoldingRunner holding;
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig(), holding.runner()));
  grpc::ClientContext first_context;
  first_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<EditOutcome> first = EditAsync(&first_context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(holding.WaitStarted(1));

  grpc::ClientContext queued_context;
  queued_context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  std::future<EditOutcome> queued = EditAsync(&queued_context, ScaleRequest(CubeMesh(), 2.0));
  // A job stays queued until a worker takes it, deadline or not.
  ASSERT_TRUE(WaitQueued(1));
  ASSERT_TRUE(Ready(queued));
  EXPECT_THAT(queued.get(), StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
  // The client's deadline can pass before the server's cancel: the server
  // drops the queued job once it sees it.
  ASSERT_TRUE(WaitQueued(0)) << "the expired Edit stayed in the queue";

  holding.Release();
  ASSERT_TRUE(Ready(first));
  EXPECT_FALSE(first.get().ok());  // the cube has no blend to edit
  EXPECT_EQ(holding.started(), 1) << "the expired Edit reached the runner";
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

TEST_F(EditServiceTest, EditsShareSegmentsQueueLimit) {
  HoldingRunner holding;
  ServerConfig config = TestConfig();
  config.max_queue = 0;  // one running job, none waiting
  ASSERT_NO_FATAL_FAILURE(Start(config, holding.runner()));
  grpc::ClientContext first_context;
  first_context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<EditOutcome> first = EditAsync(&first_context, ScaleRequest(CubeMesh(), 2.0));
  ASSERT_TRUE(holding.WaitStarted(1));

  EXPECT_THAT(client_->Edit(ScaleRequest(CubeMesh(), 2.0)),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("queue full")));
  v1::SegmentRequest segment;
  *segment.mutable_mesh() = ToRawMesh(CubeMesh());
  EXPECT_THAT(client_->Segment(segment),
              StatusIs(absl::StatusCode::kResourceExhausted, ::testing::_));
  first_context.TryCancel();
  ASSERT_TRUE(Ready(first));
  EXPECT_THAT(first.get(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  EXPECT_THAT(holding.HeldStatus(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  // The slot frees once the job has unwound past the runner, which the test
  // cannot observe; poll (bounded) until a new job is accepted.
  v1::SegmentRequest next;
  *next.mutable_mesh() = ToRawMesh(CubeMesh());
  EXPECT_TRUE(PollUntil([&] { return client_->Segment(next).ok(); }));
}

// ---------------------------------------------------------------------------
// The whole edit (needs lib/editing's EditBlends).

TEST_F(EditServiceTest, WorkingEditingStreamsTheEditedMeshAndItsSegmentation) {
  ServerConfig config = TestConfig();
  // Small messages, so that the mesh and the segmentation need many parts.
  config.max_message_bytes = 128 << 10;
  ASSERT_NO_FATAL_FAILURE(Start(config));
  const Mesh& input = RoundedBox();
  v1::EditRequest request = ScaleRequest(input, 1.2);
  // 16-bit Draco input fits the 128 KiB limit; the kept vertices are
  // compared with the input as the server decodes it.
  absl::StatusOr<std::string> input_draco = EncodeDraco(input);
  ASSERT_THAT(input_draco, IsOk());
  request.mutable_mesh()->set_draco(*input_draco);

  const RawEditStream stream = ReadEditStream(target_, request);
  ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();

  // Progress first (both segmentations, the edit, the encoding), then the
  // result; no message over the server's limit.
  bool saw_edit = false, saw_encode = false, result_started = false;
  for (const v1::EditResponse& response : stream.responses) {
    EXPECT_LE(static_cast<int64_t>(response.ByteSizeLong()), config.max_message_bytes);
    if (response.has_progress()) {
      EXPECT_FALSE(result_started) << "progress after the result";
      saw_edit |= response.progress().stage() == v1::STAGE_EDIT;
      saw_encode |= response.progress().stage() == v1::STAGE_ENCODE;
    } else {
      result_started = true;
    }
  }
  EXPECT_TRUE(saw_edit);
  EXPECT_TRUE(saw_encode);

  // The reassembled reply: the Draco bytes decode to the declared mesh, and
  // the segmentation labels every one of its faces.
  const EditOutcome reply = client_->Edit(request);
  ASSERT_THAT(reply, IsOk());
  const v1::EditSummary& summary = reply->summary;
  // The lossless edited mesh alone needs more than one message.
  ASSERT_GT(static_cast<int64_t>(reply->draco.size()), config.max_message_bytes);
  EXPECT_GE(ResultMessages(stream), 3);
  absl::StatusOr<Mesh> edited = DecodeDraco(reply->draco);
  ASSERT_THAT(edited, IsOk());
  EXPECT_EQ(edited->num_faces(), summary.face_count());
  EXPECT_EQ(edited->num_vertices(), summary.vertex_count());
  ASSERT_EQ(reply->segmentation.face_patch.size(), edited->num_faces());
  EXPECT_EQ(reply->segmentation.summary.face_count(), edited->num_faces());
  const uint32_t patch_count = static_cast<uint32_t>(reply->segmentation.patches.size());
  ASSERT_GT(patch_count, 0u);
  for (uint32_t id : reply->segmentation.face_patch) ASSERT_LT(id, patch_count);

  // The edit: every blend scaled by 1.2, input vertices kept bit for bit.
  ASSERT_GT(summary.blends_size(), 0);
  for (const v1::EditedBlend& blend : summary.blends()) {
    EXPECT_TRUE(blend.has_patch_id());
    EXPECT_NEAR(blend.new_radius(), 1.2 * blend.old_radius(), 1e-6 * blend.old_radius());
    EXPECT_EQ(blend.supports_size(), 2);
  }
  const uint64_t kept = summary.statistics().kept_vertices();
  ASSERT_GT(kept, 0u);
  ASSERT_LE(kept, edited->num_vertices());
  // The kept vertices come first, in input order, with the exact positions
  // of the input as the server decoded it.
  absl::StatusOr<Mesh> decoded_input = DecodeDraco(*input_draco);
  ASSERT_THAT(decoded_input, IsOk());
  size_t next_input = 0;
  for (size_t v = 0; v < kept; ++v) {
    while (next_input < decoded_input->num_vertices() &&
           decoded_input->positions[next_input] != edited->positions[v]) {
      ++next_input;
    }
    ASSERT_LT(next_input, decoded_input->num_vertices())
        << "edited vertex " << v << " is not a later input vertex";
    ++next_input;
  }
  EXPECT_GT(summary.statistics().zone_faces_in(), 0u);
  EXPECT_EQ(edited->num_faces() - summary.statistics().zone_faces_out(),
            input.num_faces() - summary.statistics().zone_faces_in());
  // The job's timings hold both segmentations: repair twice, edit, encode.
  int repairs = 0;
  for (const v1::StageTiming& t : summary.timings()) repairs += t.stage() == v1::STAGE_REPAIR;
  EXPECT_EQ(repairs, 2);
  EXPECT_EQ(summary.timings(summary.timings_size() - 1).stage(), v1::STAGE_ENCODE);
}

TEST_F(EditServiceTest, WorkingEditingRefusesARadiusTheBallNoLongerFits) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  v1::EditRequest request = ScaleRequest(RoundedBox(), 1.0);
  // The box is 30 deep: a ball of radius 40 fits between no two faces.
  request.mutable_set_radius()->set_radius(40);
  const RawEditStream stream = ReadEditStream(target_, request);
  EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << stream.status.error_message();
  EXPECT_EQ(ResultMessages(stream), 0);
  ASSERT_NO_FATAL_FAILURE(ExpectWorkerFree());
}

}  // namespace
}  // namespace blendseg::server
