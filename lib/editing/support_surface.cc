// support_surface.cc: see support_surface.h.
#include "editing/support_surface.h"

#include <Eigen/Dense>

namespace blendseg {

double SupportSurface::SignedDistance(const Eigen::Vector3d& p) const {
  const double d = PrimitiveDistance(fit, p);
  if (const auto* plane = std::get_if<PlaneParams>(&fit.params)) {
    return plane->normal.dot(p - plane->point);
  }
  // The foot point is p - d n or p + d n; the normal at the foot is the
  // normal at p for these surfaces (off the axis / centre).
  const Eigen::Vector3d n = PrimitiveNormal(fit, p);
  const Eigen::Vector3d foot_out = p - d * n;
  return PrimitiveDistance(fit, foot_out) <= PrimitiveDistance(fit, p + d * n) ? d : -d;
}

Eigen::Vector3d SupportSurface::Normal(const Eigen::Vector3d& p) const {
  return PrimitiveNormal(fit, p);
}

Eigen::Vector3d SupportSurface::Project(const Eigen::Vector3d& p) const {
  return p - SignedDistance(p) * Normal(p);
}

std::optional<SupportSurface> MakeSupportSurface(const Mesh& mesh,
                                                 const std::vector<int32_t>& /*face_patch*/,
                                                 const std::vector<int32_t>& patch_faces,
                                                 const Patch& patch) {
  SupportSurface surface;
  surface.patch_id = patch.id;
  PrimitiveFit& fit = surface.fit;
  if (const auto* p = std::get_if<PlaneParams>(&patch.params)) {
    fit.type = PrimitiveType::kPlane;
    fit.params = *p;
  } else if (const auto* c = std::get_if<CylinderParams>(&patch.params)) {
    fit.type = PrimitiveType::kCylinder;
    fit.params = *c;
  } else if (const auto* k = std::get_if<ConeParams>(&patch.params)) {
    fit.type = PrimitiveType::kCone;
    fit.params = *k;
  } else if (const auto* s = std::get_if<SphereParams>(&patch.params)) {
    fit.type = PrimitiveType::kSphere;
    fit.params = *s;
  } else if (const auto* t = std::get_if<TorusParams>(&patch.params)) {
    fit.type = PrimitiveType::kTorus;
    fit.params = *t;
  } else {
    return std::nullopt;
  }
  if (patch_faces.empty()) return std::nullopt;
  // Orient by the faces: the sum of area-weighted agreement decides.
  double agreement = 0;
  for (int32_t f : patch_faces) {
    const Eigen::Vector3d n = FaceNormal(mesh, f);
    agreement += FaceArea(mesh, f) * n.dot(PrimitiveNormal(fit, FaceCentroid(mesh, f)));
  }
  if (agreement < 0) {
    if (auto* plane = std::get_if<PlaneParams>(&fit.params)) {
      plane->normal = -plane->normal;
    } else {
      fit.inward = !fit.inward;
    }
  }
  return surface;
}

Eigen::Vector3d ProjectOntoIntersection(const SupportSurface& a, const SupportSurface& b,
                                        const Eigen::Vector3d& p) {
  // Newton on (sd_a, sd_b) = 0 with the minimum-norm step: converges to the
  // curve point nearest p for transversal surfaces.
  Eigen::Vector3d x = p;
  for (int it = 0; it < 20; ++it) {
    Eigen::Matrix<double, 2, 3> J;
    J.row(0) = a.Normal(x).transpose();
    J.row(1) = b.Normal(x).transpose();
    const Eigen::Vector2d r(a.SignedDistance(x), b.SignedDistance(x));
    if (r.cwiseAbs().maxCoeff() < 1e-12 * (1 + x.norm())) break;
    const Eigen::Matrix2d JJt = J * J.transpose() + 1e-12 * Eigen::Matrix2d::Identity();
    x -= J.transpose() * JJt.ldlt().solve(r);
  }
  return x;
}

}  // namespace blendseg
