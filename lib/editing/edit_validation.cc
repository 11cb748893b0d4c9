// edit_validation.cc: see edit_validation.h.
#include "editing/edit_validation.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace blendseg {

absl::Status ValidateEditSpec(const EditSpec& spec) {
  auto positive = [](double v, const char* name) -> absl::Status {
    if (!(std::isfinite(v) && v > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(name, " must be > 0, got ", v));
    }
    return absl::OkStatus();
  };
  auto check_profile = [&](const std::vector<RadiusSample>& profile,
                           const char* name) -> absl::Status {
    double last_t = -1;
    for (size_t i = 0; i < profile.size(); ++i) {
      const RadiusSample& s = profile[i];
      if (!(s.t >= 0 && s.t <= 1) || s.t < last_t) {
        return absl::InvalidArgumentError(absl::StrCat(
            name, "[", i, "].t must be in [0, 1] and not below the previous sample, got ", s.t));
      }
      if (!(std::isfinite(s.radius) && s.radius > 0)) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, "[", i, "].radius must be > 0, got ", s.radius));
      }
      last_t = s.t;
    }
    return absl::OkStatus();
  };
  switch (spec.operation) {
    case EditOperation::kSetRadius:
      return positive(spec.radius, "set_radius.radius");
    case EditOperation::kScaleRadius:
      return positive(spec.scale, "scale_radius.scale");
    case EditOperation::kRadiusProfile:
      if (spec.profile.empty()) {
        return absl::InvalidArgumentError("radius_profile.samples must not be empty");
      }
      return check_profile(spec.profile, "radius_profile.samples");
    case EditOperation::kSharpen:
      return absl::OkStatus();
    case EditOperation::kAddBlends:
      if (!(spec.sharp_angle > 0 && spec.sharp_angle < M_PI)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "add_blends.sharp_angle must be in (0, pi) radians, got ", spec.sharp_angle));
      }
      if (spec.profile.empty()) return positive(spec.radius, "add_blends.radius");
      return check_profile(spec.profile, "add_blends.profile");
  }
  return absl::InvalidArgumentError("unknown edit operation");
}

absl::Status ValidateEditOptions(const EditOptions& options) {
  if (!(options.edge_length_factor > 0.1 && options.edge_length_factor < 10)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "edit.edge_length_factor must be in (0.1, 10), got ", options.edge_length_factor));
  }
  if (options.remesh_iterations < 0 || options.remesh_iterations > 20) {
    return absl::InvalidArgumentError(absl::StrCat(
        "edit.remesh_iterations must be in 0..20, got ", options.remesh_iterations));
  }
  return absl::OkStatus();
}

}  // namespace blendseg
