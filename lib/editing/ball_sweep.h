// ball_sweep.h: the new surface of one edited blend and its supports.
//
// A blend after the edit is a ball of radius r(t) whose centre runs along
// the new trajectory, tangent to supports S1 and S2. Near the blend the new
// part surface is: S1, then the sphere arc between the two contact points,
// then S2. At a trajectory node c the contact directions are u_k = +n_k(c)
// for a convex blend (the centre lies inside the material) and -n_k(c) for
// a concave one; a point p belongs to the arc when p - c lies in the wedge
// spanned by u1 and u2. Sharpening (r = 0) leaves S1 and S2 meeting in a
// crease.
#ifndef BLENDSEG_EDITING_BALL_SWEEP_H_
#define BLENDSEG_EDITING_BALL_SWEEP_H_

#include <vector>

#include <Eigen/Core>

#include "editing/support_surface.h"

namespace blendseg {

struct BallSweep {
  const SupportSurface* support[2] = {nullptr, nullptr};
  bool convex = true;
  bool closed = false;
  std::vector<Eigen::Vector3d> nodes;  // ball centres, >= 1
  std::vector<double> radii;           // per node, >= 0
  // How far a point may lie past a support (on the far side from the arc)
  // and still belong to the arc, e.g. a few edge lengths: it keeps the
  // wedge, an unbounded cone, from reaching through the part.
  double margin = 0;
};

// Where a point lies relative to a sweep.
struct SweepLocation {
  Eigen::Vector3d centre;  // nearest point of the trajectory
  double radius = 0;       // ball radius there
  double distance = 0;     // |p - centre|
  // Which part of the new surface p projects to: 0 = S1, 1 = S2, 2 = arc.
  int piece = 0;
  // Signed distance to the new surface, > 0 outside the material.
  double material_distance = 0;
};

// The nearest point of the trajectory: the nearest point of the node
// polyline, refined on the Catmull-Rom cubic through the nodes around it;
// the radius interpolated the same way.
struct TrajectoryPoint {
  Eigen::Vector3d centre;
  double radius = 0;
  double distance = 0;  // |p - centre|
};
TrajectoryPoint NearestOnTrajectory(const BallSweep& sweep, const Eigen::Vector3d& p);

// LocateOnSweep finds the nearest trajectory point and classifies p.
SweepLocation LocateOnSweep(const BallSweep& sweep, const Eigen::Vector3d& p);

// ProjectOntoSweep: the closest point of the new surface (S1, arc or S2, by
// the location's piece).
Eigen::Vector3d ProjectOntoSweep(const BallSweep& sweep, const SweepLocation& location,
                                 const Eigen::Vector3d& p);

// NearestOnPolyline: the nearest point of the polyline (closed: wrapping)
// to p, with the segment index and the fraction along it.
struct PolylinePoint {
  Eigen::Vector3d point;
  int segment = 0;    // nodes[segment] .. nodes[segment + 1]
  double fraction = 0;
  double distance = 0;
};
PolylinePoint NearestOnPolyline(const std::vector<Eigen::Vector3d>& nodes, bool closed,
                                const Eigen::Vector3d& p);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_BALL_SWEEP_H_
