// remesh_in_steps.cc: see remesh_in_steps.h. The set-up and the loop are
// those of isotropic_remeshing in CGAL 5.5.1's
// Polygon_mesh_processing/remesh.h, with the named parameters that
// RemeshInStepsParams stands for and the defaults of the others
// (collapse_constraints, no relax_constraints, one relaxation step, split,
// collapse, flip and project all on); remesh_in_steps_test.cc checks the
// result against isotropic_remeshing's.
#include "editing/remesh_in_steps.h"

#include <CGAL/Polygon_mesh_processing/internal/Isotropic_remeshing/remesh_impl.h>
#include <CGAL/boost/graph/properties.h>
#include <CGAL/version.h>

// Incremental_remesher is CGAL's internal class: another CGAL may set it up
// or step it differently. Compare this file with that version's remesh.h
// before widening the range.
#if CGAL_VERSION_NR < 1050500000 || CGAL_VERSION_NR >= 1050600000
#error "RemeshInSteps follows CGAL 5.5's isotropic_remeshing; check it against this CGAL"
#endif

namespace blendseg {

absl::Status RemeshInSteps(const std::vector<EditSurfaceMesh::Face_index>& faces,
                           const RemeshInStepsParams& p, EditSurfaceMesh* mesh,
                           const std::function<absl::Status()>& check) {
  namespace PMP = CGAL::Polygon_mesh_processing;
  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  using VertexPointMap = boost::property_map<EditSurfaceMesh, CGAL::vertex_point_t>::type;
  using FaceIndexMap = decltype(CGAL::get_initialized_face_index_map(*mesh));
  using Remesher = PMP::internal::Incremental_remesher<
      EditSurfaceMesh, VertexPointMap, Kernel, decltype(p.edge_constrained),
      decltype(p.vertex_constrained), decltype(p.face_patch), FaceIndexMap>;

  if (faces.empty()) return absl::OkStatus();
  if (absl::Status s = check(); !s.ok()) return s;
  VertexPointMap points = get(CGAL::vertex_point, *mesh);
  const double low = 4. / 5. * p.target_edge_length;
  const double high = 4. / 3. * p.target_edge_length;
  Remesher remesher(*mesh, points, Kernel(), /*protect_constraints=*/true, p.edge_constrained,
                    p.vertex_constrained, p.face_patch, CGAL::get_initialized_face_index_map(*mesh),
                    /*build_tree=*/false);  // the projection functor replaces CGAL's AABB trees
  remesher.init_remeshing(faces);
  if (absl::Status s = check(); !s.ok()) return s;
  for (int i = 0; i < p.iterations; ++i) {
    if (p.target_edge_length > 0) {
      remesher.split_long_edges(high);
      if (absl::Status s = check(); !s.ok()) return s;
      remesher.collapse_short_edges(low, high, /*collapse_constraints=*/true);
      if (absl::Status s = check(); !s.ok()) return s;
    }
    remesher.flip_edges_for_valence_and_shape();
    if (absl::Status s = check(); !s.ok()) return s;
    remesher.tangential_relaxation_impl(/*relax_constraints=*/false, /*nb_iterations=*/1);
    if (absl::Status s = check(); !s.ok()) return s;
    remesher.project_to_surface(p.project);
    if (absl::Status s = check(); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace blendseg
