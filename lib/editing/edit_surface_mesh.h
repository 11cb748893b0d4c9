// edit_surface_mesh.h: the CGAL mesh the edit stage re-triangulates its zone
// in, shared by the editing steps that work on it.
#ifndef BLENDSEG_EDITING_EDIT_SURFACE_MESH_H_
#define BLENDSEG_EDITING_EDIT_SURFACE_MESH_H_

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

namespace blendseg {

using EditSurfaceMesh =
    CGAL::Surface_mesh<CGAL::Exact_predicates_inexact_constructions_kernel::Point_3>;

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_EDIT_SURFACE_MESH_H_
