// Tests of `blendseg edit` (client/edit_command.h through the CLI entry point
// RunCli) against an in-process server on 127.0.0.1:0: the files it writes,
// how server errors and bad flags reach the command line, and that nothing
// is written for an edit that fails.
//
// Tests whose name starts with WorkingEditing run the real editing stage on
// a rounded box of 50 x 40 x 30, r 6, edge 1 (a size the segmentation splits
// into blends with two fitted supports each).
#include "edit_command.h"

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "cli.h"
#include "client/json_value.h"
#include "mesh/mesh_io.h"
#include "server/server.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::client {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using ::blendseg::testing::ParseJsonFile;
using ::testing::HasSubstr;
using ::testing::Not;

std::unique_ptr<server::BlendSegServer> StartServer() {
  server::ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.workers = 1;
  config.shutdown_grace = std::chrono::milliseconds(2000);
  absl::StatusOr<std::unique_ptr<server::BlendSegServer>> s = server::BlendSegServer::Start(config);
  EXPECT_THAT(s, IsOk());
  return s.ok() ? *std::move(s) : nullptr;
}

// The rounded box the editing stage edits (12 edge fillets of radius 6).
Mesh RoundedBox() {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(50, 40, 30);
  spec.radius = 6;
  spec.edge_length = 1;
  return MakeRoundedBox(spec).mesh;
}

struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun RunBlendseg(const std::vector<std::string>& args) {
  std::ostringstream out, err;
  CliRun run;
  run.code = RunCli(args, CliStreams{out, err, /*err_is_terminal=*/false});
  run.out = out.str();
  run.err = err.str();
  return run;
}

class EditCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("blendseg_edit_cmd_", getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    input_ = Path("box.ply");
    ASSERT_THAT(WritePlyFile(input_, RoundedBox()), IsOk());
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  // Edit runs `blendseg edit box.ply --server ... --out out` plus `extra`.
  CliRun Edit(const server::BlendSegServer& server, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"edit", input_, "--server",
                                     absl::StrCat("127.0.0.1:", server.port()), "--out",
                                     Path("out"), "--timeout", "60"};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunBlendseg(args);
  }

  bool Wrote(const std::string& name) const {
    return std::filesystem::exists(dir_ / "out" / name);
  }

  std::filesystem::path dir_;
  std::string input_;
};

TEST_F(EditCommandTest, WorkingEditingWritesTheEditedMeshAndItsSegmentation) {
  std::unique_ptr<server::BlendSegServer> server = StartServer();
  ASSERT_NE(server, nullptr);
  const CliRun run = Edit(*server, {"--scale", "1.2"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.err, HasSubstr("stage edit finished"));
  EXPECT_THAT(run.out, HasSubstr("edited mesh segmentation"));

  // edited.ply reads back; result.json describes exactly that mesh.
  absl::StatusOr<Mesh> edited = ReadMeshFile(Path("out/edited.ply"));
  ASSERT_THAT(edited, IsOk());
  absl::StatusOr<JsonValue> doc = ParseJsonFile(Path("out/result.json"));
  ASSERT_THAT(doc, IsOk());
  const JsonValue& json = *doc;
  EXPECT_EQ(json["input"].string, Path("out/edited.ply"));
  EXPECT_EQ(json["mesh"]["faces"].number, static_cast<double>(edited->num_faces()));
  EXPECT_EQ(json["mesh"]["vertices"].number, static_cast<double>(edited->num_vertices()));
  ASSERT_EQ(json["face_patch"].array.size(), edited->num_faces());
  const size_t patches = json["patches"].array.size();
  ASSERT_GT(patches, 0u);
  for (const JsonValue& id : json["face_patch"].array) ASSERT_LT(id.number, patches);
  EXPECT_TRUE(Wrote("segmentation.ply"));
  EXPECT_TRUE(Wrote("trajectories.ply"));

  // The edit object.
  const JsonValue& edit = json["edit"];
  ASSERT_TRUE(edit.is_object());
  EXPECT_EQ(edit["source"].string, input_);
  EXPECT_EQ(edit["edited_mesh"].string, Path("out/edited.ply"));
  EXPECT_EQ(edit["operation"]["type"].string, "scale_radius");
  EXPECT_EQ(edit["operation"]["scale"].number, 1.2);
  EXPECT_TRUE(edit["patch_ids"].is_array());
  ASSERT_FALSE(edit["blends"].array.empty());
  for (const JsonValue& blend : edit["blends"].array) {
    EXPECT_TRUE(blend["patch_id"].is_number());
    EXPECT_NEAR(blend["new_radius"].number, 1.2 * blend["old_radius"].number, 1e-6);
    EXPECT_EQ(blend["supports"].array.size(), 2u);
    EXPECT_FALSE(blend["trajectory"].array.empty());
  }
  const JsonValue& statistics = edit["statistics"];
  EXPECT_GT(statistics["zone_faces_in"].number, 0);
  ASSERT_FALSE(edit["server_timings_ms"].array.empty());
  EXPECT_EQ(edit["server_timings_ms"].array.back()["stage"].string, "encode");

  // Lossless by default: the kept vertices are the file's, bit for bit, in
  // its order.
  absl::StatusOr<Mesh> input = ReadMeshFile(input_);
  ASSERT_THAT(input, IsOk());
  const size_t kept = static_cast<size_t>(statistics["kept_vertices"].number);
  ASSERT_GT(kept, 0u);
  size_t next = 0;
  for (size_t v = 0; v < kept; ++v) {
    while (next < input->num_vertices() && input->positions[next] != edited->positions[v]) ++next;
    ASSERT_LT(next, input->num_vertices()) << "edited vertex " << v << " is not an input vertex";
    ++next;
  }
}

TEST_F(EditCommandTest, WorkingEditingAnImpossibleEditFailsAndWritesNothing) {
  std::unique_ptr<server::BlendSegServer> server = StartServer();
  ASSERT_NE(server, nullptr);
  CliRun run = Edit(*server, {"--scale", "1.2", "--patches", "999"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, HasSubstr("error: NOT_FOUND: "));
  EXPECT_THAT(run.err, HasSubstr("999"));
  // The box is 30 deep: a ball of radius 40 fits between no two faces.
  run = Edit(*server, {"--radius", "40"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, HasSubstr("error: FAILED_PRECONDITION: "));
  EXPECT_FALSE(Wrote("edited.ply"));
  EXPECT_FALSE(Wrote("result.json"));
}

TEST_F(EditCommandTest, TheServersValidationReachesTheCommandLine) {
  std::unique_ptr<server::BlendSegServer> server = StartServer();
  ASSERT_NE(server, nullptr);
  const CliRun run = Edit(*server, {"--profile", "0:1,2:3"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, HasSubstr("error: INVALID_ARGUMENT: radius_profile.samples[1].t must be "
                                 "in [0, 1], got 2"));
  EXPECT_FALSE(Wrote("edited.ply"));
}

TEST_F(EditCommandTest, AnUnreachableServerIsRetriedThenReported) {
  std::unique_ptr<server::BlendSegServer> server = StartServer();
  ASSERT_NE(server, nullptr);
  server->Shutdown();  // nothing listens on its port any more
  const CliRun run = Edit(*server, {"--sharpen", "--retries", "1"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, HasSubstr("retrying after error: UNAVAILABLE"));
  EXPECT_THAT(run.err, HasSubstr("error: UNAVAILABLE: "));
}

TEST(EditCommandUsageTest, BadCommandLinesAreUsageErrors) {
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"edit", "in.ply", "--out", "o"}, "edit needs one of --radius R, --scale S"},
      {{"edit", "in.ply", "--out", "o", "--radius", "2", "--sharpen"},
       "edit takes one operation, got --radius and --sharpen"},
      {{"edit", "in.ply", "--radius", "2"}, "edit needs --out DIR"},
      {{"edit", "--out", "o", "--radius", "2"}, "edit needs exactly one INPUT"},
      {{"edit", "in.ply", "--out", "o", "--radius", "-2"}, "--radius must be a number > 0"},
      {{"edit", "in.ply", "--out", "o", "--scale", "x"}, "--scale must be a number > 0, got 'x'"},
      {{"edit", "in.ply", "--out", "o", "--add-blends", "nan"}, "--add-blends must be a number"},
      {{"edit", "in.ply", "--out", "o", "--profile", "3"}, "--profile must be A:B"},
      {{"edit", "in.ply", "--out", "o", "--profile", "0:1,1"}, "--profile must be A:B"},
      {{"edit", "in.ply", "--out", "o", "--profile", "2:-1"}, "--profile must be A:B"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--sharp-angle", "20"},
       "--sharp-angle goes with --add-blends"},
      {{"edit", "in.ply", "--out", "o", "--add-blends", "2", "--sharp-angle", "180"},
       "--sharp-angle must be in (0, 180) degrees"},
      {{"edit", "in.ply", "--out", "o", "--add-blends", "2", "--patches", "3"},
       "--patches does not go with --add-blends"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--patches", "3,x"},
       "--patches must be patch ids like 6,7,12, got '3,x'"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--remesh-iterations", "-1"},
       "--remesh-iterations: edit_options.remesh_iterations must be an integer in [0, 20], "
       "got -1"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--remesh-iterations", "30"},
       "--remesh-iterations: edit_options.remesh_iterations must be an integer in [0, 20], "
       "got 30"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--edge-length-factor", "20"},
       "--edge-length-factor: edit_options.edge_length_factor must be a finite number in "
       "[0.1, 10], got 20"},
      {{"edit", "in.ply", "--out", "o", "--sharpen", "--option", "no.such=1"}, "no.such"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    const CliRun run = RunBlendseg(c.args);
    EXPECT_EQ(run.code, kExitUsage);
    EXPECT_THAT(run.err, ::testing::StartsWith("error: "));
    EXPECT_THAT(run.err, HasSubstr(c.message));
    EXPECT_THAT(run.err, Not(HasSubstr("error: UNAVAILABLE")));  // no call was made
  }
}

TEST(EditCommandUsageTest, HelpDescribesEdit) {
  const CliRun run = RunBlendseg({"help"});
  EXPECT_EQ(run.code, kExitOk);
  EXPECT_THAT(run.out, HasSubstr("blendseg edit INPUT --out DIR"));
  EXPECT_THAT(run.out, HasSubstr("--add-blends R"));
}

}  // namespace
}  // namespace blendseg::client
