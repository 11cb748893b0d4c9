// EstimateNoiseSigma: about 0 on exact tessellations, dense or raw, and the
// sigma of the normal scatter given to a dense one.
#include "mesh/noise.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "mesh/part_scale.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

double Estimate(const Mesh& mesh) {
  absl::StatusOr<double> sigma = EstimateNoiseSigma(mesh, RunContext{}, Stage::kPatches);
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

}  // namespace
}  // namespace blendseg
