// Primitive fitting on analytic samples: full surfaces and narrow partial
// strips (fillet-like sectors a few triangles wide), exact and noisy, with
// outliers from an adjoining surface, under scaling and rigid motion, and
// with bad input.
#include "fitting/primitive_fit.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;
using Vec3 = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180;

// ---------------------------------------------------------------------------
// Samples. Each generator samples a canonical surface (axis z, centre/apex at
// the origin) on a parameter grid with exact outward normals, then moves it
// by a generic rigid motion so that nothing is axis-aligned.

struct Pose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 Point(const Vec3& x) const { return rotation * x + translation; }
  Vec3 Dir(const Vec3& d) const { return rotation * d; }
};

Pose GenericPose() {
  Pose pose;
  pose.rotation = Eigen::AngleAxisd(0.83, Vec3(1, -2, 3).normalized()).toRotationMatrix();
  pose.translation = Vec3(12.5, -7.25, 31.0);
  return pose;
}

void Add(FitSample* s, const Pose& pose, const Vec3& p, const Vec3& n) {
  s->points.push_back(pose.Point(p));
  s->normals.push_back(pose.Dir(n));
}

// Parameter t in [lo, hi] at grid index i of count (cell centres when the
// range is periodic, end points included otherwise).
double Grid(double lo, double hi, int i, int count, bool periodic) {
  if (periodic) return lo + (hi - lo) * i / count;
  return count == 1 ? 0.5 * (lo + hi) : lo + (hi - lo) * i / (count - 1);
}

FitSample PlaneSample(double width, double height, int nu, int nv, const Pose& pose) {
  FitSample s;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      Add(&s, pose, Vec3(Grid(0, width, i, nu, false), Grid(0, height, j, nv, false), 0),
          Vec3::UnitZ());
    }
  }
  return s;
}

// Polar angle 0 .. cap (cell centres, so the pole is not repeated).
FitSample SphereSample(double radius, double cap, int n_polar, int n_azimuth, const Pose& pose) {
  FitSample s;
  for (int i = 0; i < n_polar; ++i) {
    const double theta = cap * (i + 0.5) / n_polar;
    for (int j = 0; j < n_azimuth; ++j) {
      const double phi = 2 * kPi * j / n_azimuth + 0.37 * i;
      const Vec3 n(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                   std::cos(theta));
      Add(&s, pose, radius * n, n);
    }
  }
  return s;
}

FitSample CylinderSample(double radius, double length, double sector, int n_around, int n_along,
                         const Pose& pose) {
  FitSample s;
  const bool full = sector >= 2 * kPi - 1e-12;
  for (int i = 0; i < n_around; ++i) {
    const double phi = Grid(0, sector, i, n_around, full);
    for (int j = 0; j < n_along; ++j) {
      const double z = Grid(0, length, j, n_along, false);
      const Vec3 n(std::cos(phi), std::sin(phi), 0);
      Add(&s, pose, Vec3(radius * n.x(), radius * n.y(), z), n);
    }
  }
  return s;
}

// Cone with apex at the origin opening along +z; heights h0..h1 from the apex.
FitSample ConeSample(double half_angle, double h0, double h1, double sector, int n_around,
                     int n_along, const Pose& pose) {
  FitSample s;
  const bool full = sector >= 2 * kPi - 1e-12;
  const double c = std::cos(half_angle), sn = std::sin(half_angle);
  for (int i = 0; i < n_around; ++i) {
    const double phi = Grid(0, sector, i, n_around, full);
    for (int j = 0; j < n_along; ++j) {
      const double h = Grid(h0, h1, j, n_along, false);
      const double rho = h * std::tan(half_angle);
      Add(&s, pose, Vec3(rho * std::cos(phi), rho * std::sin(phi), h),
          Vec3(c * std::cos(phi), c * std::sin(phi), -sn));
    }
  }
  return s;
}

// Torus around z: u around the axis (0 .. major_sector), v around the tube
// (v0 .. v1; 0 = outer equator, pi/2 = top).
FitSample TorusSample(double major, double minor, double major_sector, double v0, double v1, int nu,
                      int nv, const Pose& pose) {
  FitSample s;
  const bool full_u = major_sector >= 2 * kPi - 1e-12;
  const bool full_v = v1 - v0 >= 2 * kPi - 1e-12;
  for (int i = 0; i < nu; ++i) {
    const double u = Grid(0, major_sector, i, nu, full_u);
    for (int j = 0; j < nv; ++j) {
      const double v = Grid(v0, v1, j, nv, full_v);
      const Vec3 n(std::cos(v) * std::cos(u), std::cos(v) * std::sin(u), std::sin(v));
      const Vec3 p((major + minor * std::cos(v)) * std::cos(u),
                   (major + minor * std::cos(v)) * std::sin(u), minor * std::sin(v));
      Add(&s, pose, p, n);
    }
  }
  return s;
}

// RMS radius of the points about their centroid: "the size" of a sample.
double SampleSize(const FitSample& s) {
  Vec3 c = Vec3::Zero();
  for (const Vec3& p : s.points) c += p;
  c /= static_cast<double>(s.points.size());
  double v = 0;
  for (const Vec3& p : s.points) v += (p - c).squaredNorm();
  return std::sqrt(v / static_cast<double>(s.points.size()));
}

// Gaussian noise: positions sigma_rel x size per coordinate; normals tilted
// by about normal_sigma radians.
FitSample Noisy(FitSample s, double sigma_rel, double normal_sigma, uint64_t seed) {
  std::mt19937_64 rng(seed);
  const double sigma = sigma_rel * SampleSize(s);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (Vec3& p : s.points) p += sigma * Vec3(gauss(rng), gauss(rng), gauss(rng));
  for (Vec3& n : s.normals) {
    n = (n + normal_sigma * Vec3(gauss(rng), gauss(rng), gauss(rng))).normalized();
  }
  return s;
}

FitSample Transformed(FitSample s, double scale, const Pose& pose) {
  for (Vec3& p : s.points) p = pose.Point(scale * p);
  for (Vec3& n : s.normals) n = pose.Dir(n);
  return s;
}

// ---------------------------------------------------------------------------
// Fitting helpers.

PrimitiveFit Fit(const FitSample& s, PrimitiveType type, const FitOptions& options = {}) {
  absl::StatusOr<PrimitiveFit> fit = FitPrimitive(s, type, options);
  EXPECT_THAT(fit, IsOk()) << PrimitiveTypeName(type);
  if (!fit.ok()) return PrimitiveFit{};
  EXPECT_EQ(fit->type, type);
  return *fit;
}

template <typename T>
T ParamsOf(const PrimitiveFit& fit) {
  const T* p = std::get_if<T>(&fit.params);
  EXPECT_NE(p, nullptr);
  return p ? *p : T{};
}

double LineDistance(const Vec3& point, const Vec3& line_point, const Vec3& line_dir) {
  const Vec3 d = point - line_point;
  return (d - d.dot(line_dir) * line_dir).norm();
}
double AxisAngle(const Vec3& a, const Vec3& b) {  // undirected
  return std::acos(std::min(1.0, std::abs(a.normalized().dot(b.normalized()))));
}
double DirAngle(const Vec3& a, const Vec3& b) {  // directed
  return std::acos(std::max(-1.0, std::min(1.0, a.normalized().dot(b.normalized()))));
}

// Truths in sample coordinates.
struct CylinderTruth {
  Vec3 point, dir;
  double radius;
};
struct ConeTruth {
  Vec3 apex, dir;
  double half_angle;
};
struct TorusTruth {
  Vec3 center, dir;
  double major, minor;
};

// Parameter errors, relative to the sample size (positions) or the radius.
struct CylinderError {
  double angle, position, radius;  // rad, / size, relative
};
CylinderError Compare(const CylinderParams& p, const CylinderTruth& t, double size) {
  return {AxisAngle(p.axis_dir, t.dir), LineDistance(p.axis_point, t.point, t.dir) / size,
          std::abs(p.radius - t.radius) / t.radius};
}
struct ConeError {
  double angle, apex, half_angle;  // rad, / size, rad
};
ConeError Compare(const ConeParams& p, const ConeTruth& t, double size) {
  return {DirAngle(p.axis_dir, t.dir), (p.apex - t.apex).norm() / size,
          std::abs(p.half_angle - t.half_angle)};
}
struct TorusError {
  double angle, center, major, minor;  // rad, / size, relative, relative
};
TorusError Compare(const TorusParams& p, const TorusTruth& t, double size) {
  return {AxisAngle(p.axis_dir, t.dir), (p.center - t.center).norm() / size,
          std::abs(p.major_radius - t.major) / t.major,
          std::abs(p.minor_radius - t.minor) / t.minor};
}

// Noise-free samples: parameters to 1e-6 relative (they come out near 1e-12).
constexpr double kExact = 1e-6;
// Noise: positions sigma = 1e-3 x sample size, normals ~0.01 rad.
constexpr double kNoise = 1e-3;
constexpr double kNormalNoise = 0.01;

// The samples of the tests, in sample coordinates via GenericPose().
struct Case {
  std::string name;
  FitSample sample;
  PrimitiveType type;
};

FitSample CylinderStrip() {  // 45 deg sector, r = 3, 10 long, 5 points across
  return CylinderSample(3, 10, 45 * kDeg, 5, 21, GenericPose());
}
CylinderTruth CylinderTruthOf(double radius) {
  const Pose pose = GenericPose();
  return {pose.Point(Vec3::Zero()), pose.Dir(Vec3::UnitZ()), radius};
}
FitSample TorusStrip() {  // 60 deg around the axis x 90 deg of the tube
  return TorusSample(20, 5, 60 * kDeg, 0, 90 * kDeg, 31, 7, GenericPose());
}
TorusTruth TorusTruthOf(double major, double minor) {
  const Pose pose = GenericPose();
  return {pose.Point(Vec3::Zero()), pose.Dir(Vec3::UnitZ()), major, minor};
}
FitSample SphereCap() {  // polar angle up to 30 deg, r = 8
  return SphereSample(8, 30 * kDeg, 8, 24, GenericPose());
}
FitSample ConeStrip() {  // 60 deg sector of a 25 deg cone frustum
  return ConeSample(25 * kDeg, 6, 14, 60 * kDeg, 9, 15, GenericPose());
}
ConeTruth ConeTruthOf(double half_angle) {
  const Pose pose = GenericPose();
  return {pose.Point(Vec3::Zero()), pose.Dir(Vec3::UnitZ()), half_angle};
}

// ---------------------------------------------------------------------------
// Parameter recovery.

TEST(PrimitiveFitTest, PlaneFullAndNoisy) {
  const Pose pose = GenericPose();
  const FitSample sample = PlaneSample(20, 10, 21, 11, pose);
  const Vec3 normal = pose.Dir(Vec3::UnitZ());
  {
    const PrimitiveFit fit = Fit(sample, PrimitiveType::kPlane);
    const PlaneParams p = ParamsOf<PlaneParams>(fit);
    EXPECT_NEAR(DirAngle(p.normal, normal), 0, 1e-12);  // oriented along the normals
    EXPECT_NEAR((p.point - pose.Point(Vec3(10, 5, 0))).norm(), 0, 1e-9);
    EXPECT_LT(fit.rms, 1e-12);
    EXPECT_TRUE(fit.converged);
    EXPECT_FALSE(fit.inward);
  }
  {
    const FitSample noisy = Noisy(sample, kNoise, kNormalNoise, 1);
    const double size = SampleSize(sample);
    const PrimitiveFit fit = Fit(noisy, PrimitiveType::kPlane);
    const PlaneParams p = ParamsOf<PlaneParams>(fit);
    EXPECT_LT(DirAngle(p.normal, normal), 5e-4);  // ~3 standard errors
    EXPECT_LT(std::abs((p.point - pose.Point(Vec3(10, 5, 0))).dot(normal)), 2e-4 * size);
    EXPECT_NEAR(fit.rms / (kNoise * size), 1.0, 0.15);  // the noise along the normal
  }
}

TEST(PrimitiveFitTest, SphereFullAndCap) {
  const Pose pose = GenericPose();
  const Vec3 center = pose.Point(Vec3::Zero());
  for (double cap : {180 * kDeg, 30 * kDeg}) {
    SCOPED_TRACE(cap / kDeg);
    const FitSample sample = SphereSample(8, cap, cap > kPi / 2 ? 16 : 8, 24, pose);
    const double size = SampleSize(sample);
    const PrimitiveFit fit = Fit(sample, PrimitiveType::kSphere);
    const SphereParams p = ParamsOf<SphereParams>(fit);
    EXPECT_NEAR(p.radius / 8, 1, kExact);
    EXPECT_LT((p.center - center).norm() / size, kExact);
    EXPECT_LT(fit.rms / size, 1e-9);
    EXPECT_TRUE(fit.converged);
    EXPECT_FALSE(fit.inward);

    const PrimitiveFit noisy = Fit(Noisy(sample, kNoise, kNormalNoise, 2), PrimitiveType::kSphere);
    const SphereParams q = ParamsOf<SphereParams>(noisy);
    // A 30 deg cap (sagitta 0.13 r) pins the radius less well than a sphere.
    // (Worst over 40 noise seeds: 3.5e-4 and 1.3e-3.)
    const double tol = cap > kPi / 2 ? 1e-3 : 3e-3;
    EXPECT_NEAR(q.radius / 8, 1, tol);
    EXPECT_LT((q.center - center).norm() / 8, tol);
  }
}

TEST(PrimitiveFitTest, CylinderFullTurnAndNarrowStrip) {
  const CylinderTruth truth = CylinderTruthOf(3);
  struct Sub {
    FitSample sample;
    double noisy_tol;
  };
  // Noisy tolerances: about twice the worst error over 40 noise seeds
  // (radius: 1.2e-4, 8.2e-3, 1.9e-2 relative).
  const std::vector<Sub> subs = {
      {CylinderSample(3, 10, 2 * kPi, 48, 21, GenericPose()), 4e-4},
      {CylinderStrip(), 2e-2},
      // A fillet strip only 3 triangles (4 points) wide over 30 degrees.
      {CylinderSample(3, 10, 30 * kDeg, 4, 21, GenericPose()), 4e-2},
  };
  for (const Sub& sub : subs) {
    const double size = SampleSize(sub.sample);
    const PrimitiveFit fit = Fit(sub.sample, PrimitiveType::kCylinder);
    const CylinderError e = Compare(ParamsOf<CylinderParams>(fit), truth, size);
    EXPECT_LT(e.angle, kExact);
    EXPECT_LT(e.position, kExact);
    EXPECT_LT(e.radius, kExact);
    EXPECT_LT(fit.rms / size, 1e-9);
    EXPECT_TRUE(fit.converged);
    EXPECT_FALSE(fit.inward);

    const PrimitiveFit noisy =
        Fit(Noisy(sub.sample, kNoise, kNormalNoise, 3), PrimitiveType::kCylinder);
    const CylinderError n = Compare(ParamsOf<CylinderParams>(noisy), truth, size);
    EXPECT_LT(n.radius, sub.noisy_tol);
    EXPECT_LT(n.angle, sub.noisy_tol);
    EXPECT_LT(n.position, sub.noisy_tol * truth.radius / size);
  }
}

TEST(PrimitiveFitTest, ConeFullFrustumAndSector) {
  const ConeTruth truth = ConeTruthOf(25 * kDeg);
  const std::vector<FitSample> samples = {
      ConeSample(25 * kDeg, 6, 14, 2 * kPi, 48, 15, GenericPose()), ConeStrip()};
  // Noisy: about twice the worst over 40 noise seeds (axis, half angle:
  // 3.4e-4, 5.8e-3 rad; apex: 7.8e-4, 4.9e-2 x size).
  const std::vector<double> noisy_tol = {8e-4, 1.2e-2};
  const std::vector<double> apex_tol = {2e-3, 0.1};
  for (size_t k = 0; k < samples.size(); ++k) {
    SCOPED_TRACE(k);
    const double size = SampleSize(samples[k]);
    const PrimitiveFit fit = Fit(samples[k], PrimitiveType::kCone);
    const ConeError e = Compare(ParamsOf<ConeParams>(fit), truth, size);
    EXPECT_LT(e.angle, kExact);  // directed: apex -> growing radius
    EXPECT_LT(e.apex, kExact);
    EXPECT_LT(e.half_angle, kExact);
    EXPECT_LT(fit.rms / size, 1e-9);
    EXPECT_TRUE(fit.converged);

    const PrimitiveFit noisy =
        Fit(Noisy(samples[k], kNoise, kNormalNoise, 4), PrimitiveType::kCone);
    const ConeError n = Compare(ParamsOf<ConeParams>(noisy), truth, size);
    EXPECT_LT(n.angle, noisy_tol[k]);
    EXPECT_LT(n.half_angle, noisy_tol[k]);
    EXPECT_LT(n.apex, apex_tol[k]);  // the apex is outside the sample
  }
}

TEST(PrimitiveFitTest, TorusFullAndTubeSector) {
  const TorusTruth truth = TorusTruthOf(20, 5);
  const std::vector<FitSample> samples = {
      TorusSample(20, 5, 2 * kPi, 0, 2 * kPi, 64, 24, GenericPose()), TorusStrip(),
      // A fillet 4 triangles wide: 30 deg of the tube over 60 deg of the axis.
      TorusSample(20, 5, 60 * kDeg, 10 * kDeg, 40 * kDeg, 31, 5, GenericPose())};
  // Noisy: about twice the worst over 40 noise seeds (2.6e-4, 2.6e-3; the
  // 4-point-wide fillet's minor radius 2.2e-2).
  const std::vector<double> noisy_tol = {5e-4, 5e-3, 5e-2};
  for (size_t k = 0; k < samples.size(); ++k) {
    SCOPED_TRACE(k);
    const double size = SampleSize(samples[k]);
    const PrimitiveFit fit = Fit(samples[k], PrimitiveType::kTorus);
    const TorusError e = Compare(ParamsOf<TorusParams>(fit), truth, size);
    EXPECT_LT(e.angle, kExact);
    EXPECT_LT(e.center, kExact);
    EXPECT_LT(e.major, kExact);
    EXPECT_LT(e.minor, kExact);
    EXPECT_LT(fit.rms / size, 1e-9);
    EXPECT_TRUE(fit.converged);
    EXPECT_FALSE(fit.inward);

    const PrimitiveFit noisy =
        Fit(Noisy(samples[k], kNoise, kNormalNoise, 5), PrimitiveType::kTorus);
    const TorusError n = Compare(ParamsOf<TorusParams>(noisy), truth, size);
    EXPECT_LT(n.angle, noisy_tol[k]);
    EXPECT_LT(n.center * size / truth.major, noisy_tol[k]);
    EXPECT_LT(n.major, noisy_tol[k]);
    EXPECT_LT(n.minor, noisy_tol[k]);
  }
}

TEST(PrimitiveFitTest, AreaWeightsAreHonouredAndZeroWeightPointsIgnored) {
  FitSample sample = CylinderStrip();
  sample.weights.assign(sample.points.size(), 1.0);
  for (size_t i = 0; i < sample.weights.size(); ++i) sample.weights[i] = 0.5 + (i % 7) * 0.25;
  // A far-off point of weight 0 must change nothing.
  sample.points.push_back(sample.points[0] + Vec3(50, 50, 50));
  sample.normals.push_back(Vec3::UnitX());
  sample.weights.push_back(0);
  const PrimitiveFit fit = Fit(sample, PrimitiveType::kCylinder);
  const CylinderError e =
      Compare(ParamsOf<CylinderParams>(fit), CylinderTruthOf(3), SampleSize(CylinderStrip()));
  EXPECT_LT(e.radius, kExact);
  EXPECT_LT(fit.max, 1e-9);
}

// ---------------------------------------------------------------------------
// Type competition.

double RmsOf(const std::vector<PrimitiveFit>& fits, PrimitiveType type) {
  for (const PrimitiveFit& f : fits) {
    if (f.type == type) return f.rms;
  }
  return std::numeric_limits<double>::infinity();  // did not fit
}

TEST(PrimitiveFitTest, RightTypeWinsOnRmsAmongAllFive) {
  const Pose pose = GenericPose();
  const std::vector<Case> cases = {
      {"plane", PlaneSample(20, 10, 21, 11, pose), PrimitiveType::kPlane},
      {"sphere cap", SphereCap(), PrimitiveType::kSphere},
      {"cylinder strip", CylinderStrip(), PrimitiveType::kCylinder},
      {"cone strip", ConeStrip(), PrimitiveType::kCone},
      {"torus strip", TorusStrip(), PrimitiveType::kTorus},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const double size = SampleSize(c.sample);
    absl::StatusOr<std::vector<PrimitiveFit>> fits = FitAllPrimitives(c.sample);
    ASSERT_THAT(fits, IsOk());
    ASSERT_FALSE(fits->empty());
    EXPECT_EQ(fits->front().type, c.type);
    EXPECT_LT(fits->front().rms / size, 1e-9);
    for (size_t k = 1; k < fits->size(); ++k) {
      EXPECT_LE((*fits)[k - 1].rms, (*fits)[k].rms);  // sorted
      // Every other type misses by orders of magnitude (or does not fit).
      EXPECT_GT((*fits)[k].rms / size, 1e-5) << PrimitiveTypeName((*fits)[k].type);
    }
  }
  // The brief's specific margins.
  {
    const auto fits = FitAllPrimitives(CylinderStrip());
    ASSERT_THAT(fits, IsOk());
    EXPECT_GT(RmsOf(*fits, PrimitiveType::kPlane),
              1e6 * RmsOf(*fits, PrimitiveType::kCylinder) + 1e-3);
  }
  {
    const auto fits = FitAllPrimitives(TorusStrip());
    ASSERT_THAT(fits, IsOk());
    EXPECT_GT(RmsOf(*fits, PrimitiveType::kCylinder),
              1e6 * RmsOf(*fits, PrimitiveType::kTorus) + 1e-3);
  }
}

TEST(PrimitiveFitTest, SimplestAdequateFitPicksTheRightTypeInNoise) {
  const Pose pose = GenericPose();
  const std::vector<Case> cases = {
      {"plane", PlaneSample(20, 10, 21, 11, pose), PrimitiveType::kPlane},
      {"sphere cap", SphereCap(), PrimitiveType::kSphere},
      {"cylinder strip", CylinderStrip(), PrimitiveType::kCylinder},
      {"cylinder full", CylinderSample(3, 10, 2 * kPi, 48, 21, pose), PrimitiveType::kCylinder},
      {"cone strip", ConeStrip(), PrimitiveType::kCone},
      {"torus strip", TorusStrip(), PrimitiveType::kTorus},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const double size = SampleSize(c.sample);
    const auto fits = FitAllPrimitives(Noisy(c.sample, kNoise, kNormalNoise, 6));
    ASSERT_THAT(fits, IsOk());
    const PrimitiveFit* best = SimplestAdequateFit(*fits);
    ASSERT_NE(best, nullptr);
    EXPECT_EQ(best->type, c.type) << PrimitiveTypeName(best->type);
    // The right type fits to the noise (isotropic sigma: 1 per axis).
    EXPECT_NEAR(RmsOf(*fits, c.type) / (kNoise * size), 1.0, 0.2);
  }
  EXPECT_EQ(SimplestAdequateFit({}), nullptr);
}

// ---------------------------------------------------------------------------
// Degenerate cases of narrow strips and nested types.

// A strip of a torus 10 long along the tube (60 deg of an r = 3 tube): its
// tube-centre line bends by the sagitta L^2 / 8R over the strip. The noise
// below is sigma = 1e-3 x size = 3.1e-3.
FitSample LongTubeStrip(double major) {
  return TorusSample(major, 3, 10 / major, -30 * kDeg, 30 * kDeg, 21, 7, GenericPose());
}

TEST(PrimitiveFitTest, TorusStripWithLargeMajorRadiusIsStillATorusWithoutNoise) {
  for (double major : {500.0, 20000.0}) {
    SCOPED_TRACE(major);
    const FitSample sample = LongTubeStrip(major);
    const double size = SampleSize(sample);
    const PrimitiveFit torus = Fit(sample, PrimitiveType::kTorus);
    const TorusError e = Compare(ParamsOf<TorusParams>(torus), TorusTruthOf(major, 3), size);
    EXPECT_LT(e.major, kExact);
    EXPECT_LT(e.minor, kExact);
    EXPECT_LT(e.angle, kExact);
    // A cylinder along the tube misses by about a third of the sagitta.
    const PrimitiveFit cylinder = Fit(sample, PrimitiveType::kCylinder);
    const double sagitta = 10.0 * 10.0 / (8 * major);
    EXPECT_GT(cylinder.rms, 0.1 * sagitta);
    EXPECT_LT(cylinder.rms, 0.5 * sagitta);
    EXPECT_NEAR(ParamsOf<CylinderParams>(cylinder).radius / 3, 1, 1e-3);
  }
}

TEST(PrimitiveFitTest, TorusStripWithLargeMajorRadiusLooksLikeACylinderInNoise) {
  // R = 500: sagitta 0.025, 8 sigma: the torus is told apart.
  {
    const auto fits = FitAllPrimitives(Noisy(LongTubeStrip(500), kNoise, kNormalNoise, 7));
    ASSERT_THAT(fits, IsOk());
    const PrimitiveFit* best = SimplestAdequateFit(*fits);
    ASSERT_NE(best, nullptr);
    EXPECT_EQ(best->type, PrimitiveType::kTorus) << PrimitiveTypeName(best->type);
    EXPECT_GT(RmsOf(*fits, PrimitiveType::kCylinder), 1.5 * RmsOf(*fits, PrimitiveType::kTorus));
  }
  // R = 20000: sagitta 6.3e-4, 0.2 sigma: within the noise it is a cylinder
  // of the tube's radius along the tube.
  {
    const FitSample sample = LongTubeStrip(20000);
    const auto fits = FitAllPrimitives(Noisy(sample, kNoise, kNormalNoise, 7));
    ASSERT_THAT(fits, IsOk());
    const PrimitiveFit* best = SimplestAdequateFit(*fits);
    ASSERT_NE(best, nullptr);
    EXPECT_EQ(best->type, PrimitiveType::kCylinder) << PrimitiveTypeName(best->type);
    const CylinderParams c = ParamsOf<CylinderParams>(*best);
    EXPECT_NEAR(c.radius / 3, 1, 2e-2);
    // The tube's tangent at the strip's middle (u = L / 2R around z).
    const double u = 0.5 * 10 / 20000;
    EXPECT_LT(AxisAngle(c.axis_dir, GenericPose().Dir(Vec3(-std::sin(u), std::cos(u), 0))), 1e-2);
  }
}

TEST(PrimitiveFitTest, NestedLimitsAreReportedAsFailedPrecondition) {
  const Pose pose = GenericPose();
  const FitSample plane = PlaneSample(20, 10, 21, 11, pose);
  for (PrimitiveType type : {PrimitiveType::kSphere, PrimitiveType::kCylinder, PrimitiveType::kCone,
                             PrimitiveType::kTorus}) {
    SCOPED_TRACE(PrimitiveTypeName(type));
    EXPECT_THAT(FitPrimitive(plane, type),
                StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("plan")));
  }
  // A cylinder is a cone with half angle 0 and a torus with R = infinity.
  for (const FitSample& cylinder :
       {CylinderStrip(), CylinderSample(3, 10, 2 * kPi, 48, 21, pose)}) {
    EXPECT_THAT(FitPrimitive(cylinder, PrimitiveType::kCone),
                StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("cylinder")));
    EXPECT_THAT(FitPrimitive(cylinder, PrimitiveType::kTorus),
                StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("cylindrical")));
  }
  // A sphere is a torus with R = 0.
  for (const FitSample& sphere : {SphereCap(), SphereSample(8, kPi, 16, 24, pose)}) {
    EXPECT_THAT(FitPrimitive(sphere, PrimitiveType::kTorus),
                StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("sphere")));
  }
}

// ---------------------------------------------------------------------------
// Robustness, invariance, orientation.

TEST(PrimitiveFitTest, OutliersFromAnAdjoiningPlaneDoNotBendTheCylinder) {
  // A 90 deg fillet strip (r = 3, 10 long) and 5 % of its points from the
  // plane it runs into: tangent at the sector's end, up to 4 away from it,
  // normals of the plane.
  const Pose pose = GenericPose();
  FitSample sample = CylinderSample(3, 10, 90 * kDeg, 10, 21, pose);
  const size_t inliers = sample.points.size();
  const size_t outliers = inliers * 5 / 95 + 1;
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> along(0, 10), away(0.5, 4);
  // At phi = 90 deg the surface point is (0, 3, z), normal +y, tangent -x.
  for (size_t k = 0; k < outliers; ++k) {
    Add(&sample, pose, Vec3(-away(rng), 3, along(rng)), Vec3::UnitY());
  }
  const CylinderTruth truth = CylinderTruthOf(3);
  const double size = SampleSize(sample);
  const PrimitiveFit robust = Fit(sample, PrimitiveType::kCylinder);
  const CylinderError e = Compare(ParamsOf<CylinderParams>(robust), truth, size);
  EXPECT_LT(e.radius, 0.01);
  EXPECT_LT(e.angle, 0.01);
  // Least squares is bent by them (so the test can tell).
  FitOptions ls;
  ls.loss = RobustLoss::kLeastSquares;
  const PrimitiveFit plain = Fit(sample, PrimitiveType::kCylinder, ls);
  EXPECT_GT(Compare(ParamsOf<CylinderParams>(plain), truth, size).radius, 0.02);

  // Same with noise on everything.
  const PrimitiveFit noisy = Fit(Noisy(sample, kNoise, kNormalNoise, 9), PrimitiveType::kCylinder);
  EXPECT_LT(Compare(ParamsOf<CylinderParams>(noisy), truth, size).radius, 0.01);
}

TEST(PrimitiveFitTest, OutliersFromAnEndFaceDoNotBendAHole) {
  // A full-turn hole (inward normals) with 5 % of points from the end face
  // it opens into (normals along the axis).
  const Pose pose = GenericPose();
  FitSample sample = CylinderSample(3, 10, 2 * kPi, 36, 21, pose);
  for (Vec3& n : sample.normals) n = -n;
  const size_t outliers = sample.points.size() * 5 / 95 + 1;
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> angle(0, 2 * kPi), radius(3.2, 6);
  for (size_t k = 0; k < outliers; ++k) {
    const double a = angle(rng), r = radius(rng);
    Add(&sample, pose, Vec3(r * std::cos(a), r * std::sin(a), 10), Vec3::UnitZ());
  }
  const PrimitiveFit fit = Fit(sample, PrimitiveType::kCylinder);
  const CylinderError e =
      Compare(ParamsOf<CylinderParams>(fit), CylinderTruthOf(3), SampleSize(sample));
  EXPECT_LT(e.radius, 0.01);
  EXPECT_LT(e.angle, 0.01);
  EXPECT_TRUE(fit.inward);
}

TEST(PrimitiveFitTest, ResultsDoNotDependOnUnitsOrPose) {
  const Pose motion = [] {
    Pose p;
    p.rotation = Eigen::AngleAxisd(2.1, Vec3(-0.3, 0.9, 0.2).normalized()).toRotationMatrix();
    p.translation = Vec3(-400, 250, 1000);
    return p;
  }();
  const std::vector<Case> cases = {
      {"cylinder strip", Noisy(CylinderStrip(), kNoise, kNormalNoise, 11),
       PrimitiveType::kCylinder},
      {"torus strip", Noisy(TorusStrip(), kNoise, kNormalNoise, 12), PrimitiveType::kTorus},
      {"cone strip", Noisy(ConeStrip(), kNoise, kNormalNoise, 13), PrimitiveType::kCone},
      {"sphere cap", Noisy(SphereCap(), kNoise, kNormalNoise, 14), PrimitiveType::kSphere},
      {"plane", Noisy(PlaneSample(20, 10, 21, 11, GenericPose()), kNoise, kNormalNoise, 15),
       PrimitiveType::kPlane},
  };
  // Equal up to where the iterations stop (a reweighting round ends at a step
  // below 0.05 standard errors; the stopping round may differ by rounding),
  // so 1e-6 relative; measured differences are 1e-12 .. 2e-7.
  constexpr double kTol = 1e-6;
  for (const Case& c : cases) {
    const PrimitiveFit base = Fit(c.sample, c.type);
    const double size = SampleSize(c.sample);
    for (double scale : {1e-3, 1.0, 1e3}) {
      SCOPED_TRACE(c.name + " x" + std::to_string(scale));
      const Pose pose = scale == 1.0 ? motion : Pose{};
      const PrimitiveFit moved = Fit(Transformed(c.sample, scale, pose), c.type);
      EXPECT_NEAR(moved.rms / scale, base.rms, kTol * base.rms);
      EXPECT_NEAR(moved.max / scale, base.max, kTol * base.max);
      // Map the base fit into the moved frame and compare.
      auto point = [&](const Vec3& p) { return pose.Point(scale * p); };
      auto dir = [&](const Vec3& d) { return pose.Dir(d); };
      switch (c.type) {
        case PrimitiveType::kPlane: {
          const PlaneParams a = ParamsOf<PlaneParams>(base), b = ParamsOf<PlaneParams>(moved);
          EXPECT_LT(DirAngle(dir(a.normal), b.normal), kTol);
          EXPECT_LT((point(a.point) - b.point).norm() / (scale * size), kTol);
          break;
        }
        case PrimitiveType::kSphere: {
          const SphereParams a = ParamsOf<SphereParams>(base), b = ParamsOf<SphereParams>(moved);
          EXPECT_NEAR(b.radius / (scale * a.radius), 1, kTol);
          EXPECT_LT((point(a.center) - b.center).norm() / (scale * size), kTol);
          break;
        }
        case PrimitiveType::kCylinder: {
          const auto a = ParamsOf<CylinderParams>(base), b = ParamsOf<CylinderParams>(moved);
          EXPECT_NEAR(b.radius / (scale * a.radius), 1, kTol);
          EXPECT_LT(AxisAngle(dir(a.axis_dir), b.axis_dir), kTol);
          EXPECT_LT((point(a.axis_point) - b.axis_point).norm() / (scale * size), kTol);
          break;
        }
        case PrimitiveType::kCone: {
          const auto a = ParamsOf<ConeParams>(base), b = ParamsOf<ConeParams>(moved);
          EXPECT_NEAR(b.half_angle, a.half_angle, kTol);
          EXPECT_LT(DirAngle(dir(a.axis_dir), b.axis_dir), kTol);
          EXPECT_LT((point(a.apex) - b.apex).norm() / (scale * size), kTol);
          break;
        }
        case PrimitiveType::kTorus: {
          const auto a = ParamsOf<TorusParams>(base), b = ParamsOf<TorusParams>(moved);
          EXPECT_NEAR(b.major_radius / (scale * a.major_radius), 1, kTol);
          EXPECT_NEAR(b.minor_radius / (scale * a.minor_radius), 1, kTol);
          EXPECT_LT(AxisAngle(dir(a.axis_dir), b.axis_dir), kTol);
          EXPECT_LT((point(a.center) - b.center).norm() / (scale * size), kTol);
          break;
        }
      }
    }
  }
}

TEST(PrimitiveFitTest, InwardNormalsAreDetectedAndFollowed) {
  // A hole (full turn, normals towards the axis) and a concave torus fillet.
  const Pose pose = GenericPose();
  FitSample hole = CylinderSample(3, 10, 2 * kPi, 36, 11, pose);
  for (Vec3& n : hole.normals) n = -n;
  const PrimitiveFit fit = Fit(hole, PrimitiveType::kCylinder);
  EXPECT_TRUE(fit.inward);
  const auto cyl = ParamsOf<CylinderParams>(fit);
  for (size_t i = 0; i < hole.points.size(); i += 17) {
    EXPECT_NEAR(PrimitiveNormal(fit, hole.points[i]).dot(hole.normals[i]), 1, 1e-9);
  }
  EXPECT_NEAR(cyl.radius, 3, 1e-9);

  FitSample fillet = TorusStrip();
  for (Vec3& n : fillet.normals) n = -n;
  const PrimitiveFit torus = Fit(fillet, PrimitiveType::kTorus);
  EXPECT_TRUE(torus.inward);
  for (size_t i = 0; i < fillet.points.size(); i += 13) {
    EXPECT_NEAR(PrimitiveNormal(torus, fillet.points[i]).dot(fillet.normals[i]), 1, 1e-9);
  }
  // The cone's axis direction does not depend on the normals' orientation.
  FitSample cone = ConeStrip();
  for (Vec3& n : cone.normals) n = -n;
  const PrimitiveFit cone_fit = Fit(cone, PrimitiveType::kCone);
  EXPECT_TRUE(cone_fit.inward);
  EXPECT_LT(Compare(ParamsOf<ConeParams>(cone_fit), ConeTruthOf(25 * kDeg), SampleSize(cone)).angle,
            kExact);
}

// ---------------------------------------------------------------------------
// Distances and normals in closed form.

TEST(PrimitiveFitTest, DistanceAndNormalAreExact) {
  PrimitiveFit fit;
  fit.type = PrimitiveType::kCone;
  ConeParams cone;
  cone.apex = Vec3(1, 2, 3);
  cone.axis_dir = Vec3::UnitZ();
  cone.half_angle = 45 * kDeg;
  fit.params = cone;
  // On the nappe's generator at height 2: (1 + 2, 2, 5); 1 outward.
  const Vec3 on(3, 2, 5);
  const Vec3 out = Vec3(1, 0, -1).normalized();
  EXPECT_NEAR(PrimitiveDistance(fit, on), 0, 1e-12);
  EXPECT_NEAR(PrimitiveDistance(fit, on + 0.5 * out), 0.5, 1e-12);
  EXPECT_NEAR((PrimitiveNormal(fit, on + 0.5 * out) - out).norm(), 0, 1e-12);
  // Behind the apex (single nappe): the distance to the apex.
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(1, 2, -1)), 4, 1e-12);
  EXPECT_NEAR((PrimitiveNormal(fit, Vec3(1, 2, -1)) - Vec3(0, 0, -1)).norm(), 0, 1e-12);
  fit.inward = true;
  EXPECT_NEAR((PrimitiveNormal(fit, on) + out).norm(), 0, 1e-12);

  fit = PrimitiveFit{};
  fit.type = PrimitiveType::kTorus;
  TorusParams torus;
  torus.center = Vec3(0, 0, 1);
  torus.axis_dir = Vec3::UnitZ();
  torus.major_radius = 10;
  torus.minor_radius = 2;
  fit.params = torus;
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(13, 0, 1)), 1, 1e-12);      // outside
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(10.5, 0, 1)), 1.5, 1e-12);  // in the tube
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(0, 0, 1)), 8, 1e-12);       // the centre
  EXPECT_NEAR((PrimitiveNormal(fit, Vec3(0, 10, 4)) - Vec3::UnitZ()).norm(), 0, 1e-12);
  EXPECT_NEAR((PrimitiveNormal(fit, Vec3(7, 0, 1)) - Vec3(-1, 0, 0)).norm(), 0, 1e-12);
  // A spindle torus (R < r) measures to both meridian circles.
  torus.major_radius = 1;
  torus.minor_radius = 3;
  fit.params = torus;
  // At rho = 0.5 the near circle (centre rho = 1) is 2.5 away, the far one
  // (centre rho = -1, the outer "apple" at rho = 2) 1.5.
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(-0.5, 0, 1)), 1.5, 1e-12);
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(2, 0, 1)), 0, 1e-12);
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(0, 0, 1 + std::sqrt(8.0))), 0, 1e-12);  // apex

  fit = PrimitiveFit{};
  fit.type = PrimitiveType::kCylinder;
  CylinderParams cyl;
  cyl.axis_point = Vec3(1, 1, 0);
  cyl.axis_dir = Vec3::UnitZ();
  cyl.radius = 2;
  fit.params = cyl;
  EXPECT_NEAR(PrimitiveDistance(fit, Vec3(1, 4, 7)), 1, 1e-12);
  EXPECT_NEAR((PrimitiveNormal(fit, Vec3(1, 4, 7)) - Vec3::UnitY()).norm(), 0, 1e-12);
  const Vec3 on_axis = PrimitiveNormal(fit, Vec3(1, 1, 5));  // any radial unit vector
  EXPECT_NEAR(on_axis.norm(), 1, 1e-12);
  EXPECT_NEAR(on_axis.z(), 0, 1e-12);
}

TEST(PrimitiveFitTest, FittedSurfacePassesThroughTheSampleWithItsNormals) {
  for (const Case& c : std::vector<Case>{{"sphere", SphereCap(), PrimitiveType::kSphere},
                                         {"cylinder", CylinderStrip(), PrimitiveType::kCylinder},
                                         {"cone", ConeStrip(), PrimitiveType::kCone},
                                         {"torus", TorusStrip(), PrimitiveType::kTorus}}) {
    SCOPED_TRACE(c.name);
    const PrimitiveFit fit = Fit(c.sample, c.type);
    for (size_t i = 0; i < c.sample.points.size(); ++i) {
      ASSERT_LT(PrimitiveDistance(fit, c.sample.points[i]), 1e-9);
      ASSERT_NEAR(PrimitiveNormal(fit, c.sample.points[i]).dot(c.sample.normals[i]), 1, 1e-9);
    }
  }
}

// ---------------------------------------------------------------------------
// Large samples, iteration caps, samples without normals.

TEST(PrimitiveFitTest, LargeSamplesAreSubsampledThenPolished) {
  // 50k points of a noisy torus strip: the subsample-then-polish fit agrees
  // with the fit on every point, to well within the noise.
  const FitSample big = Noisy(TorusSample(20, 5, 60 * kDeg, 0, 90 * kDeg, 1000, 50, GenericPose()),
                              kNoise, kNormalNoise, 16);
  ASSERT_EQ(big.points.size(), 50000u);
  FitOptions all;
  all.max_subsample = 0;
  const TorusParams fast = ParamsOf<TorusParams>(Fit(big, PrimitiveType::kTorus));
  const TorusParams full = ParamsOf<TorusParams>(Fit(big, PrimitiveType::kTorus, all));
  // Over 16 noise seeds the full fit's standard deviation is 2.4e-3 (R) and
  // 3.0e-4 (r), and subsampling moved R by 2e-5 and r by 5e-6 rms (max 6e-5
  // and 1.1e-5): about 1 % of the statistical error.
  EXPECT_NEAR(fast.major_radius, full.major_radius, 2e-4);
  EXPECT_NEAR(fast.minor_radius, full.minor_radius, 3e-5);
  const TorusError e = Compare(fast, TorusTruthOf(20, 5), SampleSize(big));
  EXPECT_LT(e.major, 1e-3);
  EXPECT_LT(e.minor, 1e-3);
}

TEST(PrimitiveFitTest, IterationCapIsReported) {
  const FitSample sample = Noisy(TorusStrip(), kNoise, kNormalNoise, 17);
  const PrimitiveFit fit = Fit(sample, PrimitiveType::kTorus);
  EXPECT_TRUE(fit.converged);
  EXPECT_GT(fit.iterations, 0);
  FitOptions capped;
  capped.max_iterations = 1;
  capped.max_robust_rounds = 1;
  capped.loss = RobustLoss::kLeastSquares;
  const PrimitiveFit short_fit = Fit(sample, PrimitiveType::kTorus, capped);
  EXPECT_FALSE(short_fit.converged);
  EXPECT_LE(short_fit.iterations, 2);  // one screening step, one refinement step
}

TEST(PrimitiveFitTest, SamplesWithoutNormalsFitPlanesAndSpheres) {
  FitSample cap = SphereCap();
  cap.normals.clear();
  const PrimitiveFit sphere = Fit(cap, PrimitiveType::kSphere);
  EXPECT_NEAR(ParamsOf<SphereParams>(sphere).radius, 8, 8 * kExact);
  EXPECT_FALSE(sphere.inward);
  EXPECT_THAT(FitPrimitive(cap, PrimitiveType::kCylinder),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("normals")));
  const auto fits = FitAllPrimitives(cap);
  ASSERT_THAT(fits, IsOk());
  ASSERT_EQ(fits->size(), 2u);  // the plane and the sphere
  EXPECT_EQ(fits->front().type, PrimitiveType::kSphere);
  EXPECT_EQ((*fits)[1].type, PrimitiveType::kPlane);
}

// ---------------------------------------------------------------------------
// Bad input.

TEST(PrimitiveFitTest, TooFewPointsNamesTheCountEachTypeNeeds) {
  const std::vector<Case> cases = {
      {"plane", PlaneSample(20, 10, 21, 11, GenericPose()), PrimitiveType::kPlane},
      {"sphere", SphereCap(), PrimitiveType::kSphere},
      {"cylinder", CylinderStrip(), PrimitiveType::kCylinder},
      {"cone", ConeStrip(), PrimitiveType::kCone},
      {"torus", TorusStrip(), PrimitiveType::kTorus}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const int need = MinimumSamplePoints(c.type);
    EXPECT_EQ(need, 3 + static_cast<int>(c.type));
    // Points spread over the sample (a stride coprime to the grid rows).
    FitSample few;
    const size_t stride = c.sample.points.size() / need + 1;
    for (int i = 0; i < need - 1; ++i) {
      few.points.push_back(c.sample.points[i * stride]);
      few.normals.push_back(c.sample.normals[i * stride]);
    }
    EXPECT_THAT(FitPrimitive(few, c.type),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr(absl::StrCat("needs at least ", need))));
    // With exactly the minimum the noise-free sample is interpolated.
    few.points.push_back(c.sample.points.back());
    few.normals.push_back(c.sample.normals.back());
    const absl::StatusOr<PrimitiveFit> fit = FitPrimitive(few, c.type);
    ASSERT_THAT(fit, IsOk());
    EXPECT_LT(fit->rms / SampleSize(c.sample), 1e-9);
  }
}

TEST(PrimitiveFitTest, InvalidSamplesAreRejected) {
  const FitSample good = CylinderStrip();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  auto expect_invalid = [](const FitSample& s, const std::string& words) {
    for (PrimitiveType type : {PrimitiveType::kPlane, PrimitiveType::kCylinder}) {
      EXPECT_THAT(FitPrimitive(s, type),
                  StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(words)));
    }
    EXPECT_THAT(FitAllPrimitives(s),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(words)));
  };
  FitSample s = good;
  s.normals.pop_back();
  expect_invalid(s, "normals for");
  s = good;
  s.weights.assign(3, 1.0);
  expect_invalid(s, "weights for");
  s = good;
  s.points[5].y() = nan;
  expect_invalid(s, "point 5 is not finite");
  s = good;
  s.normals[6].x() = inf;
  expect_invalid(s, "normal 6 is not finite");
  s = good;
  s.normals[7].setZero();
  expect_invalid(s, "normal 7 has zero length");
  s = good;
  s.weights.assign(s.points.size(), 1.0);
  s.weights[8] = -1;
  expect_invalid(s, "weight 8");
  s = good;
  s.weights.assign(s.points.size(), 0.0);
  expect_invalid(s, "0 points of positive weight");
  s = good;
  for (size_t i = 0; i < s.points.size(); ++i)
    s.points[i] = Vec3(1, 2, 3) + 0.1 * i * Vec3(1, 1, 0);
  expect_invalid(s, "collinear");
  s = good;
  for (Vec3& p : s.points) p = Vec3(4, 5, 6);
  expect_invalid(s, "coincide");
}

TEST(PrimitiveFitTest, InvalidOptionsAreRejected) {
  const FitSample good = CylinderStrip();
  auto expect_invalid = [&](const FitOptions& o, const std::string& words) {
    EXPECT_THAT(FitPrimitive(good, PrimitiveType::kCylinder, o),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(words)));
    EXPECT_THAT(FitAllPrimitives(good, o),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(words)));
  };
  FitOptions o;
  o.tukey_c = 0;
  expect_invalid(o, "tukey_c");
  o = {};
  o.tolerance = std::numeric_limits<double>::quiet_NaN();
  expect_invalid(o, "tolerance");
  o = {};
  o.max_iterations = 0;
  expect_invalid(o, "max_iterations");
  o = {};
  o.max_subsample = 10;
  expect_invalid(o, "max_subsample");
  o = {};
  o.max_size_ratio = 0.5;
  expect_invalid(o, "max_size_ratio");
  o = {};
  o.min_torus_major_ratio = 1;
  expect_invalid(o, "min_torus_major_ratio");
}

}  // namespace
}  // namespace blendseg
