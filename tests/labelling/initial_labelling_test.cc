// Stage-1 labelling on a rounded box with known fillets, and its invariance
// to units and pose.
#include "labelling/initial_labelling.h"

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace blendseg
