// Tests of RetriangulatePlanarRegion on a flat grid: a folded region comes
// back flat, unfolded, covering exactly the area its border encloses, with
// the border and everything outside untouched; borders that cannot be
// triangulated in the plane leave the mesh as it was.
#include "editing/planar_region.h"

#include <cmath>
#include <map>
#include <set>
#include <vector>

#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace blendseg {
namespace {

using ::testing::HasSubstr;
using FaceIndex = EditSurfaceMesh::Face_index;
using VertexIndex = EditSurfaceMesh::Vertex_index;
using Point = EditSurfaceMesh::Point;

// An n x n grid of unit squares in the plane z = 0, two triangles each,
// facing +z. Vertex (i, j) is at (i, j, 0).
struct Grid {
  EditSurfaceMesh mesh;
  std::vector<std::vector<VertexIndex>> vertex;  // [i][j]
  std::map<FaceIndex, std::pair<int, int>> cell;  // the square a face is in
  EditSurfaceMesh::Property_map<FaceIndex, int32_t> label;
};

Grid MakeGrid(int n) {
  Grid grid;
  grid.vertex.assign(n + 1, std::vector<VertexIndex>(n + 1));
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) grid.vertex[i][j] = grid.mesh.add_vertex(Point(i, j, 0));
  }
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const auto& v = grid.vertex;
      grid.cell[grid.mesh.add_face(v[i][j], v[i + 1][j], v[i + 1][j + 1])] = {i, j};
      grid.cell[grid.mesh.add_face(v[i][j], v[i + 1][j + 1], v[i][j + 1])] = {i, j};
    }
  }
  grid.label = grid.mesh.add_property_map<FaceIndex, int32_t>("f:label", 0).first;
  return grid;
}

// The faces of the squares [lo, hi)^2.
std::vector<FaceIndex> Square(const Grid& grid, int lo, int hi) {
  std::vector<FaceIndex> faces;
  for (const auto& [f, ij] : grid.cell) {
    if (ij.first >= lo && ij.first < hi && ij.second >= lo && ij.second < hi) faces.push_back(f);
  }
  return faces;
}

Eigen::Vector3d At(const EditSurfaceMesh& mesh, VertexIndex v) {
  const Point& p = mesh.point(v);
  return {p.x(), p.y(), p.z()};
}

Eigen::Vector3d Normal(const EditSurfaceMesh& mesh, FaceIndex f) {
  std::vector<Eigen::Vector3d> p;
  for (VertexIndex v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) p.push_back(At(mesh, v));
  return (p[1] - p[0]).cross(p[2] - p[0]);
}

double SmallestAngleDeg(const EditSurfaceMesh& mesh, FaceIndex f) {
  std::vector<Eigen::Vector3d> p;
  for (VertexIndex v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) p.push_back(At(mesh, v));
  double smallest = 180;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d a = (p[(k + 1) % 3] - p[k]).normalized();
    const Eigen::Vector3d b = (p[(k + 2) % 3] - p[k]).normalized();
    smallest = std::min(smallest, std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180 / M_PI);
  }
  return smallest;
}

TEST(RetriangulatePlanarRegion, UnfoldsAFoldedRegionAndKeepsEverythingElse) {
  Grid grid = MakeGrid(12);
  const std::vector<FaceIndex> region = Square(grid, 3, 9);  // a 6 x 6 square
  // Fold the inside: push the inner vertices across each other (and off the
  // plane a little), as moving them with a shrinking border can.
  for (int i = 4; i <= 8; ++i) {
    for (int j = 4; j <= 8; ++j) {
      grid.mesh.point(grid.vertex[i][j]) = Point(12 - i - 0.3, j + 0.2 * (i % 2), 0.05 * i);
    }
  }
  std::map<VertexIndex, Point> before;
  for (VertexIndex v : grid.mesh.vertices()) before[v] = grid.mesh.point(v);
  std::set<FaceIndex> kept;
  for (FaceIndex f : grid.mesh.faces()) kept.insert(f);
  for (FaceIndex f : region) kept.erase(f);

  absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
      region, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 2), 1.0, 7, grid.label, &grid.mesh);
  ASSERT_TRUE(rebuilt.ok()) << rebuilt.status();

  // Faces outside and the border vertices are as they were.
  for (FaceIndex f : kept) EXPECT_FALSE(grid.mesh.is_removed(f));
  for (int i = 0; i <= 12; ++i) {
    for (int j = 0; j <= 12; ++j) {
      if (i > 3 && i < 9 && j > 3 && j < 9) continue;  // inside the region
      EXPECT_EQ(grid.mesh.point(grid.vertex[i][j]), before[grid.vertex[i][j]]);
    }
  }
  // The new faces are flat, face +z, cover the 6 x 6 square once and are
  // well shaped; the whole mesh is valid and does not intersect itself.
  double area = 0;
  for (FaceIndex f : *rebuilt) {
    EXPECT_EQ(grid.label[f], 7);
    const Eigen::Vector3d n = Normal(grid.mesh, f);
    EXPECT_GT(n.z(), 0);
    EXPECT_NEAR(n.x(), 0, 1e-12);
    EXPECT_NEAR(n.y(), 0, 1e-12);
    area += 0.5 * n.norm();
    EXPECT_GE(SmallestAngleDeg(grid.mesh, f), 25.0 - 1e-9);
    for (VertexIndex v : CGAL::vertices_around_face(grid.mesh.halfedge(f), grid.mesh)) {
      EXPECT_EQ(grid.mesh.point(v).z(), 0);
    }
  }
  EXPECT_NEAR(area, 36.0, 1e-9);
  EXPECT_TRUE(CGAL::is_valid_polygon_mesh(grid.mesh));
  EXPECT_FALSE(CGAL::Polygon_mesh_processing::does_self_intersect(grid.mesh));
  EXPECT_EQ(grid.mesh.number_of_faces(), kept.size() + rebuilt->size());
}

TEST(RetriangulatePlanarRegion, SizesTheInsideToTheTargetEdge) {
  Grid grid = MakeGrid(12);
  const std::vector<FaceIndex> region = Square(grid, 2, 10);
  absl::StatusOr<std::vector<FaceIndex>> coarse = RetriangulatePlanarRegion(
      region, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 1.0, 1, grid.label, &grid.mesh);
  ASSERT_TRUE(coarse.ok()) << coarse.status();
  // Circumradius at most 0.7: every triangle has area at most that of the
  // equilateral triangle of that circumradius, so at least 64 / 0.637 faces.
  const double max_area = 3 * std::sqrt(3.0) / 4 * 0.7 * 0.7;
  EXPECT_GE(static_cast<double>(coarse->size()), 64 / max_area);
  EXPECT_LE(coarse->size(), 4 * 64u);  // not refined far below the target

  // Rebuilding the rebuilt faces at a finer target gives more faces.
  absl::StatusOr<std::vector<FaceIndex>> fine = RetriangulatePlanarRegion(
      *coarse, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.5, 1, grid.label, &grid.mesh);
  ASSERT_TRUE(fine.ok()) << fine.status();
  EXPECT_GT(fine->size(), 2 * coarse->size());
  EXPECT_TRUE(CGAL::is_valid_polygon_mesh(grid.mesh));
}

TEST(RetriangulatePlanarRegion, KeepsAHoleInTheRegion) {
  Grid grid = MakeGrid(12);
  // A ring: the square [2, 10)^2 without [5, 7)^2.
  std::vector<FaceIndex> region;
  for (FaceIndex f : Square(grid, 2, 10)) {
    const auto [i, j] = grid.cell[f];
    if (!(i >= 5 && i < 7 && j >= 5 && j < 7)) region.push_back(f);
  }
  const std::vector<FaceIndex> hole = Square(grid, 5, 7);
  absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
      region, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 1.0, 3, grid.label, &grid.mesh);
  ASSERT_TRUE(rebuilt.ok()) << rebuilt.status();
  double area = 0;
  for (FaceIndex f : *rebuilt) area += 0.5 * Normal(grid.mesh, f).norm();
  EXPECT_NEAR(area, 64.0 - 4.0, 1e-9);
  for (FaceIndex f : hole) EXPECT_FALSE(grid.mesh.is_removed(f));
  EXPECT_TRUE(CGAL::is_valid_polygon_mesh(grid.mesh));
  EXPECT_FALSE(CGAL::Polygon_mesh_processing::does_self_intersect(grid.mesh));
}

TEST(RetriangulatePlanarRegion, TakesPiecesThatTouchAtAVertex) {
  Grid grid = MakeGrid(8);
  // Two squares that share only the vertex (4, 4).
  std::vector<FaceIndex> region = Square(grid, 2, 4);
  for (const auto& [f, ij] : grid.cell) {
    if (ij.first >= 4 && ij.first < 6 && ij.second >= 4 && ij.second < 6) region.push_back(f);
  }
  absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
      region, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.8, 3, grid.label, &grid.mesh);
  ASSERT_TRUE(rebuilt.ok()) << rebuilt.status();
  double area = 0;
  for (FaceIndex f : *rebuilt) area += 0.5 * Normal(grid.mesh, f).norm();
  EXPECT_NEAR(area, 8.0, 1e-9);
  EXPECT_TRUE(CGAL::is_valid_polygon_mesh(grid.mesh));
}

TEST(RetriangulatePlanarRegion, RefusesABorderThatFoldsAndChangesNothing) {
  Grid grid = MakeGrid(8);
  const std::vector<FaceIndex> region = Square(grid, 2, 6);
  // A border vertex pulled across the opposite side of the square.
  grid.mesh.point(grid.vertex[2][4]) = Point(7, 4, 0);
  const size_t faces = grid.mesh.number_of_faces();
  absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
      region, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 1.0, 3, grid.label, &grid.mesh);
  ASSERT_EQ(rebuilt.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(grid.mesh.number_of_faces(), faces);
  for (FaceIndex f : region) EXPECT_FALSE(grid.mesh.is_removed(f));
}

TEST(RetriangulatePlanarRegion, RefusesABorderOffThePlane) {
  Grid grid = MakeGrid(8);
  const std::vector<FaceIndex> region = Square(grid, 2, 6);
  grid.mesh.point(grid.vertex[2][4]) = Point(2, 4, 0.5);
  absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
      region, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 1.0, 3, grid.label, &grid.mesh);
  ASSERT_EQ(rebuilt.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(rebuilt.status().message(), HasSubstr("off its plane"));
  EXPECT_EQ(grid.mesh.number_of_faces(), 128u);
}

}  // namespace
}  // namespace blendseg
