// option_ranges.h: the accepted range of every option of the public API
// (blendseg.v1.SegmentOptions and EditOptions), in one table. The lib's
// validators (ValidateSegmentOptions, ValidateEditOptions) check these rows
// and nothing else of the options' values, the server calls them before it
// queues a job, and tests and tools read the rows (e.g. to send every
// option just outside its range). The proto comment of each field states
// the same range.
//
// Ranges are finite: every stage's work stays bounded for any accepted
// value (e.g. a neighbourhood radius of at most 10 median edge lengths,
// iteration caps of a few hundred), while covering every sensible use.
#ifndef BLENDSEG_PIPELINE_OPTION_RANGES_H_
#define BLENDSEG_PIPELINE_OPTION_RANGES_H_

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace blendseg {

// OptionRange is the accepted range of one option: min..max, each end
// closed or open; `integer` fields take whole numbers only. Enum fields are
// listed by their proto numbers (0 = unset, which means the default) and
// bools as 0..1.
struct OptionRange {
  const char* field;  // proto path, e.g. "curvature.neighbourhood_radius",
                      // "edit_options.remesh_iterations"
  double min, max;
  bool min_open, max_open;
  bool integer;
};

// SegmentOptionRanges has one row per field of blendseg.v1.SegmentOptions
// (its nested messages' fields, by path, and patch_method), in proto
// declaration order.
absl::Span<const OptionRange> SegmentOptionRanges();

// EditOptionRanges has one row per field of blendseg.v1.EditOptions, paths
// prefixed "edit_options.".
absl::Span<const OptionRange> EditOptionRanges();

// FindOptionRange returns the row of `field` in either table, or nullptr.
const OptionRange* FindOptionRange(std::string_view field);

// RangeText writes a range as "(0, 10]", "[0, pi]".
std::string RangeText(const OptionRange& range);

// CheckOptionValue returns OK when `value` lies in `range` (finite, a
// whole number for integer fields), else INVALID_ARGUMENT naming the field,
// e.g. "curvature.neighbourhood_radius must be in (0, 10], got inf".
absl::Status CheckOptionValue(const OptionRange& range, double value);

}  // namespace blendseg

#endif  // BLENDSEG_PIPELINE_OPTION_RANGES_H_
