#include "mesh/face_graph.h"

#include <algorithm>
#include <cmath>

namespace blendseg {

FaceGraph BuildFaceGraph(const Mesh& mesh) {
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  FaceGraph graph;
  graph.face_arcs.assign(num_faces, {-1, -1, -1});

  // Half-edge records sorted by undirected key group the faces of each edge.
  struct HalfEdge {
    int32_t lo, hi, face;
    int8_t corner;
  };
  std::vector<HalfEdge> half_edges;
  half_edges.reserve(static_cast<size_t>(num_faces) * 3);
  for (int32_t f = 0; f < num_faces; ++f) {
    const Triangle& t = mesh.faces[f];
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[k], b = t[(k + 1) % 3];
      half_edges.push_back({std::min(a, b), std::max(a, b), f, static_cast<int8_t>(k)});
    }
  }
  std::sort(half_edges.begin(), half_edges.end(), [](const HalfEdge& x, const HalfEdge& y) {
    if (x.lo != y.lo) return x.lo < y.lo;
    if (x.hi != y.hi) return x.hi < y.hi;
    return x.face < y.face;
  });

  graph.arcs.reserve(half_edges.size() / 2);
  for (size_t i = 0; i < half_edges.size();) {
    size_t j = i + 1;
    while (j < half_edges.size() && half_edges[j].lo == half_edges[i].lo &&
           half_edges[j].hi == half_edges[i].hi) {
      ++j;
    }
    const size_t count = j - i;
    if (count == 1) {
      ++graph.boundary_edges;
    } else if (count == 2) {
      const HalfEdge& x = half_edges[i];
      const HalfEdge& y = half_edges[i + 1];
      if (x.face != y.face) {
        const int32_t arc = static_cast<int32_t>(graph.arcs.size());
        const Triangle& t = mesh.faces[x.face];
        graph.arcs.push_back({x.face, y.face, t[x.corner], t[(x.corner + 1) % 3]});
        graph.face_arcs[x.face][x.corner] = arc;
        graph.face_arcs[y.face][y.corner] = arc;
      }
    } else {
      ++graph.non_manifold_edges;
      if (graph.non_manifold_edge_faces.size() < 16) {
        graph.non_manifold_edge_faces.push_back(half_edges[i].face);
      }
    }
    i = j;
  }
  return graph;
}

double SignedDihedralAngle(const Mesh& mesh, const FaceGraph& graph, int32_t a) {
  const FaceGraph::Arc& arc = graph.arcs[a];
  const Eigen::Vector3d nf = FaceNormal(mesh, arc.f);
  const Eigen::Vector3d ng = FaceNormal(mesh, arc.g);
  if (nf.isZero() || ng.isZero()) return 0.0;
  const double angle = std::atan2(nf.cross(ng).norm(), std::clamp(nf.dot(ng), -1.0, 1.0));
  // Convex when g's far corner lies below f's plane.
  const Triangle& tg = mesh.faces[arc.g];
  int32_t far = tg[0];
  for (int k = 0; k < 3; ++k) {
    if (tg[k] != arc.v0 && tg[k] != arc.v1) far = tg[k];
  }
  const double side = nf.dot(mesh.positions[far] - mesh.positions[arc.v0]);
  return side <= 0 ? angle : -angle;
}

}  // namespace blendseg
