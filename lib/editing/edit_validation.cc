// edit_validation.cc: see edit_validation.h.
#include "editing/edit_validation.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "pipeline/option_ranges.h"

namespace blendseg {
namespace {

constexpr double kPi = 3.14159265358979323846;

absl::Status CheckPositive(double value, const char* field) {
  if (std::isfinite(value) && value > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(field, " must be > 0, got ", value));
}

// CheckProfile: the rules of blendseg.v1.RadiusProfileEdit.samples.
absl::Status CheckProfile(const std::vector<RadiusSample>& profile, const char* field) {
  if (absl::Status s = CheckProfileSize(profile.size(), field); !s.ok()) return s;
  for (size_t i = 0; i < profile.size(); ++i) {
    const RadiusSample& sample = profile[i];
    if (!(sample.t >= 0.0 && sample.t <= 1.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "].t must be in [0, 1], got ", sample.t));
    }
    if (i > 0 && !(sample.t > profile[i - 1].t)) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, "[", i, "].t must be greater than ", field, "[", i - 1, "].t (",
          profile[i - 1].t, "), got ", sample.t, "; samples are sorted by t"));
    }
    if (!(std::isfinite(sample.radius) && sample.radius > 0.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "].radius must be > 0, got ", sample.radius));
    }
  }
  return absl::OkStatus();
}

// CheckPatchIds: at most kMaxEditPatchIds ids, none negative or repeated.
// Sorting (id, index) pairs finds the first repeat in O(n log n).
absl::Status CheckPatchIds(const std::vector<int32_t>& ids) {
  if (absl::Status s = CheckPatchIdCount(ids.size()); !s.ok()) return s;
  std::vector<std::pair<int32_t, size_t>> sorted(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("patch_ids[", i, "] = ", ids[i], " is out of range"));
    }
    sorted[i] = {ids[i], i};
  }
  std::sort(sorted.begin(), sorted.end());
  // The first repeat in request order: the smallest index that repeats an
  // earlier one. Within a run of one id the indices ascend: the run's
  // second entry is its first repeat, its first entry the id's first use.
  size_t repeat = ids.size(), first = 0;
  for (size_t k = 1; k < sorted.size(); ++k) {
    const bool second_of_run = sorted[k].first == sorted[k - 1].first &&
                               (k == 1 || sorted[k - 2].first != sorted[k].first);
    if (second_of_run && sorted[k].second < repeat) {
      repeat = sorted[k].second;
      first = sorted[k - 1].second;
    }
  }
  if (repeat == ids.size()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("patch_ids[", repeat, "] = ", ids[repeat],
                                                 " repeats patch_ids[", first, "]"));
}

}  // namespace

absl::Status CheckPatchIdCount(size_t count) {
  if (count <= kMaxEditPatchIds) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("patch_ids has ", count,
                                                 " ids, more than the limit of ",
                                                 kMaxEditPatchIds));
}

absl::Status CheckProfileSize(size_t count, const char* field) {
  if (count >= 2 && count <= kMaxProfileSamples) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(
      field, " needs at least 2 samples (t = 0 and t = 1 for a linear ramp) and at most ",
      kMaxProfileSamples, ", got ", count));
}

absl::Status ValidateEditSpec(const EditSpec& spec) {
  switch (spec.operation) {
    case EditOperation::kSetRadius:
      if (absl::Status s = CheckPositive(spec.radius, "set_radius.radius"); !s.ok()) return s;
      break;
    case EditOperation::kScaleRadius:
      if (absl::Status s = CheckPositive(spec.scale, "scale_radius.scale"); !s.ok()) return s;
      break;
    case EditOperation::kRadiusProfile:
      if (absl::Status s = CheckProfile(spec.profile, "radius_profile.samples"); !s.ok()) return s;
      break;
    case EditOperation::kSharpen:
      break;
    case EditOperation::kAddBlends:
      if (spec.profile.empty()) {
        if (absl::Status s = CheckPositive(spec.radius, "add_blends.radius"); !s.ok()) return s;
      } else if (absl::Status s = CheckProfile(spec.profile, "add_blends.profile"); !s.ok()) {
        return s;
      }
      if (!(spec.sharp_angle > 0 && spec.sharp_angle < kPi)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "add_blends.sharp_angle must be in (0, pi) radians, got ", spec.sharp_angle));
      }
      // add_blends ignores patch_ids.
      return absl::OkStatus();
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("edit operation ", static_cast<int>(spec.operation), " is unknown"));
  }
  return CheckPatchIds(spec.patch_ids);
}

absl::Status ValidateEditOptions(const EditOptions& options) {
  const std::pair<const char*, double> values[] = {
      {"edit_options.edge_length_factor", options.edge_length_factor},
      {"edit_options.remesh_iterations", static_cast<double>(options.remesh_iterations)},
  };
  const absl::Span<const OptionRange> ranges = EditOptionRanges();
  if (ranges.size() != std::size(values)) {
    return absl::InternalError(absl::StrCat("EditOptions has ", std::size(values),
                                            " ranged values but the range table ", ranges.size(),
                                            " rows"));
  }
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (std::string_view(ranges[i].field) != values[i].first) {
      return absl::InternalError(absl::StrCat("EditOptions value ", values[i].first,
                                              " is not under row ", ranges[i].field));
    }
    if (absl::Status s = CheckOptionValue(ranges[i], values[i].second); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace blendseg
