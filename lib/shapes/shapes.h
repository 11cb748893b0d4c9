// shapes.h: analytic meshes built in code, with exact ground-truth labels:
// the project's own sample part (a rounded box) and the fixtures the tests
// use (sphere, cylinder, plane). Every vertex lies exactly on its surface.
#ifndef BLENDSEG_SHAPES_SHAPES_H_
#define BLENDSEG_SHAPES_SHAPES_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

// LabelledMesh is a mesh with its true segmentation.
struct LabelledMesh {
  Mesh mesh;
  std::vector<int32_t> face_patch;       // #F, true patch id of each face
  std::vector<PatchClass> patch_class;   // per true patch id
};

struct RoundedBoxSpec {
  // Outer dimensions along x, y, z (the box before rounding). Each must be
  // > 2 * radius.
  Eigen::Vector3d size{100.0, 60.0, 40.0};
  // Fillet radius of all 12 edges (cylinder blends; the 8 corners become
  // sphere-octant blends). >= 0; 0 = sharp box.
  double radius = 6.0;
  // Target edge length of the grid (the same on flat faces and across
  // fillets). > 0.
  double edge_length = 2.0;
};

// MakeRoundedBox builds a closed, outward-oriented, watertight rounded box
// centred at the origin. Patches: 0..5 the planes (-x, +x, -y, +y, -z, +z),
// 6..17 the edge fillets (class blend), 18..25 the corner patches (class
// blend). With radius 0 only the 6 planes exist.
LabelledMesh MakeRoundedBox(const RoundedBoxSpec& spec);

// MakeIcosphere: a sphere of `radius` at the origin from an icosahedron with
// `subdivisions` levels of 4:1 subdivision (20 * 4^s faces), vertices
// projected onto the sphere; closed, outward.
Mesh MakeIcosphere(double radius, int subdivisions);

// MakeCylinderTube: an open tube of `radius` around the z axis from z = 0 to
// `height`, `segments` around and `rings` along (2 * segments * rings
// faces); outward normals; two boundary loops.
Mesh MakeCylinderTube(double radius, double height, int segments, int rings);

// MakeGridPlane: a flat square grid in z = 0 of side `size` centred at the
// origin with n x n quads (2 n^2 faces), normals +z.
Mesh MakeGridPlane(double size, int n);

}  // namespace blendseg

#endif  // BLENDSEG_SHAPES_SHAPES_H_
