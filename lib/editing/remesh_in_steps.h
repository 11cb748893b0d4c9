// remesh_in_steps.h: CGAL's isotropic remeshing, in steps a cancelled job
// can stop between.
//
// PMP::isotropic_remeshing cannot be interrupted: over the edit zone of
// rounded_block x2 (31K faces, 3 iterations) one call ran ~250 ms on an idle
// machine. Cutting it into calls per piece or per iteration does not help:
// every call redoes work over the whole mesh (the halfedge statuses, every
// vertex normal in the relaxation); 33 calls of up to 4000 faces, one
// iteration each, made that remeshing 2.4 times slower.
// RemeshInSteps runs exactly the steps isotropic_remeshing runs, on the same
// remesher (CGAL 5.5's internal Incremental_remesher, set up as
// isotropic_remeshing sets it up), so its result is isotropic_remeshing's,
// bit for bit, and asks `check` between them: after the set-up and after
// each of the five steps of every iteration (split long edges, collapse
// short ones, flip, relax, project). On that zone the longest step, the
// first collapse, runs 40-50 ms.
#ifndef BLENDSEG_EDITING_REMESH_IN_STEPS_H_
#define BLENDSEG_EDITING_REMESH_IN_STEPS_H_

#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/status.h"
#include "editing/edit_surface_mesh.h"

namespace blendseg {

struct RemeshInStepsParams {
  double target_edge_length = 0;
  int iterations = 1;
  // Edges and vertices CGAL keeps (edge_is_constrained_map,
  // vertex_is_constrained_map, with protect_constraints).
  EditSurfaceMesh::Property_map<EditSurfaceMesh::Edge_index, bool> edge_constrained;
  EditSurfaceMesh::Property_map<EditSurfaceMesh::Vertex_index, bool> vertex_constrained;
  // face_patch_map: borders between patches are kept like constraints.
  EditSurfaceMesh::Property_map<EditSurfaceMesh::Face_index, int32_t> face_patch;
  // projection_functor: where a moved vertex goes back onto the surface.
  std::function<EditSurfaceMesh::Point(EditSurfaceMesh::Vertex_index)> project;
};

// RemeshInSteps is
//   PMP::isotropic_remeshing(faces, p.target_edge_length, *mesh,
//       number_of_iterations(p.iterations).edge_is_constrained_map(...)
//       .vertex_is_constrained_map(...).protect_constraints(true)
//       .face_patch_map(...).projection_functor(p.project))
// with `check` called after its set-up and after every step; its first
// non-OK status is returned at once, the mesh then remeshed part way (valid,
// but only for throwing away). CGAL's exceptions propagate.
absl::Status RemeshInSteps(const std::vector<EditSurfaceMesh::Face_index>& faces,
                           const RemeshInStepsParams& p, EditSurfaceMesh* mesh,
                           const std::function<absl::Status()>& check);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_REMESH_IN_STEPS_H_
