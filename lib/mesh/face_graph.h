// face_graph.h: the dual graph of a triangle mesh (nodes = faces, arcs =
// shared manifold edges), which every clustering and labelling stage walks.
#ifndef BLENDSEG_MESH_FACE_GRAPH_H_
#define BLENDSEG_MESH_FACE_GRAPH_H_

#include <array>
#include <cstdint>
#include <vector>

#include "mesh/mesh.h"

namespace blendseg {

struct FaceGraph {
  // One undirected arc per manifold interior edge.
  struct Arc {
    int32_t f = -1, g = -1;    // the two faces, f < g
    int32_t v0 = -1, v1 = -1;  // the shared mesh edge's vertices (as in face f)
  };
  std::vector<Arc> arcs;
  // Per face and corner k: the arc across edge (corner k, corner k+1), or -1
  // when that edge is a boundary or non-manifold edge (#F).
  std::vector<std::array<int32_t, 3>> face_arcs;
  // Mesh edges used by exactly one face, and by more than two.
  int64_t boundary_edges = 0;
  int64_t non_manifold_edges = 0;
  // One face on each of the first few non-manifold edges (for reports).
  std::vector<int32_t> non_manifold_edge_faces;

  // Neighbour of face f across its edge k, or -1.
  int32_t Neighbour(int32_t f, int k) const {
    const int32_t a = face_arcs[f][k];
    if (a < 0) return -1;
    return arcs[a].f == f ? arcs[a].g : arcs[a].f;
  }
};

// BuildFaceGraph connects faces that share an edge used by exactly two
// faces. An edge with more than two faces is a cut (no arcs), so
// non-manifold input is handled rather than rejected. O(#F log #F).
// Preconditions: indices in range.
FaceGraph BuildFaceGraph(const Mesh& mesh);

// SignedDihedralAngle of arc a: the angle between the two face normals, in
// [0, pi], positive where the edge is convex (the faces turn away from their
// normals), negative where concave. Meaningful only for consistently
// oriented faces; 0 if either face has zero area.
double SignedDihedralAngle(const Mesh& mesh, const FaceGraph& graph, int32_t a);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_FACE_GRAPH_H_
