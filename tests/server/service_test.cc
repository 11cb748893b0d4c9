// Integration tests of the blendseg service: BlendSegServer started
// in-process on 127.0.0.1:0 and driven through the reference client's
// connection library (client/client.h), with the real pipeline or with
// injected runners that block, fail or produce large results on purpose.
// Every wait is bounded (kWaitLimit, and every call has a deadline).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <future>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <google/protobuf/util/message_differencer.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "client.h"
#include "mesh/draco_codec.h"
#include "pipeline/segment.h"
#include "server/convert.h"
#include "server/server.h"
#include "server/service.h"
#include "server/test_support.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::Notification;
using ::blendseg::testing::PollUntil;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::AnyOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::SizeIs;

using Clock = std::chrono::steady_clock;
using SegmentOutcome = absl::StatusOr<client::SegmentReply>;

// ---------------------------------------------------------------------------
// Requests.

v1::SegmentRequest RequestFor(const v1::Mesh& mesh) {
  v1::SegmentRequest request;
  *request.mutable_mesh() = mesh;
  return request;
}

v1::SegmentRequest RawRequest(const Mesh& mesh) { return RequestFor(ToRawMesh(mesh)); }

v1::Mesh DracoMesh(const Mesh& mesh, const DracoEncodeOptions& options = {}) {
  absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
  EXPECT_THAT(bytes, IsOk());
  v1::Mesh out;
  out.set_draco(bytes.ok() ? *bytes : std::string());
  return out;
}

v1::Mesh RawMeshOf(const std::vector<float>& positions, const std::vector<uint32_t>& indices) {
  v1::Mesh mesh;
  v1::RawMesh* raw = mesh.mutable_raw();
  for (float p : positions) raw->add_positions(p);
  for (uint32_t i : indices) raw->add_indices(i);
  return mesh;
}

// A small closed mesh the real pipeline segments in milliseconds.
const Mesh& GoodMesh() {
  static const Mesh* const mesh = new Mesh(MakeSubdividedCube(3));
  return *mesh;
}

// ---------------------------------------------------------------------------
// Runners.

// GateRunner is a SegmentRunner whose first `holding_calls` calls report
// progress and then wait until Release() or until their call is cancelled
// (polling context.cancel as the pipeline's stages do); a held call that
// gets released, and every later call, runs the real pipeline. It records
// how many calls started and the status each returned.
class GateRunner {
 public:
  explicit GateRunner(int holding_calls) : state_(std::make_shared<State>()) {
    state_->holding_calls = holding_calls;
  }

  SegmentRunner runner() const {
    std::shared_ptr<State> state = state_;
    return [state](const Mesh& mesh, const SegmentOptions& options, const SegmentOutputs& outputs,
                   const MeshLimits& limits,
                   const RunContext& context) -> absl::StatusOr<SegmentResult> {
      return Run(*state, mesh, options, outputs, limits, context);
    };
  }

  void Release() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->released = true;
    state_->cv.notify_all();
  }

  // Wait until at least `n` calls have started / returned (bounded).
  bool WaitStarted(int n) const {
    return WaitFor([this, n] { return state_->started >= n; });
  }
  bool WaitReturned(int n) const {
    return WaitFor([this, n] { return static_cast<int>(state_->returned.size()) >= n; });
  }

  int started() const {
    std::lock_guard<std::mutex> lock(state_->mu);
    return state_->started;
  }

  // The status call `index` (0-based, in start order) returned.
  absl::Status returned(int index) const {
    std::lock_guard<std::mutex> lock(state_->mu);
    auto it = state_->returned.find(index);
    return it == state_->returned.end() ? absl::UnknownError("the call has not returned")
                                        : it->second;
  }

 private:
  struct State {
    std::mutex mu;
    std::condition_variable cv;
    int holding_calls = 0;
    int started = 0;
    bool released = false;
    std::map<int, absl::Status> returned;
  };

  template <typename Pred>
  bool WaitFor(Pred done) const {
    std::unique_lock<std::mutex> lock(state_->mu);
    return state_->cv.wait_for(lock, kWaitLimit, done);
  }

  static absl::StatusOr<SegmentResult> Run(State& state, const Mesh& mesh,
                                           const SegmentOptions& options,
                                           const SegmentOutputs& outputs, const MeshLimits& limits,
                                           const RunContext& context) {
    int index = 0;
    {
      std::lock_guard<std::mutex> lock(state.mu);
      index = state.started++;
      state.cv.notify_all();
    }
    absl::Status held = absl::OkStatus();
    if (index < state.holding_calls) {
      context.Report(Stage::kRepair, 0.0, "held by the test");
      held = Hold(state, context);
    }
    absl::StatusOr<SegmentResult> result =
        held.ok() ? RunSegmentation(mesh, options, outputs, limits, context)
                  : absl::StatusOr<SegmentResult>(held);
    {
      std::lock_guard<std::mutex> lock(state.mu);
      state.returned[index] = result.status();
      state.cv.notify_all();
    }
    return result;
  }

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

// SyntheticResult is a result for `faces` faces with `patches` freeform
// patches, every per-face array filled with values that depend on the face,
// and one repair whose detail is `detail_chars` long (to shift the sizes of
// the parts).
SegmentResult SyntheticResult(size_t faces, int patches, size_t detail_chars = 10) {
  SegmentResult result;
  result.statistics.input_faces = static_cast<int64_t>(faces);
  result.statistics.input_vertices = 7;
  result.statistics.working_faces = static_cast<int64_t>(faces);
  result.timings = {{Stage::kRepair, 0.5}};
  RepairAction action;
  action.kind = RepairKind::kWeldedVertices;
  action.count = 1;
  action.detail = std::string(detail_chars, 'd');
  result.repairs.push_back(action);
  result.face_patch.resize(faces);
  result.face_initial_class.resize(faces);
  result.face_k1.resize(faces);
  result.face_k2.resize(faces);
  std::vector<int64_t> counts(static_cast<size_t>(patches), 0);
  for (size_t f = 0; f < faces; ++f) {
    result.face_patch[f] = static_cast<int32_t>((f * 7) % static_cast<size_t>(patches));
    ++counts[static_cast<size_t>(result.face_patch[f])];
    result.face_initial_class[f] = static_cast<uint8_t>(1 + f % 3);
    result.face_k1[f] = 0.25f * static_cast<float>(f);
    result.face_k2[f] = -static_cast<float>(f % 977);
  }
  for (int p = 0; p < patches; ++p) {
    Patch patch;
    patch.id = p;
    patch.patch_class = PatchClass::kFreeform;
    patch.params = FreeformParams{};
    patch.face_count = counts[static_cast<size_t>(p)];
    patch.area = 0.125 * p;
    result.patches.push_back(patch);
  }
  return result;
}

// SequenceRunner returns results[0], results[1], ... to successive calls
// (cycling), after reporting one progress event; INTERNAL when the mesh has
// a different face count than the result.
SegmentRunner SequenceRunner(std::vector<SegmentResult> results) {
  auto shared = std::make_shared<const std::vector<SegmentResult>>(std::move(results));
  auto next = std::make_shared<std::atomic<size_t>>(0);
  return [shared, next](const Mesh& mesh, const SegmentOptions&, const SegmentOutputs&,
                        const MeshLimits&,
                        const RunContext& context) -> absl::StatusOr<SegmentResult> {
    const SegmentResult& result = (*shared)[next->fetch_add(1) % shared->size()];
    if (mesh.num_faces() != result.face_patch.size()) {
      return absl::InternalError(absl::StrCat("SequenceRunner: mesh has ", mesh.num_faces(),
                                              " faces, the result ", result.face_patch.size()));
    }
    context.Report(Stage::kRepair, 1.0, "fixed result");
    return result;
  };
}

SegmentRunner FixedRunner(SegmentResult result) { return SequenceRunner({std::move(result)}); }

// ---------------------------------------------------------------------------
// Raw streams, to see the messages themselves (the Client reassembles them).

struct RawStream {
  std::vector<v1::SegmentResponse> responses;
  grpc::Status status;
};

RawStream ReadSegmentStream(const std::string& target, const v1::SegmentRequest& request) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  std::unique_ptr<v1::BlendSegService::Stub> stub = v1::BlendSegService::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::unique_ptr<grpc::ClientReader<v1::SegmentResponse>> reader =
      stub->Segment(&context, request);
  RawStream out;
  v1::SegmentResponse response;
  while (reader->Read(&response)) out.responses.push_back(std::move(response));
  out.status = reader->Finish();
  return out;
}

// ---------------------------------------------------------------------------
// Fixture.

ServerConfig TestConfig() {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 2;
  config.max_queue = 4;
  config.shutdown_grace = std::chrono::milliseconds(5000);
  return config;
}

class ServiceTest : public ::testing::Test {
 protected:
  // Start starts the server and connects a client to it; call it with
  // ASSERT_NO_FATAL_FAILURE.
  void Start(const ServerConfig& config, SegmentRunner runner = nullptr) {
    absl::StatusOr<std::unique_ptr<BlendSegServer>> server =
        BlendSegServer::Start(config, std::move(runner));
    ASSERT_THAT(server, IsOk());
    server_ = *std::move(server);
    ASSERT_GT(server_->port(), 0);
    target_ = absl::StrCat("127.0.0.1:", server_->port());
    client::ConnectionOptions options;
    options.target = target_;
    options.timeout = kWaitLimit;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    ASSERT_THAT(c, IsOk());
    client_ = *std::move(c);
    ASSERT_THAT(client_->CheckHealth(), IsOk());
  }

  // SegmentAsync runs client_->Segment on another thread; `on_done` (if
  // given) is called on that thread when the call has returned.
  std::future<SegmentOutcome> SegmentAsync(v1::SegmentRequest request,
                                           std::function<void()> on_done = nullptr) {
    client::Client* c = client_.get();
    return std::async(std::launch::async,
                      [c, request = std::move(request), on_done = std::move(on_done)] {
                        SegmentOutcome outcome = c->Segment(request);
                        if (on_done) on_done();
                        return outcome;
                      });
  }

  // RaceForTheLastQueueSlot sends two calls at once while every worker is
  // held and one queue slot is free: one of them is queued, the other must
  // be refused without waiting. It stores the outcome of the call that
  // returned first in `first` and the other call in `other`; false when
  // neither returned within kWaitLimit.
  bool RaceForTheLastQueueSlot(const v1::SegmentRequest& request, SegmentOutcome* first,
                               std::future<SegmentOutcome>* other) {
    struct FirstDone {
      Notification done;
      std::atomic<int> index{-1};
    };
    auto first_done = std::make_shared<FirstDone>();
    std::future<SegmentOutcome> calls[2];
    for (int i = 0; i < 2; ++i) {
      calls[i] = SegmentAsync(request, [first_done, i] {
        int none = -1;
        if (first_done->index.compare_exchange_strong(none, i)) first_done->done.Notify();
      });
    }
    if (!first_done->done.WaitFor()) return false;
    const int winner = first_done->index.load();
    *first = calls[winner].get();
    *other = std::move(calls[1 - winner]);
    return true;
  }

  // ExpectGoodMeshSegments checks that the server is SERVING and segments
  // GoodMesh() with the real pipeline.
  void ExpectGoodMeshSegments() {
    EXPECT_THAT(client_->CheckHealth(), IsOk());
    const SegmentOutcome reply = client_->Segment(RawRequest(GoodMesh()));
    ASSERT_THAT(reply, IsOk());
    EXPECT_EQ(reply->face_patch.size(), GoodMesh().num_faces());
  }

  std::unique_ptr<BlendSegServer> server_;
  std::unique_ptr<client::Client> client_;
  std::string target_;
};

template <typename T>
bool Ready(const std::future<T>& future) {
  return future.wait_for(kWaitLimit) == std::future_status::ready;
}

template <typename T>
bool StillRunning(const std::future<T>& future) {
  return future.wait_for(std::chrono::seconds(0)) != std::future_status::ready;
}

// ---------------------------------------------------------------------------
// The real pipeline.

// The stages every Segment job runs today: the server's decode, then
// RunSegmentation's. Later pipeline stages may add to them.
const std::vector<v1::Stage>& CoreStages() {
  static const std::vector<v1::Stage>* const stages = new std::vector<v1::Stage>{
      v1::STAGE_DECODE,           v1::STAGE_REPAIR,  v1::STAGE_CURVATURE,
      v1::STAGE_INITIAL_LABELLING, v1::STAGE_PATCHES, v1::STAGE_FITTING};
  return *stages;
}

TEST_F(ServiceTest, RealPipelineStreamsOrderedProgressThenAWholeResult) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(40, 30, 20);
  spec.radius = 4;
  spec.edge_length = 2;
  const Mesh mesh = MakeRoundedBox(spec).mesh;
  const v1::SegmentRequest request = RawRequest(mesh);

  // The messages themselves: progress only before the first result part,
  // stages in pipeline order, fractions in [0, 1], each stage ending at 1.
  const RawStream stream = ReadSegmentStream(target_, request);
  ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();
  size_t first_result = stream.responses.size();
  for (size_t i = 0; i < stream.responses.size(); ++i) {
    if (stream.responses[i].has_result()) {
      first_result = i;
      break;
    }
  }
  ASSERT_GT(first_result, 0u) << "no progress before the result";
  ASSERT_LT(first_result, stream.responses.size()) << "no result part";
  std::map<v1::Stage, double> last_fraction;
  v1::Stage previous_stage = v1::STAGE_UNSPECIFIED;
  double previous_elapsed = 0;
  for (size_t i = 0; i < stream.responses.size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "message " << i);
    const v1::SegmentResponse& response = stream.responses[i];
    if (i >= first_result) {
      EXPECT_TRUE(response.has_result()) << "progress after the result began";
      continue;
    }
    ASSERT_TRUE(response.has_progress());
    const v1::Progress& progress = response.progress();
    EXPECT_GE(progress.stage(), previous_stage) << "stages out of pipeline order";
    EXPECT_GE(progress.fraction(), 0.0);
    EXPECT_LE(progress.fraction(), 1.0);
    EXPECT_GE(progress.elapsed_ms(), previous_elapsed);
    previous_stage = progress.stage();
    previous_elapsed = progress.elapsed_ms();
    last_fraction[progress.stage()] = progress.fraction();
  }
  std::vector<v1::Stage> progress_stages;
  for (const auto& [stage, fraction] : last_fraction) {
    progress_stages.push_back(stage);
    EXPECT_EQ(fraction, 1.0) << "stage " << v1::Stage_Name(stage) << " did not end at 1";
  }
  EXPECT_THAT(progress_stages, ::testing::IsSupersetOf(CoreStages()));

  // The same call through the client: reassembled and consistent.
  std::vector<v1::Progress> seen;
  const SegmentOutcome reply =
      client_->Segment(request, [&seen](const v1::Progress& p) { seen.push_back(p); });
  ASSERT_THAT(reply, IsOk());
  EXPECT_EQ(seen.size(), reply->progress.size());
  EXPECT_FALSE(seen.empty());

  const v1::SegmentSummary& summary = reply->summary;
  EXPECT_EQ(summary.face_count(), mesh.num_faces());
  EXPECT_EQ(summary.vertex_count(), mesh.num_vertices());
  EXPECT_EQ(summary.statistics().input_faces(), mesh.num_faces());
  EXPECT_EQ(summary.statistics().working_faces(), mesh.num_faces());  // a clean mesh
  EXPECT_THAT(summary.repairs(), SizeIs(0));
  ASSERT_EQ(reply->face_patch.size(), mesh.num_faces());

  // One timing per stage that ran (the stages progress was reported for),
  // in pipeline order, each one a stage GetServerInfo lists.
  std::vector<v1::Stage> timing_stages;
  for (const v1::StageTiming& timing : summary.timings()) {
    timing_stages.push_back(timing.stage());
    EXPECT_GE(timing.ms(), 0.0);
    EXPECT_TRUE(std::isfinite(timing.ms()));
  }
  EXPECT_TRUE(std::is_sorted(timing_stages.begin(), timing_stages.end()));
  EXPECT_EQ(std::adjacent_find(timing_stages.begin(), timing_stages.end()), timing_stages.end())
      << "a stage has two timings";
  EXPECT_EQ(timing_stages, progress_stages);
  const absl::StatusOr<v1::GetServerInfoResponse> info = client_->GetServerInfo();
  ASSERT_THAT(info, IsOk());
  const std::set<int> listed(info->stages().begin(), info->stages().end());
  for (v1::Stage stage : timing_stages) {
    EXPECT_EQ(listed.count(stage), 1u) << v1::Stage_Name(stage) << " is not in GetServerInfo";
  }

  // Patches: ids 0..n-1, and their face counts and areas match face_patch.
  const uint64_t patch_count = summary.patch_count();
  ASSERT_GT(patch_count, 0u);
  ASSERT_EQ(reply->patches.size(), patch_count);
  EXPECT_EQ(summary.statistics().patches(), patch_count);
  std::vector<uint32_t> faces_per_patch(patch_count, 0);
  std::vector<double> area_per_patch(patch_count, 0);
  Mesh as_sent;  // the float positions the server received
  for (const Eigen::Vector3d& p : mesh.positions) as_sent.positions.push_back(p.cast<float>().cast<double>());
  as_sent.faces = mesh.faces;
  for (size_t f = 0; f < reply->face_patch.size(); ++f) {
    const uint32_t id = reply->face_patch[f];
    ASSERT_LT(id, patch_count) << "face " << f;
    ++faces_per_patch[id];
    area_per_patch[id] += FaceArea(as_sent, static_cast<int32_t>(f));
  }
  for (uint64_t p = 0; p < patch_count; ++p) {
    SCOPED_TRACE(::testing::Message() << "patch " << p);
    const v1::Patch& patch = reply->patches[p];
    EXPECT_EQ(patch.id(), p);
    EXPECT_EQ(patch.face_count(), faces_per_patch[p]);
    // One face is ~1e-3 of a patch's area; 1e-6 allows for rounding only.
    EXPECT_NEAR(patch.area(), area_per_patch[p], 1e-6 * area_per_patch[p]);
    EXPECT_NE(patch.patch_class(), v1::PATCH_CLASS_UNSPECIFIED);
    if (patch.patch_class() == v1::PATCH_CLASS_PLANE) {
      ASSERT_TRUE(patch.has_plane());
      const v1::Vec3& n = patch.plane().normal();
      EXPECT_NEAR(std::sqrt(n.x() * n.x() + n.y() * n.y() + n.z() * n.z()), 1.0, 1e-9);
    }
  }

  // The raw stream's face_patch is the same (the pipeline is deterministic
  // and the client put the parts together in order).
  std::vector<uint32_t> raw_face_patch;
  for (size_t i = first_result; i < stream.responses.size(); ++i) {
    const v1::SegmentResultPart& part = stream.responses[i].result();
    raw_face_patch.insert(raw_face_patch.end(), part.face_patch().begin(), part.face_patch().end());
  }
  EXPECT_EQ(raw_face_patch, reply->face_patch);
}

TEST_F(ServiceTest, DracoInputKeepsItsFaceOrder) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  const Mesh mesh = MakeSubdividedCube(4);
  const SegmentOutcome from_raw = client_->Segment(RawRequest(mesh));
  const SegmentOutcome from_draco = client_->Segment(RequestFor(DracoMesh(mesh)));
  ASSERT_THAT(from_raw, IsOk());
  ASSERT_THAT(from_draco, IsOk());
  ASSERT_EQ(from_draco->face_patch.size(), mesh.num_faces());
  // 16-bit quantisation keeps a 4 x 4 grid on a cube of side 10 exact, so
  // both encodings give the same mesh and the same segmentation.
  EXPECT_EQ(from_draco->face_patch, from_raw->face_patch);
  EXPECT_EQ(from_draco->summary.patch_count(), from_raw->summary.patch_count());
}

// ---------------------------------------------------------------------------
// Bad input.

struct BadInput {
  std::string name;
  v1::SegmentRequest request;
  std::string message;  // a substring the error must contain
};

std::vector<BadInput> BadInputs(uint64_t max_faces) {
  std::vector<BadInput> cases;
  auto add = [&cases](std::string name, v1::SegmentRequest request, std::string message) {
    cases.push_back({std::move(name), std::move(request), std::move(message)});
  };
  const std::vector<float> triangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();

  v1::Mesh not_draco;
  not_draco.set_draco("solid cube\nfacet normal 0 0 1\n");  // ASCII STL, not Draco
  add("bytes that are not Draco", RequestFor(not_draco), "not a Draco file");

  v1::Mesh truncated = DracoMesh(MakeSubdividedCube(4));
  truncated.set_draco(truncated.draco().substr(0, truncated.draco().size() / 2));
  add("truncated Draco", RequestFor(truncated), "corrupt or truncated");

  v1::Mesh cloud;
  cloud.set_draco(::blendseg::testing::DracoPointCloud());
  add("Draco point cloud", RequestFor(cloud), "point cloud, not a mesh");

  v1::Mesh empty_draco;
  empty_draco.set_draco("");
  add("empty Draco bytes", RequestFor(empty_draco), "mesh.draco is empty");

  add("raw mesh with vertices and zero faces", RequestFor(RawMeshOf(triangle, {})),
      "mesh has 3 vertices but 0 faces; a point cloud is not accepted");
  add("raw mesh with nothing", RequestFor(RawMeshOf({}, {})), "mesh has no faces");
  add("index out of range", RequestFor(RawMeshOf(triangle, {0, 1, 2, 2, 1, 3})),
      "face 1 corner 2 refers to vertex 3 but the mesh has 3 vertices");
  add("NaN coordinate", RequestFor(RawMeshOf({0, 0, 0, 1, nan, 0, 0, 1, 0}, {0, 1, 2})),
      "vertex 1 has a non-finite coordinate");
  add("infinite coordinate", RequestFor(RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, inf}, {0, 1, 2})),
      "vertex 2 has a non-finite coordinate");
  add("indices not a multiple of 3",
      RequestFor(RawMeshOf(triangle, {0, 1, 2, 0, 1, 2, 0, 1, 2, 0})),
      "faces that are not triangles: indices length 10 is not a multiple of 3");
  add("positions not a multiple of 3", RequestFor(RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1}, {0, 1, 2})),
      "positions length 8 is not a multiple of 3");

  // MakeSubdividedCube(n) has 12 n^2 faces; pick n so that it is over.
  int n = 1;
  while (12ull * n * n <= max_faces) ++n;
  const Mesh big = MakeSubdividedCube(n);
  const std::string over = absl::StrCat("mesh has ", big.num_faces(),
                                        " faces, more than the limit of ", max_faces);
  add("raw mesh over max_faces", RawRequest(big), over);
  add("Draco mesh over max_faces", RequestFor(DracoMesh(big)), over);

  add("request without mesh", v1::SegmentRequest(), "request has no mesh");

  v1::SegmentRequest bad_option = RawRequest(GoodMesh());
  bad_option.mutable_options()->mutable_initial_labelling()->set_sigma1(-1);
  add("option out of range", bad_option, "initial_labelling.sigma1 must be a finite number in [0.01, 10], got -1");
  return cases;
}

TEST_F(ServiceTest, EveryBadInputIsInvalidArgumentAndTheServerKeepsServing) {
  ServerConfig config = TestConfig();
  config.max_faces = 500;
  ASSERT_NO_FATAL_FAILURE(Start(config));
  for (const BadInput& bad : BadInputs(config.max_faces)) {
    SCOPED_TRACE(bad.name);
    EXPECT_THAT(client_->Segment(bad.request),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(bad.message)));
    ASSERT_NO_FATAL_FAILURE(ExpectGoodMeshSegments());
  }
}

// Non-manifold input is handled, not refused: repair reports the edge
// (lib/mesh/repair.h) and the pipeline treats it as a cut.
TEST_F(ServiceTest, NonManifoldEdgeIsSegmentedAndReportedWithItsLocation) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  Mesh mesh = MakeSubdividedCube(3);
  const int32_t a = mesh.faces[0][0];
  const int32_t b = mesh.faces[0][1];
  // Faces on edge a-b before the fin: face 0 and its neighbour.
  std::set<uint64_t> on_edge;
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    const Triangle& t = mesh.faces[f];
    if (std::count(t.begin(), t.end(), a) == 1 && std::count(t.begin(), t.end(), b) == 1) {
      on_edge.insert(f);
    }
  }
  ASSERT_EQ(on_edge.size(), 2u);
  // A fin: a third face on edge a-b, sticking out of the cube.
  mesh.positions.push_back(0.5 * (mesh.positions[a] + mesh.positions[b]) +
                           Eigen::Vector3d(-3.0, -2.0, -1.0));
  mesh.faces.push_back({a, b, static_cast<int32_t>(mesh.positions.size() - 1)});
  on_edge.insert(mesh.num_faces() - 1);

  const SegmentOutcome reply = client_->Segment(RawRequest(mesh));
  ASSERT_THAT(reply, IsOk());
  EXPECT_EQ(reply->face_patch.size(), mesh.num_faces());
  EXPECT_EQ(reply->summary.statistics().working_faces(), mesh.num_faces());
  const v1::MeshRepair* non_manifold = nullptr;
  for (const v1::MeshRepair& repair : reply->summary.repairs()) {
    if (repair.kind() == v1::REPAIR_KIND_NON_MANIFOLD_EDGES) non_manifold = &repair;
  }
  ASSERT_NE(non_manifold, nullptr) << "no NON_MANIFOLD_EDGES repair reported";
  EXPECT_EQ(non_manifold->count(), 1u);
  EXPECT_THAT(non_manifold->detail(), HasSubstr("more than two faces"));
  ASSERT_EQ(non_manifold->examples_size(), 1);
  EXPECT_EQ(on_edge.count(non_manifold->examples(0)), 1u)
      << "example face " << non_manifold->examples(0) << " is not on the non-manifold edge";
  for (uint32_t id : reply->face_patch) ASSERT_LT(id, reply->summary.patch_count());
}

// ---------------------------------------------------------------------------
// Admission, cancellation, deadlines.

TEST_F(ServiceTest, FullQueueIsRefusedWithResourceExhaustedAtOnce) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  config.max_queue = 1;
  GateRunner gate(/*holding_calls=*/1);
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));
  const v1::SegmentRequest request = RawRequest(GoodMesh());

  std::future<SegmentOutcome> running = SegmentAsync(request);
  ASSERT_TRUE(gate.WaitStarted(1));
  // Two more calls race for the one queue slot: exactly one waits, the other
  // is refused while the first job still holds the worker.
  SegmentOutcome refused = absl::UnknownError("unset");
  std::future<SegmentOutcome> queued;
  ASSERT_TRUE(RaceForTheLastQueueSlot(request, &refused, &queued)) << "neither call was refused";
  EXPECT_THAT(refused, StatusIs(absl::StatusCode::kResourceExhausted,
                                HasSubstr("job queue full: 1 jobs waiting, limit 1")));
  EXPECT_TRUE(StillRunning(queued));
  EXPECT_TRUE(StillRunning(running));

  // Refusal does not wait for anything.
  const Clock::time_point start = Clock::now();
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("job queue full")));
  EXPECT_LT(Clock::now() - start, std::chrono::seconds(3));
  EXPECT_EQ(gate.started(), 1);

  gate.Release();
  ASSERT_TRUE(Ready(running));
  ASSERT_TRUE(Ready(queued));
  EXPECT_THAT(running.get(), IsOk());
  EXPECT_THAT(queued.get(), IsOk());
  EXPECT_EQ(gate.started(), 2);
  ASSERT_NO_FATAL_FAILURE(ExpectGoodMeshSegments());
}

TEST_F(ServiceTest, CancelledCallStopsItsJobAndFreesTheWorker) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  GateRunner gate(/*holding_calls=*/1);
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));
  const v1::SegmentRequest request = RawRequest(GoodMesh());

  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kWaitLimit);
  std::future<SegmentOutcome> cancelled = std::async(std::launch::async, [&] {
    return client_->SegmentWithContext(&context, request);
  });
  ASSERT_TRUE(gate.WaitStarted(1));
  context.TryCancel();
  ASSERT_TRUE(Ready(cancelled));
  EXPECT_THAT(cancelled.get(), StatusIs(absl::StatusCode::kCancelled, ::testing::_));

  // The job saw the cancellation (it was never released).
  ASSERT_TRUE(gate.WaitReturned(1));
  EXPECT_THAT(gate.returned(0),
              StatusIs(absl::StatusCode::kCancelled, HasSubstr("cancelled during repair")));
  // The only worker is free again: the next call runs and completes.
  ASSERT_NO_FATAL_FAILURE(ExpectGoodMeshSegments());
  EXPECT_EQ(gate.started(), 2);
}

TEST_F(ServiceTest, DeadlineEndsARunningJobAndFreesTheWorker) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  GateRunner gate(/*holding_calls=*/1);  // runs until its call is cancelled
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));

  grpc::ClientContext context;
  constexpr auto kDeadline = std::chrono::milliseconds(300);
  context.set_deadline(std::chrono::system_clock::now() + kDeadline);
  const Clock::time_point start = Clock::now();
  const SegmentOutcome outcome = client_->SegmentWithContext(&context, RawRequest(GoodMesh()));
  const auto elapsed = Clock::now() - start;
  EXPECT_THAT(outcome, StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
  EXPECT_GE(elapsed, kDeadline - std::chrono::milliseconds(50));
  EXPECT_LT(elapsed, kDeadline + std::chrono::seconds(3));

  // The job stopped by itself (the token carries the deadline, and gRPC
  // cancels the call when it passes, whichever the job sees first).
  ASSERT_TRUE(gate.WaitReturned(1));
  EXPECT_THAT(gate.returned(0), AnyOf(StatusIs(absl::StatusCode::kDeadlineExceeded,
                                               HasSubstr("deadline exceeded during repair")),
                                      StatusIs(absl::StatusCode::kCancelled,
                                               HasSubstr("cancelled during repair"))));
  ASSERT_NO_FATAL_FAILURE(ExpectGoodMeshSegments());
}

TEST_F(ServiceTest, JobWhoseDeadlinePassedInTheQueueNeverRuns) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  GateRunner gate(/*holding_calls=*/1);
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));
  const v1::SegmentRequest request = RawRequest(GoodMesh());

  std::future<SegmentOutcome> running = SegmentAsync(request);
  ASSERT_TRUE(gate.WaitStarted(1));
  grpc::ClientContext context;
  const auto deadline = std::chrono::system_clock::now() + std::chrono::milliseconds(300);
  context.set_deadline(deadline);
  EXPECT_THAT(client_->SegmentWithContext(&context, request),
              StatusIs(absl::StatusCode::kDeadlineExceeded, ::testing::_));
  // The server's deadline is the client's plus the request's transit time
  // (gRPC sends the time left), and nothing the server does before the job
  // reaches a worker is observable. So this one wait is on the clock: once
  // it is over, the server's deadline has certainly passed too.
  std::this_thread::sleep_until(deadline + std::chrono::milliseconds(500));

  gate.Release();
  ASSERT_TRUE(Ready(running));
  EXPECT_THAT(running.get(), IsOk());
  ASSERT_NO_FATAL_FAILURE(ExpectGoodMeshSegments());
  // The held call and the last one ran; the expired one was dropped unrun.
  EXPECT_EQ(gate.started(), 2);
}

// ---------------------------------------------------------------------------
// Edit, GetServerInfo, health.

TEST_F(ServiceTest, GetServerInfoReportsVersionLimitsDefaultsAndStages) {
  ServerConfig config = TestConfig();
  config.workers = 3;
  config.max_queue = 7;
  config.max_message_bytes = 8 << 20;
  config.max_faces = 12345;
  ASSERT_NO_FATAL_FAILURE(Start(config));
  const absl::StatusOr<v1::GetServerInfoResponse> info = client_->GetServerInfo();
  ASSERT_THAT(info, IsOk());
  EXPECT_EQ(info->version(), ServerVersion());
  EXPECT_THAT(info->version(), ::testing::MatchesRegex("[0-9]+\\.[0-9]+\\.[0-9]+.*"));
  EXPECT_EQ(info->limits().max_message_bytes(), 8u << 20);
  EXPECT_EQ(info->limits().max_faces(), 12345u);
  EXPECT_EQ(info->limits().workers(), 3u);
  EXPECT_EQ(info->limits().max_queue(), 7u);

  const SegmentOptions defaults;
  const v1::SegmentOptions& reported = info->default_options();
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(reported,
                                                                 OptionsToProto(defaults)))
      << reported.DebugString();
  ASSERT_TRUE(reported.curvature().has_neighbourhood_radius());
  EXPECT_EQ(reported.curvature().neighbourhood_radius(), defaults.curvature.neighbourhood_radius);
  ASSERT_TRUE(reported.initial_labelling().has_sigma1());
  EXPECT_EQ(reported.initial_labelling().sigma1(), defaults.initial_labelling.sigma1);
  EXPECT_EQ(reported.initial_labelling().xi(), defaults.initial_labelling.xi);

  EXPECT_THAT(info->stages(),
              ElementsAre(v1::STAGE_DECODE, v1::STAGE_REPAIR, v1::STAGE_CURVATURE,
                          v1::STAGE_INITIAL_LABELLING, v1::STAGE_SUPERFACETS,
                          v1::STAGE_SUPERFACET_LABELLING, v1::STAGE_PATCHES, v1::STAGE_FITTING,
                          v1::STAGE_BLEND_FITTING, v1::STAGE_EDIT, v1::STAGE_ENCODE));
}

TEST_F(ServiceTest, HealthIsServingForTheServerAndTheService) {
  ASSERT_NO_FATAL_FAILURE(Start(TestConfig()));
  EXPECT_THAT(client_->CheckHealth(""), IsOk());
  EXPECT_THAT(client_->CheckHealth(v1::BlendSegService::service_full_name()), IsOk());
  EXPECT_THAT(client_->CheckHealth("no.such.Service"),
              StatusIs(absl::StatusCode::kNotFound, ::testing::_));
}

// ---------------------------------------------------------------------------
// Shutdown.

TEST_F(ServiceTest, ShutdownRefusesNewWorkAndLetsTheInFlightJobFinish) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  config.shutdown_grace = kWaitLimit;
  GateRunner gate(/*holding_calls=*/1);
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));
  const v1::SegmentRequest request = RawRequest(GoodMesh());

  std::future<SegmentOutcome> in_flight = SegmentAsync(request);
  ASSERT_TRUE(gate.WaitStarted(1));
  std::future<void> shutdown =
      std::async(std::launch::async, [this] { server_->Shutdown(); });

  ASSERT_TRUE(PollUntil([this] { return !client_->CheckHealth().ok(); }));
  EXPECT_THAT(client_->CheckHealth(),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("NOT_SERVING")));
  EXPECT_THAT(client_->CheckHealth(v1::BlendSegService::service_full_name()),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("NOT_SERVING")));
  EXPECT_THAT(client_->Segment(request),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("server is shutting down")));
  EXPECT_TRUE(StillRunning(shutdown)) << "Shutdown did not wait for the in-flight job";
  EXPECT_TRUE(StillRunning(in_flight));

  gate.Release();
  ASSERT_TRUE(Ready(in_flight));
  const SegmentOutcome reply = in_flight.get();
  ASSERT_THAT(reply, IsOk());
  EXPECT_EQ(reply->face_patch.size(), GoodMesh().num_faces());
  ASSERT_TRUE(Ready(shutdown));
  shutdown.get();
  server_->Wait();  // returns at once: Shutdown has completed

  EXPECT_THAT(client_->Segment(request), StatusIs(absl::StatusCode::kUnavailable, ::testing::_));
  EXPECT_THAT(client_->CheckHealth(), StatusIs(absl::StatusCode::kUnavailable, ::testing::_));
  EXPECT_EQ(gate.started(), 1);
}

TEST_F(ServiceTest, ShutdownCancelsWhatOutlivesTheGracePeriod) {
  ServerConfig config = TestConfig();
  config.workers = 1;
  config.max_queue = 1;
  constexpr auto kGrace = std::chrono::milliseconds(300);
  config.shutdown_grace = kGrace;
  GateRunner gate(/*holding_calls=*/1);  // never released
  ASSERT_NO_FATAL_FAILURE(Start(config, gate.runner()));
  const v1::SegmentRequest request = RawRequest(GoodMesh());

  std::future<SegmentOutcome> running = SegmentAsync(request);
  ASSERT_TRUE(gate.WaitStarted(1));
  // Fill the queue (see FullQueueIsRefusedWithResourceExhaustedAtOnce).
  SegmentOutcome refused = absl::UnknownError("unset");
  std::future<SegmentOutcome> queued;
  ASSERT_TRUE(RaceForTheLastQueueSlot(request, &refused, &queued)) << "neither call was refused";
  EXPECT_THAT(refused, StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("job queue full")));

  const Clock::time_point start = Clock::now();
  server_->Shutdown();
  const auto took = Clock::now() - start;
  EXPECT_GE(took, kGrace - std::chrono::milliseconds(20));
  EXPECT_LT(took, kWaitLimit);

  // Every call has a final status: the running job was cancelled (and the
  // call answered UNAVAILABLE, which clients retry elsewhere), the queued
  // one dropped.
  ASSERT_TRUE(Ready(running));
  ASSERT_TRUE(Ready(queued));
  EXPECT_THAT(running.get(),
              StatusIs(absl::StatusCode::kUnavailable,
                       HasSubstr("server shut down while the job ran (cancelled during repair)")));
  EXPECT_THAT(queued.get(), StatusIs(absl::StatusCode::kUnavailable,
                                     HasSubstr("server shut down before the job started")));
  EXPECT_EQ(gate.started(), 1);
  ASSERT_TRUE(gate.WaitReturned(1));
  EXPECT_THAT(gate.returned(0), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
}

// ---------------------------------------------------------------------------
// Large results.

// The smallest max_message_bytes the server accepts (server.cc).
constexpr int64_t kSmallMessageBytes = 64 << 10;

TEST_F(ServiceTest, LargeResultIsSplitIntoPartsTheClientReassembles) {
  const Mesh mesh = MakeSubdividedCube(40);  // 19200 faces
  constexpr int kPatches = 300;              // two-byte patch ids
  const SegmentResult result = SyntheticResult(mesh.num_faces(), kPatches);
  ServerConfig config = TestConfig();
  config.max_message_bytes = kSmallMessageBytes;
  ASSERT_NO_FATAL_FAILURE(Start(config, FixedRunner(result)));

  // Edgebreaker compresses enough for the request to fit the small limit;
  // the runner does not care about the decoded face order.
  DracoEncodeOptions compact;
  compact.preserve_order = false;
  compact.compression_level = 10;
  v1::SegmentRequest request = RequestFor(DracoMesh(mesh, compact));
  ASSERT_LT(request.ByteSizeLong(), static_cast<size_t>(kSmallMessageBytes) / 2);
  request.mutable_content()->set_face_initial_class(true);
  request.mutable_content()->set_face_curvature(true);

  // About 11 bytes per face: 200 KiB of per-face arrays.
  const RawStream stream = ReadSegmentStream(target_, request);
  ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();
  int parts = 0;
  for (const v1::SegmentResponse& response : stream.responses) {
    EXPECT_LE(response.ByteSizeLong(), static_cast<size_t>(kSmallMessageBytes));
    if (response.has_result()) ++parts;
  }
  EXPECT_GE(parts, 3);

  const SegmentOutcome reply = client_->Segment(request);
  ASSERT_THAT(reply, IsOk());
  EXPECT_EQ(reply->summary.face_count(), mesh.num_faces());
  ASSERT_EQ(reply->face_patch.size(), mesh.num_faces());
  ASSERT_EQ(reply->face_initial_class.size(), mesh.num_faces());
  ASSERT_EQ(reply->face_k1.size(), mesh.num_faces());
  ASSERT_EQ(reply->face_k2.size(), mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    if (reply->face_patch[f] != static_cast<uint32_t>(result.face_patch[f]) ||
        reply->face_initial_class[f] != result.face_initial_class[f] ||
        reply->face_k1[f] != result.face_k1[f] || reply->face_k2[f] != result.face_k2[f]) {
      FAIL() << "face " << f << " differs after reassembly";
    }
  }
  ASSERT_EQ(reply->patches.size(), static_cast<size_t>(kPatches));
  for (int p = 0; p < kPatches; ++p) {
    EXPECT_EQ(reply->patches[p].id(), static_cast<uint32_t>(p));
    EXPECT_EQ(reply->patches[p].face_count(),
              static_cast<uint32_t>(result.patches[p].face_count));
  }
}

// A result part may fill its budget to the byte; the SegmentResponse around
// it (a tag and a length) must still fit max_message_bytes, or gRPC refuses
// to send it ("Sent message larger than max") and the result is lost.
TEST_F(ServiceTest, PartsThatFillTheirBudgetExactlyStillFitTheMessageLimit) {
  const Mesh mesh = MakeSubdividedCube(2);  // 48 faces
  constexpr int kPatches = 8000;             // ~160 KB: the patch list needs several parts
  // The patches are ~20 bytes each, so lengthening the first part's summary
  // one byte at a time over 40 results moves the end of the first part
  // through every remainder: one of them fills its budget exactly, whatever
  // the server adds to the summary.
  std::vector<SegmentResult> results;
  for (size_t chars = 10; chars < 50; ++chars) {
    results.push_back(SyntheticResult(mesh.num_faces(), kPatches, chars));
  }
  ServerConfig config = TestConfig();
  config.max_message_bytes = kSmallMessageBytes;
  ASSERT_NO_FATAL_FAILURE(Start(config, SequenceRunner(results)));
  const v1::SegmentRequest request = RawRequest(mesh);

  size_t largest = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "result " << i);
    const RawStream stream = ReadSegmentStream(target_, request);
    ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();
    int parts = 0;
    for (const v1::SegmentResponse& response : stream.responses) {
      EXPECT_LE(response.ByteSizeLong(), static_cast<size_t>(kSmallMessageBytes));
      largest = std::max(largest, response.ByteSizeLong());
      if (response.has_result()) ++parts;
    }
    EXPECT_GE(parts, 3);
  }
  // The sweep did reach the limit.
  EXPECT_GE(largest, static_cast<size_t>(kSmallMessageBytes) - 8);

  // And the client reassembles such a result (the sequence starts over).
  const SegmentOutcome reply = client_->Segment(request);
  ASSERT_THAT(reply, IsOk());
  ASSERT_EQ(reply->patches.size(), static_cast<size_t>(kPatches));
  EXPECT_EQ(reply->summary.repairs(0).detail(), results[0].repairs[0].detail);
  ASSERT_EQ(reply->face_patch.size(), mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    EXPECT_EQ(reply->face_patch[f], static_cast<uint32_t>(results[0].face_patch[f]));
  }
}

}  // namespace
}  // namespace blendseg::server
