// EstimateNoiseSigma: about 0 on exact tessellations, dense or raw, and the
// sigma of the normal scatter given to a dense one.
#include "mesh/noise.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "mesh/face_graph.h"
#include "mesh/part_scale.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

double Estimate(const Mesh& mesh) {
  absl::StatusOr<double> sigma =
      EstimateNoiseSigma(mesh, BuildFaceGraph(mesh), RunContext{}, Stage::kPatches);
  EXPECT_TRUE(sigma.ok()) << sigma.status();
  return sigma.value_or(-1);
}

// Vertices moved along the sphere's normal by N(0, sigma), seeded.
Mesh NoisySphere(double radius, double sigma) {
  Mesh sphere = MakeIcosphere(radius, 5);
  std::mt19937 random(7);
  std::normal_distribution<double> noise(0, sigma);
  for (Eigen::Vector3d& p : sphere.positions) p += noise(random) * p.normalized();
  return sphere;
}

TEST(NoiseTest, ExactDenseSphereHasAboutNoNoise) {
  EXPECT_LT(Estimate(MakeIcosphere(10, 5)), 1e-4);  // the quadric's misfit of a sphere
}

TEST(NoiseTest, DenseSphereGetsItsNoiseBack) {
  // 10K faces of radius 10: mean edge ~0.2, noise 0.01 = 5 % of it.
  for (double sigma : {0.005, 0.01, 0.02}) {
    SCOPED_TRACE(sigma);
    const double estimate = Estimate(NoisySphere(10, sigma));
    EXPECT_GT(estimate, 0.7 * sigma);
    EXPECT_LT(estimate, 1.3 * sigma);
  }
}

// A raw CAD tessellation of a box: every vertex sits on an edge or a
// corner, and every two-ring spans faces of several planes. Their quadric
// residuals measure the box, not noise.
TEST(NoiseTest, RawTessellationOfABoxHasNoNoise) {
  for (double edge_length : {50.0, 30.0, 20.0}) {
    SCOPED_TRACE(edge_length);
    RoundedBoxSpec spec;
    spec.size = {100, 60, 40};
    spec.radius = 0;
    spec.edge_length = edge_length;
    const Mesh box = MakeRoundedBox(spec).mesh;
    EXPECT_LT(Estimate(box), 1e-9 * PartDiameter(box)) << box.faces.size() << " faces";
  }
}

// A coarse sharp box far from the origin of a larger part: its two-rings
// stay under a tenth of the diameter, but each reaches over an edge (5 mm
// grid on a 20 mm box). The quadric estimate alone read 2.1 (0.4 of
// the edge), and the refinement then took the box for one noisy surface.
TEST(NoiseTest, CoarseSharpBoxInALargePartHasNoNoise) {
  RoundedBoxSpec spec;
  spec.size = {20, 20, 20};
  spec.radius = 0;
  spec.edge_length = 5;
  Mesh box = MakeRoundedBox(spec).mesh;
  Mesh part = box;  // and a copy 200 mm away
  const int32_t offset = static_cast<int32_t>(part.positions.size());
  for (const Eigen::Vector3d& p : box.positions) part.positions.push_back(p + Eigen::Vector3d(200, 0, 0));
  for (const Triangle& t : box.faces) part.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  EXPECT_LT(Estimate(part), 1e-9 * PartDiameter(part));
}

}  // namespace
}  // namespace blendseg
