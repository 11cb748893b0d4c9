// skeleton_start.h: the initial ball-centre trajectory of a blend patch by
// mesh contraction (paper 4.3.1, "Trajectory initialization"): CGAL's
// mean-curvature-flow skeleton of the patch, cut into chains.
//
// CGAL contracts closed meshes only, so each connected piece of the (open)
// patch is first closed into a thin shell: a copy of the piece offset along
// its vertex normals towards its centres of curvature (the side the rolling
// ball is on, for a fillet and for a round alike), reversed, and joined to
// the piece by a band of two triangles per boundary edge. Offsetting towards
// the ball rather than away from it puts the shell, and so its skeleton,
// between the patch and the ball-centre curve instead of outside the patch.
// The shell's thickness is offset_fraction times the piece's estimated
// radius (the inverse of the 90th percentile of its cross curvature, which
// keeps the copy short of the focal curve, where it would fold), capped at
// offset_fraction times twice its width estimate (2 area / boundary length)
// so that nearly flat pieces get a shell about as thick as they are wide. A
// flat piece is offset to the back of its faces.
//
// The skeleton is the medial curve of that shell, so it does NOT lie on the
// ball-centre curve: it runs through the middle of the shell's
// cross-section, about halfway between the ball centre and the surface.
// Measured with the default options on the 49 edge blends of ten
// ground-truth parts (tests/blend_fitting/skeleton_start_gt_test.cc): the
// nodes lie on average 0.57 r from the true trajectory (per patch 0.37 to
// 0.77 r; with noise of 0.0006 of the part's diagonal 0.45 to 0.70 r); on a
// quarter-cylinder strip 0.61 r, on a torus ring 0.55 r. offset_fraction
// 0.95 instead of 0.8 gives 0.52 r on the parts, 0.3 gives 0.76 r. It is a
// start for the eq. 10 iteration, not a fit.
#ifndef BLENDSEG_BLEND_FITTING_SKELETON_START_H_
#define BLENDSEG_BLEND_FITTING_SKELETON_START_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/mesh.h"

namespace blendseg {

struct SkeletonStartOptions {
  // Thickness of the closing shell as a fraction of the piece's estimated
  // ball radius (see above); in (0, 1). Default 0.8: thicker shells pull the
  // skeleton towards the ball centre, and the estimate's noise needs the
  // margin to the focal curve.
  double offset_fraction = 0.8;
  // Split a chain at a node where its direction turns by more than this
  // (degrees): the paper's "angle between consecutive skeleton edges
  // changes sharply", which marks where the ball radius or the direction
  // changes. Default 40.
  double split_angle_deg = 40;
  // The direction before and after a node is that of the chord over this
  // many piece widths (see above) of skeleton on each side, and split nodes
  // are at least twice that far apart (the sharpest kept). Contraction
  // rounds a corner over about a width, so the angle between two
  // consecutive edges, the paper's literal test (angle_window 0), stays
  // small at a 90 degree corner (14 degrees at most on a fillet swept along
  // an L) and only measures node wiggle. A chain that bends smoothly with a
  // radius below about 1.4 angle_window widths (a ring fillet around a boss
  // thinner than about 1.5 fillet radii) is cut too, into pieces at least
  // two windows long. Default 1.
  double angle_window = 1.0;
  // A spur is a chain with a free end (a skeleton node of degree 1) shorter
  // than this fraction of the piece's width estimate: the forks that
  // contraction leaves at the corners of the shell's ends, and the short end
  // pieces a sharp-turn split cuts off them. Spurs are dropped, those at a
  // junction first and shortest first (so that a junction left with two
  // chains joins them), unless nothing longer is left of the piece.
  // Default 1.
  double spur_length = 1.0;
  // Mean-curvature-flow contraction: stop when one iteration changes the
  // contracted surface's area by less than area_variation times the shell's
  // area, or after max_iterations. Defaults 1e-4 and 200 (CGAL: 1e-4, 500).
  double area_variation = 1e-4;
  int max_iterations = 200;
  // CGAL's quality/speed trade-off (w_H) and its medially-centred speed
  // trade-off (w_M, used only when medially_centered). Defaults are CGAL's:
  // 0.1 and 0.2.
  double quality_speed_tradeoff = 0.1;
  double medially_centered_speed_tradeoff = 0.2;
  // Attract the contraction to the shell's medial axis (CGAL's default,
  // Tagliasacchi et al. 2012; the paper's contraction, Au et al. 2008, has
  // no such term). Default false: the shell is thin and symmetric enough to
  // be centred without it, and it costs a ray cast per vertex per iteration.
  // Measured: on the ground-truth edge blends 0.57 r mean distance without,
  // 0.59 r with (worst patch 0.76 r / 0.71 r), and 3 to 14 times the time
  // with it on strips 7 to 150 widths long (25,600 faces: 0.6 s / 8.6 s).
  bool medially_centered = false;
};

// SkeletonChain is a polyline of skeleton nodes; when closed, the last node
// connects back to the first (the first is not repeated).
struct SkeletonChain {
  std::vector<Eigen::Vector3d> nodes;
  bool closed = false;
};

// SkeletonStart is the curve skeleton of the patch `faces` of `mesh` as
// chains, split at skeleton junctions (degree != 2) and sharp turns, with
// short spurs dropped. Pieces of the patch (faces connected through shared
// edges; non-manifold edges below) are closed and contracted one at a time,
// in the order of their lowest face id, and give their chains in that
// order; a piece that contracts to a single point gives one chain of one
// node. Time grows about linearly with the faces: 35 ms for a 1,280-face
// strip, 0.6 s for 25,600 faces (medially_centered: 0.1 s and 8.6 s).
// Within a piece, each open chain starts at its end nearer the centroid of
// the piece's first (lowest id) face, a closed chain starts at its node
// nearest it and runs along that face's corner 0 -> 1 edge, and chains come
// in order of their start's distance from it.
// Repeatability: CGAL orders edge collapses by memory address, so repeated
// runs on the same input give slightly different nodes and node counts: on
// the tests' strips about 1 % of the fillet radius apart along the chain
// and up to 20 % where a chain stops; the chains, their order, closedness
// and direction stayed the same.
// What the patch may be:
//  - any set of faces: duplicate face ids count once, zero-area faces are
//    ignored, faces are reoriented to agree within each piece;
//  - non-manifold: of more than two patch faces on an edge only the two
//    whose planes agree best are joined there (a fin standing on a strip
//    becomes a piece of its own), and a vertex where pieces or separate fans
//    of one piece meet (a bow tie) is split between them;
//  - several disconnected pieces: each gives its own chains;
//  - one face: a triangular prism, which contracts to one short chain near
//    the face's centroid, behind the face.
// Errors: INVALID_ARGUMENT naming the problem when an option is out of
// range, `faces` is empty, a face id or corner index is out of range, a
// coordinate is not finite, every face has zero area, a piece is not
// orientable (a Moebius strip) or cannot be closed into a manifold shell;
// CANCELLED / DEADLINE_EXCEEDED from context between contraction
// iterations; INTERNAL when CGAL's contraction itself fails.
absl::StatusOr<std::vector<SkeletonChain>> SkeletonStart(const Mesh& mesh,
                                                         const std::vector<int32_t>& faces,
                                                         const SkeletonStartOptions& options,
                                                         const RunContext& context);

}  // namespace blendseg

#endif  // BLENDSEG_BLEND_FITTING_SKELETON_START_H_
