// self_intersections.h: the self-intersection test of an edit's result, in
// a form a cancelled job can stop.
//
// CGAL's PMP::self_intersections and PMP::does_self_intersect cannot be
// interrupted: 70-120 ms on the 34K-face zone and ring of rounded_block x2
// on an idle machine, several times that on a loaded one. This is the same
// test, pair for pair: CGAL's box intersection over the faces' bounding
// boxes (same boxes, same cutoff), and for every pair of overlapping boxes
// the triangle tests of CGAL 5.5's PMP::internal::do_faces_intersect; only
// it asks a cancellation check every few hundred box pairs.
#ifndef BLENDSEG_EDITING_SELF_INTERSECTIONS_H_
#define BLENDSEG_EDITING_SELF_INTERSECTIONS_H_

#include <cstddef>
#include <functional>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "editing/edit_surface_mesh.h"

namespace blendseg {

using FacePair = std::pair<EditSurfaceMesh::Face_index, EditSurfaceMesh::Face_index>;

// Box pairs tested between two calls of FindSelfIntersections' check: well
// under a millisecond of work.
inline constexpr size_t kSelfIntersectionCheckInterval = 512;

// FindSelfIntersections returns the pairs of `faces` (faces of the triangle
// mesh `mesh`) that intersect, as PMP::self_intersections(faces, mesh, out)
// defines and reports them: two faces intersect when their triangles do,
// except where they only share an edge of the mesh (unless they fold onto
// each other in one plane) or only a vertex (unless the edge of either
// opposite it meets the other triangle); a degenerate face (collinear
// corners) is reported as (f, f), before the others, and tested against no
// other face. Pair order within a pair and across pairs is CGAL's box
// intersection order, not meaningful.
// It stops once it has `max_pairs` pairs (0: no limit; 1 answers
// "does it intersect itself?" as soon as it can). `check` is called before
// the test and every kSelfIntersectionCheckInterval box pairs; its first
// non-OK status is returned, nothing else.
absl::StatusOr<std::vector<FacePair>> FindSelfIntersections(
    const std::vector<EditSurfaceMesh::Face_index>& faces, const EditSurfaceMesh& mesh,
    size_t max_pairs, const std::function<absl::Status()>& check);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_SELF_INTERSECTIONS_H_
