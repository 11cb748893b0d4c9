// The segmentation driver end to end on the rounded box, with its progress,
// timings, repairs and invariance to units and pose.
#include "pipeline/segment.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

LabelledMesh TestBox(double edge_length = 2.0) {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 6;
  spec.edge_length = edge_length;
  return MakeRoundedBox(spec);
}

absl::StatusOr<SegmentResult> Segment(const Mesh& mesh, const RunContext& context = {}) {
  return RunSegmentation(mesh, SegmentOptions{}, SegmentOutputs{}, MeshLimits{}, context);
}

TEST(SegmentTest, RoundedBoxPlanesBecomeSixPlanePatches) {
  const LabelledMesh box = TestBox();
  auto result = Segment(box.mesh);
  ASSERT_THAT(result, IsOk());
  ASSERT_EQ(result->face_patch.size(), box.mesh.faces.size());
  // Each true plane is covered mostly (by area) by one predicted plane patch
  // with the right normal.
  for (int32_t plane = 0; plane < 6; ++plane) {
    SCOPED_TRACE(plane);
    std::map<int32_t, double> area_by_patch;
    double total = 0;
    for (size_t f = 0; f < box.face_patch.size(); ++f) {
      if (box.face_patch[f] != plane) continue;
      const double a = FaceArea(box.mesh, static_cast<int32_t>(f));
      area_by_patch[result->face_patch[f]] += a;
      total += a;
    }
    auto best = std::max_element(area_by_patch.begin(), area_by_patch.end(),
                                 [](auto& x, auto& y) { return x.second < y.second; });
    EXPECT_GT(best->second / total, 0.95);
    const Patch& patch = result->patches[best->first];
    ASSERT_EQ(patch.patch_class, PatchClass::kPlane);
    const auto& params = std::get<PlaneParams>(patch.params);
    Eigen::Vector3d expected = Eigen::Vector3d::Zero();
    expected[plane / 2] = plane % 2 ? 1 : -1;
    EXPECT_GT(params.normal.dot(expected), 1 - 1e-9);
    EXPECT_LT(patch.rms_error, 1e-9);
  }
}

TEST(SegmentTest, ReportsEveryStageInOrderWithProgressFromZeroToOne) {
  const LabelledMesh box = TestBox();
  std::vector<std::pair<Stage, double>> events;
  RunContext context;
  context.progress = [&](Stage stage, double fraction, std::string_view) {
    events.emplace_back(stage, fraction);
  };
  auto result = Segment(box.mesh, context);
  ASSERT_THAT(result, IsOk());
  ASSERT_FALSE(events.empty());
  for (size_t i = 1; i < events.size(); ++i) {
    ASSERT_LE(static_cast<int>(events[i - 1].first), static_cast<int>(events[i].first));
    if (events[i - 1].first == events[i].first) ASSERT_LE(events[i - 1].second, events[i].second);
  }
  std::vector<Stage> timed;
  for (const StageTiming& t : result->timings) timed.push_back(t.stage);
  EXPECT_THAT(timed, ::testing::ElementsAre(Stage::kRepair, Stage::kCurvature,
                                            Stage::kInitialLabelling, Stage::kSuperfacets,
                                            Stage::kSuperfacetLabelling, Stage::kPatches,
                                            Stage::kFitting, Stage::kBlendFitting));
}

// Stage 5 on the rounded box: every edge fillet is a rolling ball of radius
// 6 whose centre curve lies 6 from each of its faces' vertices, with a cubic
// B-spline through it; the corners are balls that do not roll. (At edge
// length 2, only five faces across a fillet, refinement still merges corner
// pieces into fillets; see the README's known issues.)
TEST(SegmentTest, RoundedBoxFilletsGetRadiusTrajectoryAndBSpline) {
  const LabelledMesh box = TestBox(1.0);
  auto result = Segment(box.mesh);
  ASSERT_THAT(result, IsOk());
  int rolling = 0;
  for (const Patch& patch : result->patches) {
    if (patch.patch_class != PatchClass::kBlend) continue;
    const auto& blend = std::get<BlendParams>(patch.params);
    SCOPED_TRACE(patch.id);
    EXPECT_NEAR(blend.radius, 6.0, 0.06);
    EXPECT_GE(blend.supports.size(), 2u);
    if (blend.trajectory.size() < 2) continue;  // a corner
    ++rolling;
    ASSERT_EQ(blend.bspline.degree, 3);
    EXPECT_EQ(blend.bspline.knots.size(), blend.bspline.control_points.size() + 4);
    EXPECT_TRUE(blend.convergence.converged);
    // Distance of the fillet's vertices to the nearest trajectory sample: the
    // radius, up to half the sample spacing (about the mean edge length, 1)
    // across; a few vertices at the corners, where the ball stops, are nearer.
    std::vector<double> nearest;
    for (size_t f = 0; f < result->face_patch.size(); ++f) {
      if (result->face_patch[f] != patch.id) continue;
      for (int c = 0; c < 3; ++c) {
        const Eigen::Vector3d& v = box.mesh.positions[box.mesh.faces[f][c]];
        double d = std::numeric_limits<double>::infinity();
        for (const Eigen::Vector3d& q : blend.trajectory) d = std::min(d, (v - q).norm());
        nearest.push_back(d);
      }
    }
    ASSERT_FALSE(nearest.empty());
    std::sort(nearest.begin(), nearest.end());
    EXPECT_GT(nearest[nearest.size() / 10], 6.0 - 0.06);
    EXPECT_LT(nearest.back(), std::hypot(6.0, 0.6));
  }
  EXPECT_EQ(rolling, 12);
}

TEST(SegmentTest, EveryBlendStartGivesTheFilletRadius) {
  const LabelledMesh box = TestBox(1.0);
  for (BlendStart start : {BlendStart::kPrimitive, BlendStart::kOffset, BlendStart::kSkeleton}) {
    SCOPED_TRACE(static_cast<int>(start));
    SegmentOptions options;
    options.blend_fitting.start = start;
    auto result = RunSegmentation(box.mesh, options, SegmentOutputs{}, MeshLimits{}, RunContext{});
    ASSERT_THAT(result, IsOk());
    int fitted = 0;
    for (const Patch& patch : result->patches) {
      if (patch.patch_class != PatchClass::kBlend) continue;
      const auto& blend = std::get<BlendParams>(patch.params);
      if (blend.convergence.iterations == 0) continue;
      ++fitted;
      EXPECT_EQ(blend.convergence.start, start);
      EXPECT_NEAR(blend.radius, 6.0, start == BlendStart::kSkeleton ? 0.6 : 0.12);
    }
    EXPECT_GE(fitted, 12);
  }
}

TEST(SegmentTest, SameLabelsAfterScalingAndRigidMotion) {
  const LabelledMesh box = TestBox();
  auto reference = Segment(box.mesh);
  ASSERT_THAT(reference, IsOk());
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(2.3, Eigen::Vector3d(3, -1, 2).normalized()).toRotationMatrix();
  for (double scale : {1e-3, 1.0, 1e3}) {
    SCOPED_TRACE(scale);
    Mesh moved = box.mesh;
    for (Eigen::Vector3d& p : moved.positions) {
      p = rotation * (scale * p) + scale * Eigen::Vector3d(-40, 7, 1000);
    }
    auto result = Segment(moved);
    ASSERT_THAT(result, IsOk());
    EXPECT_EQ(result->face_patch, reference->face_patch);
    ASSERT_EQ(result->patches.size(), reference->patches.size());
    for (size_t p = 0; p < result->patches.size(); ++p) {
      EXPECT_EQ(result->patches[p].patch_class, reference->patches[p].patch_class);
      EXPECT_NEAR(result->patches[p].area, reference->patches[p].area * scale * scale,
                  1e-9 * reference->patches[p].area * scale * scale);
    }
  }
}

// ExpectSameOnFirstFaces checks that faces 0..n-1 got the same segmentation
// in `a` and `b`: the same faces share a patch, and the patches have the same
// class (patch ids may differ).
void ExpectSameOnFirstFaces(const SegmentResult& a, const SegmentResult& b, size_t n) {
  ASSERT_GE(a.face_patch.size(), n);
  ASSERT_GE(b.face_patch.size(), n);
  std::map<int32_t, int32_t> a_to_b, b_to_a;
  size_t differing = 0;
  for (size_t f = 0; f < n; ++f) {
    const int32_t pa = a.face_patch[f], pb = b.face_patch[f];
    const bool same = a_to_b.emplace(pa, pb).first->second == pb &&
                      b_to_a.emplace(pb, pa).first->second == pa &&
                      a.patches[pa].patch_class == b.patches[pb].patch_class;
    differing += !same;
  }
  EXPECT_EQ(differing, 0u) << "of " << n << " faces";
}

// A vertex no face uses, far away, is ignored; so is a far outlier that a
// face uses (a face reaching out to it, or a speck of a triangle): the rest
// of the part is segmented as without it. Before, the unreferenced vertex
// made repair drop every face ("no face is left after repair"), and the
// outliers set the part's scale.
TEST(SegmentTest, FarOutliersDoNotChangeTheSegmentation) {
  const LabelledMesh box = TestBox();
  const size_t n = box.mesh.faces.size();
  auto reference = Segment(box.mesh);
  ASSERT_THAT(reference, IsOk());
  const int32_t first_new = static_cast<int32_t>(box.mesh.positions.size());
  const Eigen::Vector3d far(1e20, 1e20, 1e20);
  struct Case {
    const char* name;
    std::vector<Eigen::Vector3d> positions;
    std::vector<Triangle> faces;
  };
  const Triangle& t = box.mesh.faces[0];
  const Eigen::Vector3d near = box.mesh.positions[t[0]] + Eigen::Vector3d(0.5, 0.5, 0.5);
  const std::vector<Case> cases = {
      {"unreferenced vertex", {far}, {}},
      {"face to a far vertex", {far, near}, {{t[0], first_new + 1, first_new}}},
      {"far speck", {far, far + Eigen::Vector3d(2, 0, 0), far + Eigen::Vector3d(0, 2, 0)},
       {{first_new, first_new + 1, first_new + 2}}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    Mesh mesh = box.mesh;
    mesh.positions.insert(mesh.positions.end(), c.positions.begin(), c.positions.end());
    mesh.faces.insert(mesh.faces.end(), c.faces.begin(), c.faces.end());
    auto result = Segment(mesh);
    ASSERT_THAT(result, IsOk());
    ExpectSameOnFirstFaces(*reference, *result, n);
  }
}

TEST(SegmentTest, DroppedFacesStillGetAPatch) {
  LabelledMesh box = TestBox();
  const size_t original_faces = box.mesh.faces.size();
  box.mesh.faces.push_back(box.mesh.faces[10]);  // duplicate
  const Triangle& t = box.mesh.faces[20];
  box.mesh.faces.push_back({t[0], t[0], t[1]});  // zero area
  auto result = Segment(box.mesh);
  ASSERT_THAT(result, IsOk());
  ASSERT_EQ(result->face_patch.size(), original_faces + 2);
  EXPECT_EQ(result->face_patch[original_faces], result->face_patch[10]);
  std::set<RepairKind> kinds;
  for (const RepairAction& a : result->repairs) kinds.insert(a.kind);
  EXPECT_TRUE(kinds.count(RepairKind::kDroppedDuplicateFaces));
  EXPECT_TRUE(kinds.count(RepairKind::kDroppedZeroAreaFaces));
  EXPECT_EQ(result->statistics.working_faces, static_cast<int64_t>(original_faces));
}

TEST(SegmentTest, CancelledRunStopsWithCancelled) {
  const LabelledMesh box = TestBox();
  CancelToken token;
  token.Cancel();
  RunContext context;
  context.cancel = &token;
  EXPECT_THAT(Segment(box.mesh, context), StatusIs(absl::StatusCode::kCancelled, HasSubstr("during")));
}

// A cancellation that arrives while a stage runs stops that stage at its
// next check: no later stage starts.
TEST(SegmentTest, CancellationDuringAStageStopsThatStage) {
  const LabelledMesh box = TestBox();
  for (Stage victim : {Stage::kCurvature, Stage::kSuperfacets, Stage::kPatches}) {
    SCOPED_TRACE(StageName(victim));
    CancelToken token;
    Stage last = Stage::kDecode;
    RunContext context;
    context.cancel = &token;
    context.progress = [&](Stage stage, double fraction, std::string_view) {
      last = std::max(last, stage);
      if (stage == victim && fraction > 0) token.Cancel();
    };
    EXPECT_THAT(Segment(box.mesh, context),
                StatusIs(absl::StatusCode::kCancelled, HasSubstr(StageName(victim))));
    EXPECT_EQ(last, victim);
  }
}

TEST(SegmentTest, OutOfRangeOptionIsInvalidArgument) {
  SegmentOptions options;
  options.initial_labelling.sigma1 = -1;
  EXPECT_THAT(ValidateSegmentOptions(options),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("initial_labelling.sigma1")));
}

}  // namespace
}  // namespace blendseg
