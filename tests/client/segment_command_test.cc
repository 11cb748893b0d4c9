// Integration tests of the client against an in-process server on
// 127.0.0.1:0: the segment command (face order, output files), info, health,
// bench, and how server errors and deadlines reach the command line.
#include "segment_command.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "bench_command.h"
#include "cli.h"
#include "client/json_value.h"
#include "client/test_meshes.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh_io.h"
#include "option_path.h"
#include "segmentation_ply.h"
#include "server/server.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using ::blendseg::testing::ParseJsonFile;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

constexpr uint32_t kShuffleSeed = 20240607;

std::unique_ptr<server::BlendSegServer> StartServer(server::SegmentRunner runner = nullptr) {
  server::ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 2;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s =
      server::BlendSegServer::Start(config, std::move(runner));
  EXPECT_THAT(s, IsOk());
  return s.ok() ? *std::move(s) : nullptr;
}

std::string Target(const server::BlendSegServer& s) {
  return absl::StrCat("127.0.0.1:", s.port());
}

std::vector<int64_t> FacePatchOf(const std::string& result_json) {
  absl::StatusOr<JsonValue> doc = ParseJsonFile(result_json);
  EXPECT_THAT(doc, IsOk());
  std::vector<int64_t> out;
  if (!doc.ok()) return out;
  for (const JsonValue& v : (*doc)["face_patch"].array) out.push_back(static_cast<int64_t>(v.number));
  return out;
}

class ClientIntegrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("blendseg_client_it_", getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    mesh_ = testing::TwoBoxes(/*edge_length=*/5.0, &first_box_faces_);
    shuffled_ = testing::ShuffleFaces(mesh_, kShuffleSeed, &perm_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  SegmentCommandOptions Options(const server::BlendSegServer& s, const std::string& input,
                                const std::string& out) const {
    SegmentCommandOptions o;
    o.input = input;
    o.out_dir = out;
    o.connection.target = Target(s);
    o.connection.timeout = std::chrono::milliseconds(60'000);
    return o;
  }

  std::filesystem::path dir_;
  Mesh mesh_, shuffled_;
  size_t first_box_faces_ = 0;
  std::vector<size_t> perm_;
};

// The real pipeline on the two boxes and on the same faces shuffled: face i
// of the shuffled file must be labelled like its original face, up to a
// renaming of patch ids.
TEST_F(ClientIntegrationTest, ShuffledInputKeepsItsFaceOrderInResultJson) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  ASSERT_THAT(WriteMeshFile(Path("boxes.ply"), mesh_), IsOk());
  ASSERT_THAT(WriteMeshFile(Path("shuffled.ply"), shuffled_), IsOk());

  absl::StatusOr<SegmentCommandResult> plain =
      RunSegmentCommand(Options(*server, Path("boxes.ply"), Path("plain")));
  ASSERT_THAT(plain, IsOk());
  absl::StatusOr<SegmentCommandResult> shuffled =
      RunSegmentCommand(Options(*server, Path("shuffled.ply"), Path("shuffled")));
  ASSERT_THAT(shuffled, IsOk());

  const std::vector<int64_t> plain_fp = FacePatchOf(plain->result_json_path);
  const std::vector<int64_t> shuffled_fp = FacePatchOf(shuffled->result_json_path);
  ASSERT_EQ(plain_fp.size(), mesh_.num_faces());
  ASSERT_EQ(shuffled_fp.size(), mesh_.num_faces());

  // The labelling separates the two boxes (patches are connected), so a face
  // order mix-up cannot pass the renaming check below.
  std::set<int64_t> box_a, box_b;
  for (size_t f = 0; f < plain_fp.size(); ++f) (f < first_box_faces_ ? box_a : box_b).insert(plain_fp[f]);
  for (const int64_t id : box_a) EXPECT_EQ(box_b.count(id), 0u) << "patch " << id << " spans both boxes";

  std::vector<int64_t> plain_in_shuffled_order(perm_.size());
  for (size_t i = 0; i < perm_.size(); ++i) plain_in_shuffled_order[i] = plain_fp[perm_[i]];
  std::string why;
  EXPECT_TRUE(testing::SameUpToRenaming(shuffled_fp, plain_in_shuffled_order, &why)) << why;
}

// With a runner that labels faces from their geometry only, the labels must
// follow the input file's face order exactly, for every input format and
// with lossless as well as quantised positions.
TEST_F(ClientIntegrationTest, FacePatchFollowsInputOrderForEveryFormat) {
  auto server = StartServer(testing::GeometricRunner);
  ASSERT_NE(server, nullptr);
  std::vector<int32_t> expected(shuffled_.num_faces());
  for (size_t f = 0; f < expected.size(); ++f) {
    expected[f] = testing::GeometricLabel(shuffled_, static_cast<int32_t>(f));
  }
  ASSERT_GT(std::set<int32_t>(expected.begin(), expected.end()).size(), 10u);

  for (const std::string ext : {"ply", "obj", "off", "stl", "drc"}) {
    for (const int bits : {16, 0}) {
      SCOPED_TRACE(absl::StrCat(ext, ", ", bits, " bits"));
      const std::string input = Path("shuffled." + ext);
      ASSERT_THAT(WriteMeshFile(input, shuffled_), IsOk());
      SegmentCommandOptions o = Options(*server, input, Path(absl::StrCat("out_", ext, bits)));
      o.quantization_bits = bits;
      absl::StatusOr<SegmentCommandResult> r = RunSegmentCommand(o);
      ASSERT_THAT(r, IsOk());
      const std::vector<int64_t> fp = FacePatchOf(r->result_json_path);
      ASSERT_EQ(fp.size(), expected.size());
      size_t wrong = 0;
      for (size_t f = 0; f < fp.size(); ++f) wrong += fp[f] != expected[f];
      EXPECT_EQ(wrong, 0u);
    }
  }
}

TEST_F(ClientIntegrationTest, SegmentationPlyIsTheInputMeshWithPatchAndClassPerFace) {
  auto server = StartServer(testing::GeometricRunner);
  ASSERT_NE(server, nullptr);
  ASSERT_THAT(WriteMeshFile(Path("shuffled.ply"), shuffled_), IsOk());
  absl::StatusOr<SegmentCommandResult> r =
      RunSegmentCommand(Options(*server, Path("shuffled.ply"), Path("out")));
  ASSERT_THAT(r, IsOk());

  absl::StatusOr<Mesh> seg = ReadMeshFile(r->segmentation_path);
  ASSERT_THAT(seg, IsOk());
  ASSERT_EQ(seg->num_faces(), shuffled_.num_faces());
  ASSERT_EQ(seg->num_vertices(), shuffled_.num_vertices());
  EXPECT_EQ(seg->faces, shuffled_.faces);  // input order, input corners

  auto props = testing::PlyFaceInts(r->segmentation_path);
  ASSERT_THAT(props, IsOk());
  ASSERT_TRUE(props->count("patch") && props->count("class") && props->count("red"));
  const std::vector<int32_t>& patch = props->at("patch");
  const std::vector<int32_t>& cls = props->at("class");
  ASSERT_EQ(patch.size(), shuffled_.num_faces());
  for (size_t f = 0; f < patch.size(); ++f) {
    ASSERT_EQ(patch[f], static_cast<int32_t>(r->reply.face_patch[f])) << f;
    ASSERT_EQ(cls[f], static_cast<int32_t>(v1::PATCH_CLASS_PLANE)) << f;
    ASSERT_EQ(props->at("red")[f], PatchColor(static_cast<uint32_t>(patch[f]))[0]) << f;
  }

  // result.json carries the schema's top-level keys and the client's counts.
  absl::StatusOr<JsonValue> doc = ParseJsonFile(r->result_json_path);
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["mesh"]["faces"].number, static_cast<double>(shuffled_.num_faces()));
  EXPECT_EQ((*doc)["mesh"]["vertices"].number, static_cast<double>(shuffled_.num_vertices()));
  EXPECT_EQ((*doc)["patches"].array.size(), 12u);
  EXPECT_GT((*doc)["timings_ms"]["total"].number, 0);
  EXPECT_TRUE((*doc)["timings_ms"].Has("decode"));
  EXPECT_TRUE((*doc)["timings_ms"].Has("patches"));
}

TEST_F(ClientIntegrationTest, ServerErrorIsOneLineWithCodeAndExitOne) {
  auto server = StartServer([](const Mesh&, const SegmentOptions&, const SegmentOutputs&,
                               const MeshLimits&, const RunContext&) -> absl::StatusOr<SegmentResult> {
    return absl::InvalidArgumentError("mesh has no faces");
  });
  ASSERT_NE(server, nullptr);
  ASSERT_THAT(WriteMeshFile(Path("boxes.ply"), mesh_), IsOk());
  std::ostringstream out, err;
  const int code = RunCli({"segment", Path("boxes.ply"), "--server", Target(*server), "--out",
                           Path("out")},
                          CliStreams{out, err, false});
  EXPECT_EQ(code, kExitFailure);
  EXPECT_TRUE(absl::EndsWith(err.str(), "\nerror: INVALID_ARGUMENT: mesh has no faces\n"))
      << err.str();
  EXPECT_FALSE(std::filesystem::exists(Path("out/result.json")));
}

TEST_F(ClientIntegrationTest, TimeoutGivesDeadlineExceeded) {
  std::atomic<bool> cancelled_seen{false};
  auto server = StartServer([&cancelled_seen](const Mesh&, const SegmentOptions&,
                                              const SegmentOutputs&, const MeshLimits&,
                                              const RunContext& context)
                                -> absl::StatusOr<SegmentResult> {
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < give_up) {
      if (absl::Status s = context.Check(Stage::kCurvature); !s.ok()) {
        cancelled_seen = true;
        return s;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return absl::InternalError("never cancelled");
  });
  ASSERT_NE(server, nullptr);
  ASSERT_THAT(WriteMeshFile(Path("boxes.ply"), mesh_), IsOk());
  std::ostringstream out, err;
  const auto start = std::chrono::steady_clock::now();
  const int code = RunCli({"segment", Path("boxes.ply"), "--server", Target(*server), "--out",
                           Path("out"), "--timeout", "0.5"},
                          CliStreams{out, err, false});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(code, kExitFailure);
  EXPECT_THAT(err.str(), HasSubstr("error: DEADLINE_EXCEEDED"));
  EXPECT_LT(seconds, 5.0);
  server->Shutdown();
  EXPECT_TRUE(cancelled_seen.load());
}

TEST_F(ClientIntegrationTest, InfoPrintsVersionStagesAndEveryDefaultOption) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  std::ostringstream out, err;
  ASSERT_EQ(RunCli({"info", "--server", Target(*server)}, CliStreams{out, err, false}), kExitOk)
      << err.str();
  EXPECT_THAT(out.str(), HasSubstr("version   "));
  EXPECT_THAT(out.str(), HasSubstr("max_faces="));
  EXPECT_THAT(out.str(), HasSubstr("stages    decode, repair, curvature"));
  for (const OptionField& f : ListOptionFields(v1::SegmentOptions::descriptor())) {
    EXPECT_THAT(out.str(), HasSubstr("  " + f.path + " = ")) << f.path;
  }
  std::ostringstream text;
  ASSERT_EQ(RunCli({"info", "--server", Target(*server), "--textproto"},
                   CliStreams{text, err, false}),
            kExitOk);
  EXPECT_THAT(text.str(), HasSubstr("default_options {"));
}

TEST_F(ClientIntegrationTest, HealthIsZeroWhileServingAndOneAfterShutdown) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const std::string target = Target(*server);
  std::ostringstream out, err;
  EXPECT_EQ(RunCli({"health", "--server", target, "--timeout", "5"}, CliStreams{out, err, false}),
            kExitOk);
  EXPECT_THAT(out.str(), HasSubstr("SERVING"));
  server->Shutdown();
  std::ostringstream out2, err2;
  EXPECT_EQ(RunCli({"health", "--server", target, "--timeout", "2"}, CliStreams{out2, err2, false}),
            kExitFailure);
  EXPECT_THAT(out2.str(), HasSubstr("NOT SERVING"));
}

TEST_F(ClientIntegrationTest, UnreachableServerIsUnavailableOrDeadline) {
  // Port 1 on localhost: nothing listens there.
  ASSERT_THAT(WriteMeshFile(Path("boxes.ply"), mesh_), IsOk());
  std::ostringstream out, err;
  EXPECT_EQ(RunCli({"segment", Path("boxes.ply"), "--server", "127.0.0.1:1", "--out",
                    Path("out"), "--timeout", "2"},
                   CliStreams{out, err, false}),
            kExitFailure);
  EXPECT_THAT(err.str(), ::testing::AnyOf(HasSubstr("error: UNAVAILABLE: "),
                                          HasSubstr("error: DEADLINE_EXCEEDED: ")));
}

TEST_F(ClientIntegrationTest, BenchTabulatesMediansAndSavesJson) {
  auto server = StartServer(testing::GeometricRunner);
  ASSERT_NE(server, nullptr);
  ASSERT_THAT(WriteMeshFile(Path("boxes.ply"), mesh_), IsOk());
  ASSERT_THAT(WriteMeshFile(Path("shuffled.obj"), shuffled_), IsOk());
  std::ostringstream out, err;
  ASSERT_EQ(RunCli({"bench", Path("boxes.ply"), Path("shuffled.obj"), "--server", Target(*server),
                    "--repeat", "2", "--json", Path("bench.json")},
                   CliStreams{out, err, false}),
            kExitOk)
      << err.str();
  EXPECT_THAT(out.str(), HasSubstr("boxes.ply"));
  EXPECT_THAT(out.str(), HasSubstr("shuffled.obj"));
  EXPECT_THAT(out.str(), HasSubstr("  decode"));
  EXPECT_THAT(out.str(), HasSubstr("faces/s"));
  EXPECT_THAT(err.str(), HasSubstr("run 2/2"));
  absl::StatusOr<JsonValue> doc = ParseJsonFile(Path("bench.json"));
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["repeat"].number, 2);
  ASSERT_EQ((*doc)["inputs"].array.size(), 2u);
  const JsonValue& row = (*doc)["inputs"][0];
  EXPECT_EQ(row["faces"].number, static_cast<double>(mesh_.num_faces()));
  EXPECT_EQ(row["client_ms"].array.size(), 2u);
  EXPECT_TRUE(row["stages_ms"].Has("decode"));
  EXPECT_GT(row["faces_per_second"].number, 0);
  // Without --edit there is no edit section.
  EXPECT_THAT(out.str(), ::testing::Not(HasSubstr("edit")));
  EXPECT_FALSE(doc->Has("edit"));
  EXPECT_FALSE(row.Has("edit"));
}

// Needs lib/editing's EditBlends to edit the rounded box, as the
// WorkingEditing tests of edit_command_test.cc.
TEST_F(ClientIntegrationTest, BenchEditReportsTheEditStageOnTopOfSegmentation) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  RoundedBoxSpec spec;  // 12 edge fillets of radius 6
  spec.size = Eigen::Vector3d(50, 40, 30);
  spec.radius = 6;
  spec.edge_length = 1;
  const Mesh box = MakeRoundedBox(spec).mesh;
  ASSERT_THAT(WritePlyFile(Path("box.ply"), box), IsOk());
  std::ostringstream out, err;
  ASSERT_EQ(RunCli({"bench", Path("box.ply"), "--server", Target(*server), "--repeat", "2",
                    "--edit", "scale:1.2", "--timeout", "120", "--json", Path("bench.json")},
                   CliStreams{out, err, false}),
            kExitOk)
      << err.str();
  EXPECT_THAT(err.str(), HasSubstr("edit run 2/2"));
  EXPECT_THAT(out.str(), HasSubstr("\nedit scale_radius 1.2 of every blend, median of 2 runs"));
  EXPECT_THAT(out.str(), ::testing::ContainsRegex("\n  input segmentation +[0-9]+\\.[0-9]\n"));
  EXPECT_THAT(out.str(), ::testing::ContainsRegex("\n  edit +[0-9]+\\.[0-9]\n"));
  EXPECT_THAT(out.str(), ::testing::ContainsRegex("\n  edited segmentation +[0-9]+\\.[0-9]\n"));
  EXPECT_THAT(out.str(), ::testing::ContainsRegex("\nfaces/s \\(edit stage\\) +[0-9]+\n"));

  absl::StatusOr<JsonValue> doc = ParseJsonFile(Path("bench.json"));
  ASSERT_THAT(doc, IsOk());
  EXPECT_EQ((*doc)["edit"]["type"].string, "scale_radius");
  EXPECT_EQ((*doc)["edit"]["scale"].number, 1.2);
  ASSERT_EQ((*doc)["inputs"].array.size(), 1u);
  const JsonValue& row = (*doc)["inputs"][0];
  const JsonValue& edit = row["edit"];
  ASSERT_TRUE(edit.is_object());
  EXPECT_EQ(edit["blends"].number, 12);
  EXPECT_GT(edit["zone_faces_in"].number, 0);
  EXPECT_GT(edit["edited_faces"].number, 0);
  ASSERT_EQ(edit["client_ms"].array.size(), 2u);
  const double edit_stage_ms = edit["edit_stage_ms"].number;
  EXPECT_GT(edit_stage_ms, 0);
  EXPECT_EQ(edit["phases_ms"]["edit"].number, edit_stage_ms);
  EXPECT_EQ(edit["phases_ms"].key_order,
            (std::vector<std::string>{"decode", "input_segmentation", "edit",
                                      "edited_segmentation", "encode"}));
  // The edit call segments twice and edits once, so it outlasts the edit stage.
  EXPECT_GT(edit["client_median_ms"].number, edit_stage_ms);
  EXPECT_EQ(edit["faces_per_second"].number,
            row["faces"].number / (edit["client_median_ms"].number / 1000.0));
  EXPECT_EQ(edit["edit_stage_faces_per_second"].number,
            row["faces"].number / (edit_stage_ms / 1000.0));
  // Every stage is listed with its phase; the segmentation stages twice.
  double stage_sum = 0;
  int curvature_stages = 0;
  for (const JsonValue& stage : edit["stages_ms"].array) {
    if (stage["stage"].string == "curvature") ++curvature_stages;
    if (stage["phase"].string == "edit") stage_sum += stage["ms"].number;
  }
  EXPECT_EQ(curvature_stages, 2);
  EXPECT_NEAR(stage_sum, edit_stage_ms, 1e-9 * edit_stage_ms);
}

TEST(BenchTest, BadEditOperationIsAUsageError) {
  for (const std::string op : {"scale", "scale:0", "scale:x", "radius:-1", "grow:2", "sharpen:1",
                               "add-blends:nan"}) {
    SCOPED_TRACE(op);
    std::ostringstream out, err;
    // Nothing listens on port 1: a call made would fail UNAVAILABLE.
    EXPECT_EQ(RunCli({"bench", "in.ply", "--server", "127.0.0.1:1", "--edit", op},
                     CliStreams{out, err, false}),
              kExitUsage);
    EXPECT_THAT(err.str(), HasSubstr(absl::StrCat(
                               "--edit must be scale:S, radius:R, sharpen or add-blends:R (S, R "
                               "numbers > 0), got '",
                               op, "'")));
    EXPECT_THAT(err.str(), ::testing::Not(HasSubstr("UNAVAILABLE")));
  }
}

TEST(BenchTest, MedianOfOddAndEvenCounts) {
  EXPECT_EQ(Median({3, 1, 2}), 2);
  EXPECT_EQ(Median({4, 1, 3, 2}), 2.5);
  EXPECT_EQ(Median({}), 0);
}

TEST(ReadAndEncodeTest, RejectsBadQuantizationAndGarbageDraco) {
  EXPECT_THAT(ReadAndEncode("/nonexistent.ply", 31),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("quantization")));
  const std::string path = (std::filesystem::temp_directory_path() /
                            absl::StrCat("blendseg_garbage_", getpid(), ".drc"))
                               .string();
  {
    std::ofstream f(path, std::ios::binary);
    f << "this is not a draco file at all";
  }
  EXPECT_THAT(ReadAndEncode(path, 16), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(path)));
  std::filesystem::remove(path);
}

// Draco's quantisation grid spans every position it is given: an unused
// vertex at 1e20 made the 20-bit grid step 1e14 (every face of the part
// collapsed), one at 1e6 made it about 1 on a 100-unit part (61 patches
// instead of 26). Unused vertices are not sent; a far outlier a face uses
// makes the client send lossless.
TEST(ReadAndEncodeTest, FarVerticesDoNotCoarsenTheQuantisation) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(100, 60, 40);
  spec.radius = 6;
  spec.edge_length = 8;
  const Mesh box = MakeRoundedBox(spec).mesh;
  for (const bool referenced : {false, true}) {
    SCOPED_TRACE(referenced ? "a face to a far vertex" : "an unused far vertex");
    Mesh mesh = box;
    mesh.positions.emplace_back(1e20, 1e20, 1e20);
    if (referenced) {
      mesh.positions.emplace_back(1, 2, 3);
      const int32_t n = static_cast<int32_t>(mesh.positions.size());
      mesh.faces.push_back({0, n - 1, n - 2});
    }
    const std::string path = (std::filesystem::temp_directory_path() /
                              absl::StrCat("blendseg_far_", getpid(), ".ply"))
                                 .string();
    ASSERT_THAT(WriteMeshFile(path, mesh), IsOk());
    absl::StatusOr<EncodedInput> input = ReadAndEncode(path, 20);
    std::filesystem::remove(path);
    ASSERT_THAT(input, IsOk());
    absl::StatusOr<Mesh> sent = DecodeDraco(input->draco);
    ASSERT_THAT(sent, IsOk());
    ASSERT_EQ(sent->faces.size(), mesh.faces.size());
    // Face i's corners are where they were (the PLY holds floats), to
    // within the 20-bit grid of the part.
    double worst = 0;
    for (size_t f = 0; f < box.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d& was = input->mesh.positions[mesh.faces[f][k]];
        worst = std::max(worst, (sent->positions[sent->faces[f][k]] - was).norm());
      }
    }
    EXPECT_LE(worst, 1e-3);
  }
}

}  // namespace
}  // namespace blendseg::client
