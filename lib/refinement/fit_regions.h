// fit_regions.h: fit-driven refinement of the segmentation (what the paper's
// 4.3 leaves to curvature, decided here by the fitted primitives).
//
// Curvature blurs every boundary over the estimator's neighbourhood, and
// cannot tell a sharp edge from a narrow fillet. A fitted primitive can: a
// face belongs to the surface its vertices lie on. Starting from a partition
// (the superfacets of stage 2), regions are fitted, merged while their union
// still fits one primitive, stripped of the faces their primitive does not
// fit, and grown back best-fit-first, so that boundaries land on the true
// edges. What fits nothing (variable-radius or free-form blends) is split
// at sharp edges and stage-1 class changes and stays free-form.
#ifndef BLENDSEG_REFINEMENT_FIT_REGIONS_H_
#define BLENDSEG_REFINEMENT_FIT_REGIONS_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "fitting/primitive_fit.h"
#include "labelling/initial_labelling.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"

namespace blendseg {

struct FitRegionOptions {
  // Distance tolerance = max(noise_factor * estimated noise sigma,
  // tolerance_floor * part diameter). The noise is estimated from the
  // robust residuals of the initial fits, so scans and quantised meshes get
  // a looser tolerance than exact CAD tessellations. The floor covers the
  // client's 16-bit Draco quantisation (largest position error about 1.3e-5
  // of the extent). Defaults 3 and 3e-5.
  double noise_factor = 3.0;
  double tolerance_floor = 3e-5;
  // A face fits a primitive when its three vertices are within the distance
  // tolerance and its normal is within normal_tolerance (radians) of the
  // surface normal at its centroid (plus the angle the noise explains).
  // Default 0.2 (11.5 degrees).
  double normal_tolerance = 0.2;
  // A region keeps a primitive when faces covering at least this fraction
  // of its area fit it. Default 0.9.
  double inlier_fraction = 0.9;
  // Leftover pieces of fewer faces merge into a neighbour. Default 4.
  int32_t min_region_faces = 4;
  // Dihedral angle (radians) at which unfitted pieces are split. Default
  // 0.5 (29 degrees).
  double sharp_angle = 0.5;
  // Rounds of strip / grow / fit leftovers. Default 3.
  int max_rounds = 3;
};

struct FittedRegion {
  std::vector<int32_t> faces;           // ascending
  std::optional<PrimitiveFit> fit;      // none = free-form
  InitialClass majority = InitialClass::kQuadric;  // stage-1 class by area
  double area = 0;
};

struct FitRegions {
  std::vector<int32_t> face_region;  // #F
  std::vector<FittedRegion> regions; // numbered by lowest face index
  double noise = 0;                  // estimated noise sigma (length)
  double tolerance = 0;              // distance tolerance used (length)
  int rounds = 0;
};

// RefineRegionsByFitting refines `initial_face_region` (#F ids, any
// numbering; e.g. superfacets). Deterministic, and independent of pose and
// scale up to floating-point rounding. Errors: INVALID_ARGUMENT for bad
// sizes or options; CANCELLED / DEADLINE_EXCEEDED from the context.
absl::StatusOr<FitRegions> RefineRegionsByFitting(const Mesh& mesh, const FaceGraph& graph,
                                                  const std::vector<int32_t>& initial_face_region,
                                                  const std::vector<InitialClass>& face_class,
                                                  const FitRegionOptions& options,
                                                  const RunContext& context);

// ValidateFitRegionOptions names the first option out of range.
absl::Status ValidateFitRegionOptions(const FitRegionOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_REFINEMENT_FIT_REGIONS_H_
