#include "mesh/draco_codec.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "draco/attributes/geometry_attribute.h"
#include "draco/compression/encode.h"
#include "draco/core/encoder_buffer.h"
#include "draco/mesh/mesh.h"
#include "draco/point_cloud/point_cloud.h"
#include "mesh/test_meshes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::_;
using ::testing::HasSubstr;

// A bumpy 12 x 12 grid with float-exact coordinates whose faces and
// vertices are shuffled, so that any reordering shows.
Mesh ShuffledBumpyGrid() {
  const Mesh grid = blendseg::testing::Grid(12);
  std::mt19937 rng(7);
  std::vector<int32_t> perm(grid.positions.size());
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), rng);
  Mesh mesh;
  mesh.positions.resize(grid.positions.size());
  for (size_t v = 0; v < perm.size(); ++v) {
    const Eigen::Vector3d& p = grid.positions[v];
    const int i = static_cast<int>(p.x()), j = static_cast<int>(p.y());
    mesh.positions[perm[v]] = Eigen::Vector3d(0.25 * i - 1, 0.25 * j + 3, ((i * j) % 7) / 8.0);
  }
  for (const Triangle& t : grid.faces) mesh.faces.push_back({perm[t[0]], perm[t[1]], perm[t[2]]});
  std::shuffle(mesh.faces.begin(), mesh.faces.end(), rng);
  return mesh;
}

double MaxExtent(const Mesh& mesh) {
  const BoundingBox box = ComputeBoundingBox(mesh);
  return (box.max - box.min).maxCoeff();
}

TEST(DracoCodecTest, LosslessRoundTripKeepsFaceOrderVertexOrderAndPositions) {
  const Mesh mesh = ShuffledBumpyGrid();
  DracoEncodeOptions options;
  options.position_quantization_bits = 0;
  absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
  ASSERT_THAT(bytes, IsOk());
  EXPECT_EQ((*bytes)[8], 0) << "byte 8 is the encoding method; 0 = sequential";
  absl::StatusOr<Mesh> decoded = DecodeDraco(*bytes);
  ASSERT_THAT(decoded, IsOk());
  EXPECT_EQ(decoded->positions, mesh.positions);
  EXPECT_EQ(decoded->faces, mesh.faces);
}

TEST(DracoCodecTest, QuantizedRoundTripKeepsOrdersAndPositionsWithinOneStep) {
  const Mesh mesh = ShuffledBumpyGrid();
  DracoEncodeOptions options;  // 16 bits, sequential
  absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
  ASSERT_THAT(bytes, IsOk());
  absl::StatusOr<Mesh> decoded = DecodeDraco(*bytes);
  ASSERT_THAT(decoded, IsOk());
  EXPECT_EQ(decoded->faces, mesh.faces);
  ASSERT_EQ(decoded->num_vertices(), mesh.num_vertices());
  const double step = MaxExtent(mesh) / ((1 << 16) - 1);
  double worst = 0;
  for (size_t v = 0; v < mesh.num_vertices(); ++v) {
    worst = std::max(worst, (decoded->positions[v] - mesh.positions[v]).cwiseAbs().maxCoeff());
  }
  EXPECT_LE(worst, step);
  EXPECT_GT(worst, 0) << "16-bit quantisation of these coordinates is not exact";
}

TEST(DracoCodecTest, EdgebreakerDecodesEveryFace) {
  const Mesh mesh = ShuffledBumpyGrid();
  DracoEncodeOptions options;
  options.preserve_order = false;
  options.position_quantization_bits = 14;
  options.compression_level = 10;
  absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
  ASSERT_THAT(bytes, IsOk());
  EXPECT_EQ((*bytes)[8], 1) << "byte 8 is the encoding method; 1 = edgebreaker";
  absl::StatusOr<Mesh> decoded = DecodeDraco(*bytes);
  ASSERT_THAT(decoded, IsOk());
  EXPECT_EQ(decoded->num_faces(), mesh.num_faces());
  double area = 0, expected_area = 0;
  for (int32_t f = 0; f < static_cast<int32_t>(mesh.num_faces()); ++f) {
    area += FaceArea(*decoded, f);
    expected_area += FaceArea(mesh, f);
  }
  EXPECT_NEAR(area, expected_area, 1e-3 * expected_area);
}

TEST(DracoCodecTest, OutOfRangeOptionsAreInvalidArgument) {
  const Mesh mesh = blendseg::testing::UnitCube();
  for (const int bits : {-1, 31}) {
    DracoEncodeOptions options;
    options.position_quantization_bits = bits;
    EXPECT_THAT(EncodeDraco(mesh, options), StatusIs(absl::StatusCode::kInvalidArgument,
                                                     HasSubstr("position_quantization_bits")));
  }
  for (const int level : {-1, 11}) {
    DracoEncodeOptions options;
    options.compression_level = level;
    EXPECT_THAT(EncodeDraco(mesh, options),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("compression_level")));
  }
}

TEST(DracoCodecTest, UnencodableMeshesAreInvalidArgument) {
  EXPECT_THAT(EncodeDraco(Mesh{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no faces")));
  Mesh bad_index = blendseg::testing::UnitCube();
  bad_index.faces[5][2] = -3;
  EXPECT_THAT(EncodeDraco(bad_index),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 5 corner 2 refers to vertex -3")));
  Mesh not_finite = blendseg::testing::UnitCube();
  not_finite.positions[2].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(EncodeDraco(not_finite),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("vertex 2")));
  Mesh too_big = blendseg::testing::UnitCube();
  too_big.positions[1].z() = 1e39;
  EXPECT_THAT(EncodeDraco(too_big),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a finite float")));
}

TEST(DracoCodecTest, EmptyInputIsInvalidArgument) {
  EXPECT_THAT(DecodeDraco(""), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("empty")));
}

// Varint as Draco writes it (7 bits per byte, low first).
std::string Varint(uint64_t v) {
  std::string out;
  do {
    uint8_t b = v & 0x7f;
    v >>= 7;
    if (v) b |= 0x80;
    out.push_back(static_cast<char>(b));
  } while (v);
  return out;
}

// Reads a varint at `*pos` and moves past it.
uint64_t ReadVarint(const std::string& s, size_t* pos) {
  uint64_t v = 0;
  for (int shift = 0;; shift += 7) {
    const uint8_t b = static_cast<uint8_t>(s[(*pos)++]);
    v |= static_cast<uint64_t>(b & 0x7f) << shift;
    if (!(b & 0x80)) return v;
  }
}

// A stream that claims far more faces than it holds is refused before
// Draco allocates for them (an 82-byte fuzz input made it fill ~10 GB).
TEST(DracoCodecTest, DeclaredCountsBeyondTheLimitAreRefusedBeforeDecoding) {
  const Mesh mesh = ShuffledBumpyGrid();
  for (const bool sequential : {true, false}) {
    SCOPED_TRACE(sequential);
    DracoEncodeOptions options;
    options.preserve_order = sequential;
    absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
    ASSERT_THAT(bytes, IsOk());
    // Header: "DRACO", version 2.2, type, method, 2 flag bytes (no metadata).
    size_t pos = 11;
    if (!sequential) ++pos;  // edgebreaker traversal type
    const size_t first = pos;
    const uint64_t a = ReadVarint(*bytes, &pos);
    const uint64_t b = ReadVarint(*bytes, &pos);
    // Sequential: faces, points; edgebreaker: vertices, faces.
    EXPECT_EQ(sequential ? a : b, mesh.num_faces());
    const std::string huge = sequential ? Varint(2'000'000'000) + Varint(b)
                                        : Varint(a) + Varint(2'000'000'000);
    const std::string forged = bytes->substr(0, first) + huge + bytes->substr(pos);
    EXPECT_THAT(DecodeDraco(forged),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr("mesh has 2000000000 faces, more than the limit of 50000000 "
                                   "(as its Draco header declares; not decoded)")));
  }
}

// The counts are read without decoding, for both encodings, and checked
// against the caller's limits before Draco allocates for them.
TEST(DracoCodecTest, DeclaredCountsAreReadAndCheckedAgainstTheCallersLimits) {
  const Mesh mesh = ShuffledBumpyGrid();
  for (const bool sequential : {true, false}) {
    SCOPED_TRACE(sequential);
    DracoEncodeOptions options;
    options.preserve_order = sequential;
    absl::StatusOr<std::string> bytes = EncodeDraco(mesh, options);
    ASSERT_THAT(bytes, IsOk());
    absl::StatusOr<DracoCounts> counts = ReadDracoCounts(*bytes);
    ASSERT_THAT(counts, IsOk());
    EXPECT_EQ(counts->faces, mesh.num_faces());
    EXPECT_EQ(counts->points, mesh.num_vertices());

    MeshLimits limits;
    limits.max_faces = mesh.num_faces();
    limits.max_vertices = mesh.num_vertices();
    EXPECT_THAT(DecodeDraco(*bytes, limits), IsOk());
    limits.max_faces = mesh.num_faces() - 1;
    EXPECT_THAT(DecodeDraco(*bytes, limits),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr(absl::StrCat("mesh has ", mesh.num_faces(),
                                                " faces, more than the limit of ",
                                                mesh.num_faces() - 1))));
    limits.max_faces = mesh.num_faces();
    limits.max_vertices = mesh.num_vertices() - 1;
    EXPECT_THAT(DecodeDraco(*bytes, limits),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr(absl::StrCat("mesh has ", mesh.num_vertices(),
                                                " vertices, more than the limit of ",
                                                mesh.num_vertices() - 1))));
  }
  EXPECT_THAT(ReadDracoCounts(""), StatusIs(absl::StatusCode::kInvalidArgument, _));
  EXPECT_THAT(ReadDracoCounts("DRACO"), StatusIs(absl::StatusCode::kInvalidArgument, _));
}

TEST(DracoCodecTest, OldBitstreamVersionsAreRefused) {
  absl::StatusOr<std::string> bytes = EncodeDraco(ShuffledBumpyGrid());
  ASSERT_THAT(bytes, IsOk());
  std::string old = *bytes;
  old[5] = 1;
  old[6] = 1;
  EXPECT_THAT(DecodeDraco(old), StatusIs(absl::StatusCode::kInvalidArgument,
                                         HasSubstr("bitstream version 1.1 is not accepted")));
}

TEST(DracoCodecTest, GarbageIsNotADracoFile) {
  EXPECT_THAT(DecodeDraco("this is certainly not a Draco stream"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a Draco file")));
  EXPECT_THAT(DecodeDraco(std::string(3, '\xff')),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a Draco file")));
}

TEST(DracoCodecTest, EveryTruncationOfAValidStreamIsInvalidArgument) {
  for (const int bits : {0, 16}) {
    SCOPED_TRACE(bits);
    DracoEncodeOptions options;
    options.position_quantization_bits = bits;
    absl::StatusOr<std::string> bytes = EncodeDraco(blendseg::testing::UnitCube(), options);
    ASSERT_THAT(bytes, IsOk());
    for (size_t n = 1; n < bytes->size(); ++n) {
      SCOPED_TRACE(n);
      ASSERT_THAT(DecodeDraco(bytes->substr(0, n)),
                  StatusIs(absl::StatusCode::kInvalidArgument, ::testing::_));
    }
  }
}

TEST(DracoCodecTest, CorruptedBytesNeverCrash) {
  absl::StatusOr<std::string> bytes = EncodeDraco(ShuffledBumpyGrid());
  ASSERT_THAT(bytes, IsOk());
  std::mt19937 rng(99);
  for (int trial = 0; trial < 300; ++trial) {
    std::string corrupt = *bytes;
    for (int k = 0; k < 4; ++k) corrupt[16 + rng() % (corrupt.size() - 16)] = static_cast<char>(rng());
    absl::StatusOr<Mesh> decoded = DecodeDraco(corrupt);
    if (decoded.ok()) {
      // Whatever Draco made of it, the indices are valid.
      for (const Triangle& t : decoded->faces) {
        for (const int32_t v : t) {
          ASSERT_GE(v, 0);
          ASSERT_LT(static_cast<size_t>(v), decoded->num_vertices());
        }
      }
    } else {
      EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument) << decoded.status();
    }
  }
}

TEST(DracoCodecTest, PointCloudIsInvalidArgument) {
  draco::PointCloud cloud;
  cloud.set_num_points(4);
  draco::GeometryAttribute position;
  position.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
                3 * sizeof(float), 0);
  const int id = cloud.AddAttribute(position, true, 4);
  for (uint32_t i = 0; i < 4; ++i) {
    const float xyz[3] = {static_cast<float>(i), 1, 2};
    cloud.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), xyz);
  }
  draco::Encoder encoder;
  draco::EncoderBuffer buffer;
  ASSERT_TRUE(encoder.EncodePointCloudToBuffer(cloud, &buffer).ok());
  EXPECT_THAT(DecodeDraco(std::string(buffer.data(), buffer.size())),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("a point cloud, not a mesh")));
}

// EncodeRaw encodes a draco::Mesh with one 3-face fan and the given single
// attribute, sequentially.
std::string EncodeRaw(draco::GeometryAttribute::Type type, int components) {
  draco::Mesh mesh;
  mesh.set_num_points(4);
  draco::GeometryAttribute attribute;
  attribute.Init(type, nullptr, components, draco::DT_FLOAT32, false,
                 components * sizeof(float), 0);
  const int id = mesh.AddAttribute(attribute, true, 4);
  for (uint32_t i = 0; i < 4; ++i) {
    const float value[4] = {static_cast<float>(i), static_cast<float>(i % 2), 0.5f, 1};
    mesh.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), value);
  }
  for (uint32_t f = 0; f < 2; ++f) {
    mesh.AddFace({draco::PointIndex(0), draco::PointIndex(f + 1), draco::PointIndex(f + 2)});
  }
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  EXPECT_TRUE(encoder.EncodeMeshToBuffer(mesh, &buffer).ok());
  return std::string(buffer.data(), buffer.size());
}

TEST(DracoCodecTest, MeshWithoutPositionsIsInvalidArgument) {
  EXPECT_THAT(DecodeDraco(EncodeRaw(draco::GeometryAttribute::GENERIC, 3)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no position attribute")));
}

TEST(DracoCodecTest, TwoComponentPositionsAreInvalidArgument) {
  EXPECT_THAT(DecodeDraco(EncodeRaw(draco::GeometryAttribute::POSITION, 2)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("has 2 components")));
}

// Draco reads DT_BOOL values through a C++ bool; a fuzz input whose stored
// bytes were not 0/1 made that undefined behaviour. Boolean positions are
// refused whatever their bytes.
TEST(DracoCodecTest, BoolPositionsAreInvalidArgument) {
  draco::Mesh mesh;
  mesh.set_num_points(4);
  draco::GeometryAttribute position;
  position.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_BOOL, false, 3, 0);
  const int id = mesh.AddAttribute(position, true, 4);
  const uint8_t corners[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (uint32_t i = 0; i < 4; ++i) {
    mesh.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), corners[i]);
  }
  mesh.AddFace({draco::PointIndex(0), draco::PointIndex(2), draco::PointIndex(1)});
  mesh.AddFace({draco::PointIndex(0), draco::PointIndex(1), draco::PointIndex(3)});
  for (const int method : {draco::MESH_SEQUENTIAL_ENCODING, draco::MESH_EDGEBREAKER_ENCODING}) {
    SCOPED_TRACE(method);
    draco::Encoder encoder;
    encoder.SetEncodingMethod(method);
    draco::EncoderBuffer buffer;
    ASSERT_TRUE(encoder.EncodeMeshToBuffer(mesh, &buffer).ok());
    EXPECT_THAT(DecodeDraco(std::string(buffer.data(), buffer.size())),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("data type bool")));
  }
}

TEST(DracoCodecTest, RawDracoMeshDecodesInOrder) {
  absl::StatusOr<Mesh> decoded = DecodeDraco(EncodeRaw(draco::GeometryAttribute::POSITION, 3));
  ASSERT_THAT(decoded, IsOk());
  EXPECT_EQ(decoded->faces, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}}));
  EXPECT_EQ(decoded->positions[3], Eigen::Vector3d(3, 1, 0.5));
}

}  // namespace
}  // namespace blendseg
