// part_scale.h: the length that stands for "the size of the part".
//
// Stages express their length parameters relative to it. The axis-aligned
// bounding-box diagonal is not usable for that: it changes when the part is
// rotated. The diameter of the smallest enclosing sphere of the vertices is
// rotation and translation invariant, scales with the part, equals the
// bounding-box diagonal for a box in its own axes, and never exceeds the
// axis-aligned diagonal in any pose.
#ifndef BLENDSEG_MESH_PART_SCALE_H_
#define BLENDSEG_MESH_PART_SCALE_H_

#include "mesh/mesh.h"

namespace blendseg {

// PartDiameter: diameter of the smallest sphere enclosing every vertex that a
// face references (CGAL::Min_sphere_of_spheres_d). 0 for a mesh without
// faces. O(#V) expected.
double PartDiameter(const Mesh& mesh);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_PART_SCALE_H_
