// option_ranges.cc: see option_ranges.h. Each row's comment says why its
// bounds are where they are; the proto comments state the same ranges.
#include "pipeline/option_ranges.h"

#include <cmath>
#include <iterator>

#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Row shorthands: closed [min, max], half-open (min, max], [min, max), open
// (min, max), and whole numbers [min, max].
constexpr OptionRange Closed(const char* field, double min, double max) {
  return OptionRange{field, min, max, false, false, false};
}
constexpr OptionRange AboveTo(const char* field, double min, double max) {
  return OptionRange{field, min, max, true, false, false};
}
constexpr OptionRange FromBelow(const char* field, double min, double max) {
  return OptionRange{field, min, max, false, true, false};
}
constexpr OptionRange Open(const char* field, double min, double max) {
  return OptionRange{field, min, max, true, true, false};
}
constexpr OptionRange Integer(const char* field, double min, double max) {
  return OptionRange{field, min, max, false, false, true};
}

constexpr OptionRange kSegmentRanges[] = {
    // Cost per face grows with the square of the radius (10: ~700 faces
    // per neighbourhood).
    AboveTo("curvature.neighbourhood_radius", 0, 10),
    // 1: every radius of curvature up to the part's size counts as fully
    // bent; larger values change nothing.
    AboveTo("initial_labelling.curvature_length", 0, 1),
    // Widths and weights on curvatures normalised to [0, 1]: beyond these
    // bounds the terms are flat or dominate completely. A width's floor keeps
    // the unary costs k^2 / 2 sigma^2 finite (<= 5000); a denormal one made
    // them infinite and the labelling refuse its own problem.
    Closed("initial_labelling.sigma1", 0.01, 10),
    Closed("initial_labelling.beta1", 0, 100),
    Closed("initial_labelling.xi", 0, 100),
    // 1 = a superfacet per face; 1e6 = one per stage-1 region on any mesh
    // the server takes.
    Closed("superfacets.lambda", 1, 1e6),
    Closed("superfacets.alpha", 0, 1e4),
    // Up to "never cross a class border".
    Closed("superfacets.eps_same", 0, 1e6),
    Closed("superfacets.eps_different", 0, 1e6),
    // Each Lloyd iteration is a pass over the mesh.
    Integer("superfacets.max_iterations", 0, 200),
    FromBelow("superfacets.converged_fraction", 0, 1),
    Closed("superfacet_labelling.sigma", 0.01, 10),
    Closed("superfacet_labelling.beta", 0, 100),
    Closed("superfacet_labelling.xi", 0, 100),
    // The variance of values in [0, 1] is at most 0.25.
    AboveTo("superfacet_labelling.k3_variance_scale", 0, 10),
    Closed("superfacet_labelling.instance_angle", 0, kPi),
    // K1 is normalised to [0, 1]: 1 = never split.
    Closed("superfacet_labelling.instance_curvature", 0, 1),
    // PatchMethod: UNSPECIFIED, PAPER, FIT_DRIVEN.
    Integer("patch_method", 0, 2),
    AboveTo("refinement.noise_factor", 0, 100),
    // A fraction of the part diameter.
    AboveTo("refinement.tolerance_floor", 0, 0.1),
    Open("refinement.normal_tolerance", 0, kPi / 2),
    AboveTo("refinement.inlier_fraction", 0, 1),
    Integer("refinement.min_region_faces", 1, 100000),
    Open("refinement.sharp_angle", 0, kPi),
    // Each round refits every region.
    Integer("refinement.max_rounds", 1, 20),
    AboveTo("blend_roles.tangent_angle", 0, kPi),
    AboveTo("blend_roles.tangent_angle_mesh", 0, kPi),
    AboveTo("blend_roles.tangent_fraction", 0, 1),
    AboveTo("blend_roles.max_arc", 0, 2 * kPi),
    // BlendFitStart: UNSPECIFIED, AUTO, PRIMITIVE, OFFSET, SKELETON.
    Integer("blend_fitting.start", 0, 4),
    // BlendRadiusMode: UNSPECIFIED, AUTO, CONSTANT, VARIABLE.
    Integer("blend_fitting.radius_mode", 0, 3),
    Closed("blend_fitting.beta2", 0, 100),
    // Each iteration is a Gauss-Newton step per blend.
    Integer("blend_fitting.max_iterations", 1, 1000),
    AboveTo("blend_fitting.radius_tolerance", 0, 0.1),
    Integer("blend_fitting.alternate", 0, 1),
    // In ball radii (the fit keeps at least 1.5 mean edge lengths).
    AboveTo("blend_fitting.node_spacing", 0, 10),
    AboveTo("blend_fitting.split_angle", 0, kPi),
    Closed("blend_fitting.profile_threshold", 0, 10),
    Closed("blend_fitting.radius_smoothness", 0, 1000),
};

constexpr OptionRange kEditRanges[] = {
    // Below 0.1 the zone's face count grows 100-fold and more.
    Closed("edit_options.edge_length_factor", 0.1, 10),
    // Each round remeshes the whole zone.
    Integer("edit_options.remesh_iterations", 0, 20),
};

// BoundText writes a bound, naming the multiples of pi the table uses.
std::string BoundText(double value) {
  if (value == kPi) return "pi";
  if (value == kPi / 2) return "pi/2";
  if (value == 2 * kPi) return "2pi";
  return absl::StrCat(value);
}

}  // namespace

absl::Span<const OptionRange> SegmentOptionRanges() { return kSegmentRanges; }

absl::Span<const OptionRange> EditOptionRanges() { return kEditRanges; }

const OptionRange* FindOptionRange(std::string_view field) {
  for (absl::Span<const OptionRange> table : {SegmentOptionRanges(), EditOptionRanges()}) {
    for (const OptionRange& range : table) {
      if (field == range.field) return &range;
    }
  }
  return nullptr;
}

std::string RangeText(const OptionRange& range) {
  return absl::StrCat(range.min_open ? "(" : "[", BoundText(range.min), ", ",
                      BoundText(range.max), range.max_open ? ")" : "]");
}

absl::Status CheckOptionValue(const OptionRange& range, double value) {
  const bool above_min = range.min_open ? value > range.min : value >= range.min;
  const bool below_max = range.max_open ? value < range.max : value <= range.max;
  const bool whole = !range.integer || std::floor(value) == value;
  if (std::isfinite(value) && above_min && below_max && whole) return absl::OkStatus();
  const char* kind = range.integer ? "an integer" : "a finite number";
  return absl::InvalidArgumentError(
      absl::StrCat(range.field, " must be ", kind, " in ", RangeText(range), ", got ", value));
}

}  // namespace blendseg
