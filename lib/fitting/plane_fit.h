// plane_fit.h: least-squares plane through a patch.
#ifndef BLENDSEG_FITTING_PLANE_FIT_H_
#define BLENDSEG_FITTING_PLANE_FIT_H_

#include <cstdint>
#include <vector>

#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

struct FitErrors {
  double rms = 0;
  double max = 0;
};

// FitPlaneToFaces fits the plane minimising the area-weighted squared
// distances of the faces' corners (PCA of the area-weighted covariance, so
// long slivers do not outweigh the surface they cover); the normal is
// oriented to agree with the area-weighted face normals. Degenerate input
// (no area) yields the plane through the first corner with the +z normal.
PlaneParams FitPlaneToFaces(const Mesh& mesh, const std::vector<int32_t>& faces);

// PlaneErrors: rms and max distance of the faces' distinct corners to the
// plane.
FitErrors PlaneErrors(const Mesh& mesh, const std::vector<int32_t>& faces,
                      const PlaneParams& plane);

}  // namespace blendseg

#endif  // BLENDSEG_FITTING_PLANE_FIT_H_
