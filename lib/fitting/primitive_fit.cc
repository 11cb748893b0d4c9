#include "fitting/primitive_fit.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace blendseg {
namespace {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

constexpr double kHalfPi = 1.57079632679489661923;

// ---------------------------------------------------------------------------
// Closed-form distances and outward normals (any frame).

double Distance(const PlaneParams& s, const Vec3& p) {
  return std::abs((p - s.point).dot(s.normal));
}
double Distance(const SphereParams& s, const Vec3& p) {
  return std::abs((p - s.center).norm() - s.radius);
}
double Distance(const CylinderParams& s, const Vec3& p) {
  const Vec3 x = p - s.axis_point;
  return std::abs((x - x.dot(s.axis_dir) * s.axis_dir).norm() - s.radius);
}
double Distance(const ConeParams& s, const Vec3& p) {
  const Vec3 x = p - s.apex;
  const double h = x.dot(s.axis_dir);
  const double rho = (x - h * s.axis_dir).norm();
  const double c = std::cos(s.half_angle), sn = std::sin(s.half_angle);
  // Foot on the generator ray iff its parameter is >= 0, else the apex.
  if (h * c + rho * sn >= 0) return std::abs(rho * c - h * sn);
  return x.norm();
}
double Distance(const TorusParams& s, const Vec3& p) {
  const Vec3 x = p - s.center;
  const double h = x.dot(s.axis_dir);
  const double rho = (x - h * s.axis_dir).norm();
  const double near =
      std::sqrt((rho - s.major_radius) * (rho - s.major_radius) + h * h) - s.minor_radius;
  const double far =
      std::sqrt((rho + s.major_radius) * (rho + s.major_radius) + h * h) - s.minor_radius;
  return std::min(std::abs(near), std::abs(far));
}

// Unit radial direction of x about axis a, or an arbitrary orthogonal one.
Vec3 RadialDir(const Vec3& x, const Vec3& a) {
  const Vec3 g = x - x.dot(a) * a;
  const double n = g.norm();
  if (n > 0 && std::isfinite(n)) return g / n;
  return a.unitOrthogonal();
}

Vec3 OutwardNormal(const PlaneParams& s, const Vec3&) { return s.normal; }
Vec3 OutwardNormal(const SphereParams& s, const Vec3& p) {
  const Vec3 d = p - s.center;
  const double n = d.norm();
  return n > 0 ? Vec3(d / n) : Vec3::UnitZ();
}
Vec3 OutwardNormal(const CylinderParams& s, const Vec3& p) {
  return RadialDir(p - s.axis_point, s.axis_dir);
}
Vec3 OutwardNormal(const ConeParams& s, const Vec3& p) {
  const Vec3 x = p - s.apex;
  const double h = x.dot(s.axis_dir);
  const Vec3 g = RadialDir(x, s.axis_dir);
  const double rho = (x - h * s.axis_dir).norm();
  const double c = std::cos(s.half_angle), sn = std::sin(s.half_angle);
  if (h * c + rho * sn >= 0) return c * g - sn * s.axis_dir;
  const double n = x.norm();
  return n > 0 ? Vec3(x / n) : Vec3(-s.axis_dir);
}
Vec3 OutwardNormal(const TorusParams& s, const Vec3& p) {
  const Vec3 x = p - s.center;
  const double h = x.dot(s.axis_dir);
  const Vec3 g = RadialDir(x, s.axis_dir);
  const double rho = (x - h * s.axis_dir).norm();
  const double near = std::sqrt((rho - s.major_radius) * (rho - s.major_radius) + h * h);
  const double far = std::sqrt((rho + s.major_radius) * (rho + s.major_radius) + h * h);
  Vec3 e;
  if (std::abs(near - s.minor_radius) <= std::abs(far - s.minor_radius)) {
    e = (rho - s.major_radius) * g + h * s.axis_dir;
  } else {
    e = (rho + s.major_radius) * g + h * s.axis_dir;
  }
  const double n = e.norm();
  return n > 0 ? Vec3(e / n) : g;
}

// Canonical sign of an undirected axis: largest-magnitude component > 0.
Vec3 CanonicalAxis(const Vec3& a) {
  int i = 0;
  a.cwiseAbs().maxCoeff(&i);
  return a(i) < 0 ? Vec3(-a) : a;
}

// ---------------------------------------------------------------------------
// The sample in the local frame.

struct LocalSample {
  std::vector<Vec3> q;    // (p - centroid) / scale
  std::vector<Vec3> n;    // unit, empty when the sample has none
  std::vector<double> w;  // > 0, mean 1
  size_t size() const { return q.size(); }
  bool has_normals() const { return !n.empty(); }
};

struct Prepared {
  Vec3 centroid = Vec3::Zero();
  double scale = 1;
  double extent = 0;  // max |q| over the full sample (local units)
  LocalSample full;
  LocalSample sub;                  // used only when subsampled
  std::vector<uint32_t> sub_index;  // full-sample index of each sub point
  bool subsampled = false;
  const LocalSample& fit_set() const { return subsampled ? sub : full; }
};

absl::Status ValidateOptions(const FitOptions& o) {
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  if (!positive(o.huber_k) || !positive(o.tukey_c)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "FitOptions: huber_k ", o.huber_k, " and tukey_c ", o.tukey_c, " must be finite and > 0"));
  }
  if (!positive(o.tolerance)) {
    return absl::InvalidArgumentError(
        absl::StrCat("FitOptions: tolerance ", o.tolerance, " must be finite and > 0"));
  }
  if (o.max_iterations < 1 || o.max_robust_rounds < 1) {
    return absl::InvalidArgumentError(absl::StrCat("FitOptions: max_iterations ", o.max_iterations,
                                                   " and max_robust_rounds ", o.max_robust_rounds,
                                                   " must be >= 1"));
  }
  if (o.max_subsample < 0 || (o.max_subsample > 0 && o.max_subsample < 64)) {
    return absl::InvalidArgumentError(
        absl::StrCat("FitOptions: max_subsample ", o.max_subsample, " must be 0 (none) or >= 64"));
  }
  if (!(std::isfinite(o.max_size_ratio) && o.max_size_ratio > 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("FitOptions: max_size_ratio ", o.max_size_ratio, " must be > 1"));
  }
  if (!(o.min_torus_major_ratio >= 0 && o.min_torus_major_ratio < 1)) {
    return absl::InvalidArgumentError(absl::StrCat("FitOptions: min_torus_major_ratio ",
                                                   o.min_torus_major_ratio, " must be in [0, 1)"));
  }
  return absl::OkStatus();
}

absl::Status ValidateAndPrepare(const FitSample& sample, const FitOptions& options, Prepared* out) {
  if (absl::Status st = ValidateOptions(options); !st.ok()) return st;
  const size_t n = sample.points.size();
  if (!sample.normals.empty() && sample.normals.size() != n) {
    return absl::InvalidArgumentError(absl::StrCat("the sample has ", sample.normals.size(),
                                                   " normals for ", n,
                                                   " points (need none or one per point)"));
  }
  if (!sample.weights.empty() && sample.weights.size() != n) {
    return absl::InvalidArgumentError(absl::StrCat("the sample has ", sample.weights.size(),
                                                   " weights for ", n,
                                                   " points (need none or one per point)"));
  }
  const bool has_normals = !sample.normals.empty();
  LocalSample& full = out->full;
  full.q.reserve(n);
  full.w.reserve(n);
  if (has_normals) full.n.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    if (!sample.points[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("point ", i, " is not finite"));
    }
    const double w = sample.weights.empty() ? 1.0 : sample.weights[i];
    if (!std::isfinite(w) || w < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("weight ", i, " is ", w, " (need finite and >= 0)"));
    }
    Vec3 normal = Vec3::Zero();
    if (has_normals) {
      normal = sample.normals[i];
      if (!normal.allFinite()) {
        return absl::InvalidArgumentError(absl::StrCat("normal ", i, " is not finite"));
      }
      const double len = normal.norm();
      if (!(len > 0) || !std::isfinite(len)) {
        return absl::InvalidArgumentError(absl::StrCat("normal ", i, " has zero length"));
      }
      normal /= len;
    }
    if (w == 0) continue;
    full.q.push_back(sample.points[i]);
    full.w.push_back(w);
    if (has_normals) full.n.push_back(normal);
  }
  const size_t m = full.q.size();
  if (m < 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the sample has ", m, " points of positive weight; a plane needs at least 3 (a ",
        "sphere 4, a cylinder 5, a cone 6, a torus 7)"));
  }
  // Weighted centroid and RMS radius; shifted by the first point first so
  // that far-from-origin samples keep their precision.
  const Vec3 origin = full.q[0];
  double wsum = 0;
  Vec3 mean = Vec3::Zero();
  for (size_t i = 0; i < m; ++i) {
    wsum += full.w[i];
    mean += full.w[i] * (full.q[i] - origin);
  }
  mean /= wsum;
  const Vec3 centroid = origin + mean;
  double var = 0;
  for (size_t i = 0; i < m; ++i) var += full.w[i] * (full.q[i] - centroid).squaredNorm();
  const double scale = std::sqrt(var / wsum);
  // (Relative to the position: what rounding leaves of coincident points.)
  if (!(scale > 0) || !std::isfinite(scale) || scale <= 1e-14 * centroid.cwiseAbs().maxCoeff()) {
    return absl::InvalidArgumentError("all points of the sample coincide");
  }
  const double mean_w = wsum / static_cast<double>(m);
  Mat3 cov = Mat3::Zero();
  for (size_t i = 0; i < m; ++i) {
    full.q[i] = (full.q[i] - centroid) / scale;
    full.w[i] /= mean_w;
    out->extent = std::max(out->extent, full.q[i].norm());
    cov.noalias() += full.w[i] * full.q[i] * full.q[i].transpose();
  }
  cov /= static_cast<double>(m);  // trace 1
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(cov, Eigen::EigenvaluesOnly);
  if (!(es.eigenvalues()(1) > 1e-12)) {
    return absl::InvalidArgumentError(
        "the sample's points are collinear: no surface is determined");
  }
  out->centroid = centroid;
  out->scale = scale;

  // Deterministic stratified subsample: one point per stratum of indices, at
  // a pseudo-random offset (a fixed stride could alias with grid rows).
  const size_t cap = options.max_subsample > 0 ? static_cast<size_t>(options.max_subsample) : 0;
  out->subsampled = cap > 0 && m > cap;
  if (out->subsampled) {
    std::mt19937_64 rng(0x5eedb1e5dULL);
    LocalSample& sub = out->sub;
    sub.q.reserve(cap);
    sub.w.reserve(cap);
    if (has_normals) sub.n.reserve(cap);
    double sub_wsum = 0;
    for (size_t s = 0; s < cap; ++s) {
      const size_t lo = s * m / cap, hi = (s + 1) * m / cap;
      const size_t i = lo + static_cast<size_t>(rng() % static_cast<uint64_t>(hi - lo));
      out->sub_index.push_back(static_cast<uint32_t>(i));
      sub.q.push_back(full.q[i]);
      sub.w.push_back(full.w[i]);
      if (has_normals) sub.n.push_back(full.n[i]);
      sub_wsum += full.w[i];
    }
    for (double& w : sub.w) w *= static_cast<double>(cap) / sub_wsum;
  }
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------
// Small helpers.

double MedianOf(std::vector<double>& v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Robust scale of residuals: 1.4826 x median |r|, floored (noise-free fits),
// over the residuals at `subset` when given (a full sample's subsample: the
// median of 2048 residuals is as good a scale and much cheaper).
double RobustSigma(const std::vector<double>& r, const std::vector<uint32_t>* subset,
                   std::vector<double>* scratch) {
  scratch->clear();
  if (subset != nullptr) {
    for (uint32_t i : *subset) scratch->push_back(std::abs(r[i]));
  } else {
    for (double x : r) scratch->push_back(std::abs(x));
  }
  return std::max(1.4826 * MedianOf(*scratch), 1e-9);
}

double RobustWeight(RobustLoss loss, double u, const FitOptions& options) {
  const double a = std::abs(u);
  switch (loss) {
    case RobustLoss::kLeastSquares:
      return 1;
    case RobustLoss::kHuber:
      return a <= options.huber_k ? 1.0 : options.huber_k / a;
    case RobustLoss::kTukey: {
      if (a >= options.tukey_c) return 0;
      const double t = 1 - (a / options.tukey_c) * (a / options.tukey_c);
      return t * t;
    }
  }
  return 1;
}

// Robust weights of residuals r: w0 x weight(r / sigma); Huber instead of
// Tukey when Tukey would leave fewer than min_kept points.
void RobustWeights(const std::vector<double>& r, const std::vector<double>& w0, double sigma,
                   RobustLoss loss, const FitOptions& options, size_t min_kept,
                   std::vector<double>* w) {
  const size_t n = r.size();
  w->resize(n);
  size_t kept = 0;
  for (size_t i = 0; i < n; ++i) {
    (*w)[i] = w0[i] * RobustWeight(loss, r[i] / sigma, options);
    if ((*w)[i] > 0) ++kept;
  }
  if (kept < min_kept) {
    for (size_t i = 0; i < n; ++i) {
      (*w)[i] = w0[i] * RobustWeight(RobustLoss::kHuber, r[i] / sigma, options);
    }
  }
}

void Basis(const Vec3& a, Vec3* u, Vec3* v) {
  *u = a.unitOrthogonal();
  *v = a.cross(*u);
}

// Smallest eigenvector of a weighted scatter of unit vectors; centred when
// asked (the normal of the plane best fitting their tips).
Eigen::SelfAdjointEigenSolver<Mat3> NormalScatter(const LocalSample& s, bool centred) {
  Vec3 mean = Vec3::Zero();
  double wsum = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    mean += s.w[i] * s.n[i];
    wsum += s.w[i];
  }
  mean /= wsum;
  Mat3 m = Mat3::Zero();
  for (size_t i = 0; i < s.size(); ++i) {
    const Vec3 d = centred ? Vec3(s.n[i] - mean) : s.n[i];
    m.noalias() += s.w[i] * d * d.transpose();
  }
  m /= wsum;
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(m);
  return es;
}

// Pratt's algebraic hypersphere fit: minimise sum w (A|x|^2 + B.x + C)^2
// subject to |B|^2 - 4AC = 1 (Chernov's formulation through the square root
// of the moment matrix). Works on short arcs; nullopt for a line/plane.
template <int D>
struct Hypersphere {
  Eigen::Matrix<double, D, 1> center;
  double radius = 0;
};

template <int D>
std::optional<Hypersphere<D>> PrattFit(const std::vector<Eigen::Matrix<double, D, 1>>& x,
                                       const std::vector<double>& w) {
  using VecD = Eigen::Matrix<double, D, 1>;
  constexpr int K = D + 2;
  using VecK = Eigen::Matrix<double, K, 1>;
  using MatK = Eigen::Matrix<double, K, K>;
  double wsum = 0;
  VecD mean = VecD::Zero();
  for (size_t i = 0; i < x.size(); ++i) {
    wsum += w[i];
    mean += w[i] * x[i];
  }
  if (!(wsum > 0)) return std::nullopt;
  mean /= wsum;
  double var = 0;
  for (size_t i = 0; i < x.size(); ++i) var += w[i] * (x[i] - mean).squaredNorm();
  const double s = std::sqrt(var / wsum);
  if (!(s > 0)) return std::nullopt;
  MatK m = MatK::Zero();
  for (size_t i = 0; i < x.size(); ++i) {
    const VecD y = (x[i] - mean) / s;
    VecK z;
    z(0) = y.squaredNorm();
    z.template segment<D>(1) = y;
    z(K - 1) = 1;
    m.noalias() += w[i] * z * z.transpose();
  }
  m /= wsum;
  Eigen::SelfAdjointEigenSolver<MatK> es(m);
  const VecK ev = es.eigenvalues().cwiseMax(0.0);
  VecK v;
  if (ev(0) <= 1e-12 * ev(K - 1)) {
    v = es.eigenvectors().col(0);  // (nearly) exact fit
  } else {
    MatK n_inv = MatK::Zero();
    n_inv(0, K - 1) = n_inv(K - 1, 0) = -0.5;
    for (int k = 1; k <= D; ++k) n_inv(k, k) = 1;
    const MatK& vecs = es.eigenvectors();
    const MatK y = vecs * ev.cwiseSqrt().asDiagonal() * vecs.transpose();
    const MatK y_inv = vecs * ev.cwiseSqrt().cwiseInverse().asDiagonal() * vecs.transpose();
    Eigen::SelfAdjointEigenSolver<MatK> es2(y * n_inv * y);
    int best = -1;
    for (int k = 0; k < K; ++k) {
      if (es2.eigenvalues()(k) > 0) {
        best = k;
        break;
      }
    }
    if (best < 0) return std::nullopt;
    v = y_inv * es2.eigenvectors().col(best);
  }
  const double a = v(0), c = v(K - 1);
  const VecD b = v.template segment<D>(1);
  if (!(std::abs(a) > 1e-12 * v.norm())) return std::nullopt;
  const double r2 = (b.squaredNorm() - 4 * a * c) / (4 * a * a);
  if (!(r2 > 0) || !std::isfinite(r2)) return std::nullopt;
  Hypersphere<D> out;
  out.center = mean + s * (-b / (2 * a));
  out.radius = s * std::sqrt(r2);
  if (!out.center.allFinite() || !std::isfinite(out.radius)) return std::nullopt;
  return out;
}

// The point closest (least squares) to the lines x_i + t m_i (m_i unit).
template <int D>
std::optional<Eigen::Matrix<double, D, 1>> NormalLinesPoint(
    const std::vector<Eigen::Matrix<double, D, 1>>& x,
    const std::vector<Eigen::Matrix<double, D, 1>>& m, const std::vector<double>& w) {
  using VecD = Eigen::Matrix<double, D, 1>;
  using MatD = Eigen::Matrix<double, D, D>;
  MatD a = MatD::Zero();
  VecD b = VecD::Zero();
  for (size_t i = 0; i < x.size(); ++i) {
    const MatD p = MatD::Identity() - m[i] * m[i].transpose();
    a += w[i] * p;
    b += w[i] * (p * x[i]);
  }
  Eigen::SelfAdjointEigenSolver<MatD> es(a);
  const auto& ev = es.eigenvalues();
  if (!(ev(0) > 1e-9 * ev(D - 1))) return std::nullopt;
  const VecD c = es.eigenvectors() * (es.eigenvalues().cwiseInverse().asDiagonal() *
                                      (es.eigenvectors().transpose() * b));
  if (!c.allFinite()) return std::nullopt;
  return c;
}

// ---------------------------------------------------------------------------
// Models for the Levenberg-Marquardt refinement, in the local frame. Each has
// a State, a signed residual (positive outside), its Jacobian with respect to
// a local increment (axis directions move in their tangent plane), Step
// applying an increment, Valid (finite, inside the size limit) and Change (a
// parameter distance for the convergence test).

struct PlaneModel {
  static constexpr int kParams = 3;
  struct State {
    Vec3 n;    // unit
    double d;  // n . q = d on the plane
  };
  using Jac = Eigen::Matrix<double, kParams, 1>;
  struct Lin {
    Vec3 u, v;
  };
  static Lin Linearize(const State& s) {
    Lin l;
    Basis(s.n, &l.u, &l.v);
    return l;
  }
  static double Residual(const State& s, const Vec3& q) { return s.n.dot(q) - s.d; }
  static double Residual(const State& s, const Lin& l, const Vec3& q, Jac* j) {
    (*j) << q.dot(l.u), q.dot(l.v), -1;
    return s.n.dot(q) - s.d;
  }
  static State Step(const State& s, const Lin& l, const Jac& d) {
    return {(s.n + d(0) * l.u + d(1) * l.v).normalized(), s.d + d(2)};
  }
  static bool Valid(const State& s, double limit) {
    return s.n.allFinite() && std::isfinite(s.d) && std::abs(s.d) < limit;
  }
  static double Size(const State&) { return 1; }
  static double Change(const State& a, const State& b) {
    return (a.n - b.n).norm() + std::abs(a.d - b.d);
  }
};

struct SphereModel {
  static constexpr int kParams = 4;
  struct State {
    Vec3 c;
    double r;
  };
  using Jac = Eigen::Matrix<double, kParams, 1>;
  struct Lin {};
  static Lin Linearize(const State&) { return {}; }
  static double Residual(const State& s, const Vec3& q) { return (q - s.c).norm() - s.r; }
  static double Residual(const State& s, const Lin&, const Vec3& q, Jac* j) {
    const Vec3 d = q - s.c;
    const double len = d.norm();
    const Vec3 dir = len > 0 ? Vec3(d / len) : Vec3::UnitZ();
    j->head<3>() = -dir;
    (*j)(3) = -1;
    return len - s.r;
  }
  static State Step(const State& s, const Lin&, const Jac& d) {
    return {s.c + d.head<3>(), s.r + d(3)};
  }
  static bool Valid(const State& s, double limit) {
    return s.c.allFinite() && std::isfinite(s.r) && s.r > 0 && s.r < limit &&
           s.c.norm() < 2 * limit;
  }
  static double Size(const State& s) { return s.r; }
  static double Change(const State& a, const State& b) {
    return (a.c - b.c).norm() + std::abs(a.r - b.r);
  }
};

struct CylinderModel {
  static constexpr int kParams = 5;
  struct State {
    Vec3 p0;  // axis point closest to the origin (p0 . a = 0)
    Vec3 a;
    double r;
  };
  using Jac = Eigen::Matrix<double, kParams, 1>;
  struct Lin {
    Vec3 u, v;
  };
  static Lin Linearize(const State& s) {
    Lin l;
    Basis(s.a, &l.u, &l.v);
    return l;
  }
  static double Residual(const State& s, const Vec3& q) {
    const Vec3 x = q - s.p0;
    return (x - x.dot(s.a) * s.a).norm() - s.r;
  }
  static double Residual(const State& s, const Lin& l, const Vec3& q, Jac* j) {
    const Vec3 x = q - s.p0;
    const double h = x.dot(s.a);
    const Vec3 g = x - h * s.a;
    const double rho = g.norm();
    const Vec3 gh = rho > 0 ? Vec3(g / rho) : l.u;
    const double gu = gh.dot(l.u), gv = gh.dot(l.v);
    (*j) << -h * gu, -h * gv, -gu, -gv, -1;
    return rho - s.r;
  }
  static State Step(const State& s, const Lin& l, const Jac& d) {
    State t;
    t.a = (s.a + d(0) * l.u + d(1) * l.v).normalized();
    t.p0 = s.p0 + d(2) * l.u + d(3) * l.v;
    t.p0 -= t.p0.dot(t.a) * t.a;
    t.r = s.r + d(4);
    return t;
  }
  static bool Valid(const State& s, double limit) {
    return s.p0.allFinite() && s.a.allFinite() && std::isfinite(s.r) && s.r > 0 && s.r < limit &&
           s.p0.norm() < 2 * limit;
  }
  static double Size(const State& s) { return s.r; }
  static double Change(const State& a, const State& b) {
    return std::min((a.a - b.a).norm(), (a.a + b.a).norm()) + (a.p0 - b.p0).norm() +
           std::abs(a.r - b.r);
  }
};

// Cone as (p0, a, r0, theta): p0 the axis point closest to the origin, r0 the
// cone radius in the cross-section through p0, radius(h) = r0 + h tan(theta)
// along a. Well conditioned as theta -> 0 (a cylinder), unlike the apex form.
struct ConeModel {
  static constexpr int kParams = 6;
  struct State {
    Vec3 p0;
    Vec3 a;
    double r0;
    double theta;  // (-pi/2, pi/2)
    double cos_t, sin_t;
  };
  static State Make(const Vec3& p0, const Vec3& a, double r0, double theta) {
    return {p0, a, r0, theta, std::cos(theta), std::sin(theta)};
  }
  using Jac = Eigen::Matrix<double, kParams, 1>;
  struct Lin {
    Vec3 u, v;
    double c, s;
  };
  static Lin Linearize(const State& st) {
    Lin l;
    Basis(st.a, &l.u, &l.v);
    l.c = st.cos_t;
    l.s = st.sin_t;
    return l;
  }
  static double Residual(const State& st, const Vec3& q) {
    const Vec3 x = q - st.p0;
    const double h = x.dot(st.a);
    const double rho = (x - h * st.a).norm();
    return (rho - st.r0) * st.cos_t - h * st.sin_t;
  }
  static double Residual(const State& st, const Lin& l, const Vec3& q, Jac* j) {
    const Vec3 x = q - st.p0;
    const double h = x.dot(st.a);
    const Vec3 g = x - h * st.a;
    const double rho = g.norm();
    const Vec3 gh = rho > 0 ? Vec3(g / rho) : l.u;
    const double gu = gh.dot(l.u), gv = gh.dot(l.v);
    (*j) << -h * l.c * gu - l.s * x.dot(l.u), -h * l.c * gv - l.s * x.dot(l.v), -l.c * gu,
        -l.c * gv, -l.c, -(rho - st.r0) * l.s - h * l.c;
    return (rho - st.r0) * l.c - h * l.s;
  }
  static State Step(const State& st, const Lin& l, const Jac& d) {
    State t;
    t.a = (st.a + d(0) * l.u + d(1) * l.v).normalized();
    t.p0 = st.p0 + d(2) * l.u + d(3) * l.v;
    t.r0 = st.r0 + d(4);
    t.theta = st.theta + d(5);
    // Slide p0 along the new axis back to the point closest to the origin.
    const double shift = -t.p0.dot(t.a);
    t.p0 += shift * t.a;
    t.r0 += shift * std::tan(t.theta);
    t.cos_t = std::cos(t.theta);
    t.sin_t = std::sin(t.theta);
    return t;
  }
  static bool Valid(const State& st, double limit) {
    return st.p0.allFinite() && st.a.allFinite() && std::isfinite(st.r0) &&
           std::isfinite(st.theta) && std::abs(st.theta) < kHalfPi - 1e-9 &&
           std::abs(st.r0) < limit && st.p0.norm() < 2 * limit;
  }
  static double Size(const State& st) { return std::abs(st.r0); }
  static double Change(const State& a, const State& b) {
    return (a.a - b.a).norm() + (a.p0 - b.p0).norm() + std::abs(a.r0 - b.r0) +
           std::abs(a.theta - b.theta);
  }
};

struct TorusModel {
  static constexpr int kParams = 7;
  struct State {
    Vec3 c;
    Vec3 a;
    double big_r;
    double r;
  };
  using Jac = Eigen::Matrix<double, kParams, 1>;
  struct Lin {
    Vec3 u, v;
  };
  static Lin Linearize(const State& s) {
    Lin l;
    Basis(s.a, &l.u, &l.v);
    return l;
  }
  static double Residual(const State& s, const Vec3& q) {
    const Vec3 x = q - s.c;
    const double h = x.dot(s.a);
    const double rho = (x - h * s.a).norm();
    const double dr = rho - s.big_r;
    return std::sqrt(dr * dr + h * h) - s.r;
  }
  static double Residual(const State& s, const Lin& l, const Vec3& q, Jac* j) {
    const Vec3 x = q - s.c;
    const double h = x.dot(s.a);
    const Vec3 g = x - h * s.a;
    const double rho = g.norm();
    const Vec3 gh = rho > 0 ? Vec3(g / rho) : l.u;
    const double dr = rho - s.big_r;
    const double dist = std::sqrt(dr * dr + h * h);
    if (dist > 0) {
      const Vec3 e = (dr * gh + h * s.a) / dist;
      j->head<3>() = -e;
      (*j)(3) = h * s.big_r * gh.dot(l.u) / dist;
      (*j)(4) = h * s.big_r * gh.dot(l.v) / dist;
      (*j)(5) = -dr / dist;
    } else {
      j->head<3>() = -gh;
      (*j)(3) = (*j)(4) = 0;
      (*j)(5) = -1;
    }
    (*j)(6) = -1;
    return dist - s.r;
  }
  static State Step(const State& s, const Lin& l, const Jac& d) {
    State t;
    t.c = s.c + d.head<3>();
    t.a = (s.a + d(3) * l.u + d(4) * l.v).normalized();
    t.big_r = s.big_r + d(5);
    t.r = s.r + d(6);
    return t;
  }
  static bool Valid(const State& s, double limit) {
    return s.c.allFinite() && s.a.allFinite() && std::isfinite(s.big_r) && std::isfinite(s.r) &&
           s.big_r >= 0 && s.r > 0 && s.big_r < limit && s.r < limit && s.c.norm() < 2 * limit;
  }
  static double Size(const State& s) { return std::max(s.big_r, s.r); }
  static double Change(const State& a, const State& b) {
    return (a.c - b.c).norm() + std::min((a.a - b.a).norm(), (a.a + b.a).norm()) +
           std::abs(a.big_r - b.big_r) + std::abs(a.r - b.r);
  }
};

// ---------------------------------------------------------------------------
// Levenberg-Marquardt with fixed weights, then the reweighting loop.

template <class M>
struct Outcome {
  typename M::State state;
  int iterations = 0;
  bool converged = false;
  // s' J'WJ s of the first accepted step s: its size in the metric of the
  // fit's covariance (divided by sigma^2: in standard errors, squared).
  double first_step_quad = 0;
};

// Normal equations of the weighted residuals at a state.
template <class M>
struct Normal {
  Eigen::Matrix<double, M::kParams, M::kParams> jtj;
  Eigen::Matrix<double, M::kParams, 1> jtr;
  double cost = 0;
  typename M::Lin lin;

  // Rows sqrt(w) J are gathered in column-major blocks and accumulated as
  // column dot products of the lower triangle (contiguous, vectorised; a
  // general matrix product would spend its time packing 7-column blocks).
  void Compute(const typename M::State& s, const LocalSample& data, const std::vector<double>& w) {
    constexpr int kBlock = 128;
    lin = M::Linearize(s);
    jtj.setZero();
    jtr.setZero();
    cost = 0;
    Eigen::Matrix<double, kBlock, M::kParams> rows;
    Eigen::Matrix<double, kBlock, 1> res;
    typename M::Jac j;
    int filled = 0;
    auto flush = [&] {
      if (filled == 0) return;
      for (int a = 0; a < M::kParams; ++a) {
        const auto ca = rows.col(a).head(filled);
        for (int b = 0; b <= a; ++b) jtj(a, b) += ca.dot(rows.col(b).head(filled));
        jtr(a) += ca.dot(res.head(filled));
      }
      filled = 0;
    };
    for (size_t i = 0; i < data.size(); ++i) {
      if (w[i] == 0) continue;
      const double r = M::Residual(s, lin, data.q[i], &j);
      const double sw = std::sqrt(w[i]);
      rows.row(filled) = sw * j.transpose();
      res(filled) = sw * r;
      cost += w[i] * r * r;
      if (++filled == kBlock) flush();
    }
    flush();
    jtj.template triangularView<Eigen::StrictlyUpper>() = jtj.transpose();
  }
};

// Levenberg: minimises sum w r^2 from `state`, Marquardt's diagonal scaling
// and Nielsen's damping update. Converged: a step below tolerance x (1 +
// size) taken (or refused) at small damping, a negligible relative decrease,
// or a numerically exact fit.
template <class M>
Outcome<M> Levenberg(const LocalSample& data, const std::vector<double>& w, typename M::State state,
                     int max_iterations, double tolerance, double limit) {
  constexpr int P = M::kParams;
  using VecP = Eigen::Matrix<double, P, 1>;
  using MatP = Eigen::Matrix<double, P, P>;
  Outcome<M> out{state};
  double wsum = 0;
  for (double x : w) wsum += x;
  if (!(wsum > 0)) return out;
  const double cost_floor = 1e-28 * wsum;  // rms 1e-14: numerically exact
  Normal<M> now, trial_eq;
  now.Compute(state, data, w);
  double lambda = 1e-9, nu = 2;  // the initialisations are good: start near Gauss-Newton
  bool any_accepted = false;
  while (out.iterations < max_iterations) {
    if (now.cost <= cost_floor) {
      out.converged = true;
      break;
    }
    ++out.iterations;
    const VecP diag = now.jtj.diagonal().cwiseMax(1e-12 * now.jtj.diagonal().maxCoeff() + 1e-300);
    MatP a = now.jtj;
    a.diagonal() += lambda * diag;
    const Eigen::LDLT<MatP> ldlt(a);
    const VecP step = -ldlt.solve(now.jtr);
    if (ldlt.info() != Eigen::Success || !step.allFinite()) {
      lambda *= nu;
      nu *= 2;
      if (lambda > 1e16) break;
      continue;
    }
    const bool small = step.norm() <= tolerance * (1 + M::Size(state));
    const typename M::State trial = M::Step(state, now.lin, step);
    bool accepted = false;
    double rho = 0;
    if (M::Valid(trial, limit)) {
      trial_eq.Compute(trial, data, w);
      const double predicted = -(2 * step.dot(now.jtr) + step.dot(now.jtj * step));
      if (trial_eq.cost < now.cost && predicted > 0) {
        accepted = true;
        rho = (now.cost - trial_eq.cost) / predicted;
      }
    }
    if (accepted) {
      if (!any_accepted) out.first_step_quad = step.dot(now.jtj * step);
      any_accepted = true;
      const double previous = now.cost;
      const double used_lambda = lambda;
      state = trial;
      std::swap(now, trial_eq);
      const double t = 2 * rho - 1;
      lambda *= std::max(1.0 / 3, 1 - t * t * t);
      lambda = std::max(lambda, 1e-15);
      nu = 2;
      if ((small && used_lambda < 1) || previous - now.cost <= 1e-12 * previous) {
        out.converged = true;
        break;
      }
    } else {
      if (small && lambda < 1) {  // no descent within tolerance: at the minimum
        out.converged = true;
        break;
      }
      lambda *= nu;
      nu *= 2;
      if (lambda > 1e16) break;
    }
  }
  out.state = state;
  return out;
}

// Reweighting converges only linearly (about 0.15 per round for Tukey's
// biweight), so a round counts as converged when its step is statistically
// negligible: below 0.05 standard errors of the fit in the covariance metric,
// (s' J'WJ s) / sigma^2 <= 0.05^2, or below the absolute tolerance.
bool Negligible(double step_quad, double sigma) { return step_quad <= 0.0025 * sigma * sigma; }

// RobustRefine: rounds of (residuals -> robust sigma -> weights -> LM) with
// the given loss (kTukey starts with `huber_rounds` Huber rounds).
template <class M>
Outcome<M> RobustRefine(const LocalSample& data, typename M::State state, const FitOptions& options,
                        RobustLoss loss, int max_rounds, int huber_rounds, int max_iterations) {
  const double limit = options.max_size_ratio;
  Outcome<M> out{state};
  const size_t n = data.size();
  std::vector<double> r(n), w(n), scratch;
  if (loss != RobustLoss::kTukey) huber_rounds = 0;
  const int rounds = loss == RobustLoss::kLeastSquares ? 1 : std::max(1, max_rounds);
  for (int round = 0; round < rounds; ++round) {
    // FitModel returns the status; the state so far is discarded.
    if (options.cancel != nullptr && options.cancel->IsCancelled()) break;
    RobustLoss round_loss = loss;
    double sigma = 0;
    if (loss == RobustLoss::kLeastSquares) {
      w = data.w;
    } else {
      for (size_t i = 0; i < n; ++i) r[i] = M::Residual(state, data.q[i]);
      sigma = RobustSigma(r, nullptr, &scratch);
      if (round < huber_rounds) round_loss = RobustLoss::kHuber;
      RobustWeights(r, data.w, sigma, round_loss, options, 2 * M::kParams, &w);
    }
    const typename M::State before = state;
    const Outcome<M> lm = Levenberg<M>(data, w, state, max_iterations, options.tolerance, limit);
    out.iterations += lm.iterations;
    state = lm.state;
    const double change = M::Change(before, state);
    out.converged = lm.converged;
    if (loss == RobustLoss::kLeastSquares) break;
    const bool round_converged =
        lm.converged && (change <= options.tolerance * (1 + M::Size(state)) ||
                         Negligible(lm.first_step_quad, sigma));
    if (round_converged && round >= huber_rounds) break;
    if (round + 1 == rounds) out.converged = round_converged;
  }
  out.state = state;
  return out;
}

template <class M>
double MedianAbsResidual(const typename M::State& s, const LocalSample& data) {
  std::vector<double> r(data.size());
  for (size_t i = 0; i < data.size(); ++i) r[i] = std::abs(M::Residual(s, data.q[i]));
  return MedianOf(r);
}

// Budgets: the screening of a candidate, and the polish on the full sample.
constexpr int kScreenIterations = 10;
constexpr int kPolishRounds = 5;

// Polish: the fit of a subsample carried to the full sample at the cost of
// two passes per round: each round reweights (sigma from the subsample's
// residuals) and takes one Gauss-Newton step (Levenberg-damped only if it
// fails to descend). Converged when a step is negligible (see Negligible).
template <class M>
Outcome<M> Polish(const Prepared& ps, typename M::State state, const FitOptions& options,
                  int rounds) {
  constexpr int P = M::kParams;
  using VecP = Eigen::Matrix<double, P, 1>;
  using MatP = Eigen::Matrix<double, P, P>;
  const LocalSample& data = ps.full;
  const size_t n = data.size();
  Outcome<M> out{state};
  std::vector<double> r(n), w, scratch;
  Normal<M> eq;
  for (int round = 0; round < rounds; ++round) {
    if (options.cancel != nullptr && options.cancel->IsCancelled()) break;  // as RobustRefine
    for (size_t i = 0; i < n; ++i) r[i] = M::Residual(state, data.q[i]);
    const double sigma = RobustSigma(r, &ps.sub_index, &scratch);
    RobustWeights(r, data.w, sigma, options.loss, options, 2 * M::kParams, &w);
    eq.Compute(state, data, w);
    // Damped only as far as needed for descent under these weights.
    double lambda = 1e-9;
    bool stepped = false, any_valid = false;
    const double max_diag = eq.jtj.diagonal().maxCoeff();
    const VecP diag = eq.jtj.diagonal().cwiseMax(1e-12 * max_diag + 1e-300);
    for (int attempt = 0; attempt < 8 && !stepped; ++attempt, lambda *= 100) {
      ++out.iterations;
      MatP a = eq.jtj;
      a.diagonal() += lambda * diag;
      const Eigen::LDLT<MatP> ldlt(a);
      const VecP step = -ldlt.solve(eq.jtr);
      if (ldlt.info() != Eigen::Success || !step.allFinite()) continue;
      const typename M::State trial = M::Step(state, eq.lin, step);
      if (!M::Valid(trial, options.max_size_ratio)) continue;
      any_valid = true;
      const bool small = step.norm() <= options.tolerance * (1 + M::Size(state)) ||
                         Negligible(step.dot(eq.jtj * step), sigma);
      if (small) {  // below what the reweighting resolves: done
        state = trial;
        out.converged = true;
        stepped = true;
        break;
      }
      double cost = 0;
      for (size_t i = 0; i < n; ++i) {
        if (w[i] == 0) continue;
        const double ri = M::Residual(trial, data.q[i]);
        cost += w[i] * ri * ri;
      }
      if (cost < eq.cost) {
        state = trial;
        stepped = true;
      }
    }
    if (out.converged) break;
    if (!stepped) {  // no step descends: stationary for these weights
      out.converged = any_valid;
      break;
    }
  }
  out.state = state;
  return out;
}

// FitModel: every valid candidate is screened (one Huber round, or the
// chosen loss, a few iterations, on the fit set); the best by median
// absolute residual is refined with the full reweighting schedule, polished
// on the full sample when the fit set is a subsample, and checked by
// `finish`, which converts it to parameters or reports a degenerate limit. A
// degenerate best candidate is the answer: the data are explained better by
// the limit than by any proper primitive found.
template <class M, class Params, class Finish>
absl::StatusOr<std::pair<Params, Outcome<M>>> FitModel(const Prepared& ps,
                                                       std::vector<typename M::State> candidates,
                                                       const FitOptions& options,
                                                       const std::string& no_init_message,
                                                       Finish finish) {
  const LocalSample& fit_set = ps.fit_set();
  const RobustLoss screen_loss =
      options.loss == RobustLoss::kTukey ? RobustLoss::kHuber : options.loss;
  std::optional<Outcome<M>> best;
  double best_score = std::numeric_limits<double>::infinity();
  constexpr std::string_view kWhere = "primitive fit";
  for (const typename M::State& candidate : candidates) {
    BLENDSEG_RETURN_IF_ERROR(CheckCancelled(options.cancel, kWhere));
    if (!M::Valid(candidate, options.max_size_ratio)) continue;
    const Outcome<M> screened =
        RobustRefine<M>(fit_set, candidate, options, screen_loss, 1, 0,
                        std::min(kScreenIterations, options.max_iterations));
    const double score = MedianAbsResidual<M>(screened.state, fit_set);
    if (std::isfinite(score) && score < best_score) {
      best_score = score;
      best = screened;
    }
    if (best_score <= 1e-12) break;  // exact: no candidate can do better
  }
  if (!best) return absl::FailedPreconditionError(no_init_message);
  Outcome<M> fit = *best;
  if (options.loss != RobustLoss::kLeastSquares || !fit.converged) {
    const Outcome<M> main =
        RobustRefine<M>(fit_set, fit.state, options, options.loss, options.max_robust_rounds,
                        /*huber_rounds=*/1, options.max_iterations);
    fit.iterations += main.iterations;
    fit.state = main.state;
    fit.converged = main.converged;
  }
  BLENDSEG_RETURN_IF_ERROR(CheckCancelled(options.cancel, kWhere));
  if (ps.subsampled) {
    // A degenerate result is not worth polishing.
    if (absl::StatusOr<Params> params = finish(fit.state); !params.ok()) return params.status();
    const Outcome<M> polish = Polish<M>(ps, fit.state, options, kPolishRounds);
    fit.iterations += polish.iterations;
    fit.state = polish.state;
    fit.converged = fit.converged && polish.converged;
    BLENDSEG_RETURN_IF_ERROR(CheckCancelled(options.cancel, kWhere));
  }
  absl::StatusOr<Params> params = finish(fit.state);
  if (!params.ok()) return params.status();
  return std::make_pair(*std::move(params), fit);
}

// ---------------------------------------------------------------------------
// Per-type initialisation and finishing (local frame, scale 1).

absl::Status NeedNormals(const LocalSample& s, PrimitiveType type) {
  if (s.has_normals()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(std::string(PrimitiveTypeName(type)), " fitting needs the sample's normals"));
}

struct LocalFit {
  PrimitiveFitParams params;
  int iterations = 0;
  bool converged = false;
};

absl::StatusOr<LocalFit> FitPlaneLocal(const Prepared& ps, const FitOptions& options) {
  // Initialisation: weighted PCA of the fit set.
  const LocalSample& s = ps.fit_set();
  double wsum = 0;
  Vec3 mean = Vec3::Zero();
  for (size_t i = 0; i < s.size(); ++i) {
    wsum += s.w[i];
    mean += s.w[i] * s.q[i];
  }
  mean /= wsum;
  Mat3 cov = Mat3::Zero();
  for (size_t i = 0; i < s.size(); ++i) {
    const Vec3 d = s.q[i] - mean;
    cov.noalias() += s.w[i] * d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(cov / wsum);
  const Vec3 normal = es.eigenvectors().col(0).normalized();
  const LocalSample& full = ps.full;
  auto finish = [&](const PlaneModel::State& st) -> absl::StatusOr<PlaneParams> {
    PlaneParams p;
    p.normal = st.n;
    // The point: the (robust) plane's foot of the centroid.
    p.point = st.d * st.n;
    if (full.has_normals()) {
      Vec3 normal_sum = Vec3::Zero();
      for (size_t i = 0; i < full.size(); ++i) normal_sum += full.w[i] * full.n[i];
      if (p.normal.dot(normal_sum) < 0) p.normal = -p.normal;
    } else {
      p.normal = CanonicalAxis(p.normal);
    }
    return p;
  };
  auto fit = FitModel<PlaneModel, PlaneParams>(ps, {{normal, normal.dot(mean)}}, options,
                                               "plane fit: no initial plane", finish);
  if (!fit.ok()) return fit.status();
  return LocalFit{fit->first, fit->second.iterations, fit->second.converged};
}

absl::StatusOr<LocalFit> FitSphereLocal(const Prepared& ps, const FitOptions& options) {
  const LocalSample& s = ps.fit_set();
  const double limit = options.max_size_ratio;
  std::vector<SphereModel::State> candidates;
  if (auto fit = PrattFit<3>(s.q, s.w)) candidates.push_back({fit->center, fit->radius});
  if (s.has_normals()) {
    if (auto c = NormalLinesPoint<3>(s.q, s.n, s.w)) {
      double r = 0;
      for (size_t i = 0; i < s.size(); ++i) r += s.w[i] * (s.q[i] - *c).norm();
      candidates.push_back({*c, r / static_cast<double>(s.size())});
    }
  }
  auto finish = [&](const SphereModel::State& st) -> absl::StatusOr<SphereParams> {
    if (!(st.r < limit)) {
      return absl::FailedPreconditionError(
          "sphere fit degenerates to a plane (radius beyond max_size_ratio x the sample size)");
    }
    SphereParams p;
    p.center = st.c;
    p.radius = st.r;
    return p;
  };
  auto fit = FitModel<SphereModel, SphereParams>(
      ps, std::move(candidates), options, "sphere fit: no initial sphere (the sample is planar)",
      finish);
  if (!fit.ok()) return fit.status();
  return LocalFit{fit->first, fit->second.iterations, fit->second.converged};
}

// Axis candidates and the 2D picture orthogonal to an axis.
struct AxisFrame {
  Vec3 a, u, v;
};
AxisFrame MakeAxisFrame(const Vec3& a) {
  AxisFrame f;
  f.a = a.normalized();
  Basis(f.a, &f.u, &f.v);
  return f;
}

// The 2D position (in u, v) where the projected normal lines meet.
std::optional<Vec2> ProjectedNormalLinesPoint(const LocalSample& s, const AxisFrame& f) {
  std::vector<Vec2> x, m;
  std::vector<double> w;
  x.reserve(s.size());
  m.reserve(s.size());
  w.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    const Vec2 pn(s.n[i].dot(f.u), s.n[i].dot(f.v));
    const double len = pn.norm();
    if (!(len > 1e-6)) continue;
    x.emplace_back(s.q[i].dot(f.u), s.q[i].dot(f.v));
    m.push_back(pn / len);
    w.push_back(s.w[i] * len * len);
  }
  if (x.size() < 2) return std::nullopt;
  return NormalLinesPoint<2>(x, m, w);
}

absl::StatusOr<LocalFit> FitCylinderLocal(const Prepared& ps, const FitOptions& options) {
  const LocalSample& s = ps.fit_set();
  if (absl::Status st = NeedNormals(s, PrimitiveType::kCylinder); !st.ok()) return st;
  const double limit = options.max_size_ratio;
  const auto scatter = NormalScatter(s, /*centred=*/false);
  std::vector<CylinderModel::State> candidates;
  // The normals must span more than one direction.
  if (scatter.eigenvalues()(1) > 1e-14) {
    const AxisFrame f = MakeAxisFrame(scatter.eigenvectors().col(0));
    std::vector<Vec2> x(s.size());
    for (size_t i = 0; i < s.size(); ++i) x[i] = Vec2(s.q[i].dot(f.u), s.q[i].dot(f.v));
    if (auto circle = PrattFit<2>(x, s.w)) {
      candidates.push_back(
          {circle->center(0) * f.u + circle->center(1) * f.v, f.a, circle->radius});
    }
    if (auto c = ProjectedNormalLinesPoint(s, f)) {
      double r = 0;
      for (size_t i = 0; i < s.size(); ++i) r += s.w[i] * (x[i] - *c).norm();
      candidates.push_back({(*c)(0) * f.u + (*c)(1) * f.v, f.a, r / static_cast<double>(s.size())});
    }
  }
  auto finish = [&](const CylinderModel::State& st) -> absl::StatusOr<CylinderParams> {
    if (!(st.r < limit)) {
      return absl::FailedPreconditionError(
          "cylinder fit degenerates to a plane (radius beyond max_size_ratio x the sample "
          "size)");
    }
    CylinderParams p;
    p.axis_dir = CanonicalAxis(st.a);
    p.axis_point = st.p0;
    p.radius = st.r;
    return p;
  };
  auto fit = FitModel<CylinderModel, CylinderParams>(
      ps, std::move(candidates), options,
      "cylinder fit: the normals do not determine an axis (the sample is planar)", finish);
  if (!fit.ok()) return fit.status();
  return LocalFit{fit->first, fit->second.iterations, fit->second.converged};
}

absl::StatusOr<LocalFit> FitConeLocal(const Prepared& ps, const FitOptions& options) {
  const LocalSample& s = ps.fit_set();
  if (absl::Status st = NeedNormals(s, PrimitiveType::kCone); !st.ok()) return st;
  const double limit = options.max_size_ratio;
  std::vector<ConeModel::State> candidates;
  const auto centred = NormalScatter(s, /*centred=*/true);
  const auto uncentred = NormalScatter(s, /*centred=*/false);
  std::vector<Vec3> axes;
  if (centred.eigenvalues()(1) > 1e-14) axes.push_back(centred.eigenvectors().col(0));
  if (uncentred.eigenvalues()(1) > 1e-14) axes.push_back(uncentred.eigenvectors().col(0));
  double wsum = 0;
  for (double w : s.w) wsum += w;
  for (const Vec3& axis : axes) {
    const AxisFrame f = MakeAxisFrame(axis);
    const auto c2 = ProjectedNormalLinesPoint(s, f);
    if (!c2) continue;
    const Vec3 p0 = (*c2)(0) * f.u + (*c2)(1) * f.v;
    std::vector<double> h(s.size()), rho(s.size());
    double mean_na = 0, mh = 0, mrho = 0;
    for (size_t i = 0; i < s.size(); ++i) {
      const Vec3 x = s.q[i] - p0;
      h[i] = x.dot(f.a);
      rho[i] = (x - h[i] * f.a).norm();
      mean_na += s.w[i] * s.n[i].dot(f.a);
      mh += s.w[i] * h[i];
      mrho += s.w[i] * rho[i];
    }
    mean_na /= wsum;
    mh /= wsum;
    mrho /= wsum;
    // (a) |theta| from the constant normal.axis angle; its sign (which way
    // the radius grows) from the positions.
    const double theta_abs = std::asin(std::min(1.0, std::abs(mean_na)));
    double best_sse = std::numeric_limits<double>::infinity();
    ConeModel::State best{};
    for (double sign : {1.0, -1.0}) {
      const double theta = sign * theta_abs;
      const double t = std::tan(theta);
      const double r0 = mrho - t * mh;
      double sse = 0;
      for (size_t i = 0; i < s.size(); ++i) {
        const double e = rho[i] - r0 - t * h[i];
        sse += s.w[i] * e * e;
      }
      if (sse < best_sse) {
        best_sse = sse;
        best = ConeModel::Make(p0, f.a, r0, theta);
      }
    }
    candidates.push_back(best);
    // (b) radius regressed on height.
    double shh = 0, shr = 0;
    for (size_t i = 0; i < s.size(); ++i) {
      shh += s.w[i] * (h[i] - mh) * (h[i] - mh);
      shr += s.w[i] * (h[i] - mh) * (rho[i] - mrho);
    }
    if (shh > 1e-12 * wsum) {
      const double slope = shr / shh;
      candidates.push_back(ConeModel::Make(p0, f.a, mrho - slope * mh, std::atan(slope)));
    }
  }
  for (ConeModel::State& c : candidates) {  // p0 closest to the origin
    const double shift = -c.p0.dot(c.a);
    c.p0 += shift * c.a;
    c.r0 += shift * std::tan(c.theta);
  }
  const LocalSample& full = ps.full;
  auto finish = [&](const ConeModel::State& st) -> absl::StatusOr<ConeParams> {
    Vec3 a = st.a;
    double theta = st.theta;
    if (theta < 0) {
      a = -a;
      theta = -theta;
    }
    if (kHalfPi - theta < 1.0 / limit) {
      return absl::FailedPreconditionError(
          absl::StrCat("cone fit degenerates to a plane (half angle ", theta,
                       " rad, within 1/max_size_ratio "
                       "of pi/2)"));
    }
    const double t = std::tan(theta);
    const double apex_offset = st.r0 / t;  // apex = p0 - apex_offset a
    if (!(t > 0) || !std::isfinite(apex_offset) || std::abs(apex_offset) >= limit) {
      return absl::FailedPreconditionError(
          absl::StrCat("cone fit degenerates to a cylinder (half angle ", theta,
                       " rad: the apex is beyond max_size_ratio x the sample size)"));
    }
    ConeParams p;
    p.apex = st.p0 - apex_offset * a;
    p.half_angle = theta;
    // The nappe that holds the sample.
    double mean_h = 0;
    for (size_t i = 0; i < full.size(); ++i) mean_h += full.w[i] * (full.q[i] - p.apex).dot(a);
    p.axis_dir = mean_h < 0 ? Vec3(-a) : a;
    return p;
  };
  auto fit = FitModel<ConeModel, ConeParams>(
      ps, std::move(candidates), options,
      "cone fit: the normals do not determine an axis (the sample is planar)", finish);
  if (!fit.ok()) return fit.status();
  return LocalFit{fit->first, fit->second.iterations, fit->second.converged};
}

// Torus initialisations for one axis line (unit a, point o on it): the minor
// circle in the meridian half-plane, by a Pratt fit and by normal lines.
void TorusCandidatesForAxis(const LocalSample& s, const Vec3& a, const Vec3& o,
                            std::vector<TorusModel::State>* out) {
  std::vector<Vec2> x, m;
  std::vector<double> w, wm;
  std::vector<Vec2> xm;
  x.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    const Vec3 d = s.q[i] - o;
    const double h = d.dot(a);
    const Vec3 g = d - h * a;
    const double rho = g.norm();
    x.emplace_back(h, rho);
    w.push_back(s.w[i]);
    if (rho > 1e-9) {
      const Vec2 nm(s.n[i].dot(a), s.n[i].dot(g / rho));
      const double len = nm.norm();
      if (len > 1e-6) {
        xm.emplace_back(h, rho);
        m.push_back(nm / len);
        wm.push_back(s.w[i] * len * len);
      }
    }
  }
  auto add = [&](const Vec2& centre, double r) {
    // A centre at negative rho is the mirror meridian circle of the same
    // torus.
    out->push_back({o + centre(0) * a, a, std::abs(centre(1)), r});
  };
  if (auto circle = PrattFit<2>(x, w)) add(circle->center, circle->radius);
  if (xm.size() >= 2) {
    if (auto c = NormalLinesPoint<2>(xm, m, wm)) {
      double r = 0, ws = 0;
      for (size_t i = 0; i < x.size(); ++i) {
        r += w[i] * (x[i] - *c).norm();
        ws += w[i];
      }
      add(*c, r / ws);
    }
  }
}

absl::StatusOr<LocalFit> FitTorusLocal(const Prepared& ps, const FitOptions& options) {
  const LocalSample& s = ps.fit_set();
  if (absl::Status st = NeedNormals(s, PrimitiveType::kTorus); !st.ok()) return st;
  const double limit = options.max_size_ratio;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  // Normal line i has Pluecker coordinates (n_i, q_i x n_i); the axis (a, m)
  // meets it iff a.(q_i x n_i) + n_i.m = 0, linear in (a, m).
  Mat6 scatter = Mat6::Zero();
  double wsum = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    Vec6 z;
    z.head<3>() = s.q[i].cross(s.n[i]);
    z.tail<3>() = s.n[i];
    scatter.noalias() += s.w[i] * z * z.transpose();
    wsum += s.w[i];
  }
  scatter /= wsum;
  Eigen::SelfAdjointEigenSolver<Mat6> es(scatter);
  std::vector<Vec6> lines;
  const Vec6 e0 = es.eigenvectors().col(0), e1 = es.eigenvectors().col(1);
  lines.push_back(e0);
  // The pencil of the two smallest: points on the Pluecker quadric a.m = 0
  // (for a cylinder-like strip these are the axis and the line at infinity,
  // for a torus strip with large R the torus axis and a tube tangent).
  {
    const Vec3 a0 = e0.head<3>(), m0 = e0.tail<3>(), a1 = e1.head<3>(), m1 = e1.tail<3>();
    const double qa = a1.dot(m1), qb = a0.dot(m1) + a1.dot(m0), qc = a0.dot(m0);
    // qa t^2 + qb t + qc = 0 for e0 + t e1, plus t = inf (e1) when qa = 0.
    const double disc = qb * qb - 4 * qa * qc;
    if (disc >= 0) {
      if (std::abs(qa) > 1e-14) {
        const double sq = std::sqrt(disc);
        const double q = -0.5 * (qb + (qb >= 0 ? sq : -sq));
        if (q != 0) lines.push_back(e0 + (qc / q) * e1);
        lines.push_back(e0 + (q / qa) * e1);
      } else if (std::abs(qb) > 1e-14) {
        lines.push_back(e0 - (qc / qb) * e1);
        lines.push_back(e1);
      }
    }
  }
  std::vector<TorusModel::State> candidates;
  for (const Vec6& line : lines) {
    Vec3 a = line.head<3>();
    Vec3 m = line.tail<3>();
    const double len = a.norm();
    if (!(len > 1e-8 * line.norm())) continue;  // a line at infinity
    a /= len;
    m /= len;
    m -= a.dot(m) * a;  // onto the Pluecker quadric
    const Vec3 o = a.cross(m);
    if (!(o.norm() < limit)) continue;
    TorusCandidatesForAxis(s, a, o, &candidates);
  }
  const double min_ratio = options.min_torus_major_ratio;
  auto finish = [&](const TorusModel::State& st) -> absl::StatusOr<TorusParams> {
    if (!(st.r < limit)) {
      return absl::FailedPreconditionError(
          "torus fit degenerates to a cone or plane (minor radius beyond max_size_ratio x the "
          "sample size)");
    }
    if (!(st.big_r < limit)) {
      return absl::FailedPreconditionError(
          "torus fit degenerates to a cylinder (major radius beyond max_size_ratio x the "
          "sample size)");
    }
    if (st.big_r < min_ratio * st.r) {
      return absl::FailedPreconditionError(
          absl::StrCat("torus fit degenerates to a sphere (major radius ", st.big_r / st.r,
                       " x the minor radius, below min_torus_major_ratio)"));
    }
    if (st.big_r < st.r) {
      // A spindle torus crosses its axis at two singular points; one inside
      // the sample's ball means the fit folds the surface there (a noisy
      // plane or sphere cap can be "fitted" that way), not a CAD surface.
      const double h = std::sqrt(st.r * st.r - st.big_r * st.big_r);
      const double apex = std::min((st.c + h * st.a).norm(), (st.c - h * st.a).norm());
      if (apex <= ps.extent) {
        return absl::FailedPreconditionError(
            "torus fit is a spindle torus folded at its apex inside the sample (a degenerate "
            "sphere or plane)");
      }
    }
    TorusParams p;
    p.center = st.c;
    p.axis_dir = CanonicalAxis(st.a);
    p.major_radius = st.big_r;
    p.minor_radius = st.r;
    return p;
  };
  auto fit = FitModel<TorusModel, TorusParams>(
      ps, std::move(candidates), options,
      "torus fit: the normal lines meet no common finite axis (a planar or cylindrical "
      "sample)",
      finish);
  if (!fit.ok()) return fit.status();
  return LocalFit{fit->first, fit->second.iterations, fit->second.converged};
}

// ---------------------------------------------------------------------------
// Local -> sample coordinates, errors, orientation.

bool AllFinite(const PlaneParams& p) { return p.point.allFinite() && p.normal.allFinite(); }
bool AllFinite(const SphereParams& p) { return p.center.allFinite() && std::isfinite(p.radius); }
bool AllFinite(const CylinderParams& p) {
  return p.axis_point.allFinite() && p.axis_dir.allFinite() && std::isfinite(p.radius);
}
bool AllFinite(const ConeParams& p) {
  return p.apex.allFinite() && p.axis_dir.allFinite() && std::isfinite(p.half_angle);
}
bool AllFinite(const TorusParams& p) {
  return p.center.allFinite() && p.axis_dir.allFinite() && std::isfinite(p.major_radius) &&
         std::isfinite(p.minor_radius);
}

struct ToWorld {
  Vec3 c;
  double s;
  Vec3 P(const Vec3& x) const { return c + s * x; }
  PrimitiveFitParams operator()(PlaneParams p) const {
    p.point = P(p.point);
    return p;
  }
  PrimitiveFitParams operator()(SphereParams p) const {
    p.center = P(p.center);
    p.radius *= s;
    return p;
  }
  PrimitiveFitParams operator()(CylinderParams p) const {
    p.axis_point = P(p.axis_point);
    p.radius *= s;
    return p;
  }
  PrimitiveFitParams operator()(ConeParams p) const {
    p.apex = P(p.apex);
    return p;
  }
  PrimitiveFitParams operator()(TorusParams p) const {
    p.center = P(p.center);
    p.major_radius *= s;
    p.minor_radius *= s;
    return p;
  }
};

absl::StatusOr<PrimitiveFit> FitPrepared(const Prepared& ps, PrimitiveType type,
                                         const FitOptions& options) {
  const int needed = MinimumSamplePoints(type);
  if (ps.full.size() < static_cast<size_t>(needed)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the sample has ", ps.full.size(), " points of positive weight; a ",
                     std::string(PrimitiveTypeName(type)), " needs at least ", needed));
  }
  if (PrimitiveNeedsNormals(type)) {
    if (absl::Status st = NeedNormals(ps.full, type); !st.ok()) return st;
  }
  absl::StatusOr<LocalFit> local;
  switch (type) {
    case PrimitiveType::kPlane:
      local = FitPlaneLocal(ps, options);
      break;
    case PrimitiveType::kSphere:
      local = FitSphereLocal(ps, options);
      break;
    case PrimitiveType::kCylinder:
      local = FitCylinderLocal(ps, options);
      break;
    case PrimitiveType::kCone:
      local = FitConeLocal(ps, options);
      break;
    case PrimitiveType::kTorus:
      local = FitTorusLocal(ps, options);
      break;
  }
  if (!local.ok()) return local.status();
  PrimitiveFit fit;
  fit.type = type;
  fit.iterations = local->iterations;
  fit.converged = local->converged;
  // Errors and orientation in the local frame (distances scale by s).
  const LocalSample& s = ps.full;
  double sum2 = 0, wsum = 0, max = 0, orient = 0;
  std::visit(
      [&](const auto& p) {
        for (size_t i = 0; i < s.size(); ++i) {
          const double d = Distance(p, s.q[i]);
          sum2 += s.w[i] * d * d;
          wsum += s.w[i];
          max = std::max(max, d);
          if (s.has_normals()) orient += s.w[i] * s.n[i].dot(OutwardNormal(p, s.q[i]));
        }
      },
      local->params);
  fit.rms = ps.scale * std::sqrt(sum2 / wsum);
  fit.max = ps.scale * max;
  fit.inward = type != PrimitiveType::kPlane && s.has_normals() && orient < 0;
  fit.params = std::visit(ToWorld{ps.centroid, ps.scale}, local->params);
  const bool finite = std::visit([](const auto& p) { return AllFinite(p); }, fit.params);
  if (!finite || !std::isfinite(fit.rms)) {
    return absl::FailedPreconditionError(absl::StrCat(
        std::string(PrimitiveTypeName(type)), " fit is not representable in the sample's units"));
  }
  return fit;
}

}  // namespace

PatchClass PatchClassOf(PrimitiveType type) {
  switch (type) {
    case PrimitiveType::kPlane: return PatchClass::kPlane;
    case PrimitiveType::kSphere: return PatchClass::kSphere;
    case PrimitiveType::kCylinder: return PatchClass::kCylinder;
    case PrimitiveType::kCone: return PatchClass::kCone;
    case PrimitiveType::kTorus: return PatchClass::kTorus;
  }
  return PatchClass::kFreeform;
}

std::string_view PrimitiveTypeName(PrimitiveType type) {
  switch (type) {
    case PrimitiveType::kPlane:
      return "plane";
    case PrimitiveType::kSphere:
      return "sphere";
    case PrimitiveType::kCylinder:
      return "cylinder";
    case PrimitiveType::kCone:
      return "cone";
    case PrimitiveType::kTorus:
      return "torus";
  }
  return "unknown";
}

int MinimumSamplePoints(PrimitiveType type) {
  switch (type) {
    case PrimitiveType::kPlane:
      return 3;
    case PrimitiveType::kSphere:
      return 4;
    case PrimitiveType::kCylinder:
      return 5;
    case PrimitiveType::kCone:
      return 6;
    case PrimitiveType::kTorus:
      return 7;
  }
  return 3;
}

bool PrimitiveNeedsNormals(PrimitiveType type) {
  return type == PrimitiveType::kCylinder || type == PrimitiveType::kCone ||
         type == PrimitiveType::kTorus;
}

absl::StatusOr<PrimitiveFit> FitPrimitive(const FitSample& sample, PrimitiveType type,
                                          const FitOptions& options) {
  Prepared ps;
  if (absl::Status st = ValidateAndPrepare(sample, options, &ps); !st.ok()) return st;
  return FitPrepared(ps, type, options);
}

absl::StatusOr<std::vector<PrimitiveFit>> FitAllPrimitives(const FitSample& sample,
                                                           const FitOptions& options) {
  Prepared ps;
  if (absl::Status st = ValidateAndPrepare(sample, options, &ps); !st.ok()) return st;
  std::vector<PrimitiveFit> fits;
  for (PrimitiveType type :
       {PrimitiveType::kPlane, PrimitiveType::kSphere, PrimitiveType::kCylinder,
        PrimitiveType::kCone, PrimitiveType::kTorus}) {
    if (ps.full.size() < static_cast<size_t>(MinimumSamplePoints(type))) continue;
    if (PrimitiveNeedsNormals(type) && !ps.full.has_normals()) continue;
    absl::StatusOr<PrimitiveFit> fit = FitPrepared(ps, type, options);
    if (fit.ok()) {
      fits.push_back(*std::move(fit));
    } else if (fit.status().code() != absl::StatusCode::kFailedPrecondition) {
      return fit.status();
    }
  }
  std::stable_sort(fits.begin(), fits.end(),
                   [](const PrimitiveFit& a, const PrimitiveFit& b) { return a.rms < b.rms; });
  return fits;
}

const PrimitiveFit* SimplestAdequateFit(const std::vector<PrimitiveFit>& fits,
                                        double relative_margin, double absolute_tolerance) {
  if (fits.empty()) return nullptr;
  double best = std::numeric_limits<double>::infinity();
  for (const PrimitiveFit& f : fits) best = std::min(best, f.rms);
  const double threshold = std::max(absolute_tolerance, (1 + relative_margin) * best);
  const PrimitiveFit* chosen = nullptr;
  for (const PrimitiveFit& f : fits) {
    if (!(f.rms <= threshold)) continue;
    if (chosen == nullptr || static_cast<int>(f.type) < static_cast<int>(chosen->type) ||
        (f.type == chosen->type && f.rms < chosen->rms)) {
      chosen = &f;
    }
  }
  return chosen;
}

double PrimitiveDistance(const PrimitiveFit& fit, const Eigen::Vector3d& p) {
  return std::visit([&](const auto& params) { return Distance(params, p); }, fit.params);
}

Eigen::Vector3d PrimitiveNormal(const PrimitiveFit& fit, const Eigen::Vector3d& p) {
  const Vec3 n =
      std::visit([&](const auto& params) { return OutwardNormal(params, p); }, fit.params);
  const bool is_plane = std::holds_alternative<PlaneParams>(fit.params);
  return (fit.inward && !is_plane) ? Vec3(-n) : n;
}

}  // namespace blendseg
