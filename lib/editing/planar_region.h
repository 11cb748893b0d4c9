// planar_region.h: rebuilds a flat piece of a surface mesh from its border.
// An edit moves the border of the end face a blend runs into (the profile of
// the blend changes); moving the face's inside vertices with it can fold the
// face where it shrinks (sharpening a concave blend). A flat piece needs none
// of its inside vertices: its border says what it is, and a constrained
// Delaunay triangulation of the border in the plane cannot fold.
#ifndef BLENDSEG_EDITING_PLANAR_REGION_H_
#define BLENDSEG_EDITING_PLANAR_REGION_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "editing/edit_surface_mesh.h"

namespace blendseg {

// RetriangulatePlanarRegion replaces the faces `region` of `mesh` by a
// triangulation of the plane area their border loops enclose: a constrained
// Delaunay triangulation of the loops (every border vertex and edge kept, so
// the faces around stay stitched), refined inside by circumcentres until no
// triangle has a circumradius above 0.7 target_edge or an angle below 25
// degrees, except next to border edges the circumcentre would encroach on.
// The new faces get `label` in `face_label` and face the way
// `outward_normal` points; they are returned.
//
// The border loops are taken where the region's faces meet faces outside it
// (or the mesh border). FAILED_PRECONDITION, with `mesh` unchanged, when the
// border is not a set of simple loops in the plane (loops may touch at a
// vertex): a border vertex farther than target_edge / 100 from the
// plane, loops that cross in the plane, or a triangulation whose faces would
// not lie on the region's side of every loop.
absl::StatusOr<std::vector<EditSurfaceMesh::Face_index>> RetriangulatePlanarRegion(
    const std::vector<EditSurfaceMesh::Face_index>& region, const Eigen::Vector3d& plane_point,
    const Eigen::Vector3d& outward_normal, double target_edge, int32_t label,
    EditSurfaceMesh::Property_map<EditSurfaceMesh::Face_index, int32_t> face_label,
    EditSurfaceMesh* mesh);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_PLANAR_REGION_H_
