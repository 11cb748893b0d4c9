// PartDiameter: the pose-invariant part size.
#include "mesh/part_scale.h"

#include <algorithm>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "mesh/test_meshes.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

using ::blendseg::testing::UnitCube;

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

Mesh SampleBox() {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 6;
  spec.edge_length = 4;
  return MakeRoundedBox(spec).mesh;
}

TEST(PartScaleTest, UnreferencedVerticesAreNotPartOfThePart) {
  Mesh box = SampleBox();
  const double diameter = PartDiameter(box);
  box.positions.emplace_back(1e20, 1e20, 1e20);
  EXPECT_EQ(PartDiameter(box), diameter);
  EXPECT_FALSE(PartVertices(box).back());
}

// Far outliers that faces use: one vertex of a face, a speck of a triangle.
// Before, each made the diameter about 1.7e20 (or 1.7e6).
TEST(PartScaleTest, FarOutliersAreLeftOut) {
  const Mesh box = SampleBox();
  const double diameter = PartDiameter(box);
  for (const double far : {1e6, 1e20}) {
    SCOPED_TRACE(far);
    {
      // A face from two of the box's vertices to one far away.
      Mesh needle = box;
      needle.positions.emplace_back(far, far, far);
      needle.faces.push_back({0, 1, static_cast<int32_t>(needle.positions.size() - 1)});
      EXPECT_EQ(PartDiameter(needle), diameter);
      EXPECT_FALSE(PartVertices(needle).back());
    }
    {
      // A small triangle on its own, far away.
      Mesh speck = box;
      const int32_t v = static_cast<int32_t>(speck.positions.size());
      speck.positions.emplace_back(far, far, far);
      speck.positions.emplace_back(far + 1, far, far);
      speck.positions.emplace_back(far, far + 1, far);
      speck.faces.push_back({v, v + 1, v + 2});
      EXPECT_EQ(PartDiameter(speck), diameter);
    }
  }
}

// Pieces of a part that are apart, but not a thousand radii apart, all
// count, whichever is the largest; so do the long edges of a coarse one.
TEST(PartScaleTest, SeparatePiecesWithinReachCount) {
  Mesh two = SampleBox();
  const int32_t offset = static_cast<int32_t>(two.positions.size());
  const Mesh small = UnitCube(Eigen::Vector3d(5000, 0, 0), 10);
  for (const Eigen::Vector3d& p : small.positions) two.positions.push_back(p);
  for (const Triangle& t : small.faces) {
    two.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  }
  EXPECT_GT(PartDiameter(two), 5000);
  const std::vector<bool> part = PartVertices(two);
  EXPECT_EQ(std::count(part.begin(), part.end(), true), static_cast<long>(two.positions.size()));
}

TEST(PartScaleTest, MeshWithoutFacesHasZeroDiameter) {
  Mesh points;
  points.positions = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_EQ(PartDiameter(points), 0.0);
}

}  // namespace
}  // namespace blendseg
