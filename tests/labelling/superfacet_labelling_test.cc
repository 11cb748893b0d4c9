// Stage 3 on boxes with known structure: labels of eq. 5 and the split into
// instances at sharp edges.
#include "labelling/superfacet_labelling.h"

#include <map>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;

struct LabelledBox {
  LabelledMesh box;
  Superfacets superfacets;
  SuperfacetLabelling labelling;
};

LabelledBox LabelBox(double radius) {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = radius;
  spec.edge_length = 1.5;
  LabelledBox run;
  run.box = MakeRoundedBox(spec);
  const Mesh& mesh = run.box.mesh;
  const FaceGraph graph = BuildFaceGraph(mesh);
  auto curvature = ComputeFaceCurvature(mesh, graph, CurvatureOptions{}, RunContext{});
  EXPECT_THAT(curvature, IsOk());
  auto initial = RunInitialLabelling(mesh, graph, *curvature, InitialLabellingOptions{}, RunContext{});
  EXPECT_THAT(initial, IsOk());
  auto superfacets =
      BuildSuperfacets(mesh, graph, initial->face_class, SuperfacetOptions{}, RunContext{});
  EXPECT_THAT(superfacets, IsOk());
  run.superfacets = *superfacets;
  auto labelling = RunSuperfacetLabelling(mesh, graph, *curvature, initial->face_class,
                                          *superfacets, InitialLabellingOptions{},
                                          SuperfacetLabellingOptions{}, RunContext{});
  EXPECT_THAT(labelling, IsOk());
  run.labelling = *labelling;
  return run;
}

// Area fraction of the true patches in [first, last) whose face got `label`.
double AreaWithLabel(const LabelledBox& run, int32_t first, int32_t last, SurfaceLabel label) {
  double hit = 0, total = 0;
  for (size_t f = 0; f < run.box.mesh.faces.size(); ++f) {
    const int32_t patch = run.box.face_patch[f];
    if (patch < first || patch >= last) continue;
    const double a = FaceArea(run.box.mesh, static_cast<int32_t>(f));
    total += a;
    if (run.labelling.superfacet_label[run.superfacets.face_superfacet[f]] == label) hit += a;
  }
  return hit / total;
}

// Stage 3 alone, before fitting refines the boundaries: the curvature
// neighbourhood blurs the tangent lines, so a band along each side of a
// fillet is labelled with its plane (the fitting stage takes it back).
TEST(SuperfacetLabellingTest, RoundedBoxPlanesArePlanesAndFilletsBlends) {
  const LabelledBox run = LabelBox(6.0);
  EXPECT_GT(AreaWithLabel(run, 0, 6, SurfaceLabel::kPlane), 0.95);
  EXPECT_GT(AreaWithLabel(run, 6, 18, SurfaceLabel::kBlend), 0.70);
  EXPECT_LT(AreaWithLabel(run, 6, 18, SurfaceLabel::kPlane), 0.30);
}

// On a sharp box stage 1 calls the faces along each edge "blend" (their
// curvature neighbourhood straddles the edge); the rest is plane, and no
// plane instance crosses a sharp edge.
TEST(SuperfacetLabellingTest, SharpBoxPlaneInstancesStayInsideOneFace) {
  const LabelledBox run = LabelBox(0.0);
  EXPECT_GT(AreaWithLabel(run, 0, 6, SurfaceLabel::kPlane), 0.80);
  std::map<int32_t, std::map<int32_t, double>> area_by_true_patch;  // instance -> patch -> area
  for (size_t f = 0; f < run.box.mesh.faces.size(); ++f) {
    const int32_t s = run.superfacets.face_superfacet[f];
    if (run.labelling.superfacet_label[s] != SurfaceLabel::kPlane) continue;
    area_by_true_patch[run.labelling.superfacet_instance[s]][run.box.face_patch[f]] +=
        FaceArea(run.box.mesh, static_cast<int32_t>(f));
  }
  double pure = 0, total = 0;
  std::set<int32_t> faces_covered;
  for (const auto& [instance, by_patch] : area_by_true_patch) {
    double best = 0;
    int32_t best_patch = -1;
    for (const auto& [patch, area] : by_patch) {
      total += area;
      if (area > best) {
        best = area;
        best_patch = patch;
      }
    }
    pure += best;
    faces_covered.insert(best_patch);
  }
  EXPECT_GT(pure / total, 0.99);
  EXPECT_EQ(faces_covered.size(), 6u);  // every side has its own instance
}

}  // namespace
}  // namespace blendseg
