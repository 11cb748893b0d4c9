// ball_sweep.cc: see ball_sweep.h.
#include "editing/ball_sweep.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

namespace blendseg {

PolylinePoint NearestOnPolyline(const std::vector<Eigen::Vector3d>& nodes, bool closed,
                                const Eigen::Vector3d& p) {
  PolylinePoint best;
  best.distance = std::numeric_limits<double>::infinity();
  const int n = static_cast<int>(nodes.size());
  if (n == 1) {
    best.point = nodes[0];
    best.distance = (p - nodes[0]).norm();
    return best;
  }
  const int segments = closed ? n : n - 1;
  for (int s = 0; s < segments; ++s) {
    const Eigen::Vector3d& a = nodes[s];
    const Eigen::Vector3d& b = nodes[(s + 1) % n];
    const Eigen::Vector3d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const Eigen::Vector3d q = a + t * ab;
    const double d2 = (p - q).squaredNorm();  // best.distance holds squares until the end
    if (d2 < best.distance) {
      best.point = q;
      best.segment = s;
      best.fraction = t;
      best.distance = d2;
    }
  }
  best.distance = std::sqrt(best.distance);
  return best;
}

namespace {

// Uniform Catmull-Rom on the segment p1..p2 (neighbours p0, p3) at t, with
// its first and second derivatives.
template <typename T>
void CatmullRom(const T& p0, const T& p1, const T& p2, const T& p3, double t, T* c, T* d1,
                T* d2) {
  const T a = 2.0 * p1;
  const T b = p2 - p0;
  const T q = 2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3;
  const T r = -1.0 * p0 + 3.0 * p1 - 3.0 * p2 + p3;
  *c = 0.5 * (a + t * b + t * t * q + t * t * t * r);
  *d1 = 0.5 * (b + 2.0 * t * q + 3.0 * t * t * r);
  *d2 = 0.5 * (2.0 * q + 6.0 * t * r);
}

}  // namespace

TrajectoryPoint NearestOnTrajectory(const BallSweep& sweep, const Eigen::Vector3d& p) {
  const PolylinePoint near = NearestOnPolyline(sweep.nodes, sweep.closed, p);
  const int n = static_cast<int>(sweep.nodes.size());
  TrajectoryPoint out;
  out.centre = near.point;
  out.distance = near.distance;
  if (n == 1) {
    out.radius = sweep.radii[0];
    return out;
  }
  const int s = near.segment;
  out.radius = (1 - near.fraction) * sweep.radii[s] + near.fraction * sweep.radii[(s + 1) % n];
  if (n < 3) return out;
  // The nodes solve the tangency exactly; the chords between them cut
  // inside a curved trajectory (by 0.011 mm on a 70-node ring of radius
  // 11, more than the segmentation's fit tolerance). A cubic through the
  // neighbouring nodes follows the curve to fourth order.
  auto node = [&](int i) -> const Eigen::Vector3d& { return sweep.nodes[(i + n) % n]; };
  auto radius = [&](int i) { return sweep.radii[(i + n) % n]; };
  const int segments = sweep.closed ? n : n - 1;
  // The segment's Catmull-Rom control points (straight on past an open end).
  Eigen::Vector3d c0, c1, c2, c3;
  double r0, r1, r2, r3;
  auto controls = [&](int seg) {
    c1 = node(seg), c2 = node(seg + 1), r1 = radius(seg), r2 = radius(seg + 1);
    if (sweep.closed || seg > 0) {
      c0 = node(seg - 1), r0 = radius(seg - 1);
    } else {
      c0 = 2.0 * c1 - c2, r0 = 2.0 * r1 - r2;
    }
    if (sweep.closed || seg + 2 < n) {
      c3 = node(seg + 2), r3 = radius(seg + 2);
    } else {
      c3 = 2.0 * c2 - c1, r3 = 2.0 * r2 - r1;
    }
  };
  int seg = s;
  controls(seg);
  double t = near.fraction;
  Eigen::Vector3d c, d1, d2;
  // Newton on (C(t) - p) . C'(t) = 0; past a segment's end it goes on in the
  // next one (from outside a bend the polyline's nearest point is a node,
  // while the curve's is beyond it).
  for (int it = 0, hops = 0; it < 8; ++it) {
    CatmullRom(c0, c1, c2, c3, t, &c, &d1, &d2);
    const double f = (c - p).dot(d1);
    const double df = d1.squaredNorm() + (c - p).dot(d2);
    if (!(df > 0)) break;
    const double next = t - f / df;
    if (next > 1 && hops < 2 && (sweep.closed || seg + 1 < segments)) {
      seg = (seg + 1) % segments, t = 0, ++hops;
      controls(seg);
    } else if (next < 0 && hops < 2 && (sweep.closed || seg > 0)) {
      seg = (seg + segments - 1) % segments, t = 1, ++hops;
      controls(seg);
    } else {
      t = std::clamp(next, 0.0, 1.0);
    }
  }
  CatmullRom(c0, c1, c2, c3, t, &c, &d1, &d2);
  double r, dr1, dr2;
  CatmullRom(r0, r1, r2, r3, t, &r, &dr1, &dr2);
  // (The cubic can be farther than the chord: from inside a ring the
  // chord is nearer than the ring itself.)
  out.centre = c;
  out.distance = (p - c).norm();
  out.radius = std::max(r, 0.0);
  return out;
}

SweepLocation LocateOnSweep(const BallSweep& sweep, const Eigen::Vector3d& p) {
  const TrajectoryPoint near = NearestOnTrajectory(sweep, p);
  SweepLocation loc;
  loc.centre = near.centre;
  loc.radius = near.radius;
  loc.distance = near.distance;
  const SupportSurface& s1 = *sweep.support[0];
  const SupportSurface& s2 = *sweep.support[1];
  const double sign = sweep.convex ? 1.0 : -1.0;
  const Eigen::Vector3d u1 = sign * s1.Normal(loc.centre);
  const Eigen::Vector3d u2 = sign * s2.Normal(loc.centre);
  const Eigen::Vector3d v = p - loc.centre;
  // v ~ a u1 + b u2 in the cross-section plane.
  Eigen::Matrix<double, 3, 2> U;
  U.col(0) = u1;
  U.col(1) = u2;
  const Eigen::Matrix2d G = U.transpose() * U;
  const double det = G.determinant();
  double a = 0, b = 0;
  if (det > 1e-10) {
    const Eigen::Vector2d ab = G.ldlt().solve(U.transpose() * v);
    a = ab(0);
    b = ab(1);
  } else {
    // Tangent supports: no wedge; whichever side p is on.
    a = v.dot(u1);
    b = -1;
  }
  const double sd1 = s1.SignedDistance(p), sd2 = s2.SignedDistance(p);
  // The arc lies in the air for a concave blend (both signed distances
  // >= 0) and inside the material for a convex one (<= 0).
  const bool arc_side = sweep.convex ? (sd1 <= sweep.margin && sd2 <= sweep.margin)
                                     : (sd1 >= -sweep.margin && sd2 >= -sweep.margin);
  if (loc.radius > 0 && a >= 0 && b >= 0 && arc_side) {
    loc.piece = 2;
    loc.material_distance = sign * (loc.distance - loc.radius);
  } else {
    if (loc.radius > 0) {
      loc.piece = b < 0 ? 0 : 1;
    } else {
      // A crease: the support that bounds the material here.
      loc.piece = sweep.convex == (sd1 > sd2) ? 0 : 1;
    }
    loc.material_distance = sweep.convex ? std::max(sd1, sd2) : std::min(sd1, sd2);
  }
  return loc;
}

Eigen::Vector3d ProjectOntoSweep(const BallSweep& sweep, const SweepLocation& location,
                                 const Eigen::Vector3d& p) {
  if (location.piece == 2) {
    const Eigen::Vector3d v = p - location.centre;
    const double len = v.norm();
    if (len <= 0) return p;
    return location.centre + (location.radius / len) * v;
  }
  return sweep.support[location.piece]->Project(p);
}

}  // namespace blendseg
