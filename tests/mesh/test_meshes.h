// test_meshes.h: small analytic meshes built in code for the mesh tests.
#ifndef BLENDSEG_TESTS_MESH_TEST_MESHES_H_
#define BLENDSEG_TESTS_MESH_TEST_MESHES_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "mesh/mesh.h"

namespace blendseg::testing {

// UnitCube is the axis-aligned cube [0,1]^3 (times `size`, shifted by
// `offset`): 8 vertices, vertex i = (i & 1, (i >> 1) & 1, (i >> 2) & 1), and
// 12 faces, counter-clockwise seen from outside (outward normals).
inline Mesh UnitCube(const Eigen::Vector3d& offset = Eigen::Vector3d::Zero(), double size = 1.0) {
  Mesh mesh;
  for (int i = 0; i < 8; ++i) {
    mesh.positions.push_back(offset + size * Eigen::Vector3d(i & 1, (i >> 1) & 1, (i >> 2) & 1));
  }
  mesh.faces = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  return mesh;
}

// Grid is an open n x n square of 2 n^2 triangles in the z = 0 plane,
// normals +z. Vertex (i, j) has index j * (n + 1) + i.
inline Mesh Grid(int n) {
  Mesh mesh;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) mesh.positions.emplace_back(i, j, 0.0);
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int32_t a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      mesh.faces.push_back({a, b, d});
      mesh.faces.push_back({a, d, c});
    }
  }
  return mesh;
}

// Soup gives every face its own three vertices (as an STL file does):
// vertex 3 f + k is corner k of face f.
inline Mesh Soup(const Mesh& mesh) {
  Mesh soup;
  for (const Triangle& t : mesh.faces) {
    const int32_t base = static_cast<int32_t>(soup.positions.size());
    for (int k = 0; k < 3; ++k) soup.positions.push_back(mesh.positions[t[k]]);
    soup.faces.push_back({base, base + 1, base + 2});
  }
  return soup;
}

// Flipped is `t` with the opposite orientation (corners 1 and 2 swapped).
inline Triangle Flipped(const Triangle& t) { return {t[0], t[2], t[1]}; }

// SignedVolume of a closed mesh: positive when the normals point outwards.
inline double SignedVolume(const Mesh& mesh) {
  double volume = 0;
  for (const Triangle& t : mesh.faces) {
    volume += mesh.positions[t[0]].dot(mesh.positions[t[1]].cross(mesh.positions[t[2]])) / 6.0;
  }
  return volume;
}

// Iota is {0, 1, ..., n-1}.
inline std::vector<int32_t> Iota(int32_t n) {
  std::vector<int32_t> v(n);
  for (int32_t i = 0; i < n; ++i) v[i] = i;
  return v;
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_MESH_TEST_MESHES_H_
