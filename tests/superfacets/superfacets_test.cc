// Superfacets on the rounded box: count, connectivity, adherence to the
// plane/fillet boundaries, convergence and invariance.
#include "superfacets/superfacets.h"

#include <map>
#include <set>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "patches/components.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;

struct Fixture {
  LabelledMesh box;
  FaceGraph graph;
  std::vector<InitialClass> face_class;
};

Fixture MakeFixture(double scale = 1.0, bool rotate = false) {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 6;
  spec.edge_length = 1.5;
  Fixture fx;
  fx.box = MakeRoundedBox(spec);
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, -3, 2).normalized()).toRotationMatrix();
  for (Eigen::Vector3d& p : fx.box.mesh.positions) {
    p *= scale;
    if (rotate) p = rotation * p + scale * Eigen::Vector3d(3, 2, 1);
  }
  fx.graph = BuildFaceGraph(fx.box.mesh);
  // The true classes as the stage-1 labels: planes quadric, fillets blend,
  // corners irregular.
  for (int32_t patch : fx.box.face_patch) {
    fx.face_class.push_back(patch < 6 ? InitialClass::kQuadric
                                      : patch < 18 ? InitialClass::kBlend
                                                   : InitialClass::kIrregular);
  }
  return fx;
}

Superfacets Build(const Fixture& fx, const SuperfacetOptions& options = {}) {
  auto result = BuildSuperfacets(fx.box.mesh, fx.graph, fx.face_class, options, RunContext{});
  EXPECT_THAT(result, IsOk());
  return result.ok() ? *std::move(result) : Superfacets{};
}

TEST(SuperfacetsTest, MakesAboutFacesOverLambdaConnectedSuperfacets) {
  const Fixture fx = MakeFixture();
  const Superfacets sf = Build(fx);
  const double expected = fx.box.mesh.faces.size() / 100.0;
  EXPECT_NEAR(sf.count, expected, 0.05 * expected + 26);
  // Each superfacet is one edge-connected piece.
  const Components pieces = LabelComponents(fx.graph, sf.face_superfacet);
  EXPECT_EQ(pieces.count, sf.count);
}

// Area fraction of the superfacets that is of each one's majority class.
double MajorityFraction(const Fixture& fx, const Superfacets& sf) {
  std::vector<std::map<InitialClass, double>> area(sf.count);
  for (size_t f = 0; f < fx.face_class.size(); ++f) {
    area[sf.face_superfacet[f]][fx.face_class[f]] += FaceArea(fx.box.mesh, static_cast<int32_t>(f));
  }
  double majority = 0, total = 0;
  for (const auto& by_class : area) {
    double best = 0, sum = 0;
    for (const auto& [cls, a] : by_class) {
      best = std::max(best, a);
      sum += a;
    }
    majority += best;
    total += sum;
  }
  return majority / total;
}

TEST(SuperfacetsTest, BoundaryTermKeepsSuperfacetsInsideStageOneRegions) {
  const Fixture fx = MakeFixture();
  // The paper's eps1 (0.2 / 1.2 geo/d) only mildly discourages crossing a
  // stage-1 boundary: most of each superfacet is still of one class.
  const double paper = MajorityFraction(fx, Build(fx));
  EXPECT_GT(paper, 0.85);
  // Raising the cross-boundary factor makes superfacets follow the regions.
  SuperfacetOptions strict;
  strict.eps_different = 200;
  const double strict_fraction = MajorityFraction(fx, Build(fx, strict));
  EXPECT_GT(strict_fraction, 0.98);
  EXPECT_GT(strict_fraction, paper);
}

TEST(SuperfacetsTest, LloydIterationsConvergeWithinTheCap) {
  const Fixture fx = MakeFixture();
  SuperfacetOptions options;
  options.max_iterations = 50;
  const Superfacets sf = Build(fx, options);
  EXPECT_TRUE(sf.converged);
  EXPECT_LT(sf.iterations, 50);
}

TEST(SuperfacetsTest, SameSuperfacetsAfterScalingAndRigidMotion) {
  const Superfacets reference = Build(MakeFixture());
  for (double scale : {1e-3, 1e3}) {
    for (bool rotate : {false, true}) {
      SCOPED_TRACE(::testing::Message() << scale << " " << rotate);
      const Superfacets sf = Build(MakeFixture(scale, rotate));
      EXPECT_EQ(sf.face_superfacet, reference.face_superfacet);
    }
  }
}

TEST(SuperfacetsTest, BadOptionsAreInvalidArguments) {
  const Fixture fx = MakeFixture();
  SuperfacetOptions options;
  options.lambda = 0;
  EXPECT_THAT(BuildSuperfacets(fx.box.mesh, fx.graph, fx.face_class, options, RunContext{}),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("lambda")));
}

}  // namespace
}  // namespace blendseg
