#include "server/convert.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>

#include <google/protobuf/io/coded_stream.h>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/draco_codec.h"

namespace blendseg::server {
namespace {

using google::protobuf::io::CodedOutputStream;

void SetVec3(const Eigen::Vector3d& v, v1::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

void TrajectoryToProto(const std::vector<Eigen::Vector3d>& points, bool closed,
                       const BSplineCurve& bspline, v1::Trajectory* out) {
  for (const Eigen::Vector3d& point : points) SetVec3(point, out->add_points());
  out->set_closed(closed);
  if (bspline.control_points.empty()) return;
  v1::BSpline* spline = out->mutable_bspline();
  spline->set_degree(static_cast<uint32_t>(bspline.degree));
  for (double knot : bspline.knots) spline->add_knots(knot);
  for (const Eigen::Vector3d& point : bspline.control_points) {
    SetVec3(point, spline->add_control_points());
  }
}

v1::BlendFitStart BlendStartToProto(BlendStart start) {
  switch (start) {
    case BlendStart::kAuto: return v1::BLEND_FIT_START_AUTO;
    case BlendStart::kPrimitive: return v1::BLEND_FIT_START_PRIMITIVE;
    case BlendStart::kOffset: return v1::BLEND_FIT_START_OFFSET;
    case BlendStart::kSkeleton: return v1::BLEND_FIT_START_SKELETON;
  }
  return v1::BLEND_FIT_START_UNSPECIFIED;
}

// Serialized size of a length-delimited field with a one-byte tag holding
// `payload` bytes.
size_t DelimitedFieldSize(size_t payload) {
  return 1 + CodedOutputStream::VarintSize64(payload) + payload;
}

// Upper bound of a part's fixed per-face overhead: face_offset (tag + up to
// 10 bytes) and, for each of the four packed arrays, a tag and a length of up
// to 5 bytes.
constexpr size_t kFaceArraysOverhead = 11 + 4 * 6;

// ProfileFromProto converts radius samples (ValidateEditSpec checks them).
std::vector<RadiusSample> ProfileFromProto(
    const google::protobuf::RepeatedPtrField<v1::RadiusSample>& samples) {
  std::vector<RadiusSample> out;
  out.reserve(static_cast<size_t>(samples.size()));
  for (const v1::RadiusSample& sample : samples) {
    out.push_back(RadiusSample{sample.t(), sample.radius()});
  }
  return out;
}

void EditedBlendToProto(const EditedBlend& blend, v1::EditedBlend* out) {
  if (blend.patch_id >= 0) out->set_patch_id(static_cast<uint32_t>(blend.patch_id));
  out->set_old_radius(blend.old_radius);
  out->set_new_radius(blend.new_radius);
  for (int32_t support : blend.supports) out->add_supports(static_cast<uint32_t>(support));
  for (const Eigen::Vector3d& point : blend.trajectory) SetVec3(point, out->add_trajectory());
}

}  // namespace

absl::Status CheckMeshRequest(const v1::Mesh& mesh, const MeshLimits& limits) {
  switch (mesh.encoding_case()) {
    case v1::Mesh::ENCODING_NOT_SET:
      return absl::InvalidArgumentError("request has no mesh: set mesh.draco or mesh.raw");
    case v1::Mesh::kDraco:
      if (mesh.draco().empty()) return absl::InvalidArgumentError("mesh.draco is empty");
      return absl::OkStatus();
    case v1::Mesh::kRaw:
      break;
  }
  const v1::RawMesh& raw = mesh.raw();
  if (raw.positions_size() % 3 != 0) {
    return absl::InvalidArgumentError(absl::StrCat("vertex positions: positions length ",
                                                   raw.positions_size(),
                                                   " is not a multiple of 3"));
  }
  if (raw.indices_size() % 3 != 0) {
    return absl::InvalidArgumentError(absl::StrCat("faces that are not triangles: indices length ",
                                                   raw.indices_size(),
                                                   " is not a multiple of 3"));
  }
  const uint64_t faces = static_cast<uint64_t>(raw.indices_size()) / 3;
  if (faces == 0) {
    return absl::InvalidArgumentError(
        raw.positions_size() == 0
            ? std::string("mesh has no faces")
            : absl::StrCat("mesh has ", raw.positions_size() / 3,
                           " vertices but 0 faces; a point cloud is not accepted"));
  }
  if (faces > limits.max_faces) {
    return absl::InvalidArgumentError(absl::StrCat("mesh has ", faces,
                                                   " faces, more than the limit of ",
                                                   limits.max_faces));
  }
  return absl::OkStatus();
}

absl::StatusOr<Mesh> MeshFromProto(const v1::Mesh& mesh, const MeshLimits& limits) {
  BLENDSEG_RETURN_IF_ERROR(CheckMeshRequest(mesh, limits));
  if (mesh.encoding_case() == v1::Mesh::kDraco) {
    const std::string& bytes = mesh.draco();
    BLENDSEG_ASSIGN_OR_RETURN(Mesh decoded, DecodeDraco(std::string_view(bytes.data(), bytes.size())));
    BLENDSEG_RETURN_IF_ERROR(ValidateMesh(decoded, limits));
    return decoded;
  }

  const v1::RawMesh& raw = mesh.raw();
  const size_t num_vertices = static_cast<size_t>(raw.positions_size()) / 3;
  const size_t num_faces = static_cast<size_t>(raw.indices_size()) / 3;
  if (num_vertices > static_cast<size_t>(std::numeric_limits<int32_t>::max())) {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh has ", num_vertices, " vertices, more than 2^31 - 1"));
  }
  Mesh out;
  out.positions.resize(num_vertices);
  for (size_t v = 0; v < num_vertices; ++v) {
    const float x = raw.positions(static_cast<int>(3 * v));
    const float y = raw.positions(static_cast<int>(3 * v + 1));
    const float z = raw.positions(static_cast<int>(3 * v + 2));
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      return absl::InvalidArgumentError(
          absl::StrCat("vertex ", v, " has a non-finite coordinate"));
    }
    out.positions[v] = Eigen::Vector3d(x, y, z);
  }
  out.faces.resize(num_faces);
  for (size_t f = 0; f < num_faces; ++f) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t index = raw.indices(static_cast<int>(3 * f + k));
      if (index >= num_vertices) {
        return absl::InvalidArgumentError(absl::StrCat("face ", f, " corner ", k,
                                                       " refers to vertex ", index,
                                                       " but the mesh has ", num_vertices,
                                                       " vertices"));
      }
      out.faces[f][k] = static_cast<int32_t>(index);
    }
  }
  return out;
}

absl::StatusOr<SegmentOptions> OptionsFromProto(const v1::SegmentOptions& options) {
  SegmentOptions out;
  const v1::CurvatureOptions& curvature = options.curvature();
  if (curvature.has_neighbourhood_radius()) {
    out.curvature.neighbourhood_radius = curvature.neighbourhood_radius();
  }
  const v1::InitialLabellingOptions& labelling = options.initial_labelling();
  if (labelling.has_curvature_length()) {
    out.initial_labelling.curvature_length = labelling.curvature_length();
  }
  if (labelling.has_sigma1()) out.initial_labelling.sigma1 = labelling.sigma1();
  if (labelling.has_beta1()) out.initial_labelling.beta1 = labelling.beta1();
  if (labelling.has_xi()) out.initial_labelling.xi = labelling.xi();

  const v1::SuperfacetOptions& superfacets = options.superfacets();
  if (superfacets.has_lambda()) out.superfacets.lambda = superfacets.lambda();
  if (superfacets.has_alpha()) out.superfacets.alpha = superfacets.alpha();
  if (superfacets.has_eps_same()) out.superfacets.eps_same = superfacets.eps_same();
  if (superfacets.has_eps_different()) out.superfacets.eps_different = superfacets.eps_different();
  if (superfacets.has_max_iterations()) {
    out.superfacets.max_iterations = superfacets.max_iterations();
  }
  if (superfacets.has_converged_fraction()) {
    out.superfacets.converged_fraction = superfacets.converged_fraction();
  }

  const v1::SuperfacetLabellingOptions& sl = options.superfacet_labelling();
  SuperfacetLabellingOptions& sl_out = out.superfacet_labelling;
  if (sl.has_sigma()) sl_out.sigma = sl.sigma();
  if (sl.has_beta()) sl_out.beta = sl.beta();
  if (sl.has_xi()) sl_out.xi = sl.xi();
  if (sl.has_k3_variance_scale()) sl_out.k3_variance_scale = sl.k3_variance_scale();
  if (sl.has_instance_angle()) sl_out.instance_angle = sl.instance_angle();
  if (sl.has_instance_curvature()) sl_out.instance_curvature = sl.instance_curvature();

  switch (options.patch_method()) {
    case v1::PATCH_METHOD_UNSPECIFIED:
    case v1::PATCH_METHOD_FIT_DRIVEN: out.patch_method = PatchMethod::kFitDriven; break;
    case v1::PATCH_METHOD_PAPER: out.patch_method = PatchMethod::kPaper; break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("patch_method ", static_cast<int>(options.patch_method()), " is unknown"));
  }

  const v1::RefinementOptions& refinement = options.refinement();
  FitRegionOptions& r_out = out.refinement;
  if (refinement.has_noise_factor()) r_out.noise_factor = refinement.noise_factor();
  if (refinement.has_tolerance_floor()) r_out.tolerance_floor = refinement.tolerance_floor();
  if (refinement.has_normal_tolerance()) r_out.normal_tolerance = refinement.normal_tolerance();
  if (refinement.has_inlier_fraction()) r_out.inlier_fraction = refinement.inlier_fraction();
  if (refinement.has_min_region_faces()) r_out.min_region_faces = refinement.min_region_faces();
  if (refinement.has_sharp_angle()) r_out.sharp_angle = refinement.sharp_angle();
  if (refinement.has_max_rounds()) r_out.max_rounds = refinement.max_rounds();

  const v1::BlendRoleOptions& roles = options.blend_roles();
  if (roles.has_tangent_angle()) out.blend_roles.tangent_angle = roles.tangent_angle();
  if (roles.has_tangent_angle_mesh()) out.blend_roles.tangent_angle_mesh = roles.tangent_angle_mesh();
  if (roles.has_tangent_fraction()) out.blend_roles.tangent_fraction = roles.tangent_fraction();
  if (roles.has_max_arc()) out.blend_roles.max_arc = roles.max_arc();

  const v1::BlendFittingOptions& bf = options.blend_fitting();
  BlendFitOptions& bf_out = out.blend_fitting;
  switch (bf.start()) {
    case v1::BLEND_FIT_START_UNSPECIFIED:
    case v1::BLEND_FIT_START_AUTO: bf_out.start = BlendStart::kAuto; break;
    case v1::BLEND_FIT_START_PRIMITIVE: bf_out.start = BlendStart::kPrimitive; break;
    case v1::BLEND_FIT_START_OFFSET: bf_out.start = BlendStart::kOffset; break;
    case v1::BLEND_FIT_START_SKELETON: bf_out.start = BlendStart::kSkeleton; break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("blend_fitting.start ", static_cast<int>(bf.start()), " is unknown"));
  }
  switch (bf.radius_mode()) {
    case v1::BLEND_RADIUS_MODE_UNSPECIFIED:
    case v1::BLEND_RADIUS_MODE_AUTO: bf_out.radius_mode = BlendRadiusMode::kAuto; break;
    case v1::BLEND_RADIUS_MODE_CONSTANT: bf_out.radius_mode = BlendRadiusMode::kConstant; break;
    case v1::BLEND_RADIUS_MODE_VARIABLE: bf_out.radius_mode = BlendRadiusMode::kVariable; break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "blend_fitting.radius_mode ", static_cast<int>(bf.radius_mode()), " is unknown"));
  }
  if (bf.has_beta2()) bf_out.rolling_ball.beta2 = bf.beta2();
  if (bf.has_max_iterations()) bf_out.rolling_ball.max_iterations = bf.max_iterations();
  if (bf.has_radius_tolerance()) bf_out.rolling_ball.radius_tolerance = bf.radius_tolerance();
  if (bf.has_alternate()) bf_out.rolling_ball.alternate = bf.alternate();
  if (bf.has_radius_smoothness()) bf_out.rolling_ball.radius_smoothness = bf.radius_smoothness();
  if (bf.has_node_spacing()) bf_out.node_spacing = bf.node_spacing();
  if (bf.has_split_angle()) bf_out.chains.split_angle = bf.split_angle();
  if (bf.has_profile_threshold()) bf_out.profile_threshold = bf.profile_threshold();
  BLENDSEG_RETURN_IF_ERROR(ValidateSegmentOptions(out));
  return out;
}

v1::SegmentOptions OptionsToProto(const SegmentOptions& options) {
  v1::SegmentOptions out;
  out.mutable_curvature()->set_neighbourhood_radius(options.curvature.neighbourhood_radius);
  v1::InitialLabellingOptions* labelling = out.mutable_initial_labelling();
  labelling->set_curvature_length(options.initial_labelling.curvature_length);
  labelling->set_sigma1(options.initial_labelling.sigma1);
  labelling->set_beta1(options.initial_labelling.beta1);
  labelling->set_xi(options.initial_labelling.xi);

  v1::SuperfacetOptions* superfacets = out.mutable_superfacets();
  superfacets->set_lambda(options.superfacets.lambda);
  superfacets->set_alpha(options.superfacets.alpha);
  superfacets->set_eps_same(options.superfacets.eps_same);
  superfacets->set_eps_different(options.superfacets.eps_different);
  superfacets->set_max_iterations(options.superfacets.max_iterations);
  superfacets->set_converged_fraction(options.superfacets.converged_fraction);

  v1::SuperfacetLabellingOptions* sl = out.mutable_superfacet_labelling();
  sl->set_sigma(options.superfacet_labelling.sigma);
  sl->set_beta(options.superfacet_labelling.beta);
  sl->set_xi(options.superfacet_labelling.xi);
  sl->set_k3_variance_scale(options.superfacet_labelling.k3_variance_scale);
  sl->set_instance_angle(options.superfacet_labelling.instance_angle);
  sl->set_instance_curvature(options.superfacet_labelling.instance_curvature);

  out.set_patch_method(options.patch_method == PatchMethod::kPaper ? v1::PATCH_METHOD_PAPER
                                                                   : v1::PATCH_METHOD_FIT_DRIVEN);
  v1::RefinementOptions* refinement = out.mutable_refinement();
  refinement->set_noise_factor(options.refinement.noise_factor);
  refinement->set_tolerance_floor(options.refinement.tolerance_floor);
  refinement->set_normal_tolerance(options.refinement.normal_tolerance);
  refinement->set_inlier_fraction(options.refinement.inlier_fraction);
  refinement->set_min_region_faces(options.refinement.min_region_faces);
  refinement->set_sharp_angle(options.refinement.sharp_angle);
  refinement->set_max_rounds(options.refinement.max_rounds);

  v1::BlendRoleOptions* roles = out.mutable_blend_roles();
  roles->set_tangent_angle(options.blend_roles.tangent_angle);
  roles->set_tangent_angle_mesh(options.blend_roles.tangent_angle_mesh);
  roles->set_tangent_fraction(options.blend_roles.tangent_fraction);
  roles->set_max_arc(options.blend_roles.max_arc);

  v1::BlendFittingOptions* bf = out.mutable_blend_fitting();
  bf->set_start(BlendStartToProto(options.blend_fitting.start));
  switch (options.blend_fitting.radius_mode) {
    case BlendRadiusMode::kAuto: bf->set_radius_mode(v1::BLEND_RADIUS_MODE_AUTO); break;
    case BlendRadiusMode::kConstant: bf->set_radius_mode(v1::BLEND_RADIUS_MODE_CONSTANT); break;
    case BlendRadiusMode::kVariable: bf->set_radius_mode(v1::BLEND_RADIUS_MODE_VARIABLE); break;
  }
  bf->set_beta2(options.blend_fitting.rolling_ball.beta2);
  bf->set_max_iterations(options.blend_fitting.rolling_ball.max_iterations);
  bf->set_radius_tolerance(options.blend_fitting.rolling_ball.radius_tolerance);
  bf->set_alternate(options.blend_fitting.rolling_ball.alternate);
  bf->set_radius_smoothness(options.blend_fitting.rolling_ball.radius_smoothness);
  bf->set_node_spacing(options.blend_fitting.node_spacing);
  bf->set_split_angle(options.blend_fitting.chains.split_angle);
  bf->set_profile_threshold(options.blend_fitting.profile_threshold);
  return out;
}

ResultContent ContentFromProto(const v1::ResultContent& content) {
  ResultContent out;
  if (content.has_face_patch()) out.face_patch = content.face_patch();
  if (content.has_patches()) out.patches = content.patches();
  if (content.has_face_initial_class()) out.face_initial_class = content.face_initial_class();
  if (content.has_face_curvature()) out.face_curvature = content.face_curvature();
  return out;
}

SegmentOutputs OutputsFor(const ResultContent& content) {
  SegmentOutputs outputs;
  outputs.face_initial_class = content.face_initial_class;
  outputs.face_curvature = content.face_curvature;
  return outputs;
}

v1::Stage StageToProto(Stage stage) { return static_cast<v1::Stage>(static_cast<int>(stage)); }

v1::Patch PatchToProto(const Patch& patch) {
  v1::Patch out;
  out.set_id(static_cast<uint32_t>(patch.id));
  out.set_patch_class(static_cast<v1::PatchClass>(static_cast<int>(patch.patch_class)));
  out.set_area(patch.area);
  out.set_face_count(static_cast<uint32_t>(patch.face_count));
  out.set_rms_error(patch.rms_error);
  out.set_max_error(patch.max_error);
  std::visit(
      [&out](const auto& params) {
        using T = std::decay_t<decltype(params)>;
        if constexpr (std::is_same_v<T, FreeformParams>) {
          out.mutable_freeform();
        } else if constexpr (std::is_same_v<T, PlaneParams>) {
          v1::PlaneParams* p = out.mutable_plane();
          SetVec3(params.point, p->mutable_point());
          SetVec3(params.normal, p->mutable_normal());
        } else if constexpr (std::is_same_v<T, CylinderParams>) {
          v1::CylinderParams* p = out.mutable_cylinder();
          SetVec3(params.axis_point, p->mutable_axis_point());
          SetVec3(params.axis_dir, p->mutable_axis_dir());
          p->set_radius(params.radius);
        } else if constexpr (std::is_same_v<T, ConeParams>) {
          v1::ConeParams* p = out.mutable_cone();
          SetVec3(params.apex, p->mutable_apex());
          SetVec3(params.axis_dir, p->mutable_axis_dir());
          p->set_half_angle(params.half_angle);
        } else if constexpr (std::is_same_v<T, SphereParams>) {
          v1::SphereParams* p = out.mutable_sphere();
          SetVec3(params.center, p->mutable_center());
          p->set_radius(params.radius);
        } else if constexpr (std::is_same_v<T, TorusParams>) {
          v1::TorusParams* p = out.mutable_torus();
          SetVec3(params.center, p->mutable_center());
          SetVec3(params.axis_dir, p->mutable_axis_dir());
          p->set_major_radius(params.major_radius);
          p->set_minor_radius(params.minor_radius);
        } else if constexpr (std::is_same_v<T, BlendParams>) {
          v1::BlendParams* p = out.mutable_blend();
          p->set_radius(params.radius);
          for (const RadiusSample& sample : params.radius_profile) {
            v1::RadiusSample* s = p->add_radius_profile();
            s->set_t(sample.t);
            s->set_radius(sample.radius);
          }
          if (!params.trajectory.empty() || !params.bspline.control_points.empty()) {
            TrajectoryToProto(params.trajectory, params.trajectory_closed, params.bspline,
                              p->mutable_trajectory());
          }
          for (int32_t support : params.supports) {
            p->add_supports(static_cast<uint32_t>(support));
          }
          for (const BlendSection& section : params.sections) {
            v1::BlendSection* out_section = p->add_sections();
            out_section->set_radius(section.radius);
            for (const RadiusSample& sample : section.radius_profile) {
              v1::RadiusSample* s = out_section->add_radius_profile();
              s->set_t(sample.t);
              s->set_radius(sample.radius);
            }
            TrajectoryToProto(section.trajectory, section.trajectory_closed, section.bspline,
                              out_section->mutable_trajectory());
          }
          v1::BlendConvergence* convergence = p->mutable_convergence();
          convergence->set_start(BlendStartToProto(params.convergence.start));
          convergence->set_iterations(static_cast<uint32_t>(params.convergence.iterations));
          convergence->set_energy(params.convergence.energy);
          convergence->set_rms_residual(params.convergence.rms_residual);
          convergence->set_converged(params.convergence.converged);
        }
      },
      patch.params);
  return out;
}

absl::StatusOr<std::vector<v1::SegmentResultPart>> ResultToProto(const SegmentResult& result,
                                                                 const ResultContent& content,
                                                                 size_t max_part_bytes) {
  if (max_part_bytes < 1024) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_part_bytes must be at least 1024, got ", max_part_bytes));
  }
  const size_t num_faces = result.face_patch.size();
  const size_t num_patches = result.patches.size();
  if (content.face_patch) {
    for (size_t f = 0; f < num_faces; ++f) {
      const int32_t id = result.face_patch[f];
      if (id < 0 || static_cast<size_t>(id) >= num_patches) {
        return absl::InternalError(absl::StrCat("pipeline result: face ", f, " has patch id ", id,
                                                " but there are ", num_patches, " patches"));
      }
    }
  }
  if (content.face_initial_class && result.face_initial_class.size() != num_faces) {
    return absl::InternalError(absl::StrCat("pipeline result: face_initial_class has ",
                                            result.face_initial_class.size(),
                                            " entries for ", num_faces, " faces"));
  }
  if (content.face_curvature &&
      (result.face_k1.size() != num_faces || result.face_k2.size() != num_faces)) {
    return absl::InternalError(absl::StrCat("pipeline result: face_k1/face_k2 have ",
                                            result.face_k1.size(), "/", result.face_k2.size(),
                                            " entries for ", num_faces, " faces"));
  }

  std::vector<v1::SegmentResultPart> parts;
  parts.emplace_back();
  size_t used = 0;  // serialized size of parts.back() so far

  v1::SegmentSummary* summary = parts.back().mutable_summary();
  summary->set_face_count(num_faces);
  summary->set_vertex_count(static_cast<uint64_t>(result.statistics.input_vertices));
  for (const RepairAction& action : result.repairs) {
    v1::MeshRepair* repair = summary->add_repairs();
    repair->set_kind(static_cast<v1::RepairKind>(static_cast<int>(action.kind)));
    repair->set_count(action.count);
    repair->set_detail(action.detail);
    for (uint64_t example : action.examples) repair->add_examples(example);
  }
  for (const StageTiming& timing : result.timings) {
    v1::StageTiming* t = summary->add_timings();
    t->set_stage(StageToProto(timing.stage));
    t->set_ms(timing.ms);
  }
  v1::SegmentStatistics* statistics = summary->mutable_statistics();
  statistics->set_input_faces(static_cast<uint64_t>(result.statistics.input_faces));
  statistics->set_input_vertices(static_cast<uint64_t>(result.statistics.input_vertices));
  statistics->set_working_faces(static_cast<uint64_t>(result.statistics.working_faces));
  statistics->set_patches(num_patches);
  statistics->set_superfacets(static_cast<uint64_t>(result.statistics.superfacets));
  statistics->set_superfacet_iterations(
      static_cast<uint32_t>(result.statistics.superfacet_iterations));
  statistics->set_superfacets_converged(result.statistics.superfacets_converged);
  statistics->set_instances(static_cast<uint64_t>(result.statistics.instances));
  statistics->set_noise_sigma(result.statistics.noise_sigma);
  statistics->set_fit_tolerance(result.statistics.fit_tolerance);
  summary->set_patch_count(num_patches);
  used += DelimitedFieldSize(summary->ByteSizeLong());

  if (content.patches) {
    for (const Patch& patch : result.patches) {
      v1::Patch converted = PatchToProto(patch);
      const size_t size = DelimitedFieldSize(converted.ByteSizeLong());
      if (used > 0 && used + size > max_part_bytes) {
        parts.emplace_back();
        used = 0;
      }
      *parts.back().add_patches() = std::move(converted);
      used += size;
    }
  }

  // Bytes one face adds to a part, at most: the patch id as a varint (bounded
  // by the largest id), one byte of initial class (1..3), two floats.
  size_t per_face = 0;
  if (content.face_patch) {
    per_face += CodedOutputStream::VarintSize32(
        static_cast<uint32_t>(num_patches == 0 ? 0 : num_patches - 1));
  }
  if (content.face_initial_class) per_face += 1;
  if (content.face_curvature) per_face += 2 * sizeof(float);
  if (per_face == 0) return parts;

  size_t offset = 0;
  while (offset < num_faces) {
    if (used + kFaceArraysOverhead + per_face > max_part_bytes) {
      parts.emplace_back();
      used = 0;
    }
    const size_t room = (max_part_bytes - used - kFaceArraysOverhead) / per_face;
    const size_t count = std::min(room, num_faces - offset);
    v1::SegmentResultPart& part = parts.back();
    part.set_face_offset(offset);
    if (content.face_patch) {
      auto* field = part.mutable_face_patch();
      field->Reserve(static_cast<int>(count));
      for (size_t f = offset; f < offset + count; ++f) {
        field->AddAlreadyReserved(static_cast<uint32_t>(result.face_patch[f]));
      }
    }
    if (content.face_initial_class) {
      auto* field = part.mutable_face_initial_class();
      field->Reserve(static_cast<int>(count));
      for (size_t f = offset; f < offset + count; ++f) {
        field->AddAlreadyReserved(result.face_initial_class[f]);
      }
    }
    if (content.face_curvature) {
      part.mutable_face_k1()->Add(result.face_k1.begin() + static_cast<ptrdiff_t>(offset),
                                  result.face_k1.begin() + static_cast<ptrdiff_t>(offset + count));
      part.mutable_face_k2()->Add(result.face_k2.begin() + static_cast<ptrdiff_t>(offset),
                                  result.face_k2.begin() + static_cast<ptrdiff_t>(offset + count));
    }
    offset += count;
    // The part is full (or the faces are done); the next faces start a new one.
    used = max_part_bytes;
  }
  return parts;
}

absl::StatusOr<EditSpec> EditSpecFromProto(const v1::EditRequest& request) {
  EditSpec spec;
  switch (request.operation_case()) {
    case v1::EditRequest::OPERATION_NOT_SET:
      return absl::InvalidArgumentError(
          "request has no operation: set one of set_radius, scale_radius, radius_profile, "
          "sharpen, add_blends");
    case v1::EditRequest::kSetRadius:
      spec.operation = EditOperation::kSetRadius;
      spec.radius = request.set_radius().radius();
      break;
    case v1::EditRequest::kScaleRadius:
      spec.operation = EditOperation::kScaleRadius;
      spec.scale = request.scale_radius().scale();
      break;
    case v1::EditRequest::kRadiusProfile:
      spec.operation = EditOperation::kRadiusProfile;
      BLENDSEG_RETURN_IF_ERROR(CheckProfileSize(
          static_cast<size_t>(request.radius_profile().samples_size()), "radius_profile.samples"));
      spec.profile = ProfileFromProto(request.radius_profile().samples());
      break;
    case v1::EditRequest::kSharpen:
      spec.operation = EditOperation::kSharpen;
      break;
    case v1::EditRequest::kAddBlends: {
      spec.operation = EditOperation::kAddBlends;
      const v1::AddBlends& add = request.add_blends();
      if (add.profile_size() > 0) {
        BLENDSEG_RETURN_IF_ERROR(
            CheckProfileSize(static_cast<size_t>(add.profile_size()), "add_blends.profile"));
      }
      spec.profile = ProfileFromProto(add.profile());
      spec.radius = add.radius();
      if (add.has_sharp_angle()) spec.sharp_angle = add.sharp_angle();
      break;
    }
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "operation ", static_cast<int>(request.operation_case()), " is unknown"));
  }
  if (spec.operation != EditOperation::kAddBlends) {
    // Counted before anything is allocated; a uint32 id above 2^31 - 1 has
    // no int32 patch id; the rest of the rules are lib's.
    BLENDSEG_RETURN_IF_ERROR(CheckPatchIdCount(static_cast<size_t>(request.patch_ids_size())));
    std::vector<int32_t>& ids = spec.patch_ids;
    ids.reserve(static_cast<size_t>(request.patch_ids_size()));
    for (int i = 0; i < request.patch_ids_size(); ++i) {
      const uint32_t id = request.patch_ids(i);
      if (id > static_cast<uint32_t>(std::numeric_limits<int32_t>::max())) {
        return absl::InvalidArgumentError(
            absl::StrCat("patch_ids[", i, "] = ", id, " is out of range"));
      }
      ids.push_back(static_cast<int32_t>(id));
    }
  }
  BLENDSEG_RETURN_IF_ERROR(ValidateEditSpec(spec));
  return spec;
}

absl::StatusOr<EditOptions> EditOptionsFromProto(const v1::EditOptions& options) {
  EditOptions out;
  if (options.has_edge_length_factor()) out.edge_length_factor = options.edge_length_factor();
  if (options.has_remesh_iterations()) out.remesh_iterations = options.remesh_iterations();
  BLENDSEG_RETURN_IF_ERROR(ValidateEditOptions(out));
  return out;
}

absl::StatusOr<std::vector<v1::EditResultPart>> EditResultToProto(
    const EditResult& edit, const std::vector<StageTiming>& timings, const std::string& draco,
    const SegmentResult& segmentation, const ResultContent& content, size_t max_part_bytes) {
  // A segmentation piece travels inside EditResultPart.segmentation: a
  // one-byte tag and a length varint of at most 5 bytes.
  constexpr size_t kNestedEnvelopeBytes = 6;
  if (max_part_bytes < 1024 + kNestedEnvelopeBytes) {
    return absl::InvalidArgumentError(absl::StrCat("max_part_bytes must be at least ",
                                                   1024 + kNestedEnvelopeBytes, ", got ",
                                                   max_part_bytes));
  }
  if (draco.empty()) {
    return absl::InternalError("edit result: the edited mesh's Draco bytes are empty");
  }
  if (segmentation.face_patch.size() != edit.mesh.num_faces()) {
    return absl::InternalError(absl::StrCat(
        "edit result: the segmentation has ", segmentation.face_patch.size(),
        " face patch ids for the ", edit.mesh.num_faces(), " faces of the edited mesh"));
  }
  BLENDSEG_ASSIGN_OR_RETURN(
      std::vector<v1::SegmentResultPart> segmentation_parts,
      ResultToProto(segmentation, content, max_part_bytes - kNestedEnvelopeBytes));

  std::vector<v1::EditResultPart> parts;
  parts.emplace_back();
  v1::EditSummary* summary = parts.back().mutable_summary();
  for (const EditedBlend& blend : edit.blends) EditedBlendToProto(blend, summary->add_blends());
  v1::EditStatistics* statistics = summary->mutable_statistics();
  statistics->set_zone_faces_in(static_cast<uint64_t>(edit.statistics.zone_faces_in));
  statistics->set_zone_faces_out(static_cast<uint64_t>(edit.statistics.zone_faces_out));
  statistics->set_kept_vertices(static_cast<uint64_t>(edit.statistics.kept_vertices));
  statistics->set_min_angle_input(edit.statistics.min_angle_input);
  statistics->set_min_angle_zone(edit.statistics.min_angle_zone);
  statistics->set_trajectories_ms(edit.statistics.trajectories_ms);
  statistics->set_zone_ms(edit.statistics.zone_ms);
  statistics->set_move_ms(edit.statistics.move_ms);
  statistics->set_remesh_ms(edit.statistics.remesh_ms);
  statistics->set_check_ms(edit.statistics.check_ms);
  for (const StageTiming& timing : timings) {
    v1::StageTiming* t = summary->add_timings();
    t->set_stage(StageToProto(timing.stage));
    t->set_ms(timing.ms);
  }
  summary->set_face_count(edit.mesh.num_faces());
  summary->set_vertex_count(edit.mesh.num_vertices());
  parts.back().set_draco_size(draco.size());

  // Bound of a chunk part's fields besides the bytes: draco_offset (tag + up
  // to 10 bytes) and draco_chunk's tag and length (up to 5 bytes).
  constexpr size_t kChunkOverhead = 11 + 6;
  size_t offset = 0;
  while (offset < draco.size()) {
    const size_t used = parts.back().ByteSizeLong();
    if (used + kChunkOverhead >= max_part_bytes) {
      // Only the first part (a very large summary) can get here.
      parts.emplace_back();
      continue;
    }
    const size_t count = std::min(max_part_bytes - used - kChunkOverhead, draco.size() - offset);
    v1::EditResultPart& part = parts.back();
    part.set_draco_offset(offset);
    part.set_draco_chunk(draco.substr(offset, count));
    offset += count;
    if (offset < draco.size()) parts.emplace_back();
  }
  for (v1::SegmentResultPart& piece : segmentation_parts) {
    parts.emplace_back();
    *parts.back().mutable_segmentation() = std::move(piece);
  }
  return parts;
}

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(static_cast<int>(status.code())),
                      std::string(status.message()));
}

}  // namespace blendseg::server
