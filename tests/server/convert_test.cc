// Tests of server/convert: request mesh and option checks, result splitting
// into bounded parts and their reassembly, enum and status mapping.
#include "server/convert.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/draco_codec.h"
#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::MakeSubdividedCube;
using ::blendseg::testing::StatusIs;
using ::blendseg::testing::ToRawMesh;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// RawMeshOf builds a raw request mesh; the raw encoding is set even when
// both arrays are empty.
v1::Mesh RawMeshOf(std::vector<float> positions, std::vector<uint32_t> indices) {
  v1::Mesh mesh;
  v1::RawMesh* raw = mesh.mutable_raw();
  for (float p : positions) raw->add_positions(p);
  for (uint32_t i : indices) raw->add_indices(i);
  return mesh;
}

// A single triangle.
v1::Mesh Triangle() { return RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2}); }

TEST(MeshFromProtoTest, RawMeshKeepsVerticesAndFaceOrder) {
  const Mesh cube = MakeSubdividedCube(3);
  absl::StatusOr<Mesh> mesh = MeshFromProto(ToRawMesh(cube), MeshLimits{});
  ASSERT_THAT(mesh, IsOk());
  ASSERT_EQ(mesh->num_vertices(), cube.num_vertices());
  ASSERT_EQ(mesh->num_faces(), cube.num_faces());
  for (size_t v = 0; v < cube.num_vertices(); ++v) {
    EXPECT_EQ(mesh->positions[v], cube.positions[v].cast<float>().cast<double>()) << "vertex " << v;
  }
  EXPECT_EQ(mesh->faces, cube.faces);
}

TEST(MeshFromProtoTest, RawIndicesNotAMultipleOfThreeAreNotTriangles) {
  v1::Mesh mesh = RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2, 0, 1, 2, 0, 1, 2, 0});
  EXPECT_THAT(MeshFromProto(mesh, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("faces that are not triangles: indices length 10 is not a "
                                 "multiple of 3")));
}

TEST(MeshFromProtoTest, RawPositionsNotAMultipleOfThreeAreRejected) {
  v1::Mesh mesh = RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1}, {0, 1, 2});
  EXPECT_THAT(MeshFromProto(mesh, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("positions length 8 is not a multiple of 3")));
}

TEST(MeshFromProtoTest, RawMeshWithoutFacesIsRejected) {
  EXPECT_THAT(MeshFromProto(RawMeshOf({0, 0, 0, 1, 0, 0}, {}), MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("2 vertices but 0 faces; a point cloud is not accepted")));
  EXPECT_THAT(MeshFromProto(RawMeshOf({}, {}), MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("mesh has no faces")));
}

TEST(MeshFromProtoTest, RawIndexOutOfRangeNamesFaceCornerAndVertex) {
  v1::Mesh mesh = RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2, 2, 1, 3});
  EXPECT_THAT(MeshFromProto(mesh, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("face 1 corner 2 refers to vertex 3 but the mesh has 3 vertices")));
  // Indices above 2^31 must not wrap around to valid-looking ones.
  v1::Mesh huge = RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 4294967295u});
  EXPECT_THAT(MeshFromProto(huge, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("vertex 4294967295")));
}

TEST(MeshFromProtoTest, RawNonFiniteCoordinatesAreRejected) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_THAT(MeshFromProto(RawMeshOf({0, 0, 0, 1, nan, 0, 0, 1, 0}, {0, 1, 2}), MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("vertex 1 has a non-finite coordinate")));
  EXPECT_THAT(MeshFromProto(RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, -inf}, {0, 1, 2}), MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("vertex 2 has a non-finite coordinate")));
}

TEST(MeshFromProtoTest, MoreFacesThanTheLimitAreRejectedBeforeDecoding) {
  MeshLimits limits;
  limits.max_faces = 1;
  v1::Mesh two = RawMeshOf({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2, 0, 2, 1});
  EXPECT_THAT(CheckMeshRequest(two, limits),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("mesh has 2 faces, more than the limit of 1")));
  EXPECT_THAT(MeshFromProto(two, limits),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("more than the limit of 1")));
  EXPECT_THAT(MeshFromProto(Triangle(), limits), IsOk());
}

TEST(MeshFromProtoTest, MissingMeshAndEmptyDracoAreRejected) {
  EXPECT_THAT(MeshFromProto(v1::Mesh(), MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("request has no mesh")));
  v1::Mesh empty_draco;
  empty_draco.set_draco("");
  EXPECT_THAT(MeshFromProto(empty_draco, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("mesh.draco is empty")));
}

TEST(MeshFromProtoTest, DracoRoundTripKeepsFaceOrder) {
  const Mesh cube = MakeSubdividedCube(4);
  DracoEncodeOptions options;
  options.position_quantization_bits = 0;
  absl::StatusOr<std::string> bytes = EncodeDraco(cube, options);
  ASSERT_THAT(bytes, IsOk());
  v1::Mesh request;
  request.set_draco(*bytes);
  absl::StatusOr<Mesh> mesh = MeshFromProto(request, MeshLimits{});
  ASSERT_THAT(mesh, IsOk());
  EXPECT_EQ(mesh->faces, cube.faces);
  ASSERT_EQ(mesh->num_vertices(), cube.num_vertices());
}

TEST(MeshFromProtoTest, DracoMeshOverTheFaceLimitIsRejectedAfterDecoding) {
  const Mesh cube = MakeSubdividedCube(4);  // 192 faces
  absl::StatusOr<std::string> bytes = EncodeDraco(cube);
  ASSERT_THAT(bytes, IsOk());
  v1::Mesh request;
  request.set_draco(*bytes);
  MeshLimits limits;
  limits.max_faces = 100;
  EXPECT_THAT(MeshFromProto(request, limits),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("mesh has 192 faces, more than the limit of 100")));
}

TEST(MeshFromProtoTest, BytesThatAreNotDracoAreRejected) {
  v1::Mesh request;
  request.set_draco("this is not a draco file at all");
  EXPECT_THAT(MeshFromProto(request, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a Draco file")));
}

TEST(MeshFromProtoTest, DracoPointCloudIsRejected) {
  v1::Mesh request;
  request.set_draco(::blendseg::testing::DracoPointCloud());
  ASSERT_FALSE(request.draco().empty());
  EXPECT_THAT(MeshFromProto(request, MeshLimits{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("a point cloud, not a mesh")));
}

TEST(OptionsFromProtoTest, UnsetFieldsTakeTheLibDefaults) {
  absl::StatusOr<SegmentOptions> options = OptionsFromProto(v1::SegmentOptions());
  ASSERT_THAT(options, IsOk());
  const SegmentOptions defaults;
  EXPECT_EQ(options->curvature.neighbourhood_radius, defaults.curvature.neighbourhood_radius);
  EXPECT_EQ(options->initial_labelling.curvature_length,
            defaults.initial_labelling.curvature_length);
  EXPECT_EQ(options->initial_labelling.sigma1, defaults.initial_labelling.sigma1);
  EXPECT_EQ(options->initial_labelling.beta1, defaults.initial_labelling.beta1);
  EXPECT_EQ(options->initial_labelling.xi, defaults.initial_labelling.xi);
}

TEST(OptionsFromProtoTest, SetFieldsOverrideOnlyThemselves) {
  v1::SegmentOptions proto;
  proto.mutable_curvature()->set_neighbourhood_radius(4.0);
  proto.mutable_initial_labelling()->set_sigma1(0.5);
  absl::StatusOr<SegmentOptions> options = OptionsFromProto(proto);
  ASSERT_THAT(options, IsOk());
  const SegmentOptions defaults;
  EXPECT_EQ(options->curvature.neighbourhood_radius, 4.0);
  EXPECT_EQ(options->initial_labelling.sigma1, 0.5);
  EXPECT_EQ(options->initial_labelling.beta1, defaults.initial_labelling.beta1);
  EXPECT_EQ(options->initial_labelling.xi, defaults.initial_labelling.xi);
}

TEST(OptionsFromProtoTest, OutOfRangeValuesNameTheOption) {
  v1::SegmentOptions negative;
  negative.mutable_initial_labelling()->set_sigma1(-1);
  EXPECT_THAT(OptionsFromProto(negative),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("initial_labelling.sigma1")));
  v1::SegmentOptions not_a_number;
  not_a_number.mutable_curvature()->set_neighbourhood_radius(std::nan(""));
  EXPECT_THAT(OptionsFromProto(not_a_number),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("curvature.neighbourhood_radius")));
}

// The server counts a request's ids and samples before it converts them,
// with lib's rule (editing/edit_validation.h), and checks the rest with lib's
// validator too: the same request gets the same answer from both.
TEST(EditSpecFromProtoTest, CountsAreCheckedBeforeConversionWithLibsRule) {
  v1::EditRequest request;
  request.mutable_sharpen();
  for (size_t id = 0; id <= kMaxEditPatchIds; ++id) request.add_patch_ids(static_cast<uint32_t>(id));
  EXPECT_THAT(EditSpecFromProto(request),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr(std::string(CheckPatchIdCount(kMaxEditPatchIds + 1).message()))));
  request.clear_patch_ids();
  // add_blends ignores the ids, however many.
  request.mutable_add_blends()->set_radius(1);
  for (size_t id = 0; id <= kMaxEditPatchIds; ++id) request.add_patch_ids(0);
  EXPECT_THAT(EditSpecFromProto(request), IsOk());
  request.clear_patch_ids();
  v1::RadiusProfileEdit* profile = request.mutable_radius_profile();
  for (size_t i = 0; i <= kMaxProfileSamples; ++i) {
    v1::RadiusSample* sample = profile->add_samples();
    sample->set_t(static_cast<double>(i) / static_cast<double>(kMaxProfileSamples));
    sample->set_radius(1);
  }
  EXPECT_THAT(EditSpecFromProto(request),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("radius_profile.samples needs at least 2 samples (t = 0 and t = 1 "
                                 "for a linear ramp) and at most 10000, got 10001")));
}

TEST(OptionsToProtoTest, SetsEveryFieldAndRoundTrips) {
  const v1::SegmentOptions proto = OptionsToProto(SegmentOptions{});
  EXPECT_TRUE(proto.curvature().has_neighbourhood_radius());
  EXPECT_TRUE(proto.initial_labelling().has_curvature_length());
  EXPECT_TRUE(proto.initial_labelling().has_sigma1());
  EXPECT_TRUE(proto.initial_labelling().has_beta1());
  EXPECT_TRUE(proto.initial_labelling().has_xi());
  SegmentOptions custom;
  custom.initial_labelling.xi = 2.5;
  absl::StatusOr<SegmentOptions> back = OptionsFromProto(OptionsToProto(custom));
  ASSERT_THAT(back, IsOk());
  EXPECT_EQ(back->initial_labelling.xi, 2.5);
}

TEST(ContentFromProtoTest, UnsetFieldsGivePatchesAndFacePatchOnly) {
  const ResultContent content = ContentFromProto(v1::ResultContent());
  EXPECT_TRUE(content.face_patch);
  EXPECT_TRUE(content.patches);
  EXPECT_FALSE(content.face_initial_class);
  EXPECT_FALSE(content.face_curvature);
  v1::ResultContent proto;
  proto.set_patches(false);
  proto.set_face_curvature(true);
  const ResultContent custom = ContentFromProto(proto);
  EXPECT_TRUE(custom.face_patch);
  EXPECT_FALSE(custom.patches);
  EXPECT_TRUE(custom.face_curvature);
  EXPECT_TRUE(OutputsFor(custom).face_curvature);
  EXPECT_FALSE(OutputsFor(custom).face_initial_class);
}

// A synthetic result: `faces` faces over `patches` patches of every class,
// with long blend trajectories, and all per-face arrays.
SegmentResult SyntheticResult(size_t faces, int patches) {
  SegmentResult result;
  result.statistics.input_faces = static_cast<int64_t>(faces);
  result.statistics.input_vertices = static_cast<int64_t>(faces / 2 + 2);
  result.statistics.working_faces = static_cast<int64_t>(faces);
  result.timings = {{Stage::kDecode, 1.5}, {Stage::kRepair, 2.5}};
  RepairAction weld;
  weld.kind = RepairKind::kWeldedVertices;
  weld.count = 12;
  weld.detail = "welded 12 vertices";
  weld.examples = {1, 2, 3};
  result.repairs.push_back(weld);
  for (int p = 0; p < patches; ++p) {
    Patch patch;
    patch.id = p;
    patch.area = 0.5 * p;
    patch.face_count = 3;
    patch.rms_error = 1e-3 * p;
    patch.max_error = 2e-3 * p;
    switch (p % 7) {
      case 0: patch.patch_class = PatchClass::kPlane; patch.params = PlaneParams{}; break;
      case 1: {
        patch.patch_class = PatchClass::kCylinder;
        CylinderParams cylinder;
        cylinder.radius = p;
        patch.params = cylinder;
        break;
      }
      case 2: patch.patch_class = PatchClass::kCone; patch.params = ConeParams{}; break;
      case 3: patch.patch_class = PatchClass::kSphere; patch.params = SphereParams{}; break;
      case 4: patch.patch_class = PatchClass::kTorus; patch.params = TorusParams{}; break;
      case 5: {
        patch.patch_class = PatchClass::kBlend;
        BlendParams blend;
        blend.radius = 2.0;
        for (int i = 0; i < 500; ++i) blend.trajectory.emplace_back(i, 0.5 * i, -i);
        blend.radius_profile = {{0.0, 1.0}, {1.0, 2.0}};
        blend.supports = {p - 1, p + 1};
        blend.bspline.degree = 3;
        blend.bspline.knots = {0, 0, 0, 0, 1, 1, 1, 1};
        blend.bspline.control_points.assign(4, Eigen::Vector3d(1, 2, 3));
        patch.params = blend;
        break;
      }
      default: patch.patch_class = PatchClass::kFreeform; patch.params = FreeformParams{};
    }
    result.patches.push_back(patch);
  }
  result.face_patch.resize(faces);
  result.face_initial_class.resize(faces);
  result.face_k1.resize(faces);
  result.face_k2.resize(faces);
  for (size_t f = 0; f < faces; ++f) {
    result.face_patch[f] = static_cast<int32_t>((f * 7919) % static_cast<size_t>(patches));
    result.face_initial_class[f] = static_cast<uint8_t>(1 + f % 3);
    result.face_k1[f] = 1e-3f * static_cast<float>(f);
    result.face_k2[f] = -static_cast<float>(f % 1000);
  }
  return result;
}

constexpr ResultContent kEverything{true, true, true, true};

// Reassembled is what a client rebuilds from the parts.
struct Reassembled {
  v1::SegmentSummary summary;
  std::vector<v1::Patch> patches;
  std::vector<uint32_t> face_patch, face_initial_class;
  std::vector<float> face_k1, face_k2;
};

// Reassemble checks the part invariants (summary first and only there,
// offsets continue, arrays aligned) and concatenates.
Reassembled Reassemble(const std::vector<v1::SegmentResultPart>& parts, size_t max_bytes) {
  Reassembled out;
  for (size_t i = 0; i < parts.size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "part " << i);
    const v1::SegmentResultPart& part = parts[i];
    EXPECT_LE(part.ByteSizeLong(), max_bytes);
    EXPECT_EQ(part.has_summary(), i == 0);
    if (part.has_summary()) out.summary = part.summary();
    for (const v1::Patch& patch : part.patches()) out.patches.push_back(patch);
    const int n = std::max({part.face_patch_size(), part.face_initial_class_size(),
                            part.face_k1_size()});
    if (n == 0) continue;
    EXPECT_EQ(part.face_offset(), out.face_patch.size());
    EXPECT_EQ(part.face_patch_size(), n);
    EXPECT_EQ(part.face_initial_class_size(), n);
    EXPECT_EQ(part.face_k1_size(), n);
    EXPECT_EQ(part.face_k2_size(), n);
    out.face_patch.insert(out.face_patch.end(), part.face_patch().begin(), part.face_patch().end());
    out.face_initial_class.insert(out.face_initial_class.end(), part.face_initial_class().begin(),
                                  part.face_initial_class().end());
    out.face_k1.insert(out.face_k1.end(), part.face_k1().begin(), part.face_k1().end());
    out.face_k2.insert(out.face_k2.end(), part.face_k2().begin(), part.face_k2().end());
  }
  return out;
}

TEST(ResultToProtoTest, ThreeMillionFacesSplitIntoBoundedPartsThatReassembleExactly) {
  constexpr size_t kFaces = 3'000'000;
  constexpr int kPatches = 2000;
  const SegmentResult result = SyntheticResult(kFaces, kPatches);
  absl::StatusOr<std::vector<v1::SegmentResultPart>> parts = ResultToProto(result, kEverything);
  ASSERT_THAT(parts, IsOk());
  // 3M faces at 11 bytes each need at least 8 parts of 4 MiB.
  EXPECT_GE(parts->size(), 8u);
  const Reassembled whole = Reassemble(*parts, kDefaultMaxPartBytes);

  EXPECT_EQ(whole.summary.face_count(), kFaces);
  EXPECT_EQ(whole.summary.vertex_count(), kFaces / 2 + 2);
  EXPECT_EQ(whole.summary.patch_count(), static_cast<uint64_t>(kPatches));
  EXPECT_EQ(whole.summary.statistics().patches(), static_cast<uint64_t>(kPatches));
  EXPECT_EQ(whole.summary.statistics().working_faces(), kFaces);
  ASSERT_EQ(whole.summary.timings_size(), 2);
  EXPECT_EQ(whole.summary.timings(1).stage(), v1::STAGE_REPAIR);
  EXPECT_EQ(whole.summary.timings(1).ms(), 2.5);
  ASSERT_EQ(whole.summary.repairs_size(), 1);
  EXPECT_EQ(whole.summary.repairs(0).kind(), v1::REPAIR_KIND_WELDED_VERTICES);
  EXPECT_THAT(whole.summary.repairs(0).examples(), ElementsAre(1, 2, 3));

  ASSERT_EQ(whole.patches.size(), static_cast<size_t>(kPatches));
  for (int p = 0; p < kPatches; ++p) {
    ASSERT_EQ(whole.patches[p].id(), static_cast<uint32_t>(p));
    ASSERT_EQ(whole.patches[p].patch_class(),
              static_cast<v1::PatchClass>(static_cast<int>(result.patches[p].patch_class)));
  }
  ASSERT_EQ(whole.face_patch.size(), kFaces);
  ASSERT_EQ(whole.face_initial_class.size(), kFaces);
  ASSERT_EQ(whole.face_k1.size(), kFaces);
  ASSERT_EQ(whole.face_k2.size(), kFaces);
  for (size_t f = 0; f < kFaces; ++f) {
    if (whole.face_patch[f] != static_cast<uint32_t>(result.face_patch[f]) ||
        whole.face_initial_class[f] != result.face_initial_class[f] ||
        whole.face_k1[f] != result.face_k1[f] || whole.face_k2[f] != result.face_k2[f]) {
      FAIL() << "face " << f << " differs after reassembly";
    }
  }
}

TEST(ResultToProtoTest, SmallBudgetSplitsThePatchListAcrossParts) {
  const SegmentResult result = SyntheticResult(5000, 30);
  const size_t budget = 2048;
  absl::StatusOr<std::vector<v1::SegmentResultPart>> parts =
      ResultToProto(result, kEverything, budget);
  ASSERT_THAT(parts, IsOk());
  size_t max_patches_in_a_part = 0;
  for (const v1::SegmentResultPart& part : *parts) {
    max_patches_in_a_part = std::max(max_patches_in_a_part, static_cast<size_t>(part.patches_size()));
    // A blend with a 500-point trajectory (~15 KB) cannot fit: it travels alone.
    for (const v1::Patch& patch : part.patches()) {
      if (patch.has_blend()) {
        EXPECT_EQ(part.patches_size(), 1);
      }
    }
    if (part.ByteSizeLong() > budget) {
      ASSERT_EQ(part.patches_size(), 1);
      EXPECT_TRUE(part.patches(0).has_blend());
      EXPECT_EQ(part.face_patch_size(), 0);
    }
  }
  EXPECT_GT(max_patches_in_a_part, 1u);
  const Reassembled whole = Reassemble(*parts, std::numeric_limits<size_t>::max());
  ASSERT_EQ(whole.patches.size(), 30u);
  for (int p = 0; p < 30; ++p) EXPECT_EQ(whole.patches[p].id(), static_cast<uint32_t>(p));
  ASSERT_EQ(whole.face_patch.size(), 5000u);
  for (size_t f = 0; f < 5000; ++f) {
    ASSERT_EQ(whole.face_patch[f], static_cast<uint32_t>(result.face_patch[f])) << "face " << f;
  }
}

TEST(ResultToProtoTest, LeavesOutWhatTheContentDoesNotAskFor) {
  const SegmentResult result = SyntheticResult(1000, 10);
  ResultContent content;
  content.patches = false;
  absl::StatusOr<std::vector<v1::SegmentResultPart>> parts = ResultToProto(result, content);
  ASSERT_THAT(parts, IsOk());
  ASSERT_EQ(parts->size(), 1u);
  const v1::SegmentResultPart& part = (*parts)[0];
  EXPECT_EQ(part.patches_size(), 0);
  EXPECT_EQ(part.summary().patch_count(), 10u);
  EXPECT_EQ(part.face_patch_size(), 1000);
  EXPECT_EQ(part.face_initial_class_size(), 0);
  EXPECT_EQ(part.face_k1_size(), 0);
}

TEST(ResultToProtoTest, PatchIdOutOfRangeIsInternal) {
  SegmentResult result = SyntheticResult(100, 4);
  result.face_patch[42] = 4;
  EXPECT_THAT(ResultToProto(result, ResultContent{}),
              StatusIs(absl::StatusCode::kInternal, HasSubstr("face 42 has patch id 4")));
}

TEST(ResultToProtoTest, MissingRequestedArrayIsInternal) {
  SegmentResult result = SyntheticResult(100, 4);
  result.face_k2.clear();
  EXPECT_THAT(ResultToProto(result, kEverything),
              StatusIs(absl::StatusCode::kInternal, HasSubstr("face_k1/face_k2")));
}

TEST(PatchToProtoTest, ConvertsEveryParameterKind) {
  Patch cylinder;
  cylinder.id = 3;
  cylinder.patch_class = PatchClass::kCylinder;
  cylinder.face_count = 17;
  cylinder.params = CylinderParams{Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0, 1, 0), 4.5};
  const v1::Patch c = PatchToProto(cylinder);
  EXPECT_EQ(c.id(), 3u);
  EXPECT_EQ(c.patch_class(), v1::PATCH_CLASS_CYLINDER);
  EXPECT_EQ(c.face_count(), 17u);
  ASSERT_TRUE(c.has_cylinder());
  EXPECT_EQ(c.cylinder().axis_point().z(), 3);
  EXPECT_EQ(c.cylinder().axis_dir().y(), 1);
  EXPECT_EQ(c.cylinder().radius(), 4.5);

  Patch blend;
  blend.patch_class = PatchClass::kBlend;
  BlendParams params;
  params.radius = 2;
  params.trajectory = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0)};
  params.trajectory_closed = true;
  params.supports = {4, 9};
  blend.params = params;
  const v1::Patch b = PatchToProto(blend);
  ASSERT_TRUE(b.has_blend());
  EXPECT_EQ(b.blend().radius(), 2);
  EXPECT_EQ(b.blend().trajectory().points_size(), 2);
  EXPECT_TRUE(b.blend().trajectory().closed());
  EXPECT_FALSE(b.blend().trajectory().has_bspline());
  EXPECT_THAT(b.blend().supports(), ElementsAre(4u, 9u));

  Patch unfitted_blend;
  unfitted_blend.patch_class = PatchClass::kBlend;
  unfitted_blend.params = BlendParams{};
  EXPECT_FALSE(PatchToProto(unfitted_blend).blend().has_trajectory());

  Patch freeform;
  EXPECT_TRUE(PatchToProto(freeform).has_freeform());
  EXPECT_EQ(PatchToProto(freeform).patch_class(), v1::PATCH_CLASS_FREEFORM);
}

TEST(EnumMappingTest, StagesMapByNumber) {
  EXPECT_EQ(StageToProto(Stage::kDecode), v1::STAGE_DECODE);
  EXPECT_EQ(StageToProto(Stage::kRepair), v1::STAGE_REPAIR);
  EXPECT_EQ(StageToProto(Stage::kCurvature), v1::STAGE_CURVATURE);
  EXPECT_EQ(StageToProto(Stage::kInitialLabelling), v1::STAGE_INITIAL_LABELLING);
  EXPECT_EQ(StageToProto(Stage::kSuperfacets), v1::STAGE_SUPERFACETS);
  EXPECT_EQ(StageToProto(Stage::kSuperfacetLabelling), v1::STAGE_SUPERFACET_LABELLING);
  EXPECT_EQ(StageToProto(Stage::kPatches), v1::STAGE_PATCHES);
  EXPECT_EQ(StageToProto(Stage::kFitting), v1::STAGE_FITTING);
  EXPECT_EQ(StageToProto(Stage::kBlendFitting), v1::STAGE_BLEND_FITTING);
  EXPECT_EQ(StageToProto(Stage::kEdit), v1::STAGE_EDIT);
  EXPECT_EQ(StageToProto(Stage::kEncode), v1::STAGE_ENCODE);
}

TEST(ToGrpcStatusTest, EveryCodeMapsOneToOneWithItsMessage) {
  EXPECT_TRUE(ToGrpcStatus(absl::OkStatus()).ok());
  for (int code = 1; code <= 16; ++code) {
    const absl::Status status(static_cast<absl::StatusCode>(code), "what happened");
    const grpc::Status converted = ToGrpcStatus(status);
    EXPECT_EQ(static_cast<int>(converted.error_code()), code);
    EXPECT_EQ(converted.error_message(), "what happened");
  }
  EXPECT_EQ(ToGrpcStatus(absl::InvalidArgumentError("x")).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(ToGrpcStatus(absl::ResourceExhaustedError("x")).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
}

}  // namespace
}  // namespace blendseg::server
