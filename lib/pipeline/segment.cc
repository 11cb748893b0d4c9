#include "pipeline/segment.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <optional>
#include <unordered_map>
#include <variant>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "fitting/face_sample.h"
#include "fitting/primitive_fit.h"
#include "mesh/face_graph.h"
#include "patches/components.h"
#include "pipeline/option_ranges.h"

namespace blendseg {
namespace {

// Proto numbers of the lib's enums (see blendseg.v1), -1 for a value that
// is none of them, so that the range table's enum rows check them.
int ProtoNumber(PatchMethod method) {
  switch (method) {
    case PatchMethod::kPaper: return 1;
    case PatchMethod::kFitDriven: return 2;
  }
  return -1;
}
int ProtoNumber(BlendStart start) {
  switch (start) {
    case BlendStart::kAuto: return 1;
    case BlendStart::kPrimitive: return 2;
    case BlendStart::kOffset: return 3;
    case BlendStart::kSkeleton: return 4;
  }
  return -1;
}
int ProtoNumber(BlendRadiusMode mode) {
  switch (mode) {
    case BlendRadiusMode::kAuto: return 1;
    case BlendRadiusMode::kConstant: return 2;
    case BlendRadiusMode::kVariable: return 3;
  }
  return -1;
}

// RangedValue is one option's value under its SegmentOptionRanges() field.
struct RangedValue {
  const char* field;
  double value;
};

// RangedValues lists every option the range table has a row for.
std::vector<RangedValue> RangedValues(const SegmentOptions& o) {
  const InitialLabellingOptions& il = o.initial_labelling;
  const SuperfacetOptions& sf = o.superfacets;
  const SuperfacetLabellingOptions& sl = o.superfacet_labelling;
  const FitRegionOptions& r = o.refinement;
  const BlendRoleOptions& br = o.blend_roles;
  const BlendFitOptions& bf = o.blend_fitting;
  return {
      {"curvature.neighbourhood_radius", o.curvature.neighbourhood_radius},
      {"initial_labelling.curvature_length", il.curvature_length},
      {"initial_labelling.sigma1", il.sigma1},
      {"initial_labelling.beta1", il.beta1},
      {"initial_labelling.xi", il.xi},
      {"superfacets.lambda", sf.lambda},
      {"superfacets.alpha", sf.alpha},
      {"superfacets.eps_same", sf.eps_same},
      {"superfacets.eps_different", sf.eps_different},
      {"superfacets.max_iterations", static_cast<double>(sf.max_iterations)},
      {"superfacets.converged_fraction", sf.converged_fraction},
      {"superfacet_labelling.sigma", sl.sigma},
      {"superfacet_labelling.beta", sl.beta},
      {"superfacet_labelling.xi", sl.xi},
      {"superfacet_labelling.k3_variance_scale", sl.k3_variance_scale},
      {"superfacet_labelling.instance_angle", sl.instance_angle},
      {"superfacet_labelling.instance_curvature", sl.instance_curvature},
      {"patch_method", static_cast<double>(ProtoNumber(o.patch_method))},
      {"refinement.noise_factor", r.noise_factor},
      {"refinement.tolerance_floor", r.tolerance_floor},
      {"refinement.normal_tolerance", r.normal_tolerance},
      {"refinement.inlier_fraction", r.inlier_fraction},
      {"refinement.min_region_faces", static_cast<double>(r.min_region_faces)},
      {"refinement.sharp_angle", r.sharp_angle},
      {"refinement.max_rounds", static_cast<double>(r.max_rounds)},
      {"blend_roles.tangent_angle", br.tangent_angle},
      {"blend_roles.tangent_angle_mesh", br.tangent_angle_mesh},
      {"blend_roles.tangent_fraction", br.tangent_fraction},
      {"blend_roles.max_arc", br.max_arc},
      {"blend_fitting.start", static_cast<double>(ProtoNumber(bf.start))},
      {"blend_fitting.radius_mode", static_cast<double>(ProtoNumber(bf.radius_mode))},
      {"blend_fitting.beta2", bf.rolling_ball.beta2},
      {"blend_fitting.max_iterations", static_cast<double>(bf.rolling_ball.max_iterations)},
      {"blend_fitting.radius_tolerance", bf.rolling_ball.radius_tolerance},
      {"blend_fitting.alternate", bf.rolling_ball.alternate ? 1.0 : 0.0},
      {"blend_fitting.node_spacing", bf.node_spacing},
      {"blend_fitting.split_angle", bf.chains.split_angle},
      {"blend_fitting.profile_threshold", bf.profile_threshold},
      {"blend_fitting.radius_smoothness", bf.rolling_ball.radius_smoothness},
  };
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


// The paper's patches (PATCH_METHOD_PAPER): the stage-3 instances, each
// fitted with the primitive of its label ("other quadric": whichever of the
// five fits best); blend instances are blends, without fitted parameters
// until blend fitting.
struct PaperPatches {
  std::vector<int32_t> face_patch;
  std::vector<Patch> patches;
};

std::optional<PrimitiveType> TypeOfLabel(SurfaceLabel label) {
  switch (label) {
    case SurfaceLabel::kPlane: return PrimitiveType::kPlane;
    case SurfaceLabel::kSphere: return PrimitiveType::kSphere;
    case SurfaceLabel::kCylinder: return PrimitiveType::kCylinder;
    case SurfaceLabel::kCone: return PrimitiveType::kCone;
    case SurfaceLabel::kOtherQuadric:
    case SurfaceLabel::kBlend: return std::nullopt;
  }
  return std::nullopt;
}

absl::StatusOr<PaperPatches> MakePaperPatches(const Mesh& mesh, const FaceGraph& graph,
                                              const Superfacets& superfacets,
                                              const SuperfacetLabelling& labelling,
                                              const RunContext& context,
                                              std::vector<StageTiming>* timings) {
  StageTimer patches_timer(context, Stage::kPatches, timings);
  std::vector<int32_t> instance(mesh.faces.size());
  for (size_t f = 0; f < instance.size(); ++f) {
    instance[f] = labelling.superfacet_instance[superfacets.face_superfacet[f]];
  }
  // Instances numbered by lowest face, split into connected pieces.
  const Components pieces = LabelComponents(graph, instance);
  PaperPatches out;
  out.face_patch = pieces.face_component;
  std::vector<std::vector<int32_t>> faces(pieces.count);
  for (size_t f = 0; f < instance.size(); ++f) faces[pieces.face_component[f]].push_back(f);
  patches_timer.Finish(absl::StrCat(pieces.count, " patches"));

  StageTimer fitting_timer(context, Stage::kFitting, timings);
  out.patches.resize(pieces.count);
  for (int32_t p = 0; p < pieces.count; ++p) {
    if (absl::Status s = context.Check(Stage::kFitting); !s.ok()) return s;
    Patch& patch = out.patches[p];
    patch.id = p;
    patch.face_count = static_cast<int64_t>(faces[p].size());
    for (int32_t f : faces[p]) patch.area += FaceArea(mesh, f);
    const SurfaceLabel label = labelling.instance_label[instance[faces[p][0]]];
    if (label == SurfaceLabel::kBlend) {
      patch.patch_class = PatchClass::kBlend;
      patch.params = BlendParams{};
      continue;
    }
    const FitSample sample = SampleFaceVertices(mesh, faces[p]);
    // One instance may be most of the part: its fits poll the token too (a
    // cancelled fit fails, and the next patch's check returns).
    FitOptions fit_options;
    fit_options.cancel = context.cancel;
    std::optional<PrimitiveFit> best;
    for (PrimitiveType type : {PrimitiveType::kPlane, PrimitiveType::kSphere,
                               PrimitiveType::kCylinder, PrimitiveType::kCone,
                               PrimitiveType::kTorus}) {
      const std::optional<PrimitiveType> wanted = TypeOfLabel(label);
      if (wanted && *wanted != type) continue;
      absl::StatusOr<PrimitiveFit> fit = FitPrimitive(sample, type, fit_options);
      if (fit.ok() && (!best || fit->rms < best->rms)) best = *std::move(fit);
    }
    if (!best) {
      patch.patch_class = PatchClass::kFreeform;
      continue;
    }
    patch.patch_class = PatchClassOf(best->type);
    patch.rms_error = best->rms;
    patch.max_error = best->max;
    patch.params = std::visit([](const auto& params) -> PrimitiveParams { return params; },
                              best->params);
  }
  // A fit cut short by the token must not pass for a result.
  if (absl::Status s = context.Check(Stage::kFitting); !s.ok()) return s;
  fitting_timer.Finish();
  return out;
}

}  // namespace

absl::Status ValidateSegmentOptions(const SegmentOptions& options) {
  const std::vector<RangedValue> values = RangedValues(options);
  const absl::Span<const OptionRange> ranges = SegmentOptionRanges();
  if (values.size() != ranges.size()) {
    return absl::InternalError(absl::StrCat("SegmentOptions has ", values.size(),
                                            " ranged values but the range table ", ranges.size(),
                                            " rows"));
  }
  for (const OptionRange& range : ranges) {
    const auto value = std::find_if(values.begin(), values.end(), [&](const RangedValue& v) {
      return std::strcmp(v.field, range.field) == 0;
    });
    if (value == values.end()) {
      return absl::InternalError(absl::StrCat("SegmentOptions has no value for ", range.field));
    }
    BLENDSEG_RETURN_IF_ERROR(CheckOptionValue(range, value->value));
  }
  // The stages' own preconditions, which every value in range meets (the
  // range table's tests make sure); kept as a second line of defence.
  BLENDSEG_RETURN_IF_ERROR(ValidateSuperfacetOptions(options.superfacets));
  BLENDSEG_RETURN_IF_ERROR(ValidateSuperfacetLabellingOptions(options.superfacet_labelling));
  BLENDSEG_RETURN_IF_ERROR(ValidateFitRegionOptions(options.refinement));
  BLENDSEG_RETURN_IF_ERROR(ValidateBlendFitOptions(options.blend_fitting));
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
  // Building the graph sorts every half-edge (tens of milliseconds on a
  // large mesh) after the repair's last check.
  BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kRepair));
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

  // Stage 2: superfacets.
  StageTimer superfacet_timer(context, Stage::kSuperfacets, &result.timings);
  BLENDSEG_ASSIGN_OR_RETURN(
      Superfacets superfacets,
      BuildSuperfacets(mesh, graph, initial.face_class, options.superfacets, context));
  result.statistics.superfacets = superfacets.count;
  result.statistics.superfacet_iterations = superfacets.iterations;
  result.statistics.superfacets_converged = superfacets.converged;
  superfacet_timer.Finish(absl::StrCat(superfacets.count, " superfacets, ", superfacets.iterations,
                                       " iterations"));

  // Stage 3: five-class labelling of the superfacets, and instances.
  StageTimer labelling_timer(context, Stage::kSuperfacetLabelling, &result.timings);
  BLENDSEG_ASSIGN_OR_RETURN(
      SuperfacetLabelling labelling,
      RunSuperfacetLabelling(mesh, graph, curvature, initial.face_class, superfacets,
                             options.initial_labelling, options.superfacet_labelling, context));
  result.statistics.instances = labelling.instance_count;
  labelling_timer.Finish(absl::StrCat(labelling.instance_count, " instances"));

  std::vector<int32_t> face_patch;
  // Blend pieces merge when one rolling ball fits them within the
  // refinement's tolerance (the paper's patches have none: no merging).
  double merge_tolerance = 0;
  if (options.patch_method == PatchMethod::kPaper) {
    BLENDSEG_ASSIGN_OR_RETURN(PaperPatches paper,
                              MakePaperPatches(mesh, graph, superfacets, labelling, context,
                                               &result.timings));
    face_patch = std::move(paper.face_patch);
    result.patches = std::move(paper.patches);
  } else {
    // Patches: superfacets refined by fitting.
    StageTimer patches_timer(context, Stage::kPatches, &result.timings);
    BLENDSEG_ASSIGN_OR_RETURN(
        FitRegions regions,
        RefineRegionsByFitting(mesh, graph, superfacets.face_superfacet, initial.face_class,
                               options.refinement, context));
    result.statistics.noise_sigma = regions.noise;
    result.statistics.fit_tolerance = regions.tolerance;
    merge_tolerance = regions.tolerance;
    patches_timer.Finish(absl::StrCat(regions.regions.size(), " patches"));

    // Fitting results and roles.
    StageTimer fitting_timer(context, Stage::kFitting, &result.timings);
    BLENDSEG_ASSIGN_OR_RETURN(result.patches,
                              ClassifyPatches(mesh, graph, regions, options.blend_roles, context));
    face_patch = std::move(regions.face_region);
    fitting_timer.Finish();
  }

  // Stage 5: rolling-ball fitting of the blends.
  StageTimer blend_timer(context, Stage::kBlendFitting, &result.timings);
  BLENDSEG_RETURN_IF_ERROR(FitBlends(mesh, graph, curvature, merge_tolerance,
                                     options.blend_fitting, context, &face_patch,
                                     &result.patches));
  blend_timer.Finish();

  // Back to the input's face order.
  result.face_patch = ToInputFaces(input, repaired, face_patch, 0);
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
