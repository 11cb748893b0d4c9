// segment.h: the segmentation pipeline driver. It runs the stages in order,
// each a plain function with plain structs in and out, and reports progress
// and timings.
#ifndef BLENDSEG_PIPELINE_SEGMENT_H_
#define BLENDSEG_PIPELINE_SEGMENT_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "blend_fitting/fit_blends.h"
#include "common/stage.h"
#include "curvature/curvature.h"
#include "labelling/initial_labelling.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "labelling/superfacet_labelling.h"
#include "patches/patch.h"
#include "refinement/blend_roles.h"
#include "refinement/fit_regions.h"
#include "superfacets/superfacets.h"

namespace blendseg {

// How patches are formed from stages 1-3 (see blendseg.v1.PatchMethod).
enum class PatchMethod {
  // Stage-3 instances, each fitted with its label's primitive.
  kPaper = 1,
  // Superfacets refined by fitting; blends by role. Default.
  kFitDriven = 2,
};

struct SegmentOptions {
  RepairOptions repair;
  CurvatureOptions curvature;
  InitialLabellingOptions initial_labelling;
  SuperfacetOptions superfacets;
  SuperfacetLabellingOptions superfacet_labelling;
  PatchMethod patch_method = PatchMethod::kFitDriven;
  FitRegionOptions refinement;
  BlendRoleOptions blend_roles;
  BlendFitOptions blend_fitting;
};

// What per-face arrays to compute into the result (patches always are).
struct SegmentOutputs {
  bool face_initial_class = false;
  bool face_curvature = false;
};

struct SegmentStatistics {
  int64_t input_faces = 0;
  int64_t input_vertices = 0;
  int64_t working_faces = 0;
  int64_t superfacets = 0;
  int superfacet_iterations = 0;
  bool superfacets_converged = false;
  int64_t instances = 0;
  double noise_sigma = 0;    // estimated by the refinement (length)
  double fit_tolerance = 0;  // distance tolerance it used (length)
};

struct SegmentResult {
  // Patch id per face of the INPUT mesh (#F_input). Faces that repair
  // dropped take the patch of a neighbouring face.
  std::vector<int32_t> face_patch;
  std::vector<Patch> patches;  // ids 0..n-1, patches[i].id == i
  std::vector<RepairAction> repairs;
  std::vector<StageTiming> timings;  // stage order
  SegmentStatistics statistics;
  // Optional per-input-face arrays (empty unless requested).
  std::vector<uint8_t> face_initial_class;  // 1..3, 0 for dropped faces
  std::vector<float> face_k1, face_k2;
};

// RunSegmentation segments `input` (as decoded; it is validated and repaired
// here). Errors: INVALID_ARGUMENT for a mesh ValidateMesh rejects or that has
// no usable face, CANCELLED / DEADLINE_EXCEEDED from context.cancel.
absl::StatusOr<SegmentResult> RunSegmentation(const Mesh& input, const SegmentOptions& options,
                                              const SegmentOutputs& outputs,
                                              const MeshLimits& limits,
                                              const RunContext& context);

// ValidateSegmentOptions checks every option against its row of
// SegmentOptionRanges() (pipeline/option_ranges.h) in table order; it
// returns INVALID_ARGUMENT naming the first option out of range, NaN and
// infinities included (e.g. "initial_labelling.sigma1 must be a finite
// number in (0, 10], got -1"). Repair options are not part of the API and
// not checked. RunSegmentation calls it first; the server calls it before
// it queues a job.
absl::Status ValidateSegmentOptions(const SegmentOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_PIPELINE_SEGMENT_H_
