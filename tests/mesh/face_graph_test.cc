#include "mesh/face_graph.h"

#include <cmath>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/mesh.h"
#include "mesh/test_meshes.h"

namespace blendseg {
namespace {

using ::blendseg::testing::Grid;
using ::blendseg::testing::UnitCube;

constexpr double kPi = 3.14159265358979323846;

// ExpectConsistent checks the arc <-> face_arcs cross references.
void ExpectConsistent(const Mesh& mesh, const FaceGraph& graph) {
  ASSERT_EQ(graph.face_arcs.size(), mesh.num_faces());
  std::vector<int> uses(graph.arcs.size(), 0);
  for (int32_t f = 0; f < static_cast<int32_t>(mesh.num_faces()); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int32_t a = graph.face_arcs[f][k];
      if (a < 0) continue;
      ++uses[a];
      const FaceGraph::Arc& arc = graph.arcs[a];
      EXPECT_TRUE(arc.f == f || arc.g == f);
      // The arc's vertices are face f's edge k (in either direction).
      const int32_t u = mesh.faces[f][k], w = mesh.faces[f][(k + 1) % 3];
      EXPECT_TRUE((arc.v0 == u && arc.v1 == w) || (arc.v0 == w && arc.v1 == u));
      const int32_t g = graph.Neighbour(f, k);
      EXPECT_EQ(g, arc.f == f ? arc.g : arc.f);
    }
  }
  for (size_t a = 0; a < graph.arcs.size(); ++a) {
    EXPECT_EQ(uses[a], 2) << "arc " << a;
    EXPECT_LT(graph.arcs[a].f, graph.arcs[a].g);
  }
}

TEST(FaceGraphTest, ClosedCubeHasOneArcPerEdgeAndNoBoundary) {
  const Mesh cube = UnitCube();
  const FaceGraph graph = BuildFaceGraph(cube);
  EXPECT_EQ(graph.arcs.size(), 18u);
  EXPECT_EQ(graph.boundary_edges, 0);
  EXPECT_EQ(graph.non_manifold_edges, 0);
  EXPECT_TRUE(graph.non_manifold_edge_faces.empty());
  for (int32_t f = 0; f < 12; ++f) {
    for (int k = 0; k < 3; ++k) EXPECT_GE(graph.face_arcs[f][k], 0);
  }
  ExpectConsistent(cube, graph);
}

TEST(FaceGraphTest, ArcVerticesFollowTheLowerFace) {
  const Mesh cube = UnitCube();
  const FaceGraph graph = BuildFaceGraph(cube);
  for (const FaceGraph::Arc& arc : graph.arcs) {
    const Triangle& t = cube.faces[arc.f];
    bool found = false;
    for (int k = 0; k < 3; ++k) {
      found = found || (t[k] == arc.v0 && t[(k + 1) % 3] == arc.v1);
    }
    EXPECT_TRUE(found) << "arc " << arc.f << "-" << arc.g;
  }
}

TEST(FaceGraphTest, OpenGridCountsBoundaryEdges) {
  const Mesh grid = Grid(3);  // 18 faces, 12 boundary edges, 21 interior edges
  const FaceGraph graph = BuildFaceGraph(grid);
  EXPECT_EQ(graph.arcs.size(), 21u);
  EXPECT_EQ(graph.boundary_edges, 12);
  EXPECT_EQ(graph.non_manifold_edges, 0);
  ExpectConsistent(grid, graph);
}

TEST(FaceGraphTest, FinEdgeIsACutAndReported) {
  Mesh mesh = UnitCube();
  mesh.positions.emplace_back(0.5, -0.5, -0.5);
  mesh.faces.push_back({0, 1, 8});
  const FaceGraph graph = BuildFaceGraph(mesh);
  EXPECT_EQ(graph.non_manifold_edges, 1);
  EXPECT_EQ(graph.boundary_edges, 2);
  EXPECT_EQ(graph.arcs.size(), 17u);
  EXPECT_THAT(graph.non_manifold_edge_faces, ::testing::ElementsAre(1));
  for (int k = 0; k < 3; ++k) EXPECT_EQ(graph.Neighbour(12, k), -1);
  ExpectConsistent(mesh, graph);
}

TEST(FaceGraphTest, CubeEdgesAreConvexRightAngles) {
  const Mesh cube = UnitCube();
  const FaceGraph graph = BuildFaceGraph(cube);
  int right_angles = 0, flat = 0;
  for (int32_t a = 0; a < static_cast<int32_t>(graph.arcs.size()); ++a) {
    const double angle = SignedDihedralAngle(cube, graph, a);
    if (std::abs(angle - kPi / 2) < 1e-12) ++right_angles;
    if (std::abs(angle) < 1e-12) ++flat;
  }
  EXPECT_EQ(right_angles, 12);  // the cube's edges
  EXPECT_EQ(flat, 6);           // the face diagonals
}

TEST(FaceGraphTest, RidgeIsConvexAndValleyIsConcave) {
  // Two faces sharing edge A-B along x; C and D on either side.
  for (const double z : {-1.0, 1.0}) {
    SCOPED_TRACE(z);
    Mesh mesh;
    mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, z}, {0.5, -1, z}};
    mesh.faces = {{0, 1, 2}, {1, 0, 3}};
    const FaceGraph graph = BuildFaceGraph(mesh);
    ASSERT_EQ(graph.arcs.size(), 1u);
    const double angle = SignedDihedralAngle(mesh, graph, 0);
    // z = -1: a ridge (normals point away from each other), convex.
    EXPECT_NEAR(angle, z < 0 ? kPi / 2 : -kPi / 2, 1e-12);
  }
}

TEST(FaceGraphTest, ZeroAreaFaceGivesZeroAngle) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {2, 0, 0}};
  mesh.faces = {{0, 1, 2}, {1, 0, 3}};  // face 1 is collinear
  const FaceGraph graph = BuildFaceGraph(mesh);
  ASSERT_EQ(graph.arcs.size(), 1u);
  EXPECT_EQ(SignedDihedralAngle(mesh, graph, 0), 0.0);
}

}  // namespace
}  // namespace blendseg
