// curvature.h: per-face principal curvatures and directions.
#ifndef BLENDSEG_CURVATURE_CURVATURE_H_
#define BLENDSEG_CURVATURE_CURVATURE_H_

#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"

namespace blendseg {

struct CurvatureOptions {
  // Radius of the geodesic neighbourhood over which the normal-cycle tensor
  // is integrated, in multiples of the mesh's median edge length. Default 2.5.
  double neighbourhood_radius = 2.5;
};

// FaceCurvature holds, per face (#F), the principal curvatures k1, k2 with
// |k1| >= |k2|, signed (positive = convex: the surface bends away from its
// outward normal), in 1/length units, and unit principal directions d1, d2
// (tangent; d1 is the direction of k1, i.e. the direction of strongest
// bending).
struct FaceCurvature {
  std::vector<double> k1, k2;
  std::vector<Eigen::Vector3d> d1, d2;
};

// ComputeFaceCurvature estimates curvature with the normal-cycle tensor of
// Cohen-Steiner & Morvan (2003), the estimator the paper cites ([69]):
// T(B) = 1/area(B) * sum over edges e in B of beta(e) * |e ∩ B| * e e^T, with
// beta the signed dihedral angle, integrated over the faces within
// `neighbourhood_radius` (geodesic, along the face graph) of each face. The
// eigenvector of T with the largest |eigenvalue| is the direction of
// *least* bending (the tensor's convention), so d1/d2 are swapped to the
// usual one. Because T is an integral, long slivers and uneven triangles do
// not bias it the way vertex-angle estimators are biased.
// Preconditions: a repaired mesh (consistent orientation) and its face graph.
// Returns CANCELLED/DEADLINE_EXCEEDED from context.
absl::StatusOr<FaceCurvature> ComputeFaceCurvature(const Mesh& mesh, const FaceGraph& graph,
                                                   const CurvatureOptions& options,
                                                   const RunContext& context);

}  // namespace blendseg

#endif  // BLENDSEG_CURVATURE_CURVATURE_H_
