// part_scale.h: the length that stands for "the size of the part".
//
// Stages express their length parameters relative to it. The axis-aligned
// bounding-box diagonal is not usable for that: it changes when the part is
// rotated. The diameter of the smallest enclosing sphere of the vertices is
// rotation and translation invariant, scales with the part, equals the
// bounding-box diagonal for a box in its own axes, and never exceeds the
// axis-aligned diagonal in any pose.
//
// One stray vertex far away (a corrupt coordinate, a speck of a triangle
// left in the file) would make that sphere, and every tolerance derived from
// it, arbitrarily large, so the part's vertices (PartVertices) leave out far
// outliers: vertices more than kPartFarRadii "typical radii" from the bulk.
#ifndef BLENDSEG_MESH_PART_SCALE_H_
#define BLENDSEG_MESH_PART_SCALE_H_

#include <cstdint>
#include <vector>

#include "mesh/mesh.h"

namespace blendseg {

// A vertex further than kPartFarRadii radii of the part from it is an
// outlier (see PartVertices).
inline constexpr double kPartFarRadii = 1e3;

// PartVertices marks (#V) the vertices that make up the part: the vertices
// that a face references, less far outliers. The bulk is the vertices within
// kPartFarRadii * r of the coordinate-wise median vertex, r the median
// distance of the vertices from it (both over every k-th vertex, at most
// 4096); then, until nothing changes, every
// referenced vertex within kPartFarRadii radii of the centre of the
// smallest sphere around the marked vertices is marked too. A part whose
// vertices are all within a few hundred median distances of each other (any
// real part: half of the vertices would have to crowd into a thousandth of
// it) keeps all of them. Scale and translation invariant; rotation invariant
// except for vertices near the threshold. Empty for a mesh without faces.
// O(#V) expected.
std::vector<bool> PartVertices(const Mesh& mesh);

// PartDiameter: diameter of the smallest sphere enclosing the PartVertices
// (CGAL::Min_sphere_of_spheres_d). 0 for a mesh without faces.
double PartDiameter(const Mesh& mesh);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_PART_SCALE_H_
