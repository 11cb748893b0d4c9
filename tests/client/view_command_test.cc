// view_command_test.cc: `blendseg view`'s page builder without a browser:
// what gets embedded (mesh bytes, result.json, the edit's source mesh and
// zone), escaping, and the errors for a missing folder, three.js or browser.
// The page itself runs in tests/browser/view_test.py.
#include "view_command.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "absl/strings/escaping.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "mesh/mesh_io.h"

namespace blendseg::client {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void Spit(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// A unit square of two triangles.
Mesh Square() {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

// Between `open` and the next "<": the embedded text of that element.
std::string Element(const std::string& html, const std::string& open) {
  const size_t at = html.find(open);
  if (at == std::string::npos) return "";
  const size_t start = at + open.size();
  return html.substr(start, html.find('<', start) - start);
}

class ViewCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::path(::testing::TempDir()) /
            ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(root_);
    fs::create_directories(root_ / "three/examples/js/controls");
    Spit(root_ / "three/three.min.js", "var THREE = {}; // three\n");
    Spit(root_ / "three/examples/js/controls/OrbitControls.js", "// orbit\n");
  }
  // A result folder with `json` and segmentation.ply = `mesh`.
  fs::path ResultDir(const std::string& name, const std::string& json, const Mesh& mesh) {
    const fs::path dir = root_ / name;
    fs::create_directories(dir);
    Spit(dir / "result.json", json);
    EXPECT_TRUE(WritePlyFile((dir / "segmentation.ply").string(), mesh).ok());
    return dir;
  }
  fs::path root_;
};

TEST_F(ViewCommandTest, EmbedsTheMeshAsFloatPositionsAndUintCornersAndResultJsonEscaped) {
  const std::string json =
      R"({"input": "x</script><b>.ply", "face_patch": [0, 0], "patches": []})";
  const fs::path dir = ResultDir("a&b", json, Square());
  absl::StatusOr<ViewInput> input = LoadViewInput(dir.string(), nullptr);
  ASSERT_TRUE(input.ok()) << input.status();
  EXPECT_FALSE(input->before.has_value());
  absl::StatusOr<std::string> html = BuildViewHtml(*input, (root_ / "three").string());
  ASSERT_TRUE(html.ok()) << html.status();

  EXPECT_THAT(*html, Not(HasSubstr("@@")));
  EXPECT_THAT(*html, HasSubstr("<title>a&amp;b - blendseg viewer</title>"));
  EXPECT_THAT(*html, HasSubstr("var THREE = {}; // three"));
  EXPECT_THAT(*html, HasSubstr("// orbit"));
  // result.json cannot end its <script> early: "</" is written "<\/".
  EXPECT_THAT(*html, HasSubstr(R"("input": "x<\/script><b>.ply")"));
  EXPECT_THAT(Element(*html, R"(<script type="application/json" id="mesh-meta">)"),
              HasSubstr(R"("mesh": {"vertices": 4, "faces": 2, "zone": false})"));

  std::string blob;
  ASSERT_TRUE(absl::Base64Unescape(
      Element(*html, R"(<script type="application/octet-stream" id="mesh-data">)"), &blob));
  ASSERT_EQ(blob.size(), 4u * 12 + 2u * 12);
  float x2 = 0;
  std::memcpy(&x2, blob.data() + 2 * 12, 4);  // vertex 2's x
  EXPECT_EQ(x2, 1.0f);
  uint32_t corner5 = 0;
  std::memcpy(&corner5, blob.data() + 48 + 5 * 4, 4);  // face 1, corner 2
  EXPECT_EQ(corner5, 3u);
}

TEST_F(ViewCommandTest, AnEditEmbedsItsSourceMeshAndMarksTheFacesOfChangedVertices) {
  Mesh source = Square();
  Spit(root_ / "src.ply", *WritePlyToBuffer(source));
  Mesh edited = Square();
  edited.positions[3] = {0, 2, 0};  // face 1 of either mesh uses vertex 3
  const std::string json = R"({"face_patch": [0, 0], "patches": [], "edit": {"source": ")" +
                           (root_ / "src.ply").string() + R"(", "blends": []}})";
  const fs::path dir = ResultDir("edit", json, edited);
  std::string warning;
  absl::StatusOr<std::string> path;
  setenv("BLENDSEG_THREE_DIR", (root_ / "three").c_str(), 1);
  path = WriteViewHtml(dir.string(), &warning);
  unsetenv("BLENDSEG_THREE_DIR");
  ASSERT_TRUE(path.ok()) << path.status();
  EXPECT_EQ(*path, (dir / "view.html").string());
  EXPECT_EQ(warning, "");
  const std::string html = Slurp(*path);
  EXPECT_THAT(Element(html, R"(<script type="application/json" id="mesh-meta">)"),
              HasSubstr(R"("before": {"vertices": 4, "faces": 2, "zone": true})"));
  std::string blob;
  ASSERT_TRUE(absl::Base64Unescape(
      Element(html, R"(<script type="application/octet-stream" id="mesh-data">)"), &blob));
  ASSERT_EQ(blob.size(), 2 * (4u * 12 + 2u * 12) + 2 * 4 + 2 + 2);
  // Source face 0 is edited face 0; face 1 lost its vertex 3.
  int32_t same[2];
  std::memcpy(same, blob.data() + 2 * (4 * 12 + 2 * 12), sizeof(same));
  EXPECT_EQ(same[0], 0);
  EXPECT_EQ(same[1], -1);
  EXPECT_EQ(blob.substr(blob.size() - 4), std::string("\x00\x01\x00\x01", 4));

  // Without the source file the page shows the edited mesh alone, with a warning.
  fs::remove(root_ / "src.ply");
  absl::StatusOr<ViewInput> input = LoadViewInput(dir.string(), &warning);
  ASSERT_TRUE(input.ok()) << input.status();
  EXPECT_FALSE(input->before.has_value());
  EXPECT_THAT(warning, HasSubstr("src.ply cannot be read"));
}

TEST_F(ViewCommandTest, ErrorsNameTheMissingFolderThreeJsAndBrowser) {
  absl::StatusOr<ViewInput> missing = LoadViewInput((root_ / "nothing").string(), nullptr);
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("not a blendseg result folder"));

  const fs::path dir = ResultDir("r", R"({"face_patch": [0, 0], "patches": []})", Square());
  absl::StatusOr<ViewInput> input = LoadViewInput(dir.string(), nullptr);
  ASSERT_TRUE(input.ok());
  absl::StatusOr<std::string> html = BuildViewHtml(*input, (root_ / "no-three").string());
  EXPECT_EQ(html.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(html.status().message(), HasSubstr("libjs-three"));

  const absl::Status shot = SnapshotPage("x.html", "x.png", SnapshotOptions{});
  EXPECT_EQ(shot.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(shot.message(), HasSubstr("chromium-headless-shell"));
}

}  // namespace
}  // namespace blendseg::client
