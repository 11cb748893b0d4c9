// rolling_ball.h: the paper's rolling-ball fit of one blend (4.3.1, eq. 10-11).
//
// A rolling-ball blend is the surface swept by a ball of radius r whose
// centre moves along a curve c(t). Given the blend's surface samples (the
// pipeline passes its vertices; the paper uses face centroids) and a first
// guess of c as a chain of nodes, the fit iterates until r stops changing.
// The paper alternates two updates (RollingBallOptions::alternate):
//   r   <- the weighted mean distance of the samples to the trajectory;
//   c_i <- the nodes that minimise
//          E = sum_k w_k |dist(x_k, c) - r(x_k)| + beta2 * sum_i |c_i - (c_{i-1} + c_{i+1}) / 2|,
// where dist(x_k, c) is the distance of sample k to its nearest trajectory
// segment. Both sums are L1 as in the paper; each node update is one
// Gauss-Newton step of the iteratively reweighted least-squares form of E (the
// paper's eq. 11 linearises the same distance to a segment), so the data term
// is robust to stray samples at the blend's borders. By default r is an
// unknown of that same step instead of a separate update (see `alternate`).
//
// With a variable radius (eq. 13's r(u_i) read backwards), r is one value per
// node, linear along each segment, updated with the nodes in the same
// least-squares step and kept smooth by a second-difference penalty.
#ifndef BLENDSEG_BLEND_FITTING_ROLLING_BALL_H_
#define BLENDSEG_BLEND_FITTING_ROLLING_BALL_H_

#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/stage.h"

namespace blendseg {

struct RollingBallOptions {
  // beta2 of eq. 10: weight of the smoothness term (paper: 0.4). The term is
  // a length like the data term, and the data term is normalised to the
  // samples' mean weight, so beta2 means the same for any tessellation.
  double beta2 = 0.4;
  // Iteration cap of the alternating updates. Default 50.
  int max_iterations = 50;
  // Converged when r changes by less than this fraction between two
  // iterations (and the nodes by less than this fraction of r). Default 1e-5.
  double radius_tolerance = 1e-5;
  // Fit one radius per node instead of one for the whole trajectory.
  bool variable_radius = false;
  // The paper alternates: r <- mean distance, then the nodes with r held
  // fixed. On a blend's cross-section arc (at most a half turn) moving the
  // centre towards the arc and shrinking r change the distances almost
  // alike, so the alternation crawls (on a quarter-turn fillet started 0.35 r
  // off the axis it stalls 0.15 r away). false (the default) updates r with
  // the nodes in one Gauss-Newton step; true is the paper's alternation.
  bool alternate = false;
  // Weight of the second-difference penalty on the per-node radii, relative
  // to beta2's smoothness of the nodes. Default 4.
  double radius_smoothness = 4;
};

// BallChain is a trajectory: ball-centre nodes in order, open or closed.
struct BallChain {
  std::vector<Eigen::Vector3d> nodes;
  bool closed = false;
};

struct RollingBallFit {
  BallChain chain;                   // the fitted nodes
  double radius = 0;                 // constant radius, or the mean of node_radius
  std::vector<double> node_radius;   // one per node (all equal when constant)
  int iterations = 0;
  double energy = 0;                 // E of eq. 10 at the end, per unit sample weight
  double rms_residual = 0;           // rms of dist(x_k, c) - r(x_k)
  double max_residual = 0;           // largest |dist(x_k, c) - r(x_k)|
  bool converged = false;
};

// FitRollingBall fits one trajectory to `samples` (e.g. face centroids) with
// `weights` (e.g. face areas; empty = all 1), starting from `start` (at least
// two nodes; an open start's end segments extend as rays so that samples past
// the ends pull the ends outward). At the end the ends of an open chain are
// moved to the extreme projections of the samples, so the chain spans the
// blend. Errors: INVALID_ARGUMENT (too few nodes or samples, sizes differ,
// options out of range), CANCELLED / DEADLINE_EXCEEDED from the context
// (checked every iteration).
absl::StatusOr<RollingBallFit> FitRollingBall(const std::vector<Eigen::Vector3d>& samples,
                                              const std::vector<double>& weights,
                                              const BallChain& start,
                                              const RollingBallOptions& options,
                                              const RunContext& context);

// ResampleChain returns the chain with nodes spaced about `spacing` apart
// along its length (at least 2 nodes for an open chain, 4 for a closed one).
BallChain ResampleChain(const BallChain& chain, double spacing);

// ChainLength is the polyline length, including the closing segment of a
// closed chain.
double ChainLength(const BallChain& chain);

}  // namespace blendseg

#endif  // BLENDSEG_BLEND_FITTING_ROLLING_BALL_H_
