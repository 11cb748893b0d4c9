// primitive_fit.h: orthogonal-distance fitting of planes, spheres, cylinders,
// cones and tori to a point sample of a patch (paper section 4.3), with a
// normal-based initialisation that works on partial patches (a fillet strip
// a few triangles wide, a 30 degree cap) and robust (Huber, then Tukey)
// reweighting so that a few faces of a neighbouring surface do not bend the
// fit.
//
// Everything runs in a local frame (origin at the weighted centroid, unit =
// RMS radius of the points about it), so results do not depend on units or
// pose. Initial candidates, per type:
//  - plane: weighted PCA.
//  - sphere: Pratt's algebraic fit; the point closest to all normal lines.
//  - cylinder: axis = the direction least spanned by the normals (smallest
//    eigenvector of the weighted normal scatter); then a Pratt circle fit, or
//    the point where the projected normal lines meet, in the plane
//    orthogonal to it.
//  - cone: the normals make a constant angle with the axis, so their tips lie
//    on a plane whose normal is the axis (smallest eigenvector of the centred
//    normal covariance; the cylinder axis is a second candidate, for nearly
//    cylindrical cones); the axis position is where the projected normal
//    lines meet; the half angle comes from the mean normal.axis or from
//    regressing radius on height.
//  - torus: every normal line meets the axis; the axis is the line closest to
//    all of them in the Pluecker sense (a . (q_i x n_i) + n_i . m = 0, linear
//    in the axis (a, m): smallest eigenvectors of a 6x6 scatter, the pencil
//    of the two smallest resolved by the Pluecker constraint a . m = 0); then
//    the minor circle in the meridian half-plane (Pratt, or normal lines).
// Each candidate is screened by a short Huber-weighted Levenberg-Marquardt
// run on the signed orthogonal distances; the best (median residual) is
// refined by iteratively reweighted LM (weights = sample weight x Huber, then
// Tukey, weight of residual / (1.4826 MAD)). Samples larger than
// FitOptions::max_subsample are fitted on a deterministic stratified
// subsample and then polished on all points (a few reweighted Gauss-Newton
// steps), so the cost is linear in the sample size and the result is, to
// about 1 % of its statistical error, that of a fit to every point.
//
// Degenerate limits. Some types contain others as limits; a fit that runs
// into one is FAILED_PRECONDITION, not a primitive with absurd parameters:
//  - sphere or cylinder radius beyond max_size_ratio x the sample size: a
//    plane;
//  - cone apex beyond max_size_ratio x the size (half angle -> 0): a
//    cylinder; half angle within 1 / max_size_ratio of 90 degrees: a plane;
//  - torus major radius R beyond max_size_ratio x the size: a cylinder along
//    the tube (or a cone or plane when the minor radius r grows too, the
//    meridian circle tending to a line); R below min_torus_major_ratio x r:
//    a sphere (R = 0 leaves the axis undetermined); a spindle torus (R < r)
//    with a singular apex inside the sample: a folded sphere or plane;
//  - a cylinder is also the torus limit R, r -> infinity with R - r fixed
//    (the inner equator), reported the same way once R exceeds the limit.
// Samples that admit no surface at all (points all coincide or are collinear)
// are INVALID_ARGUMENT. Below the limits the nested types are close in rms:
// a torus strip whose tube-centre line bends by less than the noise over
// the strip (sagitta L^2 / 8R) is, within the noise, a cylinder along the
// tube; a noisy cylinder is fitted a little better by a cone of tiny half
// angle or a torus of huge R. More general types always fit noise slightly
// better, so choose a type with SimplestAdequateFit(), not the raw rms
// order.
#ifndef BLENDSEG_FITTING_PRIMITIVE_FIT_H_
#define BLENDSEG_FITTING_PRIMITIVE_FIT_H_

#include <string_view>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/cancel.h"
#include "patches/patch.h"

namespace blendseg {

// FitSample: the points to fit. normals are unit surface normals at the
// points (e.g. area-weighted vertex normals or face normals of the mesh;
// noise is fine); they must be consistently oriented (all outward or all
// inward) for the cone, and are normalised on input. They may be empty for
// planes and spheres; the other types need them. weights are >= 0 (e.g. the
// area a point stands for); empty means all 1. Points of weight 0 are
// ignored, also in rms/max.
struct FitSample {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> weights;
};

// Ordered by number of parameters: 3, 4, 5, 6, 7.
enum class PrimitiveType { kPlane, kSphere, kCylinder, kCone, kTorus };

// "plane", "sphere", "cylinder", "cone", "torus".
std::string_view PrimitiveTypeName(PrimitiveType type);

// The patch class of a surface of this type (by geometry; whether it is a
// blend is decided by its role, see refinement/blend_roles.h).
PatchClass PatchClassOf(PrimitiveType type);

// The fewest points (of positive weight) a type is fitted to: its number of
// parameters (plane 3, sphere 4, cylinder 5, cone 6, torus 7).
int MinimumSamplePoints(PrimitiveType type);

// Whether fitting the type needs normals (cylinder, cone, torus).
bool PrimitiveNeedsNormals(PrimitiveType type);

enum class RobustLoss {
  kLeastSquares,  // plain orthogonal least squares
  kHuber,         // Huber weights, k = huber_k sigma
  kTukey,         // Huber while screening and for one round, then Tukey's
                  // biweight, c = tukey_c sigma (rejects far outliers)
};

struct FitOptions {
  RobustLoss loss = RobustLoss::kTukey;
  double huber_k = 1.345;
  double tukey_c = 4.685;
  // Reweighting rounds of the refinement, and Levenberg-Marquardt iterations
  // per round (caps; PrimitiveFit::converged says whether they sufficed).
  // Each initial candidate is first screened by one short Huber round (at
  // most 10 iterations); subsampled fits end with at most 5 rounds of one
  // Gauss-Newton step each on the full sample.
  int max_robust_rounds = 8;
  int max_iterations = 20;
  // Convergence: an LM step below tolerance x (1 + size of the primitive) in
  // the local frame (unit = RMS radius of the sample). Reweighting converges
  // only linearly (about 0.15 per round for Tukey), so a round also counts as
  // converged when its step is statistically negligible: below 0.05 standard
  // errors of the fit (s' J'WJ s <= (0.05 sigma)^2).
  double tolerance = 1e-8;
  // Larger samples are first fitted on this many points (stratified by index,
  // deterministic), then polished on all. 0 = always use every point; else
  // at least 64.
  int max_subsample = 2048;
  // Degenerate limits, see the file comment.
  double max_size_ratio = 1e4;
  double min_torus_major_ratio = 1e-3;
  // Polled between the candidates' screenings and between refinement rounds
  // (a fit of a large sample can take tens of milliseconds): a fit that
  // sees it cancelled returns its CANCELLED / DEADLINE_EXCEEDED status.
  // Null = never cancelled. Not validated; it does not change a fit.
  const CancelToken* cancel = nullptr;
};
// Options out of range (k, c, tolerance <= 0; caps < 1; max_subsample in
// 1..63; max_size_ratio <= 1; min_torus_major_ratio outside [0, 1)) are
// INVALID_ARGUMENT.

using PrimitiveFitParams =
    std::variant<PlaneParams, SphereParams, CylinderParams, ConeParams, TorusParams>;

// PrimitiveFit: the fitted primitive in the sample's coordinates.
//  - plane: point = the foot of the weighted centroid; normal oriented to
//    agree with the weighted sum of the sample's normals (without normals:
//    canonical sign, see below);
//  - sphere: centre, radius;
//  - cylinder: axis_point = the axis point closest to the weighted centroid;
//  - cone: apex, axis_dir from the apex into the nappe holding the sample;
//  - torus: centre (on the axis, in the plane of the tube-centre circle).
// Cylinder and torus axis_dir signs are canonical: the component of largest
// magnitude is positive.
struct PrimitiveFit {
  PrimitiveType type = PrimitiveType::kPlane;
  PrimitiveFitParams params;
  // For sphere, cylinder, cone and torus: the sample's normals point, on
  // weighted average, towards the centre / axis / tube-centre circle (a hole,
  // a concave fillet). PrimitiveNormal follows it. Always false for planes and
  // for samples without normals.
  bool inward = false;
  double rms = 0;      // sqrt(sum w d^2 / sum w), d = PrimitiveDistance
  double max = 0;      // over points of positive weight
  int iterations = 0;  // LM / Gauss-Newton steps taken for the chosen candidate
  bool converged = false;
};

// FitPrimitive fits one type. INVALID_ARGUMENT: fewer points of positive
// weight than MinimumSamplePoints(type); normals or weights neither empty nor
// one per point; a non-finite coordinate, normal or weight; a zero normal; a
// negative weight; no normals for a type that needs them; all points
// coincident or collinear. FAILED_PRECONDITION: the fit reaches a degenerate
// limit of the type (see the file comment), or no initialisation exists
// (e.g. normals that do not vary, for a cylinder).
absl::StatusOr<PrimitiveFit> FitPrimitive(const FitSample& sample, PrimitiveType type,
                                          const FitOptions& options = {});

// FitAllPrimitives fits every type the sample supports (enough points;
// normals where needed) and returns those that fit (no FAILED_PRECONDITION),
// sorted by rms, smallest first. Input errors that concern every type (sizes,
// non-finite values, degenerate point sets, fewer than 3 points) are
// returned as INVALID_ARGUMENT.
absl::StatusOr<std::vector<PrimitiveFit>> FitAllPrimitives(const FitSample& sample,
                                                           const FitOptions& options = {});

// SimplestAdequateFit: among fits, the one of fewest parameters whose rms is
// at most max(absolute_tolerance, (1 + relative_margin) x the smallest rms).
// nullptr for an empty list. The pointer is into fits. The default margin:
// with 100 noisy points, two extra parameters fitted to pure noise lowered
// the rms by over 5 % in 1 of 30 noise samples (a cylinder strip against a
// torus whose inner equator hugs it), by 10 % in none of 60; a real
// difference of type (a torus strip against its best cylinder) is far
// larger. absolute_tolerance is e.g. the mesh's chordal tolerance.
const PrimitiveFit* SimplestAdequateFit(const std::vector<PrimitiveFit>& fits,
                                        double relative_margin = 0.1,
                                        double absolute_tolerance = 0);

// PrimitiveDistance: unsigned distance from p to the surface, in closed form.
// The cone is the single nappe (points behind the apex measure to the apex);
// the torus is the full surface of revolution of the minor circle (both
// meridian circles, so spindle tori are exact too).
double PrimitiveDistance(const PrimitiveFit& fit, const Eigen::Vector3d& p);

// PrimitiveNormal: unit normal of the surface at the foot point of p (the
// closest surface point). Orientation: planes use the fitted normal; the
// others point away from the centre / axis / tube-centre circle, reversed
// when fit.inward. Where that normal is undefined or the foot point is not
// unique it still returns a unit vector: (p - apex) / |p - apex| when the
// cone's apex is the foot point; the radial direction for p on a torus's
// tube-centre circle; an arbitrary unit vector orthogonal to the axis for p
// on a cylinder or torus axis; +z at a sphere's centre.
Eigen::Vector3d PrimitiveNormal(const PrimitiveFit& fit, const Eigen::Vector3d& p);

}  // namespace blendseg

#endif  // BLENDSEG_FITTING_PRIMITIVE_FIT_H_
