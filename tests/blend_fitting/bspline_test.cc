// Cubic B-spline interpolation of trajectories: a closed circle and an open
// helix arc (interpolation, distance to the analytic curve, knot layout,
// sample spacing), similarity invariance, the 2- and 3-point curves, and
// bad input.
#include "blend_fitting/bspline.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;
using Vec3 = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;

std::vector<Vec3> CirclePoints(double radius, int count) {
  std::vector<Vec3> points;
  for (int i = 0; i < count; ++i) {
    const double a = 2 * kPi * i / count;
    points.emplace_back(radius * std::cos(a), radius * std::sin(a), 0);
  }
  return points;
}

// Helix (r cos a, r sin a, pitch a) for a in [0, turns * 2 pi].
Vec3 Helix(double radius, double pitch, double a) {
  return Vec3(radius * std::cos(a), radius * std::sin(a), pitch * a);
}
std::vector<Vec3> HelixPoints(double radius, double pitch, double turns, int count) {
  std::vector<Vec3> points;
  for (int i = 0; i < count; ++i)
    points.push_back(Helix(radius, pitch, turns * 2 * kPi * i / (count - 1)));
  return points;
}

double Extent(const std::vector<Vec3>& points) {
  Vec3 lo = points[0], hi = points[0];
  for (const Vec3& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return (hi - lo).norm();
}

// The curve parameter where each point lies is found by dense sampling plus
// golden-section refinement; the distance is what interpolation leaves.
double DistanceToCurve(const BSplineCurve& curve, const Vec3& p) {
  const double lo = curve.knots[curve.degree];
  const double hi = curve.knots[curve.control_points.size()];
  const int n = 4000;
  int best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= n; ++i) {
    const double d = (EvaluateBSpline(curve, lo + (hi - lo) * i / n) - p).norm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  double a = lo + (hi - lo) * std::max(0, best - 1) / n;
  double b = lo + (hi - lo) * std::min(n, best + 1) / n;
  const double g = (std::sqrt(5.0) - 1) / 2;
  for (int it = 0; it < 100; ++it) {
    const double c = b - g * (b - a), d = a + g * (b - a);
    if ((EvaluateBSpline(curve, c) - p).norm() < (EvaluateBSpline(curve, d) - p).norm()) {
      b = d;
    } else {
      a = c;
    }
  }
  return std::min(best_d, (EvaluateBSpline(curve, 0.5 * (a + b)) - p).norm());
}

// Every input point is on the curve, to 1e-9 of the points' extent.
void ExpectInterpolates(const BSplineCurve& curve, const std::vector<Vec3>& points) {
  const double tolerance = 1e-9 * Extent(points);
  for (size_t i = 0; i < points.size(); ++i) {
    EXPECT_LE(DistanceToCurve(curve, points[i]), tolerance) << "point " << i;
  }
}

void ExpectValidKnots(const BSplineCurve& curve) {
  EXPECT_EQ(curve.degree, 3);
  EXPECT_EQ(curve.knots.size(), curve.control_points.size() + 4);
  EXPECT_TRUE(std::is_sorted(curve.knots.begin(), curve.knots.end()));
  EXPECT_DOUBLE_EQ(curve.knots[3], 0.0);
  EXPECT_DOUBLE_EQ(curve.knots[curve.control_points.size()], 1.0);
}

void ExpectSpacing(const std::vector<Vec3>& samples, double max_spacing, bool closed) {
  ASSERT_GE(samples.size(), 2u);
  for (size_t i = 1; i < samples.size(); ++i) {
    EXPECT_LE((samples[i] - samples[i - 1]).norm(), max_spacing)
        << "samples " << i - 1 << ", " << i;
  }
  if (closed) {
    EXPECT_LE((samples.front() - samples.back()).norm(), max_spacing * (1 + 1e-9));
  }
}

// ---------------------------------------------------------------------------
// Closed circle.

TEST(BSplineTest, ClosedCircleInterpolatesIsPeriodicAndStaysOnTheCircle) {
  const double r = 3;
  const std::vector<Vec3> points = CirclePoints(r, 24);
  auto curve = InterpolateCubicBSpline(points, /*closed=*/true);
  ASSERT_THAT(curve, IsOk());
  ExpectValidKnots(*curve);
  ASSERT_EQ(curve->control_points.size(), points.size() + 3);
  // Not clamped: the periodic knots run outside [0, 1] with equal steps
  // (equal chords), and the last three control points repeat the first three.
  EXPECT_LT(curve->knots[0], 0.0);
  EXPECT_GT(curve->knots.back(), 1.0);
  for (size_t i = 1; i < curve->knots.size(); ++i) {
    EXPECT_NEAR(curve->knots[i] - curve->knots[i - 1], 1.0 / 24, 1e-12);
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(curve->control_points[points.size() + k], curve->control_points[k]);
  }
  // Closed and C2 across the seam: one-sided differences agree.
  EXPECT_LE((EvaluateBSpline(*curve, 0) - points[0]).norm(), 1e-12 * r);
  EXPECT_LE((EvaluateBSpline(*curve, 1) - points[0]).norm(), 1e-12 * r);
  const double h = 1e-4;
  const Vec3 c0 = EvaluateBSpline(*curve, 0), c1 = EvaluateBSpline(*curve, 1);
  const Vec3 right1 = (EvaluateBSpline(*curve, h) - c0) / h;
  const Vec3 left1 = (c1 - EvaluateBSpline(*curve, 1 - h)) / h;
  EXPECT_LE((right1 - left1).norm(), 1e-3 * right1.norm());
  const Vec3 right2 =
      (EvaluateBSpline(*curve, 2 * h) - 2 * EvaluateBSpline(*curve, h) + c0) / (h * h);
  const Vec3 left2 =
      (c1 - 2 * EvaluateBSpline(*curve, 1 - h) + EvaluateBSpline(*curve, 1 - 2 * h)) / (h * h);
  // One-sided second differences are O(h) accurate: 1e-2 against a jump
  // of order 1 where the seam is only C1.
  EXPECT_LE((right2 - left2).norm(), 1e-2 * right2.norm());

  ExpectInterpolates(*curve, points);
  // Between the nodes the spline stays close to the circle: 24 nodes give a
  // chord of 0.26 r; cubic error is O(h^4).
  double worst = 0;
  for (const Vec3& s : SampleBSpline(*curve, 0.01)) {
    worst = std::max(worst, std::abs(Eigen::Vector2d(s.x(), s.y()).norm() - r) + std::abs(s.z()));
  }
  EXPECT_LT(worst, 2e-4 * r);
}

TEST(BSplineTest, ClosedSamplesRespectTheSpacingAndDoNotRepeatTheFirstPoint) {
  const std::vector<Vec3> points = CirclePoints(3, 10);
  auto curve = InterpolateCubicBSpline(points, true);
  ASSERT_THAT(curve, IsOk());
  for (const double spacing : {1.0, 0.1, 0.013}) {
    const std::vector<Vec3> samples = SampleBSpline(*curve, spacing);
    ExpectSpacing(samples, spacing, /*closed=*/true);
    EXPECT_LE((samples.front() - points[0]).norm(), 1e-12);
    EXPECT_GT((samples.back() - samples.front()).norm(), 0.0);
    // Not wastefully dense: the circumference over the spacing, within 2x.
    const double needed = 2 * kPi * 3 / spacing;
    EXPECT_GE(static_cast<double>(samples.size()), needed);
    EXPECT_LE(static_cast<double>(samples.size()), 2 * needed + 20) << spacing;
  }
}

TEST(BSplineTest, ClosedPolylineThatRepeatsItsFirstPointGivesTheSameCurve) {
  std::vector<Vec3> points = CirclePoints(2, 12);
  auto plain = InterpolateCubicBSpline(points, true);
  points.push_back(points.front());
  auto repeated = InterpolateCubicBSpline(points, true);
  ASSERT_THAT(plain, IsOk());
  ASSERT_THAT(repeated, IsOk());
  EXPECT_EQ(plain->knots, repeated->knots);
  ASSERT_EQ(plain->control_points.size(), repeated->control_points.size());
  for (size_t i = 0; i < plain->control_points.size(); ++i) {
    EXPECT_LE((plain->control_points[i] - repeated->control_points[i]).norm(), 1e-12);
  }
}

// The documented knot / control point layout is plain B-spline math: the
// Cox-de Boor recursion, written out here independently, gives the same
// points as EvaluateBSpline for the periodic and the clamped curves.
double CoxDeBoor(const std::vector<double>& u, int i, int p, double x) {
  if (p == 0) return (u[i] <= x && x < u[i + 1]) ? 1.0 : 0.0;
  double value = 0;
  if (u[i + p] > u[i]) value += (x - u[i]) / (u[i + p] - u[i]) * CoxDeBoor(u, i, p - 1, x);
  if (u[i + p + 1] > u[i + 1]) {
    value += (u[i + p + 1] - x) / (u[i + p + 1] - u[i + 1]) * CoxDeBoor(u, i + 1, p - 1, x);
  }
  return value;
}

TEST(BSplineTest, EvaluationMatchesTheCoxDeBoorRecursion) {
  for (const bool closed : {true, false}) {
    std::vector<Vec3> points = closed ? CirclePoints(2, 7) : HelixPoints(2, 0.5, 1, 9);
    points[3] += Vec3(0.3, -0.2, 0.4);  // uneven chords, so uneven knots
    auto curve = InterpolateCubicBSpline(points, closed);
    ASSERT_THAT(curve, IsOk());
    for (const double x : {0.0, 0.05, 0.31, 0.5, 0.73, 0.999}) {
      Vec3 sum = Vec3::Zero();
      for (size_t i = 0; i < curve->control_points.size(); ++i) {
        sum += CoxDeBoor(curve->knots, static_cast<int>(i), 3, x) * curve->control_points[i];
      }
      EXPECT_LE((sum - EvaluateBSpline(*curve, x)).norm(), 1e-12)
          << (closed ? "closed " : "open ") << x;
    }
  }
}

// ---------------------------------------------------------------------------
// Open helix arc.

TEST(BSplineTest, OpenHelixInterpolatesIsClampedAndStaysOnTheHelix) {
  const double r = 2, pitch = 0.5, turns = 1.25;
  // Uneven spacing, as skeleton nodes come: a in [0, 2.5 pi] with jitter.
  std::vector<Vec3> points;
  std::vector<double> angles;
  const int n = 40;
  for (int i = 0; i < n; ++i) {
    const double jitter = (i == 0 || i == n - 1) ? 0 : 0.3 * std::sin(7.3 * i);
    angles.push_back(turns * 2 * kPi * (i + jitter) / (n - 1));
    points.push_back(Helix(r, pitch, angles.back()));
  }
  auto curve = InterpolateCubicBSpline(points, /*closed=*/false);
  ASSERT_THAT(curve, IsOk());
  ExpectValidKnots(*curve);
  EXPECT_EQ(curve->control_points.size(), points.size());
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(curve->knots[k], 0.0);
    EXPECT_EQ(curve->knots[curve->knots.size() - 1 - k], 1.0);
  }
  for (size_t i = 4; i + 4 < curve->knots.size(); ++i) {
    EXPECT_GT(curve->knots[i], 0.0);
    EXPECT_LT(curve->knots[i], 1.0);
  }
  // Clamped: the ends are the end points and the end control points.
  EXPECT_EQ(EvaluateBSpline(*curve, 0), points.front());
  EXPECT_EQ(EvaluateBSpline(*curve, 1), points.back());
  EXPECT_EQ(curve->control_points.front(), points.front());
  EXPECT_EQ(curve->control_points.back(), points.back());
  ExpectInterpolates(*curve, points);

  // Distance of samples to the helix (nearest helix angle by local search
  // around the previous one): small against the node spacing of ~0.4.
  double worst = 0;
  double a = 0;
  const std::vector<Vec3> samples = SampleBSpline(*curve, 0.02);
  for (const Vec3& s : samples) {
    double best = std::numeric_limits<double>::infinity(), best_a = a;
    for (int k = -200; k <= 400; ++k) {
      const double t = a + k * 1e-4;
      const double d = (Helix(r, pitch, t) - s).norm();
      if (d < best) {
        best = d;
        best_a = t;
      }
    }
    a = best_a;
    worst = std::max(worst, best);
  }
  EXPECT_LT(worst, 2e-3 * r);
  ExpectSpacing(samples, 0.02, /*closed=*/false);
  EXPECT_EQ(samples.front(), points.front());
  EXPECT_EQ(samples.back(), points.back());
}

TEST(BSplineTest, OpenSamplesRespectTheSpacing) {
  const std::vector<Vec3> points = HelixPoints(2, 0.5, 1, 9);
  auto curve = InterpolateCubicBSpline(points, false);
  ASSERT_THAT(curve, IsOk());
  for (const double spacing : {5.0, 0.5, 0.01}) {
    const std::vector<Vec3> samples = SampleBSpline(*curve, spacing);
    ExpectSpacing(samples, spacing, /*closed=*/false);
    EXPECT_EQ(samples.front(), points.front());
    EXPECT_EQ(samples.back(), points.back());
  }
  EXPECT_TRUE(SampleBSpline(*curve, 0).empty());
  EXPECT_TRUE(SampleBSpline(*curve, -1).empty());
  EXPECT_TRUE(SampleBSpline(*curve, std::numeric_limits<double>::quiet_NaN()).empty());
  EXPECT_TRUE(SampleBSpline(BSplineCurve{}, 0.1).empty());
  EXPECT_TRUE(EvaluateBSpline(BSplineCurve{}, 0.5).hasNaN());
}

TEST(BSplineTest, ParametersOutsideTheDomainAreClamped) {
  auto curve = InterpolateCubicBSpline(HelixPoints(2, 0.5, 1, 9), false);
  ASSERT_THAT(curve, IsOk());
  EXPECT_EQ(EvaluateBSpline(*curve, -3), EvaluateBSpline(*curve, 0));
  EXPECT_EQ(EvaluateBSpline(*curve, 7), EvaluateBSpline(*curve, 1));
}

// ---------------------------------------------------------------------------
// Similarity invariance: the knots do not change and the control points move
// with the points.

TEST(BSplineTest, InvariantUnderRigidMotionAndScale) {
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(1.1, Vec3(2, -1, 0.5).normalized()).toRotationMatrix();
  const Vec3 translation(1e3, -250, 42);
  const double scale = 37.5;
  auto moved = [&](const Vec3& p) -> Vec3 { return scale * (rotation * p) + translation; };
  for (const bool closed : {false, true}) {
    const std::vector<Vec3> points = closed ? CirclePoints(2, 9) : HelixPoints(2, 0.5, 1.3, 11);
    std::vector<Vec3> moved_points;
    for (const Vec3& p : points) moved_points.push_back(moved(p));
    auto a = InterpolateCubicBSpline(points, closed);
    auto b = InterpolateCubicBSpline(moved_points, closed);
    ASSERT_THAT(a, IsOk());
    ASSERT_THAT(b, IsOk());
    ASSERT_EQ(a->knots.size(), b->knots.size());
    for (size_t i = 0; i < a->knots.size(); ++i) EXPECT_NEAR(a->knots[i], b->knots[i], 1e-12);
    ASSERT_EQ(a->control_points.size(), b->control_points.size());
    for (size_t i = 0; i < a->control_points.size(); ++i) {
      EXPECT_LE((moved(a->control_points[i]) - b->control_points[i]).norm(), 1e-9 * scale)
          << (closed ? "closed" : "open") << " control point " << i;
    }
    for (const double u : {0.0, 0.123, 0.5, 0.77, 1.0}) {
      EXPECT_LE((moved(EvaluateBSpline(*a, u)) - EvaluateBSpline(*b, u)).norm(), 1e-9 * scale);
    }
  }
}

// ---------------------------------------------------------------------------
// Few points and bad input.

TEST(BSplineTest, TwoPointsGiveTheStraightSegment) {
  const Vec3 a(1, 2, 3), b(4, -2, 3);
  auto curve = InterpolateCubicBSpline({a, b}, false);
  ASSERT_THAT(curve, IsOk());
  ExpectValidKnots(*curve);
  EXPECT_EQ(curve->control_points.size(), 4u);
  for (const double u : {0.0, 0.25, 0.5, 1.0}) {
    // On the segment at the linear (chord-length) parameter.
    EXPECT_LE((EvaluateBSpline(*curve, u) - (a + u * (b - a))).norm(), 1e-12) << u;
  }
}

TEST(BSplineTest, ThreePointsGiveTheInterpolatingQuadratic) {
  const std::vector<Vec3> points = {Vec3(0, 0, 0), Vec3(1, 1, 0), Vec3(3, 1, 1)};
  auto curve = InterpolateCubicBSpline(points, false);
  ASSERT_THAT(curve, IsOk());
  ExpectValidKnots(*curve);
  EXPECT_EQ(curve->control_points.size(), 4u);
  ExpectInterpolates(*curve, points);
  // The middle point at its chord-length parameter.
  const double t1 = std::sqrt(2.0) / (std::sqrt(2.0) + std::sqrt(5.0));
  EXPECT_LE((EvaluateBSpline(*curve, t1) - points[1]).norm(), 1e-12);
  // A quadratic: the third derivative (constant on one Bezier segment) is 0.
  const std::vector<Vec3>& c = curve->control_points;
  EXPECT_LE((c[3] - 3 * c[2] + 3 * c[1] - c[0]).norm(), 1e-12);
}

TEST(BSplineTest, FourPointsGiveOneCubicSegment) {
  const std::vector<Vec3> points = {Vec3(0, 0, 0), Vec3(1, 1, 0), Vec3(2, 1, 1), Vec3(4, 0, 1)};
  auto curve = InterpolateCubicBSpline(points, false);
  ASSERT_THAT(curve, IsOk());
  EXPECT_EQ(curve->knots, (std::vector<double>{0, 0, 0, 0, 1, 1, 1, 1}));
  ExpectInterpolates(*curve, points);
}

TEST(BSplineTest, SmallClosedCurvesInterpolate) {
  const std::vector<Vec3> three = {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(1, 1.5, 0)};
  auto loop = InterpolateCubicBSpline(three, true);
  ASSERT_THAT(loop, IsOk());
  ExpectValidKnots(*loop);
  ExpectInterpolates(*loop, three);
  // Two points: a degenerate loop there and back along the segment.
  const std::vector<Vec3> two = {Vec3(0, 0, 0), Vec3(2, 1, 0)};
  auto back_and_forth = InterpolateCubicBSpline(two, true);
  ASSERT_THAT(back_and_forth, IsOk());
  ExpectValidKnots(*back_and_forth);
  EXPECT_LE((EvaluateBSpline(*back_and_forth, 0.5) - two[1]).norm(), 1e-12);
  for (const Vec3& s : SampleBSpline(*back_and_forth, 0.05)) {
    const Vec3 d = s - two[0];
    const double along = d.dot((two[1] - two[0]).normalized());
    EXPECT_LE((d - along * (two[1] - two[0]).normalized()).norm(), 1e-12);
    EXPECT_GE(along, -1e-12);
    EXPECT_LE(along, (two[1] - two[0]).norm() + 1e-12);
  }
}

TEST(BSplineTest, RepeatedConsecutivePointsAreMerged) {
  std::vector<Vec3> points = HelixPoints(2, 0.5, 1, 8);
  std::vector<Vec3> doubled;
  for (const Vec3& p : points) {
    doubled.push_back(p);
    doubled.push_back(p);
  }
  auto a = InterpolateCubicBSpline(points, false);
  auto b = InterpolateCubicBSpline(doubled, false);
  ASSERT_THAT(a, IsOk());
  ASSERT_THAT(b, IsOk());
  EXPECT_EQ(a->knots, b->knots);
  ExpectInterpolates(*b, doubled);
}

TEST(BSplineTest, RejectsTooFewCoincidentAndNonFinitePoints) {
  EXPECT_THAT(InterpolateCubicBSpline({}, false),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("at least 2 points")));
  EXPECT_THAT(InterpolateCubicBSpline({Vec3(1, 2, 3)}, true),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("got 1")));
  EXPECT_THAT(InterpolateCubicBSpline({Vec3(1, 2, 3), Vec3(1, 2, 3), Vec3(1, 2, 3)}, false),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("coincide")));
  EXPECT_THAT(InterpolateCubicBSpline(
                  {Vec3(0, 0, 0), Vec3(1, std::numeric_limits<double>::quiet_NaN(), 0)}, false),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("point 1 has a non-finite")));
}

}  // namespace
}  // namespace blendseg
