// face_sample.h: the fitting sample of a set of mesh faces.
#ifndef BLENDSEG_FITTING_FACE_SAMPLE_H_
#define BLENDSEG_FITTING_FACE_SAMPLE_H_

#include <cstdint>
#include <vector>

#include "fitting/primitive_fit.h"
#include "mesh/mesh.h"

namespace blendseg {

// SampleFaceVertices returns the distinct vertices of `faces` (in order of
// first use), each with the area-weighted mean normal of those faces only
// (so a vertex on an edge gets the normal of this side) and a third of their
// area as weight. `vertex_slot`, when given, is scratch of one entry per
// mesh vertex, all -1, and is left so; callers that sample often pass one to
// avoid an allocation per call.
FitSample SampleFaceVertices(const Mesh& mesh, const std::vector<int32_t>& faces,
                             std::vector<int32_t>* vertex_slot = nullptr);

}  // namespace blendseg

#endif  // BLENDSEG_FITTING_FACE_SAMPLE_H_
