// Stage-1 labelling on a rounded box with known fillets, its invariance to
// units and pose, and its Potts problem solved with bounded cuts.
#include "labelling/initial_labelling.h"

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "labelling/mrf.h"
#include "mesh/face_graph.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;

std::vector<InitialClass> Label(const Mesh& mesh) {
  const FaceGraph graph = BuildFaceGraph(mesh);
  auto curvature = ComputeFaceCurvature(mesh, graph, CurvatureOptions{}, RunContext{});
  EXPECT_THAT(curvature, IsOk());
  if (!curvature.ok()) return {};
  auto labelling =
      RunInitialLabelling(mesh, graph, *curvature, InitialLabellingOptions{}, RunContext{});
  EXPECT_THAT(labelling, IsOk());
  return labelling.ok() ? labelling->face_class : std::vector<InitialClass>{};
}

LabelledMesh TestBox() {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 6;
  spec.edge_length = 1.5;
  return MakeRoundedBox(spec);
}

TEST(InitialLabellingTest, PlanesAreQuadricAndEdgeFilletsAreBlend) {
  const LabelledMesh box = TestBox();
  const std::vector<InitialClass> labels = Label(box.mesh);
  ASSERT_EQ(labels.size(), box.mesh.faces.size());
  double plane_area = 0, plane_ok = 0, fillet_area = 0, fillet_ok = 0;
  for (size_t f = 0; f < labels.size(); ++f) {
    const double area = FaceArea(box.mesh, static_cast<int32_t>(f));
    const int32_t patch = box.face_patch[f];
    if (patch < 6) {
      plane_area += area;
      plane_ok += labels[f] == InitialClass::kQuadric ? area : 0;
    } else if (patch < 18) {
      fillet_area += area;
      fillet_ok += labels[f] == InitialClass::kBlend ? area : 0;
    }
  }
  EXPECT_GT(plane_ok / plane_area, 0.97);
  EXPECT_GT(fillet_ok / fillet_area, 0.90);
}

TEST(InitialLabellingTest, LabelsUnchangedUnderUniformScalingAndRigidMotion) {
  const LabelledMesh box = TestBox();
  const std::vector<InitialClass> reference = Label(box.mesh);
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(-2, 1, 5).normalized()).toRotationMatrix();
  struct Motion {
    double scale;
    bool rotate;
  };
  for (const Motion& motion : {Motion{1e-3, false}, Motion{1e3, false}, Motion{1.0, true},
                               Motion{1e-3, true}, Motion{1e3, true}}) {
    SCOPED_TRACE(::testing::Message() << "scale " << motion.scale << " rotate " << motion.rotate);
    Mesh moved = box.mesh;
    for (Eigen::Vector3d& p : moved.positions) {
      p = motion.scale * p;
      if (motion.rotate) p = rotation * p + motion.scale * Eigen::Vector3d(13, -4, 250);
    }
    const std::vector<InitialClass> labels = Label(moved);
    ASSERT_EQ(labels.size(), reference.size());
    int differing = 0;
    for (size_t f = 0; f < labels.size(); ++f) differing += labels[f] != reference[f];
    EXPECT_EQ(differing, 0);
  }
}

// The bench and the tests below solve BuildInitialLabellingProblem's
// problem: solved with the stage's defaults, it gives the stage's labels and
// eq. 2 energy.
TEST(InitialLabellingTest, BuiltProblemSolvesToTheStageLabelling) {
  const LabelledMesh box = TestBox();
  const FaceGraph graph = BuildFaceGraph(box.mesh);
  auto curvature = ComputeFaceCurvature(box.mesh, graph, CurvatureOptions{}, RunContext{});
  ASSERT_THAT(curvature, IsOk());
  auto stage =
      RunInitialLabelling(box.mesh, graph, *curvature, InitialLabellingOptions{}, RunContext{});
  ASSERT_THAT(stage, IsOk());
  const InitialLabellingProblem built =
      BuildInitialLabellingProblem(box.mesh, graph, *curvature, InitialLabellingOptions{});
  auto solution = SolvePotts(built.problem);
  ASSERT_THAT(solution, IsOk());
  ASSERT_EQ(solution->labels.size(), stage->face_class.size());
  for (size_t f = 0; f < stage->face_class.size(); ++f) {
    ASSERT_EQ(static_cast<InitialClass>(solution->labels[f] + 1), stage->face_class[f]) << f;
  }
  EXPECT_NEAR(solution->energy + built.constant_energy, stage->energy, 1e-6 * stage->energy);
}

// Blocks far smaller than the mesh (22K faces) but not than its surfaces
// (an edge fillet has ~1000 faces; blocks of 1000 lose 3e-4 of the energy):
// block moves find the whole-graph labelling.
TEST(InitialLabellingTest, BlockMovesMatchTheWholeGraphOnARoundedBox) {
  const LabelledMesh box = TestBox();
  const FaceGraph graph = BuildFaceGraph(box.mesh);
  auto curvature = ComputeFaceCurvature(box.mesh, graph, CurvatureOptions{}, RunContext{});
  ASSERT_THAT(curvature, IsOk());
  const PottsProblem problem =
      BuildInitialLabellingProblem(box.mesh, graph, *curvature, InitialLabellingOptions{}).problem;
  PottsSolverOptions whole_graph;
  whole_graph.max_nodes_per_cut = 0;
  auto whole = SolvePotts(problem, whole_graph);
  ASSERT_THAT(whole, IsOk());
  for (int32_t cap : {2000, 6000}) {
    SCOPED_TRACE(cap);
    PottsSolverOptions bounded;
    bounded.max_nodes_per_cut = cap;
    auto blocks = SolvePotts(problem, bounded);
    ASSERT_THAT(blocks, IsOk());
    EXPECT_GT(blocks->cuts, 3 * problem.num_nodes / cap);  // a move per label and block
    EXPECT_EQ(blocks->labels, whole->labels);
    EXPECT_DOUBLE_EQ(blocks->energy, whole->energy);
  }
}

}  // namespace
}  // namespace blendseg
