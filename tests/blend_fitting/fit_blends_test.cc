// Tests of stage 5 as a whole (FitBlends) on analytic free-form blends: a
// fillet whose trajectory turns a right angle becomes two sections, each with
// its own radius; a fillet whose radius grows from 3 to 9 gets that profile;
// blend pieces that one rolling ball fits are merged into one patch, with
// the free-form pieces beside them.
#include "blend_fitting/fit_blends.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include <gtest/gtest.h>

#include "mesh/face_graph.h"

namespace blendseg {
namespace {

using Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

// A strip swept along `length` steps of `along`: vertex (i, j) at
// surface(i / along, j / across); two outward triangles per quad. Appends to
// `mesh` and returns the first face index.
void AddStrip(const std::function<Vector3d(double, double)>& surface, int along, int across,
              Mesh* mesh) {
  const int32_t base = static_cast<int32_t>(mesh->positions.size());
  for (int i = 0; i <= along; ++i) {
    for (int j = 0; j <= across; ++j) {
      mesh->positions.push_back(surface(static_cast<double>(i) / along,
                                        static_cast<double>(j) / across));
    }
  }
  auto id = [&](int i, int j) { return base + i * (across + 1) + j; };
  for (int i = 0; i < along; ++i) {
    for (int j = 0; j < across; ++j) {
      mesh->faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh->faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
}

// A quarter-turn fillet of radius r(t) around the segment a -> b; the
// cross-section spans the two directions u and v (perpendicular to b - a).
std::function<Vector3d(double, double)> Fillet(Vector3d a, Vector3d b, Vector3d u, Vector3d v,
                                               std::function<double(double)> radius) {
  return [=](double t, double s) {
    const double angle = 0.5 * kPi * s;
    return Vector3d(a + t * (b - a) + radius(t) * (std::cos(angle) * u + std::sin(angle) * v));
  };
}

// Fills every face's curvature with the signed k1 of a convex fillet of the
// given radius at that face (the stage-1 curvature is not what is tested).
FaceCurvature ConvexCurvature(const Mesh& mesh, const std::function<double(const Vector3d&)>& r) {
  FaceCurvature c;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    c.k1.push_back(1.0 / r(FaceCentroid(mesh, static_cast<int32_t>(f))));
    c.k2.push_back(0.0);
    c.d1.push_back(Vector3d::UnitX());
    c.d2.push_back(Vector3d::UnitY());
  }
  return c;
}

std::vector<Patch> OneFreeformBlend(const Mesh& mesh) {
  Patch patch;
  patch.id = 0;
  patch.patch_class = PatchClass::kBlend;
  patch.face_count = static_cast<int64_t>(mesh.faces.size());
  patch.params = BlendParams{};
  return {patch};
}

TEST(FitBlendsTest, ARightAngleTurnGivesTwoSectionsWithTheirRadius) {
  // Along x from the origin to (30, 0, 0), then along y to (30, 30, 0): the
  // two arms of one free-form blend (radius 2), mitred at the corner.
  Mesh mesh;
  AddStrip(Fillet({0, 0, 0}, {30, 0, 0}, {0, -1, 0}, {0, 0, 1}, [](double) { return 2.0; }), 60,
           8, &mesh);
  AddStrip(Fillet({30, 0, 0}, {30, 30, 0}, {1, 0, 0}, {0, 0, 1}, [](double) { return 2.0; }), 60,
           8, &mesh);
  const FaceCurvature curvature = ConvexCurvature(mesh, [](const Vector3d&) { return 2.0; });
  std::vector<int32_t> face_patch(mesh.faces.size(), 0);
  std::vector<Patch> patches = OneFreeformBlend(mesh);
  ASSERT_TRUE(FitBlends(mesh, BuildFaceGraph(mesh), curvature, /*merge_tolerance=*/0, {}, {},
                        &face_patch, &patches)
                  .ok());
  const auto& blend = std::get<BlendParams>(patches[0].params);
  ASSERT_EQ(blend.sections.size(), 2u);
  for (const BlendSection& section : blend.sections) {
    EXPECT_NEAR(section.radius, 2.0, 0.02);
    EXPECT_TRUE(section.radius_profile.empty());  // constant within 5 %
    ASSERT_GE(section.trajectory.size(), 2u);
    // Each section runs along its arm's axis.
    const Vector3d span = section.trajectory.back() - section.trajectory.front();
    EXPECT_GT(span.norm(), 25.0);
    for (const Vector3d& p : section.trajectory) EXPECT_NEAR(p.z(), 0.0, 0.05);
  }
  EXPECT_NEAR(blend.radius, 2.0, 0.02);
  EXPECT_EQ(blend.trajectory, blend.sections.front().trajectory);
  EXPECT_GT(blend.convergence.iterations, 0);
  EXPECT_EQ(blend.convergence.start, BlendStart::kOffset);
}

// One fillet with r from 3 to 9 along 60, cut into three pieces (three
// patches), as refinement leaves a variable fillet that no primitive fits.
double GrowingRadius(double x) { return 3.0 + 6.0 * x / 60.0; }
void GrowingFilletInThreePieces(Mesh* mesh, std::vector<int32_t>* face_patch) {
  for (int piece = 0; piece < 3; ++piece) {
    const double x0 = 20.0 * piece, x1 = x0 + 20.0;
    AddStrip(Fillet({x0, 0, 0}, {x1, 0, 0}, {0, -1, 0}, {0, 0, 1},
                    [=](double t) { return GrowingRadius(x0 + t * (x1 - x0)); }),
             40, 10, mesh);
    face_patch->resize(mesh->faces.size(), piece);
  }
  // Weld the pieces' shared seams so that the patches are neighbours.
  std::vector<int32_t> remap(mesh->positions.size());
  for (size_t v = 0; v < remap.size(); ++v) {
    remap[v] = static_cast<int32_t>(v);
    for (size_t w = 0; w < v; ++w) {
      if ((mesh->positions[w] - mesh->positions[v]).norm() < 1e-9) {
        remap[v] = remap[w];
        break;
      }
    }
  }
  for (auto& face : mesh->faces) {
    for (int c = 0; c < 3; ++c) face[c] = remap[face[c]];
  }
}

TEST(FitBlendsTest, AGrowingRadiusGivesAProfileAndPiecesMerge) {
  Mesh mesh;
  std::vector<int32_t> face_patch;
  GrowingFilletInThreePieces(&mesh, &face_patch);
  auto radius = [](double x) { return GrowingRadius(x); };
  const FaceCurvature curvature =
      ConvexCurvature(mesh, [&](const Vector3d& p) { return radius(p.x()); });
  std::vector<Patch> patches;
  for (int piece = 0; piece < 3; ++piece) {
    Patch patch = OneFreeformBlend(mesh)[0];
    patch.id = piece;
    patches.push_back(patch);
  }
  ASSERT_TRUE(FitBlends(mesh, BuildFaceGraph(mesh), curvature, /*merge_tolerance=*/1e-3, {}, {},
                        &face_patch, &patches)
                  .ok());
  ASSERT_EQ(patches.size(), 1u);
  EXPECT_TRUE(std::all_of(face_patch.begin(), face_patch.end(), [](int32_t p) { return p == 0; }));
  const auto& blend = std::get<BlendParams>(patches[0].params);
  ASSERT_GE(blend.radius_profile.size(), 3u);
  const double first = blend.radius_profile.front().radius;
  const double last = blend.radius_profile.back().radius;
  EXPECT_NEAR(std::min(first, last), 3.0, 0.3);
  EXPECT_NEAR(std::max(first, last), 9.0, 0.9);
  EXPECT_NEAR(blend.radius, 6.0, 0.3);
  EXPECT_TRUE(blend.sections.empty());
}

// A coarse tessellation leaves pieces of a variable fillet that fit no
// primitive and join no two surfaces tangentially: free-form patches. They
// join an adjacent blend piece when one rolling ball fits the union; pieces
// that are all free-form stay as they are.
TEST(FitBlendsTest, FreeFormPiecesJoinAnAdjacentBlend) {
  Mesh mesh;
  std::vector<int32_t> face_patch;
  GrowingFilletInThreePieces(&mesh, &face_patch);
  const FaceCurvature curvature =
      ConvexCurvature(mesh, [&](const Vector3d& p) { return GrowingRadius(p.x()); });
  for (const bool middle_is_blend : {true, false}) {
    SCOPED_TRACE(middle_is_blend ? "free-form, blend, free-form" : "three free-form pieces");
    std::vector<int32_t> labels = face_patch;
    std::vector<Patch> patches;
    for (int piece = 0; piece < 3; ++piece) {
      Patch patch = OneFreeformBlend(mesh)[0];
      patch.id = piece;
      if (piece != 1 || !middle_is_blend) {
        patch.patch_class = PatchClass::kFreeform;
        patch.params = FreeformParams{};
      }
      patches.push_back(patch);
    }
    ASSERT_TRUE(FitBlends(mesh, BuildFaceGraph(mesh), curvature, /*merge_tolerance=*/1e-3, {}, {},
                          &labels, &patches)
                    .ok());
    if (!middle_is_blend) {
      EXPECT_EQ(patches.size(), 3u);
      EXPECT_EQ(labels, face_patch);
      continue;
    }
    ASSERT_EQ(patches.size(), 1u);
    EXPECT_EQ(patches[0].patch_class, PatchClass::kBlend);
    EXPECT_TRUE(std::all_of(labels.begin(), labels.end(), [](int32_t p) { return p == 0; }));
    const auto& blend = std::get<BlendParams>(patches[0].params);
    EXPECT_NEAR(blend.radius, 6.0, 0.3);
  }
}

TEST(FitBlendsTest, RejectsSizesThatDoNotMatchTheMesh) {
  Mesh mesh;
  AddStrip(Fillet({0, 0, 0}, {10, 0, 0}, {0, -1, 0}, {0, 0, 1}, [](double) { return 2.0; }), 10,
           4, &mesh);
  const FaceCurvature curvature = ConvexCurvature(mesh, [](const Vector3d&) { return 2.0; });
  std::vector<int32_t> short_labels(mesh.faces.size() - 1, 0);
  std::vector<Patch> patches = OneFreeformBlend(mesh);
  EXPECT_EQ(FitBlends(mesh, BuildFaceGraph(mesh), curvature, 0, {}, {}, &short_labels, &patches)
                .code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<int32_t> bad_ids(mesh.faces.size(), 5);
  EXPECT_EQ(
      FitBlends(mesh, BuildFaceGraph(mesh), curvature, 0, {}, {}, &bad_ids, &patches).code(),
      absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace blendseg
