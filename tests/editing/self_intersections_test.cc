// Tests of FindSelfIntersections against CGAL's PMP::self_intersections: the
// same pairs on meshes with and without intersections (folded neighbours
// that share an edge or a vertex, crossing parts, degenerate faces, subsets
// of the faces), stopping after max_pairs, and a check that is polled while
// the scan runs and whose status ends it.
#include "editing/self_intersections.h"

#include <algorithm>
#include <random>
#include <vector>

#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/mesh.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using FaceIndex = EditSurfaceMesh::Face_index;
using VertexIndex = EditSurfaceMesh::Vertex_index;
using Point = EditSurfaceMesh::Point;

absl::Status NeverStop() { return absl::OkStatus(); }

EditSurfaceMesh ToSurfaceMesh(const Mesh& mesh, const Eigen::Vector3d& offset = {0, 0, 0}) {
  EditSurfaceMesh sm;
  std::vector<VertexIndex> v;
  for (const Eigen::Vector3d& p : mesh.positions) {
    v.push_back(sm.add_vertex(Point(p.x() + offset.x(), p.y() + offset.y(), p.z() + offset.z())));
  }
  for (const Triangle& t : mesh.faces) sm.add_face(v[t[0]], v[t[1]], v[t[2]]);
  return sm;
}

std::vector<FaceIndex> AllFaces(const EditSurfaceMesh& sm) {
  return std::vector<FaceIndex>(sm.faces().begin(), sm.faces().end());
}

// Pairs as sorted (lower, higher) face indices, sorted: comparable across
// the two implementations, which report in different orders.
std::vector<std::pair<int, int>> Normalised(const std::vector<FacePair>& pairs) {
  std::vector<std::pair<int, int>> out;
  for (const auto& [a, b] : pairs) {
    out.push_back({static_cast<int>(std::min(a.idx(), b.idx())),
                   static_cast<int>(std::max(a.idx(), b.idx()))});
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::pair<int, int>> CgalPairs(const std::vector<FaceIndex>& faces,
                                           const EditSurfaceMesh& sm) {
  std::vector<FacePair> pairs;
  PMP::self_intersections(faces, sm, std::back_inserter(pairs));
  return Normalised(pairs);
}

std::vector<std::pair<int, int>> OurPairs(const std::vector<FaceIndex>& faces,
                                          const EditSurfaceMesh& sm) {
  absl::StatusOr<std::vector<FacePair>> pairs = FindSelfIntersections(faces, sm, 0, NeverStop);
  EXPECT_TRUE(pairs.ok()) << pairs.status();
  return pairs.ok() ? Normalised(*pairs) : std::vector<std::pair<int, int>>{};
}

// An n x n grid of unit squares in z = 0, two triangles each, every inner
// vertex moved by up to `jitter` cells in x and y and `jitter_z` in z: with
// a jitter near 1 neighbouring faces fold over each other (in the plane
// when jitter_z is 0), across shared edges, shared vertices and not.
EditSurfaceMesh JitteredGrid(int n, double jitter, double jitter_z, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  EditSurfaceMesh sm;
  std::vector<std::vector<VertexIndex>> v(n + 1, std::vector<VertexIndex>(n + 1));
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const bool inner = i > 0 && j > 0 && i < n && j < n;
      const double dx = inner ? jitter * u(rng) : 0, dy = inner ? jitter * u(rng) : 0;
      const double dz = inner ? jitter_z * u(rng) : 0;
      v[i][j] = sm.add_vertex(Point(i + dx, j + dy, dz));
    }
  }
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      sm.add_face(v[i][j], v[i + 1][j], v[i + 1][j + 1]);
      sm.add_face(v[i][j], v[i + 1][j + 1], v[i][j + 1]);
    }
  }
  return sm;
}

TEST(SelfIntersectionsTest, AClosedSurfaceHasNone) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(30, 20, 10);
  spec.radius = 3;
  spec.edge_length = 1;
  const EditSurfaceMesh sm = ToSurfaceMesh(MakeRoundedBox(spec).mesh);
  ASSERT_GT(sm.number_of_faces(), 1000u);
  EXPECT_THAT(CgalPairs(AllFaces(sm), sm), ::testing::IsEmpty());
  EXPECT_THAT(OurPairs(AllFaces(sm), sm), ::testing::IsEmpty());
}

TEST(SelfIntersectionsTest, TwoCrossingSpheresGiveCgalsPairs) {
  // Two icospheres in one mesh, the second moved half a radius: their faces
  // cross along a circle.
  const Mesh sphere = MakeIcosphere(1.0, 4);
  EditSurfaceMesh sm = ToSurfaceMesh(sphere);
  const EditSurfaceMesh other = ToSurfaceMesh(sphere, {0.5, 0.1, 0.05});
  sm.join(other);
  const std::vector<std::pair<int, int>> cgal = CgalPairs(AllFaces(sm), sm);
  ASSERT_GT(cgal.size(), 50u);
  EXPECT_EQ(OurPairs(AllFaces(sm), sm), cgal);
}

TEST(SelfIntersectionsTest, FoldedGridsGiveCgalsPairs) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    for (double jitter_z : {0.0, 0.3}) {
      SCOPED_TRACE(::testing::Message() << "seed " << seed << ", z jitter " << jitter_z);
      const EditSurfaceMesh sm = JitteredGrid(40, 0.9, jitter_z, seed);
      const std::vector<std::pair<int, int>> cgal = CgalPairs(AllFaces(sm), sm);
      // Folds between faces that share an edge, a vertex, or nothing.
      ASSERT_GT(cgal.size(), 20u);
      EXPECT_EQ(OurPairs(AllFaces(sm), sm), cgal);
    }
  }
}

TEST(SelfIntersectionsTest, ASubsetOfTheFacesGivesCgalsPairsOfThatSubset) {
  const EditSurfaceMesh sm = JitteredGrid(40, 0.9, 0.3, 7);
  std::vector<FaceIndex> half;
  for (FaceIndex f : sm.faces()) {
    if (f.idx() % 3 != 0) half.push_back(f);
  }
  const std::vector<std::pair<int, int>> cgal = CgalPairs(half, sm);
  ASSERT_GT(cgal.size(), 10u);
  ASSERT_LT(cgal.size(), CgalPairs(AllFaces(sm), sm).size());
  EXPECT_EQ(OurPairs(half, sm), cgal);
}

// Two faces (a, b, c) and (b, a, d) that share the edge ab.
EditSurfaceMesh EdgeNeighbours(const Point& d) {
  EditSurfaceMesh sm;
  const VertexIndex a = sm.add_vertex(Point(0, 0, 0)), b = sm.add_vertex(Point(1, 0, 0));
  const VertexIndex c = sm.add_vertex(Point(0.5, 1, 0)), dv = sm.add_vertex(d);
  sm.add_face(a, b, c);
  sm.add_face(b, a, dv);
  return sm;
}

TEST(SelfIntersectionsTest, EdgeNeighboursIntersectOnlyWhenFoldedInOnePlane) {
  struct Case {
    Point d;
    bool intersect;
  };
  const Case cases[] = {
      {Point(0.5, -1, 0), false},   // flat, one on each side of the edge
      {Point(0.5, 0.5, 0), true},   // folded onto the other in its plane
      {Point(0.5, 0.5, 0.1), false},  // folded but not in one plane: only the edge is shared
      {Point(0.5, -1, 0.3), false},   // a crease
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << "d = " << c.d);
    const EditSurfaceMesh sm = EdgeNeighbours(c.d);
    EXPECT_EQ(CgalPairs(AllFaces(sm), sm).size(), c.intersect ? 1u : 0u);
    EXPECT_EQ(OurPairs(AllFaces(sm), sm), CgalPairs(AllFaces(sm), sm));
  }
}

// Two faces (o, a, b) and (o, c, d) that share the vertex o.
EditSurfaceMesh VertexNeighbours(const Point& c, const Point& d) {
  EditSurfaceMesh sm;
  const VertexIndex o = sm.add_vertex(Point(0, 0, 0));
  const VertexIndex a = sm.add_vertex(Point(2, 0, 0)), b = sm.add_vertex(Point(0, 2, 0));
  const VertexIndex cv = sm.add_vertex(c), dv = sm.add_vertex(d);
  sm.add_face(o, a, b);
  sm.add_face(o, cv, dv);
  return sm;
}

TEST(SelfIntersectionsTest, VertexNeighboursIntersectOnlyWhereAnOppositeEdgeMeetsTheOther) {
  struct Case {
    Point c, d;
    bool intersect;
  };
  const Case cases[] = {
      {Point(-1, -1, 1), Point(-1, 1, 1), false},        // touching at o only
      {Point(0.5, 0.5, -1), Point(0.5, 0.5, 1), true},   // cd pierces (o, a, b)
      {Point(0.5, 0.2, 0), Point(0.2, 0.5, 0), true},    // lies on it, in its plane
      {Point(-1, -0.5, 0), Point(-0.5, -1, 0), false},   // in its plane, outside it
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << "c = " << c.c << ", d = " << c.d);
    const EditSurfaceMesh sm = VertexNeighbours(c.c, c.d);
    EXPECT_EQ(CgalPairs(AllFaces(sm), sm).size(), c.intersect ? 1u : 0u);
    EXPECT_EQ(OurPairs(AllFaces(sm), sm), CgalPairs(AllFaces(sm), sm));
  }
}

TEST(SelfIntersectionsTest, ADegenerateFaceIsAPairOfItsOwn) {
  // A face whose third corner lies on its first edge, next to a face that
  // crosses it: CGAL reports (f, f) for the degenerate one and no other pair
  // with it.
  EditSurfaceMesh sm;
  const VertexIndex a = sm.add_vertex(Point(0, 0, 0)), b = sm.add_vertex(Point(2, 0, 0));
  const VertexIndex m = sm.add_vertex(Point(1, 0, 0));
  const VertexIndex p = sm.add_vertex(Point(1, -1, -1)), q = sm.add_vertex(Point(1, 1, 1));
  const VertexIndex r = sm.add_vertex(Point(1, 1, -1));
  const FaceIndex flat = sm.add_face(a, b, m);
  sm.add_face(p, q, r);
  const std::vector<std::pair<int, int>> cgal = CgalPairs(AllFaces(sm), sm);
  ASSERT_EQ(cgal.size(), 1u);
  EXPECT_EQ(cgal[0], std::make_pair(static_cast<int>(flat.idx()), static_cast<int>(flat.idx())));
  EXPECT_EQ(OurPairs(AllFaces(sm), sm), cgal);
}

TEST(SelfIntersectionsTest, StopsAfterMaxPairsWithPairsCgalReports) {
  const EditSurfaceMesh sm = JitteredGrid(40, 0.9, 0.3, 3);
  const std::vector<std::pair<int, int>> cgal = CgalPairs(AllFaces(sm), sm);
  ASSERT_GT(cgal.size(), 5u);
  for (size_t max_pairs : {size_t{1}, size_t{5}}) {
    absl::StatusOr<std::vector<FacePair>> pairs =
        FindSelfIntersections(AllFaces(sm), sm, max_pairs, NeverStop);
    ASSERT_TRUE(pairs.ok()) << pairs.status();
    ASSERT_EQ(pairs->size(), max_pairs);
    for (const auto& pair : Normalised(*pairs)) {
      EXPECT_TRUE(std::binary_search(cgal.begin(), cgal.end(), pair))
          << pair.first << " " << pair.second;
    }
  }
}

TEST(SelfIntersectionsTest, PollsTheCheckWhileItScans) {
  // No intersection: the scan runs to its end, asking the check once first
  // and then once per kSelfIntersectionCheckInterval box pairs.
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(30, 20, 10);
  spec.radius = 3;
  spec.edge_length = 0.5;
  const EditSurfaceMesh sm = ToSurfaceMesh(MakeRoundedBox(spec).mesh);
  int calls = 0;
  absl::StatusOr<std::vector<FacePair>> pairs =
      FindSelfIntersections(AllFaces(sm), sm, 0, [&calls] {
        ++calls;
        return absl::OkStatus();
      });
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  EXPECT_THAT(*pairs, ::testing::IsEmpty());
  // Every face's box meets those of its neighbours: several pairs per face.
  EXPECT_GT(calls, static_cast<int>(sm.number_of_faces() / kSelfIntersectionCheckInterval));

  // A check that says stop at its third call ends the scan there with its
  // status.
  calls = 0;
  pairs = FindSelfIntersections(AllFaces(sm), sm, 0, [&calls] {
    return ++calls == 3 ? absl::DeadlineExceededError("edit") : absl::OkStatus();
  });
  EXPECT_EQ(pairs.status(), absl::DeadlineExceededError("edit"));
  EXPECT_EQ(calls, 3);
}

TEST(SelfIntersectionsTest, AStoppedCheckBeforeTheScanTestsNothing) {
  const EditSurfaceMesh sm = JitteredGrid(10, 0.9, 0.3, 1);
  int calls = 0;
  absl::StatusOr<std::vector<FacePair>> pairs = FindSelfIntersections(AllFaces(sm), sm, 0, [&] {
    ++calls;
    return absl::CancelledError("edit");
  });
  EXPECT_EQ(pairs.status(), absl::CancelledError("edit"));
  EXPECT_EQ(calls, 1);
}

}  // namespace
}  // namespace blendseg
