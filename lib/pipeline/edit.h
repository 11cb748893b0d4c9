// edit.h: the editing pipeline driver: segment the input, edit its blends,
// segment the edited mesh (so the caller gets the edited part's patches and
// blend fits in the edited mesh's face order).
#ifndef BLENDSEG_PIPELINE_EDIT_H_
#define BLENDSEG_PIPELINE_EDIT_H_

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "editing/edit_blends.h"
#include "editing/edit_validation.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "pipeline/segment.h"

namespace blendseg {

struct EditRunResult {
  EditResult edit;                   // edited mesh, edited blends, statistics
  SegmentResult input_segmentation;  // of the input, whose ids spec.patch_ids name
  SegmentResult edited_segmentation; // of edit.mesh
  std::vector<StageTiming> timings;  // all stages in run order
};

// RunEdit segments `input` with `segment_options`, applies `spec` with
// EditBlends, then segments the edited mesh with the same options. The
// segmentation's outputs (per-face arrays) follow `outputs`. The spec and
// both options are validated before the first segmentation (a bad request
// fails at once). Errors: those of RunSegmentation and EditBlends; INVALID_ARGUMENT when the input needed
// a repair that changes its faces (editing keeps untouched faces exactly,
// so it works on the mesh as sent).
absl::StatusOr<EditRunResult> RunEdit(const Mesh& input, const SegmentOptions& segment_options,
                                      const SegmentOutputs& outputs, const EditSpec& spec,
                                      const EditOptions& edit_options, const MeshLimits& limits,
                                      const RunContext& context);

}  // namespace blendseg

#endif  // BLENDSEG_PIPELINE_EDIT_H_
