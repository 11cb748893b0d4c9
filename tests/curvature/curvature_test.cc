// Curvature on analytic meshes whose principal curvatures are known in
// closed form, and its invariance to scale and rigid motion.
#include "curvature/curvature.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/face_graph.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;

FaceCurvature Curvature(const Mesh& mesh, const CurvatureOptions& options = {}) {
  const FaceGraph graph = BuildFaceGraph(mesh);
  auto result = ComputeFaceCurvature(mesh, graph, options, RunContext{});
  EXPECT_THAT(result, IsOk());
  return result.ok() ? *std::move(result) : FaceCurvature{};
}

// Tolerances: the normal-cycle estimate on these meshes (>= 16 faces per
// radian of arc) is within 3 % of the exact value.
constexpr double kRelTol = 0.03;

TEST(CurvatureTest, SphereHasBothPrincipalCurvaturesEqualToInverseRadius) {
  for (double radius : {0.5, 3.0, 200.0}) {
    SCOPED_TRACE(radius);
    const Mesh sphere = MakeIcosphere(radius, 4);
    const FaceCurvature c = Curvature(sphere);
    for (size_t f = 0; f < sphere.faces.size(); ++f) {
      ASSERT_NEAR(c.k1[f] * radius, 1.0, kRelTol) << "face " << f;
      ASSERT_NEAR(c.k2[f] * radius, 1.0, kRelTol) << "face " << f;
    }
  }
}

TEST(CurvatureTest, CylinderHasInverseRadiusAcrossAndZeroAlongTheAxis) {
  const double radius = 5.0;
  const Mesh tube = MakeCylinderTube(radius, 40.0, 96, 120);
  const FaceCurvature c = Curvature(tube);
  int checked = 0;
  for (size_t f = 0; f < tube.faces.size(); ++f) {
    const double z = FaceCentroid(tube, static_cast<int32_t>(f)).z();
    if (z < 5.0 || z > 35.0) continue;  // away from the open ends
    ++checked;
    ASSERT_NEAR(c.k1[f] * radius, 1.0, kRelTol) << "face " << f;
    ASSERT_NEAR(c.k2[f] * radius, 0.0, kRelTol) << "face " << f;
    // d1 goes around the axis, d2 along it.
    ASSERT_NEAR(std::abs(c.d2[f].z()), 1.0, 1e-3) << "face " << f;
    ASSERT_NEAR(c.d1[f].z(), 0.0, 1e-3) << "face " << f;
  }
  EXPECT_GT(checked, 1000);
}

TEST(CurvatureTest, ConvexSurfacesArePositiveAndConcaveNegative) {
  Mesh inside_out = MakeIcosphere(2.0, 3);
  for (Triangle& t : inside_out.faces) std::swap(t[1], t[2]);
  const FaceCurvature convex = Curvature(MakeIcosphere(2.0, 3));
  const FaceCurvature concave = Curvature(inside_out);
  for (size_t f = 0; f < inside_out.faces.size(); ++f) {
    ASSERT_GT(convex.k1[f], 0.0);
    ASSERT_LT(concave.k1[f], 0.0);
  }
}

TEST(CurvatureTest, PlaneHasZeroCurvature) {
  const Mesh plane = MakeGridPlane(10.0, 40);
  const FaceCurvature c = Curvature(plane);
  for (size_t f = 0; f < plane.faces.size(); ++f) {
    ASSERT_EQ(c.k1[f], 0.0);
    ASSERT_EQ(c.k2[f], 0.0);
  }
}

TEST(CurvatureTest, RoundedBoxFilletsMeasureTheirRadius) {
  RoundedBoxSpec spec;
  spec.size = {60, 40, 30};
  spec.radius = 6.0;
  spec.edge_length = 0.5;
  const LabelledMesh box = MakeRoundedBox(spec);
  const FaceCurvature c = Curvature(box.mesh);
  int checked = 0;
  for (size_t f = 0; f < box.mesh.faces.size(); ++f) {
    const int32_t patch = box.face_patch[f];
    const Eigen::Vector3d p = FaceCentroid(box.mesh, static_cast<int32_t>(f));
    // Fillet faces away from their ends and from the planes.
    if (patch < 6 || patch >= 18) continue;
    const Eigen::Vector3d inner = 0.5 * spec.size - Eigen::Vector3d::Constant(spec.radius);
    int inside = 0;
    for (int a = 0; a < 3; ++a) inside += std::abs(p[a]) < inner[a] - 3.0;
    if (inside != 1) continue;
    // Skip the rims, where the neighbourhood reaches onto the planes: keep
    // faces whose normal is at least 20 degrees from both planes' normals.
    Eigen::Vector3d n = FaceNormal(box.mesh, static_cast<int32_t>(f)).cwiseAbs();
    std::sort(n.data(), n.data() + 3);
    if (n[1] < std::sin(20.0 * M_PI / 180.0)) continue;
    ++checked;
    ASSERT_NEAR(c.k1[f] * spec.radius, 1.0, kRelTol) << "face " << f;
  }
  EXPECT_GT(checked, 100);
}

TEST(CurvatureTest, ScalesInverselyWithTheMeshAndIgnoresRigidMotion) {
  const Mesh sphere = MakeIcosphere(1.0, 3);
  const FaceCurvature reference = Curvature(sphere);
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (double scale : {1e-3, 1e3}) {
    SCOPED_TRACE(scale);
    Mesh moved = sphere;
    for (Eigen::Vector3d& p : moved.positions) p = rotation * (scale * p) + Eigen::Vector3d(5, -7, 11) * scale;
    const FaceCurvature c = Curvature(moved);
    for (size_t f = 0; f < sphere.faces.size(); ++f) {
      ASSERT_NEAR(c.k1[f] * scale, reference.k1[f], 1e-7 * std::abs(reference.k1[f]));
      ASSERT_NEAR(c.k2[f] * scale, reference.k2[f], 1e-7 * std::abs(reference.k1[f]));
    }
  }
}

}  // namespace
}  // namespace blendseg
