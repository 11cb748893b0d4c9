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

SweepLocation LocateOnSweep(const BallSweep& sweep, const Eigen::Vector3d& p) {
  const PolylinePoint near = NearestOnPolyline(sweep.nodes, sweep.closed, p);
  const int n = static_cast<int>(sweep.nodes.size());
  SweepLocation loc;
  loc.centre = near.point;
  loc.radius = n == 1 ? sweep.radii[0]
                      : (1 - near.fraction) * sweep.radii[near.segment] +
                            near.fraction * sweep.radii[(near.segment + 1) % n];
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
