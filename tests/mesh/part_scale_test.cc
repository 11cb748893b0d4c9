// PartDiameter: the pose-invariant part size.
#include "mesh/part_scale.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "shapes/shapes.h"

namespace blendseg {
namespace {

TEST(PartScaleTest, BoxDiameterIsItsDiagonalInAnyPose) {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 0;
  spec.edge_length = 10;
  Mesh box = MakeRoundedBox(spec).mesh;
  const double diagonal = spec.size.norm();
  EXPECT_NEAR(PartDiameter(box), diagonal, 1e-9 * diagonal);
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  for (Eigen::Vector3d& p : box.positions) p = rotation * p + Eigen::Vector3d(1e3, 5, -3);
  EXPECT_NEAR(PartDiameter(box), diagonal, 1e-9 * diagonal);
  EXPECT_GT(ComputeBoundingBox(box).Diagonal(), diagonal * 1.05);  // the AABB is not invariant
}

TEST(PartScaleTest, MeshWithoutFacesHasZeroDiameter) {
  Mesh points;
  points.positions = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_EQ(PartDiameter(points), 0.0);
}

}  // namespace
}  // namespace blendseg
