// new_trajectory.h: the ball-centre trajectory for a new radius (paper
// eq. 12, and eq. 13 for a radius that varies along the trajectory): every
// node moves to where the ball touches both supports, starting from the
// fitted trajectory, so it keeps its place along the blend. Trajectory ends
// obey the geometry they meet: at a corner where blends meet, the ball also
// touches the third surface; where the blend runs into a face, the centre
// lies on that face.
#ifndef BLENDSEG_EDITING_NEW_TRAJECTORY_H_
#define BLENDSEG_EDITING_NEW_TRAJECTORY_H_

#include <functional>
#include <vector>

#include <Eigen/Core>

#include "editing/support_surface.h"

namespace blendseg {

struct TrajectoryEnd {
  enum class Kind { kFree, kCorner, kOnFace };
  Kind kind = Kind::kFree;
  const SupportSurface* third = nullptr;  // kCorner, kOnFace
  // kCorner: which corner (ends with the same key meet in one ball): the
  // corner patch id, or for a sharp corner -2 - its mesh vertex.
  int64_t corner_key = -1;
};

struct TrajectoryProblem {
  const SupportSurface* support[2] = {nullptr, nullptr};
  bool convex = true;  // centre inside the material: signed distances -r
  bool closed = false;
  std::vector<Eigen::Vector3d> start;  // the fitted trajectory, >= 2 nodes
  TrajectoryEnd ends[2];               // at start.front() and start.back()
  // The new radius at arclength fraction t in [0, 1] of the trajectory.
  std::function<double(double)> radius;
  double node_spacing = 1;  // of the result
};

struct NewTrajectory {
  std::vector<Eigen::Vector3d> nodes;
  std::vector<double> radii;
  double max_residual = 0;  // largest |distance to a support - radius| over nodes
};

// SolveBallCentre: Gauss-Newton with minimum-norm steps from `start` for
// the point whose signed distances to `surfaces` equal `targets` (2 or 3).
Eigen::Vector3d SolveBallCentre(const std::vector<const SupportSurface*>& surfaces,
                                const std::vector<double>& targets,
                                const Eigen::Vector3d& start);

// SolveTrajectory returns the new nodes, resampled at node_spacing (closed
// trajectories stay closed; the first node is not repeated).
NewTrajectory SolveTrajectory(const TrajectoryProblem& problem);

// ArclengthFractions of a polyline's nodes (closed: the closing segment
// counts in the total, the first node is 0).
std::vector<double> ArclengthFractions(const std::vector<Eigen::Vector3d>& nodes, bool closed);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_NEW_TRAJECTORY_H_
