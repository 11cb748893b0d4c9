// blend_roles.h: which fitted regions are blends, decided by their role.
//
// Geometrically a fillet between two planes is a cylinder strip and one
// between a plane and a cylinder is a torus strip. What makes a surface a
// blend is how it sits in the part (paper-notes, stage 3): it joins at
// least two other surfaces tangentially (G1) and its cross-section is an arc
// of less than a half turn. A hole or a boss is a full-turn cylinder, a pipe
// elbow a full-turn torus, a chamfer a plane meeting its neighbours at sharp
// edges: none of them is a blend. A region that fits no primitive is a blend
// when stage 1 called most of it a blend and it joins two surfaces
// tangentially (variable-radius and free-form fillets).
#ifndef BLENDSEG_REFINEMENT_BLEND_ROLES_H_
#define BLENDSEG_REFINEMENT_BLEND_ROLES_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"
#include "patches/patch.h"
#include "refinement/fit_regions.h"

namespace blendseg {

struct BlendRoleOptions {
  // Two fitted surfaces join tangentially along a boundary edge when their
  // normals at the edge midpoint differ by less than this (radians).
  // Default 0.15 (8.6 degrees).
  double tangent_angle = 0.15;
  // The same with mesh face normals, for boundaries of free-form regions
  // (the faces next to a G1 line differ by about half a face's turn).
  // Default 0.6 (34 degrees).
  double tangent_angle_mesh = 0.6;
  // A neighbour counts as tangent when this fraction of the shared boundary
  // length is tangent. Default 0.6.
  double tangent_fraction = 0.6;
  // Largest cross-section arc of a blend (radians). Default 3.3 (a half turn
  // plus margin).
  double max_arc = 3.3;
};

// ClassifyPatches turns fitted regions into patches (ids = region ids):
// class from the role and the primitive, typed parameters, rms / max
// error, and for blends the radius, the supporting patches and, for
// cylinder and torus blends, the ball-centre trajectory (the axis segment,
// or the arc of the torus's centre circle) sampled at about the mean edge
// length.
absl::StatusOr<std::vector<Patch>> ClassifyPatches(const Mesh& mesh, const FaceGraph& graph,
                                                   const FitRegions& regions,
                                                   const BlendRoleOptions& options,
                                                   const RunContext& context);

}  // namespace blendseg

#endif  // BLENDSEG_REFINEMENT_BLEND_ROLES_H_
