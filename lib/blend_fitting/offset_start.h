// offset_start.h: a start for the rolling-ball fit from offset points.
//
// On a rolling-ball blend of radius r, the ball centre touching the surface
// at p lies at p - r n (n the outward normal at p, for a convex blend; p + r n
// for a concave one). So the blend's points offset by the signed radius
// cluster along the centre trajectory, whatever the mesh's tessellation,
// where the paper's mesh-contraction start follows the strip's own shape
// (paper-notes, stage 5: the start the paper admits can be poor).
#ifndef BLENDSEG_BLEND_FITTING_OFFSET_START_H_
#define BLENDSEG_BLEND_FITTING_OFFSET_START_H_

#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "blend_fitting/rolling_ball.h"
#include "common/stage.h"

namespace blendseg {

struct ChainExtractionOptions {
  // A chain is split where consecutive node edges turn by more than this
  // (radians): the paper splits a blend into sub-trajectories where the
  // skeleton turns sharply. Default 0.7 (40 degrees).
  double split_angle = 0.7;
  // Branches shorter than this many node spacings are dropped as spurs.
  // Default 3.
  double min_branch_spacings = 3;
};

// ChainsFromPoints orders a cloud of points that lie along one or more
// curves (offset points, contracted vertices) into chains of nodes about
// `spacing` apart: a greedy covering by nodes, each moved to the mean of its
// points, joined by a minimum spanning tree; the tree's longest path is the
// main chain, long side branches are further chains (where trajectories
// branch), short spurs are dropped; a chain whose ends meet is closed; chains
// are split at sharp turns. Deterministic for a given point order. Returns no
// chain for fewer than two distinct nodes.
std::vector<BallChain> ChainsFromPoints(const std::vector<Eigen::Vector3d>& points,
                                        double spacing, const ChainExtractionOptions& options);

// OffsetStart offsets every point by its signed radius (positive = convex:
// centre at p - signed_radius * n; one radius per point, so that a blend
// whose radius varies offsets each point by its own) and orders the offsets
// into chains spaced `spacing` apart. INVALID_ARGUMENT when sizes differ, a
// radius is 0 or not finite, or the spacing is not positive.
absl::StatusOr<std::vector<BallChain>> OffsetStart(const std::vector<Eigen::Vector3d>& points,
                                                   const std::vector<Eigen::Vector3d>& normals,
                                                   const std::vector<double>& signed_radii,
                                                   double spacing,
                                                   const ChainExtractionOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_BLEND_FITTING_OFFSET_START_H_
