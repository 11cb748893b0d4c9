#include "pipeline/segment.h"

#include <cmath>
#include <cstring>
#include <string>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "fitting/plane_fit.h"
#include "mesh/face_graph.h"
#include "patches/components.h"

namespace blendseg {
namespace {

absl::Status RequirePositive(double value, const char* name) {
  if (!(value > 0) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(absl::StrCat(name, " must be > 0, got ", value));
  }
  return absl::OkStatus();
}

absl::Status RequireNonNegative(double value, const char* name) {
  if (!(value >= 0) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(absl::StrCat(name, " must be >= 0, got ", value));
  }
  return absl::OkStatus();
}

PatchClass ClassOfInitialLabel(InitialClass label) {
  switch (label) {
    case InitialClass::kQuadric: return PatchClass::kPlane;
    case InitialClass::kBlend: return PatchClass::kBlend;
    case InitialClass::kIrregular: return PatchClass::kFreeform;
  }
  return PatchClass::kFreeform;
}

// Key of a position by its bits (welding in repair is bitwise too).
struct PositionKey {
  uint64_t bits[3];
  bool operator==(const PositionKey& o) const {
    return bits[0] == o.bits[0] && bits[1] == o.bits[1] && bits[2] == o.bits[2];
  }
};
struct PositionKeyHash {
  size_t operator()(const PositionKey& k) const {
    return std::hash<uint64_t>()(k.bits[0] * 0x9E3779B97F4A7C15ULL ^ k.bits[1] * 0xC2B2AE3D27D4EB4FULL ^
                                 k.bits[2]);
  }
};
PositionKey KeyOf(const Eigen::Vector3d& p) {
  PositionKey key;
  for (int i = 0; i < 3; ++i) std::memcpy(&key.bits[i], &p[i], sizeof(double));
  return key;
}

// Maps per-working-face values to input faces. A face that repair dropped
// (zero area or duplicate) takes the value of a working face that shares one
// of its corner positions, so that every input face gets a patch.
template <typename T>
std::vector<T> ToInputFaces(const Mesh& input, const RepairedMesh& repaired,
                            const std::vector<T>& working_values, T fallback) {
  std::vector<T> out(input.faces.size(), fallback);
  std::unordered_map<PositionKey, int32_t, PositionKeyHash> face_at_position;
  bool any_dropped = false;
  for (size_t f = 0; f < input.faces.size(); ++f) {
    const int32_t w = repaired.working_face[f];
    if (w >= 0) {
      out[f] = working_values[w];
    } else {
      any_dropped = true;
    }
  }
  if (!any_dropped) return out;
  for (size_t w = 0; w < repaired.mesh.faces.size(); ++w) {
    for (int32_t v : repaired.mesh.faces[w]) {
      face_at_position.emplace(KeyOf(repaired.mesh.positions[v]), static_cast<int32_t>(w));
    }
  }
  for (size_t f = 0; f < input.faces.size(); ++f) {
    if (repaired.working_face[f] >= 0) continue;
    for (int32_t v : input.faces[f]) {
      auto it = face_at_position.find(KeyOf(input.positions[v]));
      if (it != face_at_position.end()) {
        out[f] = working_values[it->second];
        break;
      }
    }
  }
  return out;
}

}  // namespace

absl::Status ValidateSegmentOptions(const SegmentOptions& options) {
  BLENDSEG_RETURN_IF_ERROR(
      RequirePositive(options.curvature.neighbourhood_radius, "curvature.neighbourhood_radius"));
  const InitialLabellingOptions& initial = options.initial_labelling;
  BLENDSEG_RETURN_IF_ERROR(
      RequirePositive(initial.curvature_length, "initial_labelling.curvature_length"));
  BLENDSEG_RETURN_IF_ERROR(RequirePositive(initial.sigma1, "initial_labelling.sigma1"));
  BLENDSEG_RETURN_IF_ERROR(RequireNonNegative(initial.beta1, "initial_labelling.beta1"));
  BLENDSEG_RETURN_IF_ERROR(RequireNonNegative(initial.xi, "initial_labelling.xi"));
  return absl::OkStatus();
}

absl::StatusOr<SegmentResult> RunSegmentation(const Mesh& input, const SegmentOptions& options,
                                              const SegmentOutputs& outputs,
                                              const MeshLimits& limits,
                                              const RunContext& context) {
  BLENDSEG_RETURN_IF_ERROR(ValidateSegmentOptions(options));
  SegmentResult result;
  result.statistics.input_faces = static_cast<int64_t>(input.faces.size());
  result.statistics.input_vertices = static_cast<int64_t>(input.positions.size());

  // Repair.
  StageTimer repair_timer(context, Stage::kRepair, &result.timings);
  BLENDSEG_ASSIGN_OR_RETURN(RepairedMesh repaired,
                            RepairMesh(input, options.repair, limits, context.cancel));
  const Mesh& mesh = repaired.mesh;
  result.repairs = repaired.actions;
  result.statistics.working_faces = static_cast<int64_t>(mesh.faces.size());
  const FaceGraph graph = BuildFaceGraph(mesh);
  repair_timer.Finish(absl::StrCat(mesh.faces.size(), " faces"));

  // Curvature.
  StageTimer curvature_timer(context, Stage::kCurvature, &result.timings);
  BLENDSEG_ASSIGN_OR_RETURN(FaceCurvature curvature,
                            ComputeFaceCurvature(mesh, graph, options.curvature, context));
  curvature_timer.Finish();

  // Stage 1: three-class MRF.
  StageTimer initial_timer(context, Stage::kInitialLabelling, &result.timings);
  BLENDSEG_ASSIGN_OR_RETURN(
      InitialLabelling initial,
      RunInitialLabelling(mesh, graph, curvature, options.initial_labelling, context));
  initial_timer.Finish();

  // Patches: connected components of the stage-1 classes.
  StageTimer patches_timer(context, Stage::kPatches, &result.timings);
  std::vector<int32_t> labels(initial.face_class.size());
  for (size_t f = 0; f < labels.size(); ++f) labels[f] = static_cast<int32_t>(initial.face_class[f]);
  const Components components = LabelComponents(graph, labels);
  std::vector<std::vector<int32_t>> patch_faces(components.count);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    patch_faces[components.face_component[f]].push_back(static_cast<int32_t>(f));
  }
  result.patches.resize(components.count);
  for (int32_t p = 0; p < components.count; ++p) {
    Patch& patch = result.patches[p];
    patch.id = p;
    patch.patch_class = ClassOfInitialLabel(initial.face_class[patch_faces[p][0]]);
    patch.face_count = static_cast<int64_t>(patch_faces[p].size());
    for (int32_t f : patch_faces[p]) patch.area += FaceArea(mesh, f);
  }
  patches_timer.Finish(absl::StrCat(components.count, " patches"));
  BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kPatches));

  // Fitting: planes get their least-squares plane; the other classes get
  // their primitives from the fitting stages that follow.
  StageTimer fitting_timer(context, Stage::kFitting, &result.timings);
  for (Patch& patch : result.patches) {
    if (patch.patch_class == PatchClass::kPlane) {
      const PlaneParams plane = FitPlaneToFaces(mesh, patch_faces[patch.id]);
      const FitErrors errors = PlaneErrors(mesh, patch_faces[patch.id], plane);
      patch.params = plane;
      patch.rms_error = errors.rms;
      patch.max_error = errors.max;
    } else if (patch.patch_class == PatchClass::kBlend) {
      patch.params = BlendParams{};
    }
  }
  fitting_timer.Finish();

  // Back to the input's face order.
  result.face_patch = ToInputFaces(input, repaired, components.face_component, 0);
  if (outputs.face_initial_class) {
    std::vector<uint8_t> classes(initial.face_class.size());
    for (size_t f = 0; f < classes.size(); ++f) classes[f] = static_cast<uint8_t>(initial.face_class[f]);
    result.face_initial_class = ToInputFaces<uint8_t>(input, repaired, classes, 0);
  }
  if (outputs.face_curvature) {
    std::vector<float> k1(curvature.k1.begin(), curvature.k1.end());
    std::vector<float> k2(curvature.k2.begin(), curvature.k2.end());
    result.face_k1 = ToInputFaces<float>(input, repaired, k1, 0.0f);
    result.face_k2 = ToInputFaces<float>(input, repaired, k2, 0.0f);
  }
  return result;
}

}  // namespace blendseg
