// edit_blends.h: stage 6, editing rolling-ball blends (paper 5.3, eq. 12-13).
//
// An edit changes the radius of chosen blends (constant, scaled, or varying
// along the trajectory), sharpens them away (r' = 0), or adds blends on the
// sharp edges of a part. The new ball-centre trajectory keeps the ball
// tangent to the blend's two supporting surfaces (eq. 12, or eq. 13 for a
// varying radius). The mesh changes only in the edit zone: the blend strip,
// the bands of its supports that the new radius covers or exposes, and the
// ends of the faces the blend runs into. The zone is moved onto the new
// surface and re-triangulated (CGAL isotropic remeshing, projecting onto the
// new surface, the zone's border fixed), so every vertex outside it keeps its
// exact input position.
#ifndef BLENDSEG_EDITING_EDIT_BLENDS_H_
#define BLENDSEG_EDITING_EDIT_BLENDS_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

enum class EditOperation : int {
  kSetRadius = 1,      // r' = radius
  kScaleRadius = 2,    // r' = scale * r
  kRadiusProfile = 3,  // r'(t) from profile samples, t = arclength fraction
  kSharpen = 4,        // r' = 0
  kAddBlends = 5,      // new blends of radius / profile on sharp edges
};

struct EditSpec {
  EditOperation operation = EditOperation::kSetRadius;
  double radius = 0;                  // kSetRadius, kAddBlends (without profile)
  double scale = 1;                   // kScaleRadius
  std::vector<RadiusSample> profile;  // kRadiusProfile; optional for kAddBlends
  // kAddBlends: an edge is sharp when its faces' normals differ by more
  // than this, radians.
  double sharp_angle = 0.5236;
  // Blend patch ids to edit; empty = all blends. Ignored by kAddBlends.
  std::vector<int32_t> patch_ids;
};

struct EditOptions {
  // Target edge length of the re-triangulated zone, as a multiple of the
  // median edge length of the input faces it replaces.
  double edge_length_factor = 1.0;
  // Isotropic remeshing rounds over the zone.
  int remesh_iterations = 3;
  // Refuse results whose zone intersects itself (the check costs about as
  // much as the remeshing; off only for inspecting a failing edit).
  bool check_self_intersections = true;
};

// One edited (or created) blend.
struct EditedBlend {
  int32_t patch_id = -1;   // in the input segmentation; -1 for a created blend
  double old_radius = 0;   // 0 for a created blend
  double new_radius = 0;   // mean over the trajectory; 0 when sharpened
  std::vector<int32_t> supports;  // the two supporting patches
  std::vector<Eigen::Vector3d> trajectory;  // new ball-centre polyline
};

struct EditStatistics {
  int64_t zone_faces_in = 0;   // input faces replaced
  int64_t zone_faces_out = 0;  // faces that replace them
  int64_t kept_vertices = 0;   // input vertices kept bit-identical
  double min_angle_input = 0;  // smallest triangle angle of the whole input, radians
  double min_angle_zone = 0;   // smallest angle of the re-triangulated zone, radians
  int64_t planar_faces_rebuilt = 0;  // flat end faces triangulated afresh from their border
  // Time per step, ms: targets and trajectories, zone, moving and cutting,
  // remeshing, assembling and checking.
  double trajectories_ms = 0, zone_ms = 0, move_ms = 0, remesh_ms = 0, check_ms = 0;
};

struct EditResult {
  // The edited mesh. Input vertices outside the zone come first, in input
  // order, with their exact positions; new vertices follow. Faces outside
  // the zone come first in input order; the zone's faces follow.
  Mesh mesh;
  std::vector<EditedBlend> blends;
  EditStatistics statistics;
  std::vector<StageTiming> timings;
};

// EditBlends edits `mesh` (the mesh that was segmented, a closed or open
// 2-manifold) given its segmentation (`face_patch` per face of `mesh`,
// `patches` with fitted primitives and blend fits).
// Errors, with a message that names the blend and the reason; nothing is
// returned half-done:
//  - INVALID_ARGUMENT: a bad spec or options (see editing/edit_validation.h:
//    ValidateEditSpec, ValidateEditOptions), a face_patch of the
//    wrong size, a non-manifold mesh;
//  - NOT_FOUND: a patch id that does not exist;
//  - FAILED_PRECONDITION: a chosen patch that is not a blend; a blend without
//    two supporting patches fitted by primitives; a blend that meets another
//    blend at a corner that is not edited with it; a radius for which the
//    ball no longer fits between its supports or runs into other geometry;
//    no sharp edge to blend (kAddBlends); a result that would not be
//    manifold or would intersect itself;
//  - CANCELLED / DEADLINE_EXCEEDED from the context.
absl::StatusOr<EditResult> EditBlends(const Mesh& mesh, const std::vector<int32_t>& face_patch,
                                      const std::vector<Patch>& patches, const EditSpec& spec,
                                      const EditOptions& options, const RunContext& context);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_EDIT_BLENDS_H_
