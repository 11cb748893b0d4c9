// edit_validation.h: the checks of an edit's spec and options, apart from
// the editing itself so that a caller (the server) can refuse a bad request
// before any work is queued.
#ifndef BLENDSEG_EDITING_EDIT_VALIDATION_H_
#define BLENDSEG_EDITING_EDIT_VALIDATION_H_

#include <cstddef>

#include "absl/status/status.h"
#include "editing/edit_blends.h"

namespace blendseg {

// Most patch ids one edit may name (blendseg.v1.EditRequest.patch_ids).
inline constexpr size_t kMaxEditPatchIds = 100000;
// Most samples of a radius profile (RadiusProfileEdit.samples,
// AddBlends.profile).
inline constexpr size_t kMaxProfileSamples = 10000;

// ValidateEditSpec checks, in O(n log n) of the ids and samples, the rules
// that blendseg.v1.EditRequest states:
//  - set_radius.radius, scale_radius.scale and add_blends.radius (without a
//    profile) are finite and > 0;
//  - a profile has 2..kMaxProfileSamples samples, t in [0, 1] strictly
//    increasing, radii finite and > 0;
//  - add_blends.sharp_angle is in (0, pi);
//  - patch_ids (ignored by add_blends) has at most kMaxEditPatchIds ids,
//    none negative, none repeated.
// Returns INVALID_ARGUMENT naming the first bad field and its value (e.g.
// "set_radius.radius must be > 0, got -1", "patch_ids[2] = 6 repeats
// patch_ids[0]").
absl::Status ValidateEditSpec(const EditSpec& spec);

// CheckPatchIdCount and CheckProfileSize are ValidateEditSpec's count rules
// alone, for a caller that checks a count before it converts the entries
// (the server, so that a huge request allocates nothing).
absl::Status CheckPatchIdCount(size_t count);
absl::Status CheckProfileSize(size_t count, const char* field);

// ValidateEditOptions checks every option against its row of
// EditOptionRanges() (pipeline/option_ranges.h); INVALID_ARGUMENT naming
// the first option out of range, e.g. "edit_options.remesh_iterations must
// be an integer in [0, 20], got 30". check_self_intersections is not part
// of the API and takes any value.
absl::Status ValidateEditOptions(const EditOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_EDIT_VALIDATION_H_
