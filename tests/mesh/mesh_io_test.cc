#include "mesh/mesh_io.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/repair.h"
#include "mesh/test_meshes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::IsOkAndHolds;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::UnitCube;
using ::testing::AnyOf;
using ::testing::HasSubstr;

// Append writes `value` in the requested byte order.
template <typename T>
void Append(std::string* out, T value, bool big_endian = false) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  const bool host_little = __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;
  if (big_endian == host_little) std::reverse(bytes, bytes + sizeof(T));
  out->append(bytes, sizeof(T));
}

// A mesh whose coordinates are exact in float, with a non-trivial face and
// vertex order.
Mesh ScrambledCube() {
  Mesh mesh = UnitCube(Eigen::Vector3d(-0.25, 1.5, 3.0), 2.5);
  std::swap(mesh.positions[0], mesh.positions[6]);
  for (Triangle& t : mesh.faces) {
    for (int32_t& v : t) v = v == 0 ? 6 : (v == 6 ? 0 : v);
  }
  std::reverse(mesh.faces.begin(), mesh.faces.end());
  return mesh;
}

void ExpectSameMesh(const Mesh& actual, const Mesh& expected) {
  EXPECT_EQ(actual.positions, expected.positions);
  EXPECT_EQ(actual.faces, expected.faces);
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / name).string();
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// ------------------------------------------------------------ formats

TEST(MeshFormatTest, ExtensionPicksTheFormatCaseInsensitively) {
  EXPECT_THAT(MeshFormatFromPath("a/b.ply"), IsOkAndHolds(MeshFormat::kPly));
  EXPECT_THAT(MeshFormatFromPath("B.PLY"), IsOkAndHolds(MeshFormat::kPly));
  EXPECT_THAT(MeshFormatFromPath("x.obj"), IsOkAndHolds(MeshFormat::kObj));
  EXPECT_THAT(MeshFormatFromPath("x.Off"), IsOkAndHolds(MeshFormat::kOff));
  EXPECT_THAT(MeshFormatFromPath("x.stl"), IsOkAndHolds(MeshFormat::kStl));
  EXPECT_THAT(MeshFormatFromPath("dir.v2/x.drc"), IsOkAndHolds(MeshFormat::kDraco));
}

TEST(MeshFormatTest, UnknownOrMissingExtensionIsUnimplemented) {
  EXPECT_THAT(MeshFormatFromPath("x.xyz"),
              StatusIs(absl::StatusCode::kUnimplemented, HasSubstr(".xyz")));
  EXPECT_THAT(MeshFormatFromPath("dir.ply/mesh"),
              StatusIs(absl::StatusCode::kUnimplemented, HasSubstr("no file extension")));
  EXPECT_THAT(MeshFormatFromPath("mesh."),
              StatusIs(absl::StatusCode::kUnimplemented, HasSubstr("no file extension")));
}

// ------------------------------------------------------------ PLY

TEST(MeshIoTest, PlyBinaryRoundTripKeepsFaceOrder) {
  const Mesh mesh = ScrambledCube();
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(mesh, MeshFormat::kPly);
  ASSERT_THAT(bytes, IsOk());
  EXPECT_THAT(*bytes, HasSubstr("format binary_little_endian 1.0\n"));
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kPly);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, mesh);
}

TEST(MeshIoTest, PlyFacePropertiesAreWrittenPerFace) {
  const Mesh mesh = UnitCube();
  PlyFaceProperties properties;
  std::vector<int32_t> patch(12), other(12);
  for (int f = 0; f < 12; ++f) {
    properties.colors.push_back({static_cast<uint8_t>(f), 2, 250});
    patch[f] = 100 + f;
    other[f] = -f;
  }
  properties.int_properties = {{"patch", patch}, {"other", other}};
  absl::StatusOr<std::string> bytes = WritePlyToBuffer(mesh, properties);
  ASSERT_THAT(bytes, IsOk());
  const std::string header_end = "end_header\n";
  const size_t data = bytes->find(header_end) + header_end.size();
  const std::string header = bytes->substr(0, data);
  EXPECT_THAT(header, HasSubstr("element face 12\nproperty list uchar int vertex_indices\n"
                                "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                                "property int patch\nproperty int other\nend_header\n"));
  // 8 vertices of 12 bytes, then 12 faces of 1 + 12 + 3 + 4 + 4 bytes.
  ASSERT_EQ(bytes->size(), data + 8 * 12 + 12 * 24);
  const char* face5 = bytes->data() + data + 96 + 5 * 24;
  EXPECT_EQ(face5[0], 3);
  EXPECT_EQ(static_cast<uint8_t>(face5[13]), 5);
  EXPECT_EQ(static_cast<uint8_t>(face5[15]), 250);
  int32_t patch5 = 0, other5 = 0;
  std::memcpy(&patch5, face5 + 16, 4);
  std::memcpy(&other5, face5 + 20, 4);
  EXPECT_EQ(patch5, 105);
  EXPECT_EQ(other5, -5);
  // The reader skips the extra face properties.
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kPly);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, mesh);
}

TEST(MeshIoTest, PlyPropertyWithWrongLengthIsInvalidArgument) {
  PlyFaceProperties properties;
  properties.int_properties = {{"patch", std::vector<int32_t>(11, 0)}};
  EXPECT_THAT(WritePlyToBuffer(UnitCube(), properties),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("11 values for 12 faces")));
  PlyFaceProperties colors;
  colors.colors.resize(13);
  EXPECT_THAT(WritePlyToBuffer(UnitCube(), colors),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("13 colours for 12 faces")));
}

TEST(MeshIoTest, PlyPropertyWithBadNameIsInvalidArgument) {
  for (const char* name : {"", "two words", "vertex_indices"}) {
    SCOPED_TRACE(name);
    PlyFaceProperties properties;
    properties.int_properties = {{name, std::vector<int32_t>(12, 0)}};
    EXPECT_THAT(WritePlyToBuffer(UnitCube(), properties),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("PLY property name")));
  }
}

TEST(MeshIoTest, PlyAsciiWithCrlfCommentsAndExtraPropertiesIsRead) {
  const std::string ply =
      "ply\r\n"
      "format ascii 1.0\r\n"
      "comment made by hand\r\n"
      "obj_info whatever\r\n"
      "element vertex 4\r\n"
      "property uchar flags\r\n"
      "property double z\r\n"
      "property list uchar float normals\r\n"
      "property float y\r\n"
      "property float x\r\n"
      "element material 2\r\n"
      "property int id\r\n"
      "property list int uchar name\r\n"
      "element face 2\r\n"
      "property list uchar float texcoord\r\n"
      "property list ushort uint vertex_index\r\n"
      "property short group\r\n"
      "end_header\r\n"
      "7 0.5 3 1 2 3 -2 1e1\r\n"
      "7 1 0 0 +2.5\r\n"
      "7 -1.25 1 9 0 0\r\n"
      "7 0 0 0 0\r\n"
      "1 3 65 66 67\r\n"
      "2 0\r\n"
      "2 0.5 0.5 3 0 1 2 -4\r\n"
      "0 3 3 2 1 5\r\n";
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(ply, MeshFormat::kPly);
  ASSERT_THAT(mesh, IsOk());
  ASSERT_EQ(mesh->num_vertices(), 4u);
  EXPECT_EQ(mesh->positions[0], Eigen::Vector3d(10, -2, 0.5));
  EXPECT_EQ(mesh->positions[1], Eigen::Vector3d(2.5, 0, 1));
  EXPECT_EQ(mesh->positions[2], Eigen::Vector3d(0, 0, -1.25));
  EXPECT_EQ(mesh->faces, (std::vector<Triangle>{{0, 1, 2}, {3, 2, 1}}));
}

TEST(MeshIoTest, PlyBinaryBigEndianWithMixedTypesIsRead) {
  std::string ply =
      "ply\nformat binary_big_endian 1.0\n"
      "element vertex 3\nproperty double x\nproperty short y\nproperty float z\n"
      "property float confidence\n"
      "element face 1\nproperty list uint ushort vertex_indices\nproperty list uchar int extra\n"
      "end_header\n";
  const double xs[3] = {0.125, -1e10, 3};
  const int16_t ys[3] = {-7, 300, 0};
  const float zs[3] = {1.5f, 2, -0.0f};
  for (int i = 0; i < 3; ++i) {
    Append(&ply, xs[i], true);
    Append(&ply, ys[i], true);
    Append(&ply, zs[i], true);
    Append(&ply, 0.75f, true);
  }
  Append(&ply, uint32_t{3}, true);
  for (const uint16_t v : {2, 0, 1}) Append(&ply, v, true);
  Append(&ply, uint8_t{2}, true);
  Append(&ply, int32_t{-5}, true);
  Append(&ply, int32_t{77}, true);
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(ply, MeshFormat::kPly);
  ASSERT_THAT(mesh, IsOk());
  ASSERT_EQ(mesh->num_vertices(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(mesh->positions[i], Eigen::Vector3d(xs[i], ys[i], zs[i]));
  }
  EXPECT_EQ(mesh->faces, (std::vector<Triangle>{{2, 0, 1}}));
}

TEST(MeshIoTest, PlyHeaderWithAbsurdFaceCountFailsFast) {
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 2147483648\n"
      "property list uchar int vertex_indices\nend_header\n";
  ply.resize(1024, '\0');
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THAT(ReadMeshFromBuffer(ply, MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("2147483648 'face'")));
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(100));
  // The same for ascii and for an unknown element that is skipped.
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement junk 99999999999\nproperty float a\n"
      "element vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n1\n";
  EXPECT_THAT(ReadMeshFromBuffer(ascii, MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("99999999999 'junk'")));
}

TEST(MeshIoTest, PlyHugeListLengthIsInvalidArgument) {
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty list uint float x\n"
      "property float y\nproperty float z\nend_header\n";
  Append(&ply, uint32_t{0xFFFFFFFFu});
  ply.append(64, '\0');
  EXPECT_THAT(ReadMeshFromBuffer(ply, MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'x' is a list")));
  std::string skipped =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty list uint float n\n"
      "property float x\nproperty float y\nproperty float z\nend_header\n";
  Append(&skipped, uint32_t{0xFFFFFFFFu});
  skipped.append(64, '\0');
  EXPECT_THAT(ReadMeshFromBuffer(skipped, MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("vertex 0 property 'n'")));
}

TEST(MeshIoTest, PlyEveryTruncationIsInvalidArgument) {
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(ScrambledCube(), MeshFormat::kPly);
  ASSERT_THAT(bytes, IsOk());
  for (size_t n = 0; n < bytes->size(); ++n) {
    SCOPED_TRACE(n);
    ASSERT_THAT(ReadMeshFromBuffer(bytes->substr(0, n), MeshFormat::kPly),
                StatusIs(absl::StatusCode::kInvalidArgument, ::testing::_));
  }
}

TEST(MeshIoTest, PlyQuadIsInvalidArgumentNamingTheFace) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n4 0 1 2 3\n";
  EXPECT_THAT(ReadMeshFromBuffer(ply, MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 1 has 4 corners; only triangles are supported")));
}

TEST(MeshIoTest, PlyBadIndicesAreInvalidArgument) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n1 1 0\n";
  EXPECT_THAT(ReadMeshFromBuffer(head + "3 0 -1 2\n", MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 0 corner 1 has invalid vertex index -1")));
  EXPECT_THAT(ReadMeshFromBuffer(head + "3 0 1 3\n", MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 0 corner 2 refers to vertex 3 but the file has 3 vertices")));
  EXPECT_THAT(ReadMeshFromBuffer(head + "3 0 1 x\n", MeshFormat::kPly),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("malformed number 'x'")));
}

TEST(MeshIoTest, PlyMalformedHeadersAreInvalidArgument) {
  const struct {
    const char* text;
    const char* message;
  } cases[] = {
      {"", "not a PLY file"},
      {"plyx\n", "not a PLY file"},
      {"ply\nformat ascii 1.0\nelement vertex 0\n", "no 'end_header'"},
      {"ply\nelement vertex 0\nend_header\n", "no 'format'"},
      {"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "property before any element"},
      {"ply\nformat binary_middle_endian 1.0\nend_header\n", "unknown format"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n", "'half'"},
      {"ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", "element <name> <count>"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
       "end_header\n1 2\n",
       "no property 'z'"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
       "property float z\nelement face 0\nproperty list float int vertex_indices\nend_header\n",
       "not an integer"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
       "property float z\nelement face 0\nproperty list uchar float vertex_indices\nend_header\n",
       "must be a list of an integer type"},
      {"ply\nformat ascii 1.0\nelement face 0\nproperty int x\nend_header\n",
       "no 'vertex_indices'"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nelement vertex 0\nend_header\n", "twice"},
      {"ply\nformat ascii 1.0\nbogus\nend_header\n", "unknown keyword 'bogus'"},
      {"ply\nformat ascii 1.0\nend_header\n", "no vertex element"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    EXPECT_THAT(ReadMeshFromBuffer(c.text, MeshFormat::kPly),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(c.message)));
  }
}

TEST(MeshIoTest, PlyPolylinesAreWrittenAsAnEdgeElement) {
  PlyPolylines polylines;
  polylines.points = {{0, 0, 0}, {1, 0, 0}, {2, 1, 0}};
  polylines.edges = {{0, 1}, {1, 2}};
  polylines.int_edge_properties = {{"patch", {4, 9}}};
  const std::string path = TempPath("polylines.ply");
  ASSERT_THAT(WritePolylinesPlyFile(path, polylines), IsOk());
  const std::string bytes = ReadBytes(path);
  const std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment blendseg polylines\nelement vertex 3\n"
      "property float x\nproperty float y\nproperty float z\nelement edge 2\n"
      "property int vertex1\nproperty int vertex2\nproperty int patch\nend_header\n";
  ASSERT_EQ(bytes.substr(0, header.size()), header);
  ASSERT_EQ(bytes.size(), header.size() + 3 * 12 + 2 * 12);
  int32_t values[6];
  std::memcpy(values, bytes.data() + header.size() + 36, sizeof(values));
  EXPECT_THAT(values, ::testing::ElementsAre(0, 1, 4, 1, 2, 9));
  // Read back as a mesh: the points, no faces.
  absl::StatusOr<Mesh> mesh = ReadMeshFile(path);
  ASSERT_THAT(mesh, IsOk());
  EXPECT_EQ(mesh->positions, polylines.points);
  EXPECT_EQ(mesh->num_faces(), 0u);
}

TEST(MeshIoTest, PlyPolylinesWithBadEdgeAreInvalidArgument) {
  PlyPolylines polylines;
  polylines.points = {{0, 0, 0}, {1, 0, 0}};
  polylines.edges = {{0, 1}, {1, 2}};
  EXPECT_THAT(WritePolylinesPlyFile(TempPath("bad.ply"), polylines),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("edge 1 end 1 refers to point 2")));
  polylines.edges = {{0, 1}};
  polylines.int_edge_properties = {{"patch", {1, 2}}};
  EXPECT_THAT(WritePolylinesPlyFile(TempPath("bad.ply"), polylines),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("2 values for 1 edges")));
}

// ------------------------------------------------------------ OBJ

TEST(MeshIoTest, ObjRoundTripIsExact) {
  Mesh mesh = ScrambledCube();
  mesh.positions[3] = Eigen::Vector3d(0.1, 1.0 / 3.0, -1e-300);
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(mesh, MeshFormat::kObj);
  ASSERT_THAT(bytes, IsOk());
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kObj);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, mesh);
}

TEST(MeshIoTest, ObjSlashesNegativeIndicesCommentsAndCrlfAreRead) {
  const std::string obj =
      "# comment\r\n"
      "mtllib x.mtl\r\n"
      "o thing\r\n"
      "v 0 0 0\r\n"
      "v 1 0 0 1.0\r\n"
      "vt 0.5 0.5\r\n"
      "vn 0 0 1\r\n"
      "v 0 1 0 0.1 0.2 0.3\r\n"
      "f 1/1/1 2/1/1 3/1/1\r\n"
      "v 1 1 0  # trailing comment\r\n"
      "usemtl m\r\n"
      "s off\r\n"
      "f -3//1 -1//1 -2//1 # tail\r\n"
      "f\t2/1 4/1 3/1";
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(obj, MeshFormat::kObj);
  ASSERT_THAT(mesh, IsOk());
  ASSERT_EQ(mesh->num_vertices(), 4u);
  EXPECT_EQ(mesh->positions[3], Eigen::Vector3d(1, 1, 0));
  EXPECT_EQ(mesh->faces, (std::vector<Triangle>{{0, 1, 2}, {1, 3, 2}, {1, 3, 2}}));
}

TEST(MeshIoTest, ObjErrorsAreInvalidArgument) {
  const std::string verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n";
  const struct {
    std::string text;
    const char* message;
  } cases[] = {
      {verts + "f 1 2 3\nf 1 2 3 4\n", "face 1 has 4 corners; only triangles are supported"},
      {verts + "f 1 2\n", "face 0 has 2 corners"},
      {verts + "f 0 1 2\n", "line 5: malformed face corner '0'"},
      {verts + "f 1 2 -5\n", "face 0 corner 2 index -5 is out of range"},
      {verts + "f 1 2 5\n", "face 0 corner 2 refers to vertex 4 but the file has 4 vertices"},
      {verts + "f 1 2 a\n", "malformed face corner 'a'"},
      {verts + "f 1 2 99999999999\n", "out of range"},
      {"v 0 0\n", "line 1: expected 3 numbers after 'v'"},
      {"v 0 zero 0\n", "got 'zero'"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    EXPECT_THAT(ReadMeshFromBuffer(c.text, MeshFormat::kObj),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(c.message)));
  }
}

// ------------------------------------------------------------ OFF

TEST(MeshIoTest, OffRoundTripIsExact) {
  Mesh mesh = ScrambledCube();
  mesh.positions[2] = Eigen::Vector3d(1e-7, 123456.789, -0.3);
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(mesh, MeshFormat::kOff);
  ASSERT_THAT(bytes, IsOk());
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kOff);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, mesh);
}

TEST(MeshIoTest, OffVariantsWithCommentsAndExtraColumnsAreRead) {
  const std::string coff =
      "# leading comment\r\n"
      "COFF\r\n"
      "\r\n"
      "4 2 0 # counts\r\n"
      "0 0 0 255 0 0 255\r\n"
      "# between vertices\r\n"
      "1 0 0 0 255 0 255\r\n"
      "0 1 0 0 0 255 255\r\n"
      "1 1 0 9 9 9 9\r\n"
      "3 0 1 2 0.5 0.5 0.5\r\n"
      "3 1 3 2";
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(coff, MeshFormat::kOff);
  ASSERT_THAT(mesh, IsOk());
  EXPECT_EQ(mesh->positions[3], Eigen::Vector3d(1, 1, 0));
  EXPECT_EQ(mesh->faces, (std::vector<Triangle>{{0, 1, 2}, {1, 3, 2}}));
  // Counts on the keyword line; NOFF normals.
  absl::StatusOr<Mesh> noff = ReadMeshFromBuffer(
      "NOFF 3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n", MeshFormat::kOff);
  ASSERT_THAT(noff, IsOk());
  EXPECT_EQ(noff->faces, (std::vector<Triangle>{{0, 1, 2}}));
}

TEST(MeshIoTest, OffErrorsAreInvalidArgument) {
  // The padding comment keeps the byte-count bound from firing first.
  const std::string padding = "# padding padding padding\n";
  const std::string head = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n" + padding;
  const struct {
    std::string text;
    const char* message;
  } cases[] = {
      {"", "empty"},
      {"PLY\n", "not an OFF file"},
      {"XOFF\n3 1 0\n", "not an OFF file"},
      {"OFF\n", "ends before the vertex and face counts"},
      {"OFF\n3 x 0\n", "expected non-negative"},
      {"OFF\n-3 1 0\n", "expected non-negative"},
      {"OFF\n3 2147483648 0\n", "more than this reader supports"},
      {"OFF\n1000 2000 0\n0 0 0\n", "more than the 6 bytes after the header can hold"},
      {"OFF\n3 1 0\n0 0 0\n1 0 0\n" + padding, "ends at vertex 2 of 3"},
      {"OFF\n3 1 0\n0 0 0\n1 0 0\n0 a 0\n3 0 1 2\n", "vertex 2 needs 3 numbers"},
      {head, "ends at face 0 of 1"},
      {head + "4 0 1 2 0\n", "face 0 has 4 corners; only triangles are supported"},
      {head + "3 0 1\n", "face 0 needs 3 vertex indices"},
      {head + "3 0 -1 2\n", "face 0 corner 1 has invalid vertex index -1"},
      {head + "3 0 1 3\n", "face 0 corner 2 refers to vertex 3 but the file has 3 vertices"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    EXPECT_THAT(ReadMeshFromBuffer(c.text, MeshFormat::kOff),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(c.message)));
  }
}

TEST(MeshIoTest, OffFourDimensionalIsUnimplemented) {
  EXPECT_THAT(ReadMeshFromBuffer("4OFF\n1 0 0\n0 0 0 1\n", MeshFormat::kOff),
              StatusIs(absl::StatusCode::kUnimplemented, HasSubstr("4OFF")));
  EXPECT_THAT(ReadMeshFromBuffer("OFF BINARY\n", MeshFormat::kOff),
              StatusIs(absl::StatusCode::kUnimplemented, HasSubstr("binary OFF")));
}

// ------------------------------------------------------------ STL

TEST(MeshIoTest, StlBinaryRoundTripGivesASoupInFaceOrder) {
  const Mesh mesh = ScrambledCube();
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(mesh, MeshFormat::kStl);
  ASSERT_THAT(bytes, IsOk());
  ASSERT_EQ(bytes->size(), 84u + 50u * 12u);
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kStl);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, blendseg::testing::Soup(mesh));
  // The stored normal is the face normal.
  float normal[3];
  std::memcpy(normal, bytes->data() + 84, sizeof(normal));
  const Eigen::Vector3d n = FaceNormal(mesh, 0);
  EXPECT_EQ(Eigen::Vector3d(normal[0], normal[1], normal[2]), n.cast<float>().cast<double>());
}

TEST(MeshIoTest, StlBinaryWhoseHeaderStartsWithSolidIsDetectedBySize) {
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(UnitCube(), MeshFormat::kStl);
  ASSERT_THAT(bytes, IsOk());
  std::memcpy(bytes->data(), "solid cube exported by a CAD tool", 33);
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kStl);
  ASSERT_THAT(read, IsOk());
  EXPECT_EQ(read->num_faces(), 12u);
  EXPECT_EQ(read->positions, blendseg::testing::Soup(UnitCube()).positions);
}

TEST(MeshIoTest, StlAsciiIsRead) {
  const std::string stl =
      "solid test piece\r\n"
      "  facet normal 0 0 1\r\n"
      "    outer loop\r\n"
      "      vertex 0 0 0\r\n"
      "      vertex 1 0 0\r\n"
      "      vertex 0 1 0\r\n"
      "    endloop\r\n"
      "  endfacet\r\n"
      "  FACET NORMAL 0 0 -1\n"
      "    OUTER LOOP\n"
      "      VERTEX 0 0 0\n"
      "      VERTEX 0 1 0\n"
      "      VERTEX 1e0 +1 -2.5E-1\n"
      "    ENDLOOP\n"
      "  ENDFACET\n"
      "endsolid test piece\n";
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(stl, MeshFormat::kStl);
  ASSERT_THAT(mesh, IsOk());
  ASSERT_EQ(mesh->num_vertices(), 6u);
  EXPECT_EQ(mesh->positions[5], Eigen::Vector3d(1, 1, -0.25));
  EXPECT_EQ(mesh->faces, (std::vector<Triangle>{{0, 1, 2}, {3, 4, 5}}));
}

TEST(MeshIoTest, StlErrorsAreInvalidArgument) {
  const std::string facet =
      "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n";
  std::string truncated_binary = *WriteMeshToBuffer(UnitCube(), MeshFormat::kStl);
  truncated_binary.pop_back();
  const struct {
    std::string text;
    const char* message;
  } cases[] = {
      {"", "too short for binary STL"},
      {"hello", "too short for binary STL"},
      {truncated_binary, "declares 12 triangles (684 bytes) but the file has 683 bytes"},
      {"solid x\n" + facet + "vertex 1 1 0\nendloop\nendfacet\nendsolid\n",
       "face 0 has 4 corners; only triangles are supported"},
      {"solid x\n" + facet + "endloop\nendfacet\n", "without 'endsolid'"},
      {"solid x\n" + facet, "ends inside facet 0"},
      {"solid x\nfacet normal 0 0 q\n", "normal needs 3 numbers, got 'q'"},
      {"solid x\nfacet normal 0 0 1\nouter ring\n", "expected 'loop', got 'ring'"},
      {"solid x\n" + facet + "endloop\nendsolid\n", "expected 'endfacet'"},
      {"solid x\nvertex 0 0 0\n", "expected 'facet' or 'endsolid'"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    EXPECT_THAT(ReadMeshFromBuffer(c.text, MeshFormat::kStl),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(c.message)));
  }
}

TEST(MeshIoTest, StlEveryBinaryTruncationIsInvalidArgument) {
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(UnitCube(), MeshFormat::kStl);
  ASSERT_THAT(bytes, IsOk());
  for (size_t n = 0; n < bytes->size(); ++n) {
    SCOPED_TRACE(n);
    ASSERT_THAT(ReadMeshFromBuffer(bytes->substr(0, n), MeshFormat::kStl),
                StatusIs(absl::StatusCode::kInvalidArgument, ::testing::_));
  }
}

// ------------------------------------------------------------ Draco

TEST(MeshIoTest, DracoRoundTripThroughMeshIoIsLossless) {
  const Mesh mesh = ScrambledCube();
  absl::StatusOr<std::string> bytes = WriteMeshToBuffer(mesh, MeshFormat::kDraco);
  ASSERT_THAT(bytes, IsOk());
  absl::StatusOr<Mesh> read = ReadMeshFromBuffer(*bytes, MeshFormat::kDraco);
  ASSERT_THAT(read, IsOk());
  ExpectSameMesh(*read, mesh);
}

// ------------------------------------------------------------ writers

TEST(MeshIoTest, WritersRejectOutOfRangeIndices) {
  Mesh mesh = UnitCube();
  mesh.faces[4][0] = 8;
  for (const MeshFormat format :
       {MeshFormat::kPly, MeshFormat::kObj, MeshFormat::kOff, MeshFormat::kStl,
        MeshFormat::kDraco}) {
    SCOPED_TRACE(static_cast<int>(format));
    EXPECT_THAT(WriteMeshToBuffer(mesh, format),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr("face 4 corner 0 refers to vertex 8")));
  }
}

TEST(MeshIoTest, FileRoundTripInEveryFormat) {
  const Mesh mesh = ScrambledCube();
  for (const char* name : {"m.ply", "m.obj", "m.off", "m.stl", "m.drc"}) {
    SCOPED_TRACE(name);
    const std::string path = TempPath(name);
    ASSERT_THAT(WriteMeshFile(path, mesh), IsOk());
    absl::StatusOr<Mesh> read = ReadMeshFile(path);
    ASSERT_THAT(read, IsOk());
    EXPECT_EQ(read->faces.size(), mesh.faces.size());
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(read->positions[read->faces[f][k]], mesh.positions[mesh.faces[f][k]]);
      }
    }
  }
}

TEST(MeshIoTest, MissingFileIsNotFound) {
  EXPECT_THAT(ReadMeshFile(TempPath("does-not-exist.ply")),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("does-not-exist.ply")));
  EXPECT_THAT(ReadMeshFile(::testing::TempDir() + "/."),
              StatusIs(absl::StatusCode::kUnimplemented, ::testing::_));
  const std::string dir = TempPath("dir.ply");
  std::filesystem::create_directories(dir);
  EXPECT_THAT(ReadMeshFile(dir), StatusIs(absl::StatusCode::kNotFound, HasSubstr("dir.ply")));
}

TEST(MeshIoTest, ReadErrorNamesTheFile) {
  const std::string path = TempPath("broken.off");
  std::ofstream(path) << "OFF\n1 1 0\n0 0 0\n3 0 0 1\n";
  EXPECT_THAT(ReadMeshFile(path),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("broken.off: OFF: face 0")));
}

TEST(MeshIoTest, WriteToMissingDirectoryFails) {
  EXPECT_THAT(WriteMeshFile(TempPath("no/such/dir/m.ply"), UnitCube()),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("cannot open")));
}

// ------------------------------------------------------------ hostile input

TEST(MeshIoTest, RandomBytesNeverCrashAndGiveOkOrInvalidArgument) {
  std::mt19937 rng(12345);
  const std::string prefixes[] = {"ply\nformat ascii 1.0\n", "ply\nformat binary_big_endian 1.0\n",
                                  "OFF\n", "solid ", "v ", ""};
  for (int trial = 0; trial < 600; ++trial) {
    std::string bytes = prefixes[trial % 6];
    const int n = static_cast<int>(rng() % 300);
    const char alphabet[] = "0123456789 .-+e\nfv/#elementpropertyfacevertexlistucharintend_header";
    for (int i = 0; i < n; ++i) {
      bytes += (trial % 3 == 0) ? static_cast<char>(rng() & 0xff)
                                : alphabet[rng() % (sizeof(alphabet) - 1)];
    }
    for (const MeshFormat format : {MeshFormat::kPly, MeshFormat::kObj, MeshFormat::kOff,
                                    MeshFormat::kStl, MeshFormat::kDraco}) {
      absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(bytes, format);
      ASSERT_THAT(mesh.status().code(), AnyOf(absl::StatusCode::kOk,
                                              absl::StatusCode::kInvalidArgument,
                                              absl::StatusCode::kUnimplemented))
          << mesh.status();
      if (mesh.ok()) {
        EXPECT_THAT(ValidateMesh(*mesh).code(),
                    AnyOf(absl::StatusCode::kOk, absl::StatusCode::kInvalidArgument));
      }
    }
  }
}

// ------------------------------------------------------------ real meshes

TEST(MeshIoTest, ScrewdriverBigEndianPlyWithConfidenceIsRead) {
  const std::string path = std::string(BLENDSEG_SHARED_DIR) + "/data/real/screwdriver.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is absent";
  absl::StatusOr<Mesh> mesh = ReadMeshFile(path);
  ASSERT_THAT(mesh, IsOk());
  EXPECT_EQ(mesh->num_vertices(), 6789u);
  EXPECT_EQ(mesh->num_faces(), 13574u);
  EXPECT_THAT(ValidateMesh(*mesh), IsOk());
  const BoundingBox box = ComputeBoundingBox(*mesh);
  EXPECT_GT(box.Diagonal(), 1e-3);
  EXPECT_LT(box.Diagonal(), 1e4);
}

TEST(MeshIoTest, LargePlyReadsQuickly) {
  const std::string path = std::string(BLENDSEG_SHARED_DIR) + "/data/gt/boss_plate_250k.ply";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is absent";
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<Mesh> mesh = ReadMeshFile(path);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_THAT(mesh, IsOk());
  EXPECT_EQ(mesh->num_vertices(), 126574u);
  EXPECT_EQ(mesh->num_faces(), 253144u);
  std::printf("read %zu faces in %.3f s\n", mesh->num_faces(), seconds);
#ifdef NDEBUG
  // Generous bound for a loaded shared machine; typical is well under 0.1 s.
  EXPECT_LT(seconds, 1.0);
#endif
}

}  // namespace
}  // namespace blendseg
