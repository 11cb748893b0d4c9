// Tests of the option range table's checks (pipeline/option_ranges.h) and of
// the edit validators (editing/edit_validation.h) that use it. The table
// against the proto is tested in tests/server/option_validation_test.cc.
#include "pipeline/option_ranges.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "editing/edit_validation.h"
#include "pipeline/segment.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(OptionRangesTest, CheckOptionValueNamesTheFieldAndTheRange) {
  const OptionRange* radius = FindOptionRange("curvature.neighbourhood_radius");
  ASSERT_NE(radius, nullptr);
  EXPECT_THAT(CheckOptionValue(*radius, 2.5), IsOk());
  EXPECT_THAT(CheckOptionValue(*radius, 10), IsOk());
  EXPECT_THAT(CheckOptionValue(*radius, 1e300),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("curvature.neighbourhood_radius must be a finite number in "
                                 "(0, 10], got 1e+300")));
  EXPECT_THAT(CheckOptionValue(*radius, 0), StatusIs(absl::StatusCode::kInvalidArgument,
                                                     HasSubstr("got 0")));
  for (double bad : {std::nan(""), kInf, -kInf}) {
    EXPECT_THAT(CheckOptionValue(*radius, bad),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         HasSubstr("curvature.neighbourhood_radius")));
  }
  const OptionRange* iterations = FindOptionRange("edit_options.remesh_iterations");
  ASSERT_NE(iterations, nullptr);
  EXPECT_THAT(CheckOptionValue(*iterations, 20), IsOk());
  EXPECT_THAT(CheckOptionValue(*iterations, 2.5), StatusIs(absl::StatusCode::kInvalidArgument,
                                                           HasSubstr("an integer in [0, 20]")));
  const OptionRange* normal = FindOptionRange("refinement.normal_tolerance");
  ASSERT_NE(normal, nullptr);
  EXPECT_EQ(RangeText(*normal), "(0, pi/2)");
  EXPECT_EQ(FindOptionRange("curvature.radius"), nullptr);
}

TEST(OptionRangesTest, ValidateSegmentOptionsRefusesNonFiniteValues) {
  SegmentOptions options;
  options.blend_fitting.node_spacing = kInf;  // used to be accepted
  EXPECT_THAT(ValidateSegmentOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("blend_fitting.node_spacing must be a finite number")));
  options = SegmentOptions{};
  options.curvature.neighbourhood_radius = 1e300;  // held a worker for 79 s
  EXPECT_THAT(ValidateSegmentOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("curvature.neighbourhood_radius")));
  options = SegmentOptions{};
  options.blend_fitting.rolling_ball.radius_smoothness = -1;  // was not checked at all
  EXPECT_THAT(ValidateSegmentOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("blend_fitting.radius_smoothness")));
  options = SegmentOptions{};
  options.patch_method = static_cast<PatchMethod>(7);
  EXPECT_THAT(ValidateSegmentOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("patch_method")));
}

TEST(EditValidationTest, EditOptionsFollowTheTable) {
  EditOptions options;
  options.remesh_iterations = 30;  // the server used to accept up to 50
  EXPECT_THAT(ValidateEditOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("edit_options.remesh_iterations must be an integer in [0, 20], "
                                 "got 30")));
  options = EditOptions{};
  options.edge_length_factor = 0.1;  // the editing stage used to refuse both ends
  EXPECT_THAT(ValidateEditOptions(options), IsOk());
  options.edge_length_factor = 10;
  EXPECT_THAT(ValidateEditOptions(options), IsOk());
}

// The profile rule of blendseg.v1.RadiusProfileEdit, which the server used
// to check alone (lib took one sample and repeated t).
TEST(EditValidationTest, ProfilesNeedTwoStrictlyIncreasingSamples) {
  EditSpec spec;
  spec.operation = EditOperation::kRadiusProfile;
  spec.profile = {{0.5, 2}};
  EXPECT_THAT(ValidateEditSpec(spec),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("radius_profile.samples needs at least 2 samples")));
  spec.profile = {{0, 2}, {0, 3}, {1, 3}};
  EXPECT_THAT(ValidateEditSpec(spec),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("radius_profile.samples[1].t must be greater than "
                                 "radius_profile.samples[0].t")));
  spec.profile = {{0, 2}, {1, 3}};
  EXPECT_THAT(ValidateEditSpec(spec), IsOk());
  spec.operation = EditOperation::kAddBlends;
  spec.profile = {{0, 2}};
  EXPECT_THAT(ValidateEditSpec(spec), StatusIs(absl::StatusCode::kInvalidArgument,
                                               HasSubstr("add_blends.profile needs")));
}

TEST(EditValidationTest, PatchIdsAreLimitedAndRepeatsFoundInRequestOrder) {
  EditSpec spec;
  spec.operation = EditOperation::kScaleRadius;
  spec.scale = 2;
  spec.patch_ids = {6, 9, 9, 6};
  EXPECT_THAT(ValidateEditSpec(spec), StatusIs(absl::StatusCode::kInvalidArgument,
                                               HasSubstr("patch_ids[2] = 9 repeats patch_ids[1]")));
  // The same id throughout: still one sort, not a search per id.
  spec.patch_ids.assign(kMaxEditPatchIds, 3);
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THAT(ValidateEditSpec(spec), StatusIs(absl::StatusCode::kInvalidArgument,
                                               HasSubstr("patch_ids[1] = 3 repeats patch_ids[0]")));
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1.0);
  spec.patch_ids.assign(kMaxEditPatchIds + 1, 0);
  EXPECT_THAT(ValidateEditSpec(spec),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("more than the limit")));
  spec.patch_ids = {-1};
  EXPECT_THAT(ValidateEditSpec(spec),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("patch_ids[0] = -1")));
  // add_blends ignores the ids.
  spec.operation = EditOperation::kAddBlends;
  spec.radius = 1;
  EXPECT_THAT(ValidateEditSpec(spec), IsOk());
}

}  // namespace
}  // namespace blendseg
