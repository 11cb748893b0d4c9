#include "mesh/repair.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/mesh_io.h"
#include "mesh/test_meshes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::Flipped;
using ::blendseg::testing::Grid;
using ::blendseg::testing::Iota;
using ::blendseg::testing::IsOk;
using ::blendseg::testing::SignedVolume;
using ::blendseg::testing::Soup;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::UnitCube;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

std::vector<int> Kinds(const RepairedMesh& repaired) {
  std::vector<int> kinds;
  for (const RepairAction& a : repaired.actions) kinds.push_back(static_cast<int>(a.kind));
  return kinds;
}

const RepairAction* Find(const RepairedMesh& repaired, RepairKind kind) {
  for (const RepairAction& a : repaired.actions) {
    if (a.kind == kind) return &a;
  }
  return nullptr;
}

int K(RepairKind kind) { return static_cast<int>(kind); }

// ExpectSameCorners checks that working face w has exactly the corner
// positions of its input face, either in order or flipped (corners 1, 2
// swapped) when `flipped`.
void ExpectSameCorners(const Mesh& input, const RepairedMesh& repaired, int32_t w, bool flipped) {
  const Triangle& in = input.faces[repaired.input_face[w]];
  const Triangle out = flipped ? Flipped(repaired.mesh.faces[w]) : repaired.mesh.faces[w];
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(repaired.mesh.positions[out[k]], input.positions[in[k]])
        << "working face " << w << " corner " << k;
  }
}

TEST(RepairMeshTest, CleanCubeYieldsNoActionsAndIdentityMaps) {
  const Mesh cube = UnitCube();
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(cube);
  ASSERT_THAT(repaired, IsOk());
  EXPECT_THAT(repaired->actions, IsEmpty());
  EXPECT_EQ(repaired->input_face, Iota(12));
  EXPECT_EQ(repaired->working_face, Iota(12));
  EXPECT_EQ(repaired->mesh.positions, cube.positions);
  EXPECT_EQ(repaired->mesh.faces, cube.faces);
}

TEST(RepairMeshTest, EveryDefectInOneSoupIsRepairedWithExactCountsAndMaps) {
  const Mesh cube = UnitCube();
  Mesh input = Soup(cube);  // 36 vertices, 12 faces
  input.faces[4] = Flipped(input.faces[4]);
  input.faces.push_back({21, 23, 22});  // face 12: face 7 reversed (duplicate)
  input.faces.push_back({0, 3, 1});     // face 13: soup vertices 0 and 3 weld together
  input.positions.emplace_back(5, 5, 5);  // vertex 36: unreferenced

  // Independent expectation for welding: every soup vertex whose position
  // occurred at a lower index.
  std::vector<uint64_t> welded_examples;
  uint64_t welded = 0;
  for (size_t v = 0; v < input.positions.size(); ++v) {
    for (size_t u = 0; u < v; ++u) {
      if (input.positions[u] == input.positions[v]) {
        ++welded;
        if (welded_examples.size() < 16) welded_examples.push_back(v);
        break;
      }
    }
  }
  ASSERT_EQ(welded, 28u);

  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  EXPECT_THAT(Kinds(*repaired),
              ElementsAre(K(RepairKind::kWeldedVertices), K(RepairKind::kDroppedZeroAreaFaces),
                          K(RepairKind::kDroppedDuplicateFaces), K(RepairKind::kReorientedFaces),
                          K(RepairKind::kUnreferencedVertices)));
  const RepairAction* weld = Find(*repaired, RepairKind::kWeldedVertices);
  ASSERT_NE(weld, nullptr);
  EXPECT_EQ(weld->count, 28u);
  EXPECT_EQ(weld->examples, welded_examples);
  EXPECT_THAT(weld->detail, HasSubstr("welded 28 duplicate vertices onto 8 positions"));

  const RepairAction* zero = Find(*repaired, RepairKind::kDroppedZeroAreaFaces);
  ASSERT_NE(zero, nullptr);
  EXPECT_EQ(zero->count, 1u);
  EXPECT_THAT(zero->examples, ElementsAre(13u));

  const RepairAction* duplicate = Find(*repaired, RepairKind::kDroppedDuplicateFaces);
  ASSERT_NE(duplicate, nullptr);
  EXPECT_EQ(duplicate->count, 1u);
  EXPECT_THAT(duplicate->examples, ElementsAre(12u));

  const RepairAction* reoriented = Find(*repaired, RepairKind::kReorientedFaces);
  ASSERT_NE(reoriented, nullptr);
  EXPECT_EQ(reoriented->count, 1u);
  EXPECT_THAT(reoriented->examples, ElementsAre(4u));

  const RepairAction* unreferenced = Find(*repaired, RepairKind::kUnreferencedVertices);
  ASSERT_NE(unreferenced, nullptr);
  EXPECT_EQ(unreferenced->count, 1u);
  EXPECT_THAT(unreferenced->examples, ElementsAre(36u));

  EXPECT_EQ(repaired->input_face, Iota(12));
  std::vector<int32_t> expected_working = Iota(12);
  expected_working.push_back(-1);
  expected_working.push_back(-1);
  EXPECT_EQ(repaired->working_face, expected_working);
  // 37 input vertices = 28 welded + 1 unreferenced + 8 working.
  EXPECT_EQ(repaired->mesh.num_vertices(), 8u);
  ASSERT_EQ(repaired->mesh.num_faces(), 12u);
  for (int32_t w = 0; w < 12; ++w) {
    SCOPED_TRACE(w);
    // The working face is the cube face, corner for corner.
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(repaired->mesh.positions[repaired->mesh.faces[w][k]],
                cube.positions[cube.faces[w][k]]);
    }
  }
  EXPECT_NEAR(SignedVolume(repaired->mesh), 1.0, 1e-12);
}

TEST(RepairMeshTest, CollinearFaceIsDroppedAndFaceMapsShift) {
  Mesh input = UnitCube();
  input.positions.emplace_back(0.5, 0, 0);                        // vertex 8 on edge 0-1
  input.faces.insert(input.faces.begin() + 5, Triangle{0, 8, 1});  // face 5, area 0
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  EXPECT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kDroppedZeroAreaFaces),
                                            K(RepairKind::kUnreferencedVertices)));
  EXPECT_THAT(Find(*repaired, RepairKind::kDroppedZeroAreaFaces)->examples, ElementsAre(5u));
  EXPECT_THAT(Find(*repaired, RepairKind::kUnreferencedVertices)->examples, ElementsAre(8u));
  EXPECT_EQ(repaired->input_face,
            (std::vector<int32_t>{0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 12}));
  EXPECT_EQ(repaired->working_face,
            (std::vector<int32_t>{0, 1, 2, 3, 4, -1, 5, 6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(repaired->mesh.faces, UnitCube().faces);
}

TEST(RepairMeshTest, ZeroAreaToleranceIsRelativeToTheBoundingBox) {
  for (const double scale : {1e-3, 1.0, 1e3}) {
    SCOPED_TRACE(scale);
    // A sliver with height 1e-15 (area 5e-16 << 1e-14 * 3) is dropped, one
    // with height 1e-6 is kept, at every scale.
    for (const double height : {1e-15, 1e-6}) {
      Mesh input = UnitCube(Eigen::Vector3d::Zero(), scale);
      input.positions.push_back(scale * Eigen::Vector3d(0.5, height, 0));
      input.faces.push_back({0, 8, 1});
      absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
      ASSERT_THAT(repaired, IsOk());
      const RepairAction* zero = Find(*repaired, RepairKind::kDroppedZeroAreaFaces);
      if (height < 1e-9) {
        ASSERT_NE(zero, nullptr);
        EXPECT_THAT(zero->examples, ElementsAre(12u));
        EXPECT_EQ(repaired->mesh.num_faces(), 12u);
      } else {
        EXPECT_EQ(zero, nullptr);
        EXPECT_EQ(repaired->mesh.num_faces(), 13u);
      }
    }
  }
}

// A vertex no face uses, or a far outlier that one does, is not part of the
// scale: before, one unreferenced vertex at 1e20 made every face of the part
// "zero area" and the mesh was refused.
TEST(RepairMeshTest, FarVerticesDoNotEnterTheZeroAreaTolerance) {
  for (const bool referenced : {false, true}) {
    SCOPED_TRACE(referenced ? "a far face" : "an unreferenced vertex");
    Mesh input = UnitCube();
    input.positions.emplace_back(1e20, 1e20, 1e20);  // vertex 8
    if (referenced) {
      // A face of its own: two vertices near the cube, one far away.
      input.positions.emplace_back(2, 0, 0);
      input.positions.emplace_back(2, 1, 0);
      input.faces.push_back({9, 10, 8});
    }
    absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
    ASSERT_THAT(repaired, IsOk());
    EXPECT_EQ(Find(*repaired, RepairKind::kDroppedZeroAreaFaces), nullptr);
    EXPECT_EQ(repaired->mesh.num_faces(), referenced ? 13u : 12u);
  }
}

TEST(RepairMeshTest, DuplicateFaceInAnyCornerOrderKeepsTheFirst) {
  Mesh input = UnitCube();
  input.faces.insert(input.faces.begin(), Triangle{7, 3, 2});  // face 0 duplicates cube face 7
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kDroppedDuplicateFaces)));
  // The first of the two (input face 0) is kept, the later one dropped.
  EXPECT_THAT(repaired->actions[0].examples, ElementsAre(8u));
  EXPECT_EQ(repaired->working_face[0], 0);
  EXPECT_EQ(repaired->working_face[8], -1);
  EXPECT_EQ(repaired->mesh.num_faces(), 12u);
}

TEST(RepairMeshTest, SingleFlippedFaceIsTurnedBack) {
  Mesh input = UnitCube();
  input.faces[9] = Flipped(input.faces[9]);
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kReorientedFaces)));
  EXPECT_EQ(repaired->actions[0].count, 1u);
  EXPECT_THAT(repaired->actions[0].examples, ElementsAre(9u));
  EXPECT_EQ(repaired->mesh.faces, UnitCube().faces);
}

TEST(RepairMeshTest, InsideOutClosedCubeIsFlippedOutwards) {
  Mesh input = UnitCube();
  for (Triangle& t : input.faces) t = Flipped(t);
  ASSERT_LT(SignedVolume(input), 0);
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kReorientedFaces)));
  EXPECT_EQ(repaired->actions[0].count, 12u);
  EXPECT_EQ(repaired->actions[0].examples,
            (std::vector<uint64_t>{0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));
  EXPECT_NEAR(SignedVolume(repaired->mesh), 1.0, 1e-12);
  EXPECT_EQ(repaired->mesh.faces, UnitCube().faces);
}

TEST(RepairMeshTest, OpenSurfaceKeepsTheMajorityOrientation) {
  // Face 0 (the BFS root) is the odd one out; the other 7 keep theirs.
  Mesh input = Grid(2);
  input.faces[0] = Flipped(input.faces[0]);
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kReorientedFaces)));
  EXPECT_THAT(repaired->actions[0].examples, ElementsAre(0u));
  for (int32_t f = 0; f < 8; ++f) {
    EXPECT_GT(FaceNormal(repaired->mesh, f).z(), 0.99) << "face " << f;
  }
}

TEST(RepairMeshTest, NonManifoldFinEdgeIsReportedAndLeftUnchanged) {
  Mesh input = UnitCube();
  input.positions.emplace_back(0.5, -0.5, -0.5);
  input.faces.push_back({0, 1, 8});  // a fin on edge 0-1, which cube faces 1 and 4 share
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kNonManifoldEdges)));
  EXPECT_EQ(repaired->actions[0].count, 1u);
  EXPECT_THAT(repaired->actions[0].examples, ElementsAre(1u));  // lowest face on the edge
  EXPECT_THAT(repaired->actions[0].detail, HasSubstr("more than two faces"));
  EXPECT_EQ(repaired->mesh.faces, input.faces);
  EXPECT_EQ(repaired->mesh.positions, input.positions);
}

TEST(RepairMeshTest, CubesTouchingAtOneVertexReportANonManifoldVertex) {
  // Cube B (vertices 8..15) has its own copy of the shared corner: vertex 8
  // at (1,1,1) is welded onto cube A's vertex 7.
  Mesh input = UnitCube();
  const Mesh b = UnitCube(Eigen::Vector3d(1, 1, 1));
  for (const Eigen::Vector3d& p : b.positions) input.positions.push_back(p);
  for (const Triangle& t : b.faces) input.faces.push_back({t[0] + 8, t[1] + 8, t[2] + 8});
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input);
  ASSERT_THAT(repaired, IsOk());
  ASSERT_THAT(Kinds(*repaired), ElementsAre(K(RepairKind::kWeldedVertices),
                                            K(RepairKind::kNonManifoldVertices)));
  EXPECT_THAT(repaired->actions[0].examples, ElementsAre(8u));
  EXPECT_EQ(repaired->actions[1].count, 1u);
  EXPECT_THAT(repaired->actions[1].examples, ElementsAre(7u));
  EXPECT_EQ(repaired->mesh.num_vertices(), 15u);
  EXPECT_EQ(repaired->input_face, Iota(24));
  for (int32_t w = 0; w < 24; ++w) ExpectSameCorners(input, *repaired, w, false);
}

TEST(RepairMeshTest, DisabledRepairsLeaveTheSoupAlone) {
  const Mesh input = Soup(UnitCube());
  RepairOptions options;
  options.weld_duplicate_vertices = false;
  options.drop_zero_area_faces = false;
  options.drop_duplicate_faces = false;
  options.orient_faces = false;
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input, options);
  ASSERT_THAT(repaired, IsOk());
  EXPECT_THAT(repaired->actions, IsEmpty());
  EXPECT_EQ(repaired->mesh.positions, input.positions);
  EXPECT_EQ(repaired->mesh.faces, input.faces);
}

TEST(RepairMeshTest, DisabledOrientationKeepsAFlippedFace) {
  Mesh input = UnitCube();
  input.faces[3] = Flipped(input.faces[3]);
  RepairOptions options;
  options.orient_faces = false;
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(input, options);
  ASSERT_THAT(repaired, IsOk());
  EXPECT_THAT(repaired->actions, IsEmpty());
  EXPECT_EQ(repaired->mesh.faces, input.faces);
}

TEST(RepairMeshTest, AllFacesDegenerateIsInvalidArgument) {
  Mesh input;
  input.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  input.faces = {{0, 1, 2}, {0, 0, 1}};
  EXPECT_THAT(RepairMesh(input),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no face is left")));
}

TEST(RepairMeshTest, InvalidToleranceIsInvalidArgument) {
  RepairOptions options;
  options.zero_area_tolerance = -1;
  EXPECT_THAT(RepairMesh(UnitCube(), options),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("zero_area_tolerance")));
  options.zero_area_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(RepairMesh(UnitCube(), options),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("zero_area_tolerance")));
}

TEST(RepairMeshTest, CancelledTokenStopsTheRepair) {
  CancelToken token;
  token.Cancel();
  EXPECT_THAT(RepairMesh(UnitCube(), {}, {}, &token),
              StatusIs(absl::StatusCode::kCancelled, HasSubstr("repair")));
}

TEST(RepairMeshTest, PassedDeadlineStopsTheRepair) {
  CancelToken token;
  token.SetDeadline(CancelToken::Clock::now() - std::chrono::seconds(1));
  EXPECT_THAT(RepairMesh(UnitCube(), {}, {}, &token),
              StatusIs(absl::StatusCode::kDeadlineExceeded, HasSubstr("repair")));
}

TEST(RepairMeshTest, InvalidMeshIsRejectedBeforeRepair) {
  Mesh input = UnitCube();
  input.faces[2][1] = 8;
  EXPECT_THAT(RepairMesh(input), StatusIs(absl::StatusCode::kInvalidArgument,
                                          HasSubstr("face 2 corner 1 refers to vertex 8")));
}

// ------------------------------------------------------------ ValidateMesh

TEST(ValidateMeshTest, CleanCubeIsOk) { EXPECT_THAT(ValidateMesh(UnitCube()), IsOk()); }

TEST(ValidateMeshTest, EmptyMeshHasNoFaces) {
  EXPECT_THAT(ValidateMesh(Mesh{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("mesh has no faces")));
}

TEST(ValidateMeshTest, PointCloudIsRejected) {
  Mesh cloud;
  cloud.positions = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THAT(ValidateMesh(cloud), StatusIs(absl::StatusCode::kInvalidArgument,
                                            HasSubstr("a point cloud is not accepted")));
}

TEST(ValidateMeshTest, TooManyFacesIsRejected) {
  MeshLimits limits;
  limits.max_faces = 11;
  EXPECT_THAT(ValidateMesh(UnitCube(), limits),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("12 faces, more than the limit of 11")));
  limits.max_faces = 12;
  EXPECT_THAT(ValidateMesh(UnitCube(), limits), IsOk());
}

TEST(ValidateMeshTest, OutOfRangeIndexNamesFaceCornerAndVertex) {
  Mesh mesh = UnitCube();
  mesh.faces[3][2] = 99;
  EXPECT_THAT(ValidateMesh(mesh),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 3 corner 2 refers to vertex 99 but the mesh has 8 vertices")));
}

TEST(ValidateMeshTest, NegativeIndexIsRejected) {
  Mesh mesh = UnitCube();
  mesh.faces[0][0] = -1;
  EXPECT_THAT(ValidateMesh(mesh), StatusIs(absl::StatusCode::kInvalidArgument,
                                           HasSubstr("face 0 corner 0 refers to vertex -1")));
}

TEST(ValidateMeshTest, NonFiniteCoordinateNamesTheVertex) {
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(),
                           std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()}) {
    SCOPED_TRACE(bad);
    Mesh mesh = UnitCube();
    mesh.positions[7].y() = bad;
    EXPECT_THAT(ValidateMesh(mesh), StatusIs(absl::StatusCode::kInvalidArgument,
                                             HasSubstr("vertex 7 has a non-finite coordinate")));
  }
}

// ------------------------------------------------------------ real meshes

struct RealMesh {
  const char* path;  // relative to BLENDSEG_SHARED_DIR
  size_t faces;
  size_t vertices;  // distinct positions (SOURCES.md)
  uint64_t non_manifold_edges;
  bool reoriented;
  // Faces that repeat another face's three vertices (in either winding);
  // SOURCES.md does not list them, but crank.off and conrod.stl have such
  // pairs, which is where their non-manifold edges come from.
  size_t duplicate_faces = 0;
};

TEST(RepairMeshTest, RealMeshesReadAndRepairAsSourcesDescribe) {
  const std::string shared = BLENDSEG_SHARED_DIR;
  if (!std::filesystem::exists(shared + "/data/real")) {
    GTEST_SKIP() << "no shared data folder at " << shared << "/data/real";
  }
  const RealMesh meshes[] = {
      {"data/real/fandisk.off", 14454, 7229, 0, false},
      {"data/real/rocker-arm.obj", 20088, 10044, 0, false},
      {"data/real/conrod.stl", 6442, 3223, 3, true, 3},
      {"data/real/screwdriver.ply", 13574, 6789, 0, false},
      {"data/real/crank.off", 100028, 49986, 24, false, 12},
      {"data/gt/boss_plate.ply", 40000, 0, 0, false},
  };
  for (const RealMesh& m : meshes) {
    SCOPED_TRACE(m.path);
    const std::string path = shared + "/" + m.path;
    if (!std::filesystem::exists(path)) {
      ADD_FAILURE() << path << " is missing from the shared data folder";
      continue;
    }
    absl::StatusOr<Mesh> input = ReadMeshFile(path);
    ASSERT_THAT(input, IsOk());
    if (m.vertices > 0) {
      EXPECT_EQ(input->num_faces(), m.faces);
    } else {
      EXPECT_GT(input->num_faces(), 35000u);  // boss_plate: ~40k (iso remesh)
    }
    absl::StatusOr<RepairedMesh> repaired = RepairMesh(*input);
    ASSERT_THAT(repaired, IsOk());
    if (m.vertices > 0) EXPECT_EQ(repaired->mesh.num_vertices(), m.vertices);
    // SOURCES.md: no degenerate faces, no unreferenced vertices.
    EXPECT_EQ(repaired->mesh.num_faces(), input->num_faces() - m.duplicate_faces);
    EXPECT_EQ(Find(*repaired, RepairKind::kDroppedZeroAreaFaces), nullptr);
    const RepairAction* duplicates = Find(*repaired, RepairKind::kDroppedDuplicateFaces);
    EXPECT_EQ(duplicates == nullptr ? 0u : duplicates->count, m.duplicate_faces);
    EXPECT_EQ(Find(*repaired, RepairKind::kUnreferencedVertices), nullptr);
    const RepairAction* nm = Find(*repaired, RepairKind::kNonManifoldEdges);
    EXPECT_EQ(nm == nullptr ? 0u : nm->count, m.non_manifold_edges);
    const RepairAction* reoriented = Find(*repaired, RepairKind::kReorientedFaces);
    EXPECT_EQ(reoriented != nullptr, m.reoriented);
    // Every working face keeps its input corners (flipped where reported).
    if (reoriented != nullptr) {
      EXPECT_GT(reoriented->count, 1000u);
      EXPECT_EQ(reoriented->examples.size(), 16u);
    }
    ASSERT_EQ(repaired->input_face.size(), repaired->mesh.num_faces());
    for (int32_t w = 0; w < static_cast<int32_t>(repaired->mesh.num_faces()); ++w) {
      ASSERT_EQ(repaired->working_face[repaired->input_face[w]], w);
      const Triangle& in = input->faces[repaired->input_face[w]];
      const Triangle& out = repaired->mesh.faces[w];
      const bool same = repaired->mesh.positions[out[1]] == input->positions[in[1]];
      ExpectSameCorners(*input, *repaired, w, !same);
      if (!same && reoriented == nullptr) ADD_FAILURE() << "face " << w << " flipped silently";
      if (HasFailure()) break;
    }
  }
}

}  // namespace
}  // namespace blendseg
