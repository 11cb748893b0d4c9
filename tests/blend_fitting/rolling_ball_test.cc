// Tests of the eq. 10 rolling-ball fit and of the offset start on analytic
// blends: a straight fillet (cylinder strip), a ring fillet (torus strip), and
// a variable-radius fillet whose radius grows linearly along a straight path.
#include "blend_fitting/rolling_ball.h"

#include <cmath>
#include <vector>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "blend_fitting/offset_start.h"
#include "common/cancel.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

struct Strip {
  std::vector<Vector3d> points, normals;  // normals outward (away from the axis: convex)
};

// A quarter-turn cylinder strip of radius r around the x axis, x in [0, length].
Strip CylinderStrip(double r, double length, int along, int across) {
  Strip s;
  for (int i = 0; i <= along; ++i) {
    for (int j = 0; j <= across; ++j) {
      const double x = length * i / along;
      const double a = 0.5 * kPi * j / across;
      const Vector3d n(0, std::cos(a), std::sin(a));
      s.points.push_back(Vector3d(x, 0, 0) + r * n);
      s.normals.push_back(n);
    }
  }
  return s;
}

// A ring: tube radius r around the circle of radius big_r in the xy plane,
// tube angles [0, quarter turn] (the upper outer quarter of a torus).
Strip TorusRing(double big_r, double r, int around, int across) {
  Strip s;
  for (int i = 0; i < around; ++i) {
    const double phi = 2 * kPi * i / around;
    const Vector3d radial(std::cos(phi), std::sin(phi), 0);
    for (int j = 0; j <= across; ++j) {
      const double a = 0.5 * kPi * j / across;
      const Vector3d n = std::cos(a) * radial + std::sin(a) * Vector3d::UnitZ();
      s.points.push_back(big_r * radial + r * n);
      s.normals.push_back(n);
    }
  }
  return s;
}

// Radius r(x) = r0 + (r1 - r0) x / length around the x axis (the ball of a
// variable fillet whose centre runs straight).
Strip VariableStrip(double r0, double r1, double length, int along, int across) {
  Strip s;
  for (int i = 0; i <= along; ++i) {
    const double x = length * i / along;
    const double r = r0 + (r1 - r0) * x / length;
    for (int j = 0; j <= across; ++j) {
      const double a = 0.5 * kPi * j / across;
      const Vector3d n(0, std::cos(a), std::sin(a));
      s.points.push_back(Vector3d(x, 0, 0) + r * n);
      s.normals.push_back(n);
    }
  }
  return s;
}

// The value of a StatusOr that must be OK (fails the test otherwise).
template <typename T>
T ValueOrFail(absl::StatusOr<T> result) {
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? *std::move(result) : T{};
}

std::vector<double> Radii(const Strip& strip, double r) {
  return std::vector<double>(strip.points.size(), r);
}

double DistanceToXAxis(const Vector3d& p) { return std::hypot(p.y(), p.z()); }

TEST(FitRollingBallTest, StraightFilletFromAPoorStartFindsTheAxisAndRadius) {
  const Strip strip = CylinderStrip(2.0, 20.0, 40, 8);
  // Start off the axis, towards the strip, and short of its ends.
  BallChain start;
  for (int i = 0; i <= 4; ++i) start.nodes.push_back(Vector3d(2 + 4.0 * i, 0.6, 0.4));
  const RollingBallFit fit = ValueOrFail(FitRollingBall(strip.points, {}, start, RollingBallOptions{}, RunContext{}));
  EXPECT_TRUE(fit.converged);
  EXPECT_NEAR(fit.radius, 2.0, 2e-3);
  for (const Vector3d& node : fit.chain.nodes) EXPECT_LT(DistanceToXAxis(node), 2e-3);
  // The ends were moved out to the strip's ends.
  EXPECT_NEAR(fit.chain.nodes.front().x(), 0.0, 1e-6);
  EXPECT_NEAR(fit.chain.nodes.back().x(), 20.0, 1e-6);
  EXPECT_LT(fit.rms_residual, 2e-3);
}

TEST(FitRollingBallTest, RingFilletGivesAClosedCircleOfCentres) {
  const double big_r = 10, r = 2;
  const Strip strip = TorusRing(big_r, r, 120, 8);
  BallChain start;
  start.closed = true;
  for (int i = 0; i < 48; ++i) {
    const double phi = 2 * kPi * i / 48;
    start.nodes.push_back(Vector3d(11 * std::cos(phi), 11 * std::sin(phi), 0.5));
  }
  const RollingBallFit fit = ValueOrFail(FitRollingBall(strip.points, {}, start, RollingBallOptions{}, RunContext{}));
  EXPECT_NEAR(fit.radius, r, 0.01 * r);
  for (const Vector3d& node : fit.chain.nodes) {
    EXPECT_NEAR(std::hypot(node.x(), node.y()), big_r, 0.02 * r);
    EXPECT_NEAR(node.z(), 0.0, 0.02 * r);
  }
  EXPECT_TRUE(fit.chain.closed);
}

TEST(FitRollingBallTest, VariableRadiusRecoversALinearProfile) {
  const Strip strip = VariableStrip(3.0, 9.0, 60.0, 120, 10);
  BallChain start;
  for (int i = 0; i <= 30; ++i) start.nodes.push_back(Vector3d(2.0 * i, 1.0, 1.0));
  RollingBallOptions options;
  options.variable_radius = true;
  const RollingBallFit fit = ValueOrFail(FitRollingBall(strip.points, {}, start, options, RunContext{}));
  ASSERT_EQ(fit.node_radius.size(), fit.chain.nodes.size());
  EXPECT_NEAR(fit.node_radius.front(), 3.0, 0.15);
  EXPECT_NEAR(fit.node_radius.back(), 9.0, 0.45);
  EXPECT_NEAR(fit.radius, 6.0, 0.3);
  // The radius grows monotonically along the chain.
  for (size_t i = 1; i < fit.node_radius.size(); ++i) {
    EXPECT_GT(fit.node_radius[i], fit.node_radius[i - 1] - 0.05);
  }
}

TEST(FitRollingBallTest, ConstantFitOfAVariableBlendReportsTheMeanRadius) {
  const Strip strip = VariableStrip(3.0, 9.0, 60.0, 120, 10);
  BallChain start;
  for (int i = 0; i <= 30; ++i) start.nodes.push_back(Vector3d(2.0 * i, 1.0, 1.0));
  const RollingBallFit fit = ValueOrFail(FitRollingBall(strip.points, {}, start, RollingBallOptions{}, RunContext{}));
  // The best single radius of a cone-like blend lies between its ends'
  // radii (the chain tilts to follow the cone), and every node has it.
  EXPECT_GT(fit.radius, 3.0);
  EXPECT_LT(fit.radius, 9.0);
  for (double r : fit.node_radius) EXPECT_EQ(r, fit.radius);
}

TEST(FitRollingBallTest, ResultFollowsRigidMotionAndScale) {
  const Strip strip = CylinderStrip(2.0, 20.0, 40, 8);
  BallChain start;
  for (int i = 0; i <= 4; ++i) start.nodes.push_back(Vector3d(2 + 4.0 * i, 0.6, 0.4));
  const RollingBallFit base = ValueOrFail(FitRollingBall(strip.points, {}, start, RollingBallOptions{}, RunContext{}));

  const double scale = 1e3;
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Vector3d shift(100, -50, 7);
  auto move = [&](const Vector3d& p) { return Vector3d(scale * (rotation * p) + shift); };
  std::vector<Vector3d> moved;
  for (const Vector3d& p : strip.points) moved.push_back(move(p));
  BallChain moved_start = start;
  for (Vector3d& n : moved_start.nodes) n = move(n);
  const RollingBallFit fit = ValueOrFail(FitRollingBall(moved, {}, moved_start,
                                                          RollingBallOptions{}, RunContext{}));
  EXPECT_NEAR(fit.radius / scale, base.radius, 1e-6 * base.radius);
  ASSERT_EQ(fit.chain.nodes.size(), base.chain.nodes.size());
  for (size_t i = 0; i < fit.chain.nodes.size(); ++i) {
    EXPECT_LT((fit.chain.nodes[i] - move(base.chain.nodes[i])).norm(), 1e-6 * scale);
  }
}

TEST(FitRollingBallTest, RejectsBadInputAndHonoursCancellation) {
  const Strip strip = CylinderStrip(2.0, 20.0, 10, 4);
  BallChain one;
  one.nodes = {Vector3d::Zero()};
  EXPECT_EQ(FitRollingBall(strip.points, {}, one, {}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  BallChain start;
  start.nodes = {Vector3d(0, 0, 0), Vector3d(20, 0, 0)};
  EXPECT_EQ(FitRollingBall({Vector3d::Zero()}, {}, start, {}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FitRollingBall(strip.points, {1.0, 2.0}, start, {}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  CancelToken cancel;
  cancel.Cancel();
  RunContext context;
  context.cancel = &cancel;
  EXPECT_EQ(FitRollingBall(strip.points, {}, start, {}, context).status().code(),
            absl::StatusCode::kCancelled);
}

TEST(OffsetStartTest, StraightFilletGivesOneChainOnTheAxis) {
  const Strip strip = CylinderStrip(2.0, 20.0, 40, 8);
  const std::vector<BallChain> chains = ValueOrFail(OffsetStart(strip.points, strip.normals, Radii(strip, 2.0), 1.0, {}));
  ASSERT_EQ(chains.size(), 1u);
  EXPECT_FALSE(chains[0].closed);
  for (const Vector3d& node : chains[0].nodes) EXPECT_LT(DistanceToXAxis(node), 1e-9);
  EXPECT_GT(ChainLength(chains[0]), 18.0);
}

TEST(OffsetStartTest, ConcaveSideOffsetsTheOtherWay) {
  Strip strip = CylinderStrip(2.0, 20.0, 40, 8);
  for (Vector3d& n : strip.normals) n = -n;  // the same strip seen as a concave fillet
  const std::vector<BallChain> chains = ValueOrFail(OffsetStart(strip.points, strip.normals, Radii(strip, -2.0), 1.0, {}));
  ASSERT_EQ(chains.size(), 1u);
  for (const Vector3d& node : chains[0].nodes) EXPECT_LT(DistanceToXAxis(node), 1e-9);
}

TEST(OffsetStartTest, RingGivesOneClosedChain) {
  const Strip strip = TorusRing(10.0, 2.0, 120, 8);
  const std::vector<BallChain> chains = ValueOrFail(OffsetStart(strip.points, strip.normals, Radii(strip, 2.0), 1.0, {}));
  ASSERT_EQ(chains.size(), 1u);
  EXPECT_TRUE(chains[0].closed);
  EXPECT_NEAR(ChainLength(chains[0]), 2 * kPi * 10.0, 0.05 * 2 * kPi * 10.0);
}

TEST(OffsetStartTest, PerPointRadiiFollowAVariableBlend) {
  const Strip strip = VariableStrip(3.0, 9.0, 60.0, 120, 10);
  std::vector<double> radii;
  for (const Vector3d& p : strip.points) radii.push_back(3.0 + 6.0 * p.x() / 60.0);
  const std::vector<BallChain> chains =
      ValueOrFail(OffsetStart(strip.points, strip.normals, radii, 1.5, {}));
  ASSERT_EQ(chains.size(), 1u);
  for (const Vector3d& node : chains[0].nodes) EXPECT_LT(DistanceToXAxis(node), 1e-6);
}

TEST(ChainsFromPointsTest, SplitsASharpTurnAndKeepsBranches) {
  // An L: along x to (10, 0, 0), then along y to (10, 10, 0).
  std::vector<Vector3d> l_shape;
  for (int i = 0; i <= 100; ++i) l_shape.push_back(Vector3d(0.1 * i, 0, 0));
  for (int i = 1; i <= 100; ++i) l_shape.push_back(Vector3d(10, 0.1 * i, 0));
  const std::vector<BallChain> pieces = ChainsFromPoints(l_shape, 0.5, {});
  ASSERT_EQ(pieces.size(), 2u);
  for (const BallChain& c : pieces) EXPECT_NEAR(ChainLength(c), 10.0, 1.0);

  // A T: a long bar along x and a long stem along y from its middle.
  std::vector<Vector3d> t_shape;
  for (int i = -100; i <= 100; ++i) t_shape.push_back(Vector3d(0.1 * i, 0, 0));
  for (int i = 1; i <= 80; ++i) t_shape.push_back(Vector3d(0, -0.1 * i, 0));
  const std::vector<BallChain> branches = ChainsFromPoints(t_shape, 0.5, {});
  double total = 0;
  for (const BallChain& c : branches) total += ChainLength(c);
  EXPECT_GE(branches.size(), 2u);
  EXPECT_NEAR(total, 28.0, 2.0);

  // Short spurs are dropped: a bar with a 0.6-long bump.
  std::vector<Vector3d> spur = l_shape;
  spur.resize(101);
  for (int i = 1; i <= 6; ++i) spur.push_back(Vector3d(5, 0.1 * i, 0));
  EXPECT_EQ(ChainsFromPoints(spur, 0.5, {}).size(), 1u);
}

TEST(OffsetStartTest, RejectsBadInput) {
  const Strip strip = CylinderStrip(2.0, 20.0, 4, 2);
  std::vector<Vector3d> fewer = strip.normals;
  fewer.pop_back();
  EXPECT_EQ(OffsetStart(strip.points, fewer, Radii(strip, 2.0), 1.0, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OffsetStart(strip.points, strip.normals, Radii(strip, 0.0), 1.0, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OffsetStart(strip.points, strip.normals, Radii(strip, 2.0), 0.0, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace blendseg
