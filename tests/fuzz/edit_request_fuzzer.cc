// edit_request_fuzzer: bytes parsed as a blendseg.v1.EditRequest, then the
// conversions the service makes before it queues an Edit job:
// EditSpecFromProto, EditOptionsFromProto and OptionsFromProto (the
// segmentation options an edit carries) and CheckMeshRequest. The pipeline
// is not run (pipeline_fuzzer does that on small meshes).
//
// Invariants (convert.h, edit_blends.h): an accepted spec passes
// ValidateEditSpec and holds what EditSpecFromProto promises (a finite
// radius / scale > 0, a profile of >= 2 samples with t in [0, 1] strictly
// increasing and finite radii > 0, a sharp angle in (0, pi), patch ids that
// fit an int32 and do not repeat, copied in order); accepted edit options
// lie in lib's range table (pipeline/option_ranges.h), and an unset field
// keeps its default;
// accepted segmentation options survive OptionsToProto / OptionsFromProto.
// A pre-queue check that is not O(n log n) shows as a libFuzzer timeout.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "blendseg/v1/blendseg.pb.h"
#include "editing/edit_blends.h"
#include "fuzz/fuzz_check.h"
#include "mesh/repair.h"
#include "pipeline/option_ranges.h"
#include "server/convert.h"

namespace {

constexpr double kPi = 3.14159265358979323846;

bool PositiveFinite(double x) { return std::isfinite(x) && x > 0.0; }

// InRange: `value` lies in the range lib's table gives `field`.
bool InRange(const char* field, double value) {
  const blendseg::OptionRange* range = blendseg::FindOptionRange(field);
  BLENDSEG_FUZZ_CHECK(range != nullptr, std::string("no range row for ") + field);
  return blendseg::CheckOptionValue(*range, value).ok();
}

void CheckProfile(const std::vector<blendseg::RadiusSample>& profile) {
  BLENDSEG_FUZZ_CHECK(profile.size() >= 2, "an accepted profile has fewer than two samples");
  for (size_t i = 0; i < profile.size(); ++i) {
    BLENDSEG_FUZZ_CHECK(profile[i].t >= 0.0 && profile[i].t <= 1.0, "profile t outside [0, 1]");
    BLENDSEG_FUZZ_CHECK(PositiveFinite(profile[i].radius), "profile radius not finite and > 0");
    if (i > 0) BLENDSEG_FUZZ_CHECK(profile[i].t > profile[i - 1].t, "profile t not increasing");
  }
}

void CheckSpec(const blendseg::v1::EditRequest& request, const blendseg::EditSpec& spec) {
  using blendseg::EditOperation;
  BLENDSEG_FUZZ_CHECK(blendseg::ValidateEditSpec(spec).ok(),
                      "EditSpecFromProto accepted what ValidateEditSpec refuses");
  switch (spec.operation) {
    case EditOperation::kSetRadius:
      BLENDSEG_FUZZ_CHECK(PositiveFinite(spec.radius), "set_radius.radius");
      break;
    case EditOperation::kScaleRadius:
      BLENDSEG_FUZZ_CHECK(PositiveFinite(spec.scale), "scale_radius.scale");
      break;
    case EditOperation::kRadiusProfile: CheckProfile(spec.profile); break;
    case EditOperation::kAddBlends:
      if (spec.profile.empty()) {
        BLENDSEG_FUZZ_CHECK(PositiveFinite(spec.radius), "add_blends.radius");
      } else {
        CheckProfile(spec.profile);
      }
      BLENDSEG_FUZZ_CHECK(spec.sharp_angle > 0.0 && spec.sharp_angle < kPi,
                          "add_blends.sharp_angle outside (0, pi)");
      break;
    default: break;
  }
  if (spec.operation != EditOperation::kAddBlends) {
    BLENDSEG_FUZZ_CHECK(spec.patch_ids.size() == static_cast<size_t>(request.patch_ids_size()),
                        "patch ids lost or added");
    std::set<int32_t> seen;
    for (size_t i = 0; i < spec.patch_ids.size(); ++i) {
      BLENDSEG_FUZZ_CHECK(spec.patch_ids[i] >= 0, "a negative patch id");
      BLENDSEG_FUZZ_CHECK(static_cast<uint32_t>(spec.patch_ids[i]) ==
                              request.patch_ids(static_cast<int>(i)),
                          "patch ids reordered or changed");
      BLENDSEG_FUZZ_CHECK(seen.insert(spec.patch_ids[i]).second, "a repeated patch id accepted");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  blendseg::v1::EditRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;

  absl::StatusOr<blendseg::EditSpec> spec = blendseg::server::EditSpecFromProto(request);
  if (spec.ok()) {
    CheckSpec(request, *spec);
  } else {
    BLENDSEG_FUZZ_CHECK(spec.status().code() == absl::StatusCode::kInvalidArgument,
                        blendseg::fuzz::StatusText("EditSpecFromProto", spec.status()));
  }

  const blendseg::v1::EditOptions& proto_options = request.edit_options();
  absl::StatusOr<blendseg::EditOptions> options =
      blendseg::server::EditOptionsFromProto(proto_options);
  if (options.ok()) {
    const blendseg::EditOptions defaults;
    BLENDSEG_FUZZ_CHECK(InRange("edit_options.edge_length_factor", options->edge_length_factor),
                        "edit_options.edge_length_factor outside its range");
    BLENDSEG_FUZZ_CHECK(InRange("edit_options.remesh_iterations", options->remesh_iterations),
                        "edit_options.remesh_iterations outside its range");
    if (!proto_options.has_edge_length_factor()) {
      BLENDSEG_FUZZ_CHECK(options->edge_length_factor == defaults.edge_length_factor,
                          "unset edge_length_factor lost its default");
    }
    if (!proto_options.has_remesh_iterations()) {
      BLENDSEG_FUZZ_CHECK(options->remesh_iterations == defaults.remesh_iterations,
                          "unset remesh_iterations lost its default");
    }
  } else {
    BLENDSEG_FUZZ_CHECK(options.status().code() == absl::StatusCode::kInvalidArgument,
                        blendseg::fuzz::StatusText("EditOptionsFromProto", options.status()));
  }

  absl::StatusOr<blendseg::SegmentOptions> segment =
      blendseg::server::OptionsFromProto(request.options());
  if (segment.ok()) {
    const blendseg::v1::SegmentOptions full = blendseg::server::OptionsToProto(*segment);
    absl::StatusOr<blendseg::SegmentOptions> again = blendseg::server::OptionsFromProto(full);
    BLENDSEG_FUZZ_CHECK(again.ok(), "OptionsFromProto refused what OptionsToProto wrote");
  } else {
    BLENDSEG_FUZZ_CHECK(segment.status().code() == absl::StatusCode::kInvalidArgument,
                        blendseg::fuzz::StatusText("OptionsFromProto", segment.status()));
  }

  blendseg::MeshLimits limits;
  limits.max_faces = 1 << 16;
  (void)blendseg::server::CheckMeshRequest(request.mesh(), limits);
  return 0;
}
