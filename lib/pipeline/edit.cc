// edit.cc: see edit.h.
#include "pipeline/edit.h"

#include <utility>

#include "common/status_macros.h"

namespace blendseg {

absl::StatusOr<EditRunResult> RunEdit(const Mesh& input, const SegmentOptions& segment_options,
                                      const SegmentOutputs& outputs, const EditSpec& spec,
                                      const EditOptions& edit_options, const MeshLimits& limits,
                                      const RunContext& context) {
  // Every check of the request before the first segmentation, so that a bad
  // edit fails at once.
  if (absl::Status valid = ValidateEditSpec(spec); !valid.ok()) return valid;
  if (absl::Status valid = ValidateEditOptions(edit_options); !valid.ok()) return valid;
  if (absl::Status valid = ValidateSegmentOptions(segment_options); !valid.ok()) return valid;
  EditRunResult run;
  absl::StatusOr<SegmentResult> input_segmentation =
      RunSegmentation(input, segment_options, outputs, limits, context);
  if (!input_segmentation.ok()) return input_segmentation.status();
  run.input_segmentation = *std::move(input_segmentation);
  for (const RepairAction& action : run.input_segmentation.repairs) {
    if (action.kind != RepairKind::kWeldedVertices) {
      return absl::InvalidArgumentError(
          "editing needs a mesh that needs no repair but welding; this one needed: " +
          action.detail);
    }
  }
  run.timings = run.input_segmentation.timings;
  absl::StatusOr<EditResult> edit =
      EditBlends(input, run.input_segmentation.face_patch, run.input_segmentation.patches, spec,
                 edit_options, context);
  if (!edit.ok()) return edit.status();
  run.edit = *std::move(edit);
  run.timings.insert(run.timings.end(), run.edit.timings.begin(), run.edit.timings.end());
  absl::StatusOr<SegmentResult> edited_segmentation =
      RunSegmentation(run.edit.mesh, segment_options, outputs, limits, context);
  if (!edited_segmentation.ok()) return edited_segmentation.status();
  run.edited_segmentation = *std::move(edited_segmentation);
  return run;
}

}  // namespace blendseg
