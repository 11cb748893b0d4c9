// support_surface.h: a fitted primitive seen as the boundary of the solid:
// signed distance (positive outside the material), outward normal, and the
// closest point. The surfaces a blend rolls on and the faces it ends at.
#ifndef BLENDSEG_EDITING_SUPPORT_SURFACE_H_
#define BLENDSEG_EDITING_SUPPORT_SURFACE_H_

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "fitting/primitive_fit.h"
#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

struct SupportSurface {
  int32_t patch_id = -1;
  PrimitiveFit fit;  // fit.inward set so that PrimitiveNormal points out of the material

  // Signed distance: > 0 on the side the outward normal points to.
  double SignedDistance(const Eigen::Vector3d& p) const;
  // Outward unit normal at the foot point of p.
  Eigen::Vector3d Normal(const Eigen::Vector3d& p) const;
  // The closest surface point.
  Eigen::Vector3d Project(const Eigen::Vector3d& p) const;
};

// MakeSupportSurface builds the surface of a primitive patch (plane,
// cylinder, cone, sphere, torus) and orients it by the patch's face normals
// (area-weighted), so that its normal points out of the material. nullopt for
// blends, freeform patches and patches without faces.
std::optional<SupportSurface> MakeSupportSurface(const Mesh& mesh,
                                                 const std::vector<int32_t>& face_patch,
                                                 const std::vector<int32_t>& patch_faces,
                                                 const Patch& patch);

// ProjectOntoIntersection: the point of the curve where a and b meet that is
// nearest p (alternating projections, then a Newton step on both distances).
Eigen::Vector3d ProjectOntoIntersection(const SupportSurface& a, const SupportSurface& b,
                                        const Eigen::Vector3d& p);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_SUPPORT_SURFACE_H_
