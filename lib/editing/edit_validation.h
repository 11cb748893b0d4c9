// edit_validation.h: the checks of an edit's spec and options, apart from
// the editing itself so that a caller (the server) can refuse a bad request
// before any work is queued.
#ifndef BLENDSEG_EDITING_EDIT_VALIDATION_H_
#define BLENDSEG_EDITING_EDIT_VALIDATION_H_

#include "absl/status/status.h"
#include "editing/edit_blends.h"

namespace blendseg {

// ValidateEditSpec returns INVALID_ARGUMENT naming the first bad field
// (e.g. "set_radius.radius must be > 0, got -1").
absl::Status ValidateEditSpec(const EditSpec& spec);

// ValidateEditOptions returns INVALID_ARGUMENT naming the first option out
// of range.
absl::Status ValidateEditOptions(const EditOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_EDIT_VALIDATION_H_
