// fit_blends.h: stage 5, rolling-ball fitting of every blend patch (paper
// 4.3.1): radius, ball-centre trajectory as nodes, a cubic B-spline and a
// dense polyline, a radius profile where the radius varies, and
// sub-trajectories where the blend is several.
#ifndef BLENDSEG_BLEND_FITTING_FIT_BLENDS_H_
#define BLENDSEG_BLEND_FITTING_FIT_BLENDS_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "blend_fitting/offset_start.h"
#include "blend_fitting/rolling_ball.h"
#include "blend_fitting/skeleton_start.h"
#include "common/stage.h"
#include "curvature/curvature.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

enum class BlendRadiusMode : int {
  // Variable for blends that fit no primitive, constant for cylinder and
  // torus blends (whose radius is constant by construction).
  kAuto = 0,
  kConstant = 1,
  kVariable = 2,
};

struct BlendFitOptions {
  // The start trajectory. Default kAuto (see BlendStart); kSkeleton is the
  // paper's.
  BlendStart start = BlendStart::kAuto;
  BlendRadiusMode radius_mode = BlendRadiusMode::kAuto;
  // Trajectory node spacing, in ball radii (never below 1.5 mean edge
  // lengths of the patch). Default 0.5.
  double node_spacing = 0.5;
  // A variable-radius fit is reported as a radius profile when its radii
  // spread (max - min) by more than this fraction of their mean; below that
  // the blend is reported with one radius. Default 0.05.
  double profile_threshold = 0.05;
  RollingBallOptions rolling_ball;
  ChainExtractionOptions chains;
  SkeletonStartOptions skeleton;
};

// ValidateBlendFitOptions names the first option out of range.
absl::Status ValidateBlendFitOptions(const BlendFitOptions& options);

// FitBlends first merges adjacent blend patches that are pieces of one
// blend (see MergeBlendPieces in the .cc; only when merge_tolerance > 0:
// the largest rms distance of a union's vertices to its rolling ball, e.g.
// the refinement's fit tolerance), renumbering `face_patch` and `patches`.
// Then it fits every patch of class kBlend in `patches` (ids = indices;
// `face_patch` gives each face's patch) and fills its BlendParams: radius,
// radius_profile, trajectory (B-spline sampled at about the mean edge
// length), bspline, sections and convergence; supports are left as they
// are. A sphere blend (a corner where the ball does not roll) keeps its
// single-point trajectory. A blend whose fit fails (too few faces, no start)
// keeps what the fitting stage gave it and reports convergence.iterations 0.
// Deterministic; independent of pose and scale. CANCELLED /
// DEADLINE_EXCEEDED from the context.
absl::Status FitBlends(const Mesh& mesh, const FaceGraph& graph, const FaceCurvature& curvature,
                       double merge_tolerance, const BlendFitOptions& options,
                       const RunContext& context, std::vector<int32_t>* face_patch,
                       std::vector<Patch>* patches);

}  // namespace blendseg

#endif  // BLENDSEG_BLEND_FITTING_FIT_BLENDS_H_
