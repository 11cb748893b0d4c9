// Tests of the fit-driven refinement on a surface of revolution whose
// pieces meet tangentially and share one stage-1 class: a boss's cylinder,
// the convex fillet on its top edge and the top face. No sharp edge and no
// class change separates them, so only fitting can; started from one region
// (a superfacet that straddles all three), the refinement must find the
// three primitives with their exact faces.
#include "refinement/fit_regions.h"

#include <cmath>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "mesh/face_graph.h"

namespace blendseg {
namespace {

enum Piece { kCylinder = 0, kFillet = 1, kTop = 2 };

struct Boss {
  Mesh mesh;
  std::vector<Piece> face_piece;
};

// Profile in (radius, height): the cylinder r = 15 from z = 0 to 10, the
// quarter torus of tube radius 4 around (11, 10), the top plane z = 14 from
// r = 11 in to r = 2 (an open hole at the axis keeps triangles well shaped).
Boss MakeBoss(int segments) {
  struct Row {
    double r, z;
    Piece below;  // the piece of the band from the previous row to this one
  };
  std::vector<Row> rows;
  for (int i = 0; i <= 10; ++i) rows.push_back({15.0, 1.0 * i, kCylinder});
  for (int i = 1; i <= 8; ++i) {
    const double a = M_PI / 2 * i / 8;
    rows.push_back({11 + 4 * std::cos(a), 10 + 4 * std::sin(a), kFillet});
  }
  for (int i = 1; i <= 9; ++i) rows.push_back({11.0 - i, 14.0, kTop});
  Boss boss;
  for (const Row& row : rows) {
    for (int k = 0; k < segments; ++k) {
      const double a = 2 * M_PI * k / segments;
      boss.mesh.positions.push_back({row.r * std::cos(a), row.r * std::sin(a), row.z});
    }
  }
  for (size_t i = 0; i + 1 < rows.size(); ++i) {
    for (int k = 0; k < segments; ++k) {
      const int32_t a = static_cast<int32_t>(i * segments + k);
      const int32_t b = static_cast<int32_t>(i * segments + (k + 1) % segments);
      const int32_t c = a + segments, d = b + segments;
      boss.mesh.faces.push_back({a, b, d});
      boss.mesh.faces.push_back({a, d, c});
      boss.face_piece.push_back(rows[i + 1].below);
      boss.face_piece.push_back(rows[i + 1].below);
    }
  }
  return boss;
}

TEST(RefineRegionsByFitting, SplitsSmoothPiecesOfOneClassByFitting) {
  const Boss boss = MakeBoss(96);
  const FaceGraph graph = BuildFaceGraph(boss.mesh);
  const std::vector<int32_t> one_region(boss.mesh.faces.size(), 0);
  const std::vector<InitialClass> all_blend(boss.mesh.faces.size(), InitialClass::kBlend);
  absl::StatusOr<FitRegions> refined =
      RefineRegionsByFitting(boss.mesh, graph, one_region, all_blend, FitRegionOptions{}, {});
  ASSERT_TRUE(refined.ok()) << refined.status();

  // Each true piece must be one fitted region of the right type, holding
  // (nearly) all of the piece's faces and nothing else.
  const PrimitiveType expected[] = {PrimitiveType::kCylinder, PrimitiveType::kTorus,
                                    PrimitiveType::kPlane};
  for (int piece = 0; piece < 3; ++piece) {
    std::map<int32_t, int> regions;  // region -> faces of this piece
    int piece_faces = 0;
    for (size_t f = 0; f < boss.face_piece.size(); ++f) {
      if (boss.face_piece[f] != piece) continue;
      ++piece_faces;
      regions[refined->face_region[f]]++;
    }
    auto largest = std::max_element(regions.begin(), regions.end(),
                                     [](const auto& a, const auto& b) { return a.second < b.second; });
    const FittedRegion& region = refined->regions[largest->first];
    ASSERT_TRUE(region.fit.has_value()) << "piece " << piece << " stayed free-form";
    EXPECT_EQ(region.fit->type, expected[piece]) << "piece " << piece;
    EXPECT_GE(largest->second, 0.95 * piece_faces) << "piece " << piece;
    int foreign = 0;
    for (int32_t f : region.faces) foreign += boss.face_piece[f] != piece;
    EXPECT_LE(foreign, 0.05 * region.faces.size()) << "piece " << piece;
  }
  const auto& cylinder =
      std::get<CylinderParams>(refined->regions[refined->face_region[0]].fit->params);
  EXPECT_NEAR(cylinder.radius, 15, 1e-6);
}

}  // namespace
}  // namespace blendseg
