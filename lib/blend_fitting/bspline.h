// bspline.h: cubic B-spline interpolation of a ball-centre trajectory
// (paper 4.3.1: "a cubic B-spline curve through the nodes"), evaluation and
// dense sampling.
//
// Conventions of the curves InterpolateCubicBSpline returns, so that any
// standard de Boor evaluator reproduces them from the knots alone:
//  - degree 3; knots.size() == control_points.size() + 4; knots are
//    non-decreasing; the curve's domain is [knots[3], knots[n]] with
//    n = control_points.size(), and it is [0, 1] for every curve returned.
//  - Parameters are chord length: node i sits at (sum of the chords up to i)
//    / (total chord length). Chord length rather than centripetal because
//    the trajectories are smooth (the skeleton start is split at sharp
//    turns) and on smooth data chordal cubic interpolation is fourth-order
//    accurate (Floater, IMA J. Numer. Anal. 2006) where uniform and
//    centripetal parameters are in general only second-order; it also makes
//    the parameter close to arclength, which the radius profile uses.
//    Centripetal would be the choice for data with sharp corners.
//  - Open curves (m >= 4 points Q_0..Q_{m-1}, parameters t_0 = 0 .. t_{m-1} = 1):
//    clamped knots {0,0,0,0, u_4 .. u_{m-1}, 1,1,1,1} with the interior
//    knots averaged from the parameters (Piegl & Tiller, The NURBS Book,
//    eq. 9.8: u_{j+3} = (t_j + t_{j+1} + t_{j+2}) / 3), m control points; the
//    curve starts at Q_0 and ends at Q_{m-1}.
//  - Open curves through 2 or 3 points: the line segment / the quadratic
//    through them, written as one cubic Bezier segment (degree-elevated;
//    4 control points, knots {0,0,0,0,1,1,1,1}), so every curve is cubic.
//  - Closed curves (m >= 2 points; the curve returns from Q_{m-1} to Q_0):
//    the C2 periodic cubic spline with a knot at every node. The parameters
//    include the closing chord, t_0 = 0 .. t_{m-1} < 1, t_m = 1 (the seam),
//    and are extended periodically, t_{j+m} = t_j + 1. knots[i] = t_{i-3}
//    for i = 0 .. m+6 (so knots[3] = 0, knots[m+3] = 1 and knots run
//    slightly outside [0, 1] at both ends: the knots are NOT clamped) and
//    control_points = P_0 .. P_{m-1}, P_0, P_1, P_2 (m + 3 points; the last
//    three repeat the first three). The periodic knot spacing plus the
//    wrapped control points make the curve C2 across the seam, and
//    C(0) = C(1) = Q_0. Two points give a degenerate loop that runs from
//    Q_0 to Q_1 and back along their segment.
#ifndef BLENDSEG_BLEND_FITTING_BSPLINE_H_
#define BLENDSEG_BLEND_FITTING_BSPLINE_H_

#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "patches/patch.h"

namespace blendseg {

// InterpolateCubicBSpline returns the cubic B-spline through `points` in
// order (conventions above). Consecutive points closer than 1e-12 of the
// polyline's length are merged first (also the last and first of a closed
// curve, so a polyline that repeats its first point is accepted), and the
// curve then passes through every input point.
// INVALID_ARGUMENT when fewer than 2 points are given, a coordinate is not
// finite, or all points coincide; INTERNAL if the interpolation system is
// numerically singular (distinct chord-length parameters make it regular).
absl::StatusOr<BSplineCurve> InterpolateCubicBSpline(const std::vector<Eigen::Vector3d>& points,
                                                     bool closed);

// EvaluateBSpline is the point at parameter u (de Boor's algorithm) of any
// B-spline with knots.size() == control_points.size() + degree + 1 and
// non-decreasing knots (clamped or not). u is clamped to the domain
// [knots[degree], knots[control_points.size()]]. A curve that breaks the
// size rule (for example the empty "no curve" BSplineCurve) gives NaN.
Eigen::Vector3d EvaluateBSpline(const BSplineCurve& curve, double u);

// SampleBSpline is a polyline along the curve over its whole domain with
// consecutive points at most max_spacing apart (straight-line distance). It
// starts at the domain start and ends at the domain end; for a closed curve
// (first and last sample within 1e-12 of the curve's extent of each other)
// the end point is left out instead of repeating the first. Each knot span is
// sampled at equal parameter steps, as many as its speed bound (the largest
// control point of the derivative curve, times the span's parameter length,
// bounds the span's arclength) divided by max_spacing, so no stretch of
// curve longer than max_spacing lies between two samples. Empty when
// max_spacing is not a positive finite number or the curve is invalid (as in
// EvaluateBSpline).
std::vector<Eigen::Vector3d> SampleBSpline(const BSplineCurve& curve, double max_spacing);

}  // namespace blendseg

#endif  // BLENDSEG_BLEND_FITTING_BSPLINE_H_
