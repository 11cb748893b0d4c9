// Tests of the fit-driven refinement where curvature and sharp edges cannot
// tell the surfaces apart and only fitting can:
// - a surface of revolution whose pieces meet tangentially and share one
//   stage-1 class: a boss's cylinder, the convex fillet on its top edge and
//   the top face; started from one region (a superfacet that straddles all
//   three), the refinement must find the three primitives with their exact
//   faces;
// - the fillets and corners of a rounded box, one region to start with (a
//   coarse mesh's few superfacets straddle them): each is a small share of
//   the whole, and each must still be found;
// - a wavy free-form surface started from small blocks, each of which fits
//   some curved primitive within the tolerance: it must come out as one
//   free-form region, not a mosaic of primitives;
// - a raw CAD tessellation of a box, two triangles per face, one region to
//   start with: six planes;
// - scans of a rounded box with noise, started from small blocks: each
//   plane and fillet one region, few regions in all, no cones.
#include "refinement/fit_regions.h"

#include <cmath>
#include <map>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "mesh/face_graph.h"
#include "shapes/shapes.h"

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

// The refined region holding most of a true patch's faces.
struct PatchCover {
  int32_t region = -1;      // the region holding most of the patch
  int faces_in_region = 0;  // the patch's faces in it
  int patch_faces = 0;
  size_t regions = 0;       // regions the patch's faces are spread over
};
PatchCover LargestRegionOf(const std::vector<int32_t>& face_patch, const FitRegions& refined,
                           int32_t patch) {
  std::map<int32_t, int> regions;  // region -> faces of this patch
  PatchCover cover;
  for (size_t f = 0; f < face_patch.size(); ++f) {
    if (face_patch[f] != patch) continue;
    ++cover.patch_faces;
    regions[refined.face_region[f]]++;
  }
  for (const auto& [region, faces] : regions) {
    if (faces > cover.faces_in_region) {
      cover.region = region;
      cover.faces_in_region = faces;
    }
  }
  cover.regions = regions.size();
  return cover;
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

// The fillets (cylinders) and corners (sphere octants) of a rounded box meet
// tangentially, with one stage-1 class: one region to start with, as a
// coarse mesh's superfacets leave them. The longest fillet is under a tenth
// of that region, so a split that only takes regions covering a large share
// of it leaves the network free-form.
TEST(RefineRegionsByFitting, FindsEachFilletAndCornerOfANetwork) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(40, 30, 20);
  spec.radius = 3;
  spec.edge_length = 1;
  const LabelledMesh box = MakeRoundedBox(spec);
  const FaceGraph graph = BuildFaceGraph(box.mesh);
  const size_t num_faces = box.mesh.faces.size();
  std::vector<int32_t> initial(num_faces);
  std::vector<InitialClass> classes(num_faces);
  for (size_t f = 0; f < num_faces; ++f) {
    const bool plane = box.face_patch[f] < 6;
    initial[f] = plane ? box.face_patch[f] : 6;  // the planes, then one region for the rest
    classes[f] = plane ? InitialClass::kQuadric : InitialClass::kBlend;
  }
  absl::StatusOr<FitRegions> refined =
      RefineRegionsByFitting(box.mesh, graph, initial, classes, FitRegionOptions{}, {});
  ASSERT_TRUE(refined.ok()) << refined.status();

  for (int32_t patch = 6; patch < 26; ++patch) {
    const PatchCover cover = LargestRegionOf(box.face_patch, *refined, patch);
    const FittedRegion& region = refined->regions[cover.region];
    ASSERT_TRUE(region.fit.has_value()) << "patch " << patch << " stayed free-form";
    EXPECT_EQ(region.fit->type, patch < 18 ? PrimitiveType::kCylinder : PrimitiveType::kSphere)
        << "patch " << patch;
    EXPECT_GE(cover.faces_in_region, 0.9 * cover.patch_faces) << "patch " << patch;
    if (patch < 18) {
      EXPECT_NEAR(std::get<CylinderParams>(region.fit->params).radius, 3, 1e-3) << "patch " << patch;
    }
  }
}

// A height field z = a sin(x / w) sin(y / w): smooth, curved everywhere, no
// primitive. Started from blocks of 4 x 4 grid cells (32 faces, a fine mesh's
// superfacets), each block fits some curved primitive within the tolerance,
// and no two blocks fit one. The result must be one free-form region over
// (nearly) the whole surface.
TEST(RefineRegionsByFitting, KeepsAWavySurfaceOneFreeFormRegion) {
  constexpr int kCells = 64;
  constexpr double kStep = 0.25, kAmplitude = 1.0, kWavelength = 4.0;
  constexpr int kBlock = 4;
  Mesh mesh;
  for (int j = 0; j <= kCells; ++j) {
    for (int i = 0; i <= kCells; ++i) {
      const double x = i * kStep, y = j * kStep;
      mesh.positions.push_back(
          {x, y, kAmplitude * std::sin(x / kWavelength) * std::sin(y / kWavelength)});
    }
  }
  std::vector<int32_t> initial;
  for (int j = 0; j < kCells; ++j) {
    for (int i = 0; i < kCells; ++i) {
      const int32_t a = j * (kCells + 1) + i, b = a + 1, c = a + kCells + 1, d = c + 1;
      mesh.faces.push_back({a, b, d});
      mesh.faces.push_back({a, d, c});
      const int32_t block = (j / kBlock) * (kCells / kBlock) + i / kBlock;
      initial.push_back(block);
      initial.push_back(block);
    }
  }
  const FaceGraph graph = BuildFaceGraph(mesh);
  const std::vector<InitialClass> classes(mesh.faces.size(), InitialClass::kBlend);
  absl::StatusOr<FitRegions> refined =
      RefineRegionsByFitting(mesh, graph, initial, classes, FitRegionOptions{}, {});
  ASSERT_TRUE(refined.ok()) << refined.status();

  std::map<int32_t, int> faces_of;
  for (int32_t r : refined->face_region) faces_of[r]++;
  auto largest = std::max_element(faces_of.begin(), faces_of.end(),
                                   [](const auto& a, const auto& b) { return a.second < b.second; });
  EXPECT_FALSE(refined->regions[largest->first].fit.has_value())
      << "the largest region fits a primitive";
  EXPECT_GE(largest->second, 0.95 * mesh.faces.size())
      << refined->regions.size() << " regions; the largest has " << largest->second << " of "
      << mesh.faces.size() << " faces";
}

// A raw CAD tessellation meshes each face of a box with two triangles, and
// a coarse mesh's superfacets take the whole box as one region. The sharp
// edges cut it into two-triangle pieces, too few faces for a general fit;
// each must still become its plane.
TEST(RefineRegionsByFitting, FindsThePlanesOfARawTessellationOfTwoTrianglesEach) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(100, 60, 40);
  spec.radius = 0;
  spec.edge_length = 1000;  // one quad per face
  const LabelledMesh box = MakeRoundedBox(spec);
  ASSERT_EQ(box.mesh.faces.size(), 12u);
  const FaceGraph graph = BuildFaceGraph(box.mesh);
  const std::vector<int32_t> one_region(12, 0);
  const std::vector<InitialClass> classes(12, InitialClass::kQuadric);
  absl::StatusOr<FitRegions> refined =
      RefineRegionsByFitting(box.mesh, graph, one_region, classes, FitRegionOptions{}, {});
  ASSERT_TRUE(refined.ok()) << refined.status();
  ASSERT_EQ(refined->regions.size(), 6u);
  for (const FittedRegion& region : refined->regions) {
    ASSERT_TRUE(region.fit.has_value());
    EXPECT_EQ(region.fit->type, PrimitiveType::kPlane);
    ASSERT_EQ(region.faces.size(), 2u);
    EXPECT_EQ(box.face_patch[region.faces[0]], box.face_patch[region.faces[1]]);
  }
}

// A scan of a 40 x 30 x 20 rounded box (fillet radius `radius`, grid
// `edge`) with noise of `sigma` along each axis, started from 5 mm
// blocks, as a fine mesh's superfacets. Each plane and each fillet
// must come out as one region of its type, with few fragments in all, and
// no cone or torus. (Within 3 sigma a plane and its fillet are alike over
// a couple of faces from their tangent line, up to a quarter of a plane's
// faces here: those may go either way.)
void ExpectNoisyBoxFound(double radius, double edge, double sigma) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(40, 30, 20);
  spec.radius = radius;
  spec.edge_length = edge;
  LabelledMesh box = MakeRoundedBox(spec);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, sigma);
  for (Eigen::Vector3d& p : box.mesh.positions) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  const FaceGraph graph = BuildFaceGraph(box.mesh);
  const size_t num_faces = box.mesh.faces.size();
  std::vector<int32_t> initial(num_faces);
  std::vector<InitialClass> classes(num_faces);
  std::map<std::array<int, 3>, int32_t> block_of_cell;
  const double block = 5.0;  // 50 faces on a plane at edge 1, 22 at 1.5
  for (size_t f = 0; f < num_faces; ++f) {
    const Eigen::Vector3d c = FaceCentroid(box.mesh, static_cast<int32_t>(f)) / block;
    const std::array<int, 3> cell = {static_cast<int>(std::floor(c.x())),
                                     static_cast<int>(std::floor(c.y())),
                                     static_cast<int>(std::floor(c.z()))};
    auto [it, inserted] = block_of_cell.emplace(cell, static_cast<int32_t>(block_of_cell.size()));
    initial[f] = it->second;
    classes[f] = box.face_patch[f] < 6 ? InitialClass::kQuadric : InitialClass::kBlend;
  }
  absl::StatusOr<FitRegions> refined =
      RefineRegionsByFitting(box.mesh, graph, initial, classes, FitRegionOptions{}, {});
  ASSERT_TRUE(refined.ok()) << refined.status();

  for (int32_t patch = 0; patch < 18; ++patch) {
    const PatchCover cover = LargestRegionOf(box.face_patch, *refined, patch);
    const FittedRegion& region = refined->regions[cover.region];
    ASSERT_TRUE(region.fit.has_value()) << "patch " << patch << " stayed free-form";
    EXPECT_EQ(region.fit->type, patch < 6 ? PrimitiveType::kPlane : PrimitiveType::kCylinder)
        << "patch " << patch;
    EXPECT_GE(cover.faces_in_region, 0.7 * cover.patch_faces)
        << "patch " << patch << ": " << cover.regions << " regions";
  }
  EXPECT_LE(refined->regions.size(), 40u) << "26 surfaces";
  int richer = 0;
  for (const FittedRegion& region : refined->regions) {
    richer += region.fit && (region.fit->type == PrimitiveType::kCone ||
                             region.fit->type == PrimitiveType::kTorus);
  }
  EXPECT_EQ(richer, 0) << "cones or tori";
}

// Noise at a fifth of the edge length: face normals scatter by ~25 degrees
// (more on thin faces), single dihedral angles pass any fixed sharp-edge
// threshold, and blocks of a fillet fit planes within the tolerance.
TEST(RefineRegionsByFitting, FindsThePlanesAndFilletsOfANoisyScan) {
  ExpectNoisyBoxFound(/*radius=*/4, /*edge=*/1, /*sigma=*/0.2);
}

// Noise at 5 % of the fillet radius on a coarser grid: a cone about a
// corner's diagonal holds the corner and the ends of its three fillets
// within the noise, and so did the union of a corner's sphere with a
// fillet piece when unions got a richer type than either side.
TEST(RefineRegionsByFitting, KeepsTheCornersOfANoisyScanSpheres) {
  ExpectNoisyBoxFound(/*radius=*/3, /*edge=*/1.5, /*sigma=*/0.15);
}

}  // namespace
}  // namespace blendseg
