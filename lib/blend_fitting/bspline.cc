// bspline.cc: chord-length cubic B-spline interpolation (clamped with
// averaged knots for open curves, periodic for closed ones), de Boor
// evaluation and sampling. Conventions in bspline.h.
#include "blend_fitting/bspline.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>

#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

using Vec3 = Eigen::Vector3d;

constexpr int kDegree = 3;
// Consecutive points closer than this fraction of the polyline length are
// one point: they would give a repeated parameter and a singular system.
constexpr double kDuplicateTolerance = 1e-12;

bool IsValidCurve(const BSplineCurve& curve) {
  const int p = curve.degree;
  if (p < 1 || curve.control_points.size() < static_cast<size_t>(p) + 1) return false;
  if (curve.knots.size() != curve.control_points.size() + static_cast<size_t>(p) + 1) {
    return false;
  }
  if (!std::is_sorted(curve.knots.begin(), curve.knots.end())) return false;
  // The domain must not be empty.
  return curve.knots[p] < curve.knots[curve.control_points.size()];
}

// FindSpan is the index s in [degree, n - 1] (n control points) with
// knots[s] <= u < knots[s + 1]; at the domain end it is the last non-empty
// span. u must lie in the domain.
int FindSpan(const std::vector<double>& knots, int degree, int n, double u) {
  const auto first = knots.begin() + degree;
  const auto last = knots.begin() + n;  // knots[n] is the domain end
  int s = static_cast<int>(std::upper_bound(first, last, u) - knots.begin()) - 1;
  s = std::clamp(s, degree, n - 1);
  while (s > degree && knots[s] >= knots[s + 1]) --s;  // skip empty end spans
  return s;
}

// DeBoor evaluates the curve at u in span s.
Vec3 DeBoor(const BSplineCurve& curve, int s, double u) {
  const int p = curve.degree;
  std::vector<Vec3> d(curve.control_points.begin() + (s - p),
                      curve.control_points.begin() + (s + 1));
  for (int r = 1; r <= p; ++r) {
    for (int j = p; j >= r; --j) {
      const double lo = curve.knots[j + s - p];
      const double hi = curve.knots[j + 1 + s - r];
      const double alpha = hi > lo ? (u - lo) / (hi - lo) : 0.0;
      d[j] = (1 - alpha) * d[j - 1] + alpha * d[j];
    }
  }
  return d[p];
}

// CubicBasis gives the four cubic basis functions N_{s-3..s} that are
// non-zero at u in span s of `knots` (Piegl & Tiller, algorithm A2.2).
std::array<double, 4> CubicBasis(const std::vector<double>& knots, int s, double u) {
  std::array<double, 4> n{1, 0, 0, 0};
  std::array<double, 4> left{}, right{};
  for (int j = 1; j <= kDegree; ++j) {
    left[j] = u - knots[s + 1 - j];
    right[j] = knots[s + j] - u;
    double saved = 0;
    for (int r = 0; r < j; ++r) {
      const double temp = n[r] / (right[r + 1] + left[j - r]);
      n[r] = saved + right[r + 1] * temp;
      saved = left[j - r] * temp;
    }
    n[j] = saved;
  }
  return n;
}

// Solve returns the control points X of A X = Q (one row per point).
absl::StatusOr<std::vector<Vec3>> Solve(const Eigen::SparseMatrix<double>& a,
                                        const std::vector<Vec3>& q) {
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(a);
  if (lu.info() != Eigen::Success) {
    return absl::InternalError(
        absl::StrCat("B-spline interpolation system with ", q.size(), " points is singular"));
  }
  Eigen::MatrixX3d rhs(static_cast<Eigen::Index>(q.size()), 3);
  for (size_t i = 0; i < q.size(); ++i) rhs.row(static_cast<Eigen::Index>(i)) = q[i].transpose();
  const Eigen::MatrixX3d x = lu.solve(rhs);
  if (lu.info() != Eigen::Success || !x.allFinite()) {
    return absl::InternalError("B-spline interpolation solve failed");
  }
  std::vector<Vec3> out(q.size());
  for (size_t i = 0; i < q.size(); ++i) out[i] = x.row(static_cast<Eigen::Index>(i)).transpose();
  return out;
}

// BezierCurve is the single cubic segment with the given control points.
BSplineCurve BezierCurve(const Vec3& c0, const Vec3& c1, const Vec3& c2, const Vec3& c3) {
  BSplineCurve curve;
  curve.degree = kDegree;
  curve.knots = {0, 0, 0, 0, 1, 1, 1, 1};
  curve.control_points = {c0, c1, c2, c3};
  return curve;
}

// Open curve through q (size >= 2) at chord-length parameters t.
absl::StatusOr<BSplineCurve> InterpolateOpen(const std::vector<Vec3>& q,
                                             const std::vector<double>& t) {
  const size_t m = q.size();
  if (m == 2) return BezierCurve(q[0], (2 * q[0] + q[1]) / 3, (q[0] + 2 * q[1]) / 3, q[1]);
  if (m == 3) {
    // The quadratic Bezier through q at t[1], degree-elevated.
    const double s = t[1];
    const Vec3 b1 = (q[1] - (1 - s) * (1 - s) * q[0] - s * s * q[2]) / (2 * s * (1 - s));
    return BezierCurve(q[0], (q[0] + 2 * b1) / 3, (2 * b1 + q[2]) / 3, q[2]);
  }
  BSplineCurve curve;
  curve.degree = kDegree;
  curve.knots.assign(m + kDegree + 1, 0.0);
  for (size_t j = 1; j + kDegree < m; ++j) {
    curve.knots[j + kDegree] = (t[j] + t[j + 1] + t[j + 2]) / kDegree;
  }
  std::fill(curve.knots.end() - (kDegree + 1), curve.knots.end(), 1.0);

  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(4 * m);
  for (size_t i = 0; i < m; ++i) {
    if (i == 0 || i + 1 == m) {  // clamped ends interpolate their control point
      entries.emplace_back(static_cast<int>(i), static_cast<int>(i), 1.0);
      continue;
    }
    const int s = FindSpan(curve.knots, kDegree, static_cast<int>(m), t[i]);
    const std::array<double, 4> n = CubicBasis(curve.knots, s, t[i]);
    for (int k = 0; k <= kDegree; ++k) {
      if (n[k] != 0) entries.emplace_back(static_cast<int>(i), s - kDegree + k, n[k]);
    }
  }
  const int size = static_cast<int>(m);
  Eigen::SparseMatrix<double> a(size, size);
  a.setFromTriplets(entries.begin(), entries.end());
  auto control = Solve(a, q);
  if (!control.ok()) return control.status();
  curve.control_points = *std::move(control);
  curve.control_points.front() = q.front();  // exact ends
  curve.control_points.back() = q.back();
  return curve;
}

// Closed curve through q (size >= 2); t has q.size() + 1 entries, the last
// being the seam 1.
absl::StatusOr<BSplineCurve> InterpolateClosed(const std::vector<Vec3>& q,
                                               const std::vector<double>& t) {
  const int m = static_cast<int>(q.size());
  // Periodic parameter t_j for any j.
  auto periodic = [&](int j) {
    const int wraps = (j >= 0 ? j / m : -((-j + m - 1) / m));
    return t[static_cast<size_t>(j - wraps * m)] + wraps;
  };
  BSplineCurve curve;
  curve.degree = kDegree;
  curve.knots.resize(static_cast<size_t>(m) + 2 * kDegree + 1);
  for (int i = 0; i < static_cast<int>(curve.knots.size()); ++i) {
    curve.knots[i] = periodic(i - kDegree);
  }
  // Row j: the curve at t_j = knots[j + 3] (span j + 3, where N_{j+3} is 0)
  // is N_j P_j + N_{j+1} P_{j+1} + N_{j+2} P_{j+2}, indices taken mod m.
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(3 * static_cast<size_t>(m));
  for (int j = 0; j < m; ++j) {
    const std::array<double, 4> n = CubicBasis(curve.knots, j + kDegree, t[j]);
    for (int k = 0; k < kDegree; ++k) entries.emplace_back(j, (j + k) % m, n[k]);
  }
  Eigen::SparseMatrix<double> a(m, m);
  a.setFromTriplets(entries.begin(), entries.end());  // sums repeated entries (m < 3)
  auto control = Solve(a, q);
  if (!control.ok()) return control.status();
  curve.control_points = *std::move(control);
  for (int k = 0; k < kDegree; ++k) curve.control_points.push_back(curve.control_points[k]);
  return curve;
}

}  // namespace

absl::StatusOr<BSplineCurve> InterpolateCubicBSpline(const std::vector<Vec3>& points, bool closed) {
  if (points.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("a B-spline needs at least 2 points to interpolate, got ", points.size()));
  }
  double length = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("B-spline point ", i, " has a non-finite coordinate"));
    }
    if (i > 0) length += (points[i] - points[i - 1]).norm();
  }
  if (closed) length += (points.front() - points.back()).norm();
  if (!(length > 0) || !std::isfinite(length)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "all ", points.size(), " B-spline points coincide (or their extent overflows)"));
  }
  const double tolerance = kDuplicateTolerance * length;
  std::vector<Vec3> q;
  q.reserve(points.size());
  for (const Vec3& p : points) {
    if (q.empty() || (p - q.back()).norm() > tolerance) q.push_back(p);
  }
  if (closed && q.size() > 1 && (q.front() - q.back()).norm() <= tolerance) q.pop_back();
  if (q.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("all ", points.size(), " B-spline points coincide"));
  }

  // Chord-length parameters normalised to [0, 1]; closed curves include the
  // closing chord, so t has one more entry (the seam).
  const size_t count = closed ? q.size() + 1 : q.size();
  std::vector<double> t(count, 0.0);
  for (size_t i = 1; i < count; ++i) {
    t[i] = t[i - 1] + (q[i % q.size()] - q[i - 1]).norm();
  }
  const double total = t.back();
  for (double& v : t) v /= total;
  t.back() = 1.0;
  return closed ? InterpolateClosed(q, t) : InterpolateOpen(q, t);
}

Vec3 EvaluateBSpline(const BSplineCurve& curve, double u) {
  if (!IsValidCurve(curve)) return Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  const double lo = curve.knots[curve.degree];
  const double hi = curve.knots[curve.control_points.size()];
  u = std::isnan(u) ? lo : std::clamp(u, lo, hi);
  return DeBoor(
      curve, FindSpan(curve.knots, curve.degree, static_cast<int>(curve.control_points.size()), u),
      u);
}

std::vector<Vec3> SampleBSpline(const BSplineCurve& curve, double max_spacing) {
  std::vector<Vec3> samples;
  if (!(max_spacing > 0) || !std::isfinite(max_spacing) || !IsValidCurve(curve)) return samples;
  const int p = curve.degree;
  const int n = static_cast<int>(curve.control_points.size());
  // Control points of the derivative: Q_i = p (P_{i+1} - P_i) / (u_{i+p+1} - u_{i+1});
  // span s uses Q_{s-p} .. Q_{s-1}, and |C'| is at most their largest norm.
  std::vector<double> speed(static_cast<size_t>(n - 1), 0.0);
  for (int i = 0; i + 1 < n; ++i) {
    const double du = curve.knots[i + p + 1] - curve.knots[i + 1];
    if (du > 0) {
      speed[i] = p * (curve.control_points[i + 1] - curve.control_points[i]).norm() / du;
    }
  }
  double extent = 0;
  for (const Vec3& c : curve.control_points) {
    extent = std::max(extent, (c - curve.control_points.front()).norm());
  }
  for (int s = p; s < n; ++s) {
    const double a = curve.knots[s], b = curve.knots[s + 1];
    if (!(b > a)) continue;
    double bound = 0;
    for (int i = s - p; i < s; ++i) bound = std::max(bound, speed[i]);
    // The small factor absorbs rounding in the chord <= arclength <= bound step.
    const double steps = std::ceil(bound * (b - a) / max_spacing * (1 + 1e-9));
    const size_t k = static_cast<size_t>(std::clamp(steps, 1.0, 1e9));
    if (samples.empty()) samples.push_back(DeBoor(curve, s, a));
    for (size_t i = 1; i <= k; ++i) {
      const double u = i == k ? b : a + (b - a) * static_cast<double>(i) / static_cast<double>(k);
      samples.push_back(DeBoor(curve, s, u));
    }
  }
  if (samples.size() > 2 && (samples.back() - samples.front()).norm() <= 1e-12 * extent) {
    samples.pop_back();
  }
  return samples;
}

}  // namespace blendseg
