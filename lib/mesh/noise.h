// noise.h: how far the vertices of a mesh scatter about the smooth surface
// they sample, estimated from the mesh alone.
#ifndef BLENDSEG_MESH_NOISE_H_
#define BLENDSEG_MESH_NOISE_H_

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"

namespace blendseg {

// EstimateNoiseSigma returns the standard deviation of the vertices' normal
// scatter, in the mesh's length units. At every vertex a quadric height
// field z = f(x, y) is fitted to its two-ring in the frame of its normal;
// curvature is absorbed by the quadric, noise is not. Sharp edges and
// corners also leave residuals, so the estimate is the lower quartile of
// the per-vertex residuals (corrected for the quadric's six degrees of
// freedom and, assuming Gaussian noise, to a standard deviation) rather than
// a mean: edges are a minority of vertices on any part. Vertices whose
// two-ring spans more than a tenth of the part diameter are left out (on a
// raw CAD tessellation, that is nearly all of them). A second estimate from
// the arcs of `graph` (how far each face's far vertex lies off its
// neighbour's plane) bounds it where every two-ring reaches over an edge or
// a hole (coarse parts); the smaller is returned. An exact CAD tessellation
// gives about 0 (floating-point and quantisation scatter).
// `stage` names the stage in cancellation errors; no progress is reported.
absl::StatusOr<double> EstimateNoiseSigma(const Mesh& mesh, const FaceGraph& graph,
                                          const RunContext& context,
                                          Stage stage);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_NOISE_H_
