// repair.cc: input validation and the safe repairs made before the pipeline
// runs (weld, drop degenerate and duplicate faces, drop unreferenced
// vertices, orient), plus non-manifold reporting.
//
// Notes on the contract in repair.h:
//  - Welding merges positions that compare equal as doubles, i.e. bitwise
//    identical except that -0.0 and +0.0 are the same coordinate. The welded
//    count is the number of input vertices merged onto an earlier vertex, so
//    #V_input = welded + unreferenced + #V_working.
//  - Orientation: faces are flipped by swapping corners 1 and 2. Within a
//    component (faces connected through manifold edges) the BFS from the
//    lowest face fixes the relative orientation. A closed component (none of
//    its edges has only one face) is then flipped as a whole if its signed
//    volume is negative. An open component has no inside, so it is flipped as
//    a whole when that changes fewer input faces (ties keep the lowest face's
//    orientation).
//  - Non-manifold edges (more than two faces) and vertices (incident faces
//    forming more than one fan, where two faces are in one fan when they are
//    linked through edges at that vertex) are computed on the working mesh
//    and reported, not changed.
#include "mesh/repair.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <new>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/part_scale.h"

namespace blendseg {
namespace {

// PartBoxDiagonal: the bounding-box diagonal of the mesh's PartVertices.
double PartBoxDiagonal(const Mesh& mesh) {
  const std::vector<bool> part = PartVertices(mesh);
  Mesh points;
  for (size_t v = 0; v < part.size(); ++v) {
    if (part[v]) points.positions.push_back(mesh.positions[v]);
  }
  return ComputeBoundingBox(points).Diagonal();
}

constexpr size_t kMaxExamples = 16;
// Loops over faces poll the cancel token once per this many iterations.
constexpr size_t kCancelStride = 1 << 16;
constexpr const char* kWhere = "mesh repair";

absl::Status Poll(const CancelToken* cancel, size_t i) {
  if ((i & (kCancelStride - 1)) != 0 || cancel == nullptr) return absl::OkStatus();
  return cancel->Check(kWhere);
}

// ActionBuilder collects the count and the first examples of one action.
struct ActionBuilder {
  uint64_t count = 0;
  std::vector<uint64_t> examples;
  void Add(uint64_t input_index) {
    ++count;
    if (examples.size() < kMaxExamples) examples.push_back(input_index);
  }
};

void Emit(RepairKind kind, ActionBuilder&& builder, std::string detail,
          std::vector<RepairAction>* actions) {
  if (builder.count == 0) return;
  RepairAction action;
  action.kind = kind;
  action.count = builder.count;
  action.detail = std::move(detail);
  action.examples = std::move(builder.examples);
  actions->push_back(std::move(action));
}

// PositionKey is the bit pattern of a position with -0.0 folded into +0.0.
std::array<uint64_t, 3> PositionKey(const Eigen::Vector3d& p) {
  std::array<uint64_t, 3> key;
  for (int a = 0; a < 3; ++a) {
    const double x = p[a] == 0.0 ? 0.0 : p[a];
    std::memcpy(&key[a], &x, sizeof(x));
  }
  return key;
}

// EdgeTopology is what one pass over the undirected edges of a mesh finds.
struct EdgeTopology {
  // Per face and corner k: the face across edge (corner k, corner k+1) when
  // that edge has exactly two distinct faces, else -1.
  std::vector<std::array<int32_t, 3>> neighbour;
  // Per face and corner: 1 when the neighbour traverses the edge in the same
  // direction (so exactly one of the two must be flipped).
  std::vector<std::array<uint8_t, 3>> same_direction;
  // Per face: one of its edges has only this face.
  std::vector<uint8_t> on_boundary;
  // Per edge with more than two faces: its lowest face.
  std::vector<int32_t> non_manifold_edge_faces;
};

absl::StatusOr<EdgeTopology> ComputeEdgeTopology(const Mesh& mesh, const CancelToken* cancel) {
  const size_t nv = mesh.positions.size();
  const size_t nf = mesh.faces.size();
  EdgeTopology topo;
  topo.neighbour.assign(nf, {-1, -1, -1});
  topo.same_direction.assign(nf, {0, 0, 0});
  topo.on_boundary.assign(nf, 0);

  // Bucket the half-edges by their lower vertex (counting sort), then sort
  // each small bucket by (upper vertex, face).
  struct HalfEdge {
    int32_t hi;
    int32_t face;
    int32_t corner;
  };
  std::vector<size_t> offset(nv + 1, 0);
  for (const Triangle& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[k], b = t[(k + 1) % 3];
      if (a != b) ++offset[std::min(a, b) + 1];
    }
  }
  for (size_t v = 0; v < nv; ++v) offset[v + 1] += offset[v];
  std::vector<HalfEdge> half_edges(offset[nv]);
  {
    std::vector<size_t> fill(offset.begin(), offset.end() - 1);
    for (size_t f = 0; f < nf; ++f) {
      BLENDSEG_RETURN_IF_ERROR(Poll(cancel, f));
      const Triangle& t = mesh.faces[f];
      for (int k = 0; k < 3; ++k) {
        const int32_t a = t[k], b = t[(k + 1) % 3];
        if (a == b) continue;
        half_edges[fill[std::min(a, b)]++] = {std::max(a, b), static_cast<int32_t>(f), k};
      }
    }
  }
  for (size_t v = 0; v < nv; ++v) {
    BLENDSEG_RETURN_IF_ERROR(Poll(cancel, v));
    HalfEdge* begin = half_edges.data() + offset[v];
    HalfEdge* end = half_edges.data() + offset[v + 1];
    std::sort(begin, end, [](const HalfEdge& x, const HalfEdge& y) {
      return x.hi != y.hi ? x.hi < y.hi : x.face < y.face;
    });
    for (HalfEdge* i = begin; i != end;) {
      HalfEdge* j = i + 1;
      while (j != end && j->hi == i->hi) ++j;
      const ptrdiff_t count = j - i;
      if (count == 1) {
        topo.on_boundary[i->face] = 1;
      } else if (count == 2 && i->face != (i + 1)->face) {
        const HalfEdge& x = *i;
        const HalfEdge& y = *(i + 1);
        const bool same = mesh.faces[x.face][x.corner] == mesh.faces[y.face][y.corner];
        topo.neighbour[x.face][x.corner] = y.face;
        topo.neighbour[y.face][y.corner] = x.face;
        topo.same_direction[x.face][x.corner] = same ? 1 : 0;
        topo.same_direction[y.face][y.corner] = same ? 1 : 0;
      } else if (count > 2) {
        topo.non_manifold_edge_faces.push_back(i->face);
      }
      i = j;
    }
  }
  return topo;
}

struct OrientResult {
  std::vector<uint8_t> flip;  // per working face
  int64_t components = 0;
  int64_t closed_components_turned = 0;
  int64_t inconsistent_edges = 0;  // left after BFS (non-orientable parts)
};

absl::StatusOr<OrientResult> Orient(const Mesh& mesh, const EdgeTopology& topo,
                                    const CancelToken* cancel) {
  const size_t nf = mesh.faces.size();
  OrientResult result;
  result.flip.assign(nf, 0);
  std::vector<uint8_t> visited(nf, 0);
  std::vector<int32_t> component;  // faces of the current component, BFS order
  component.reserve(nf);
  size_t processed = 0;
  for (size_t root = 0; root < nf; ++root) {
    if (visited[root]) continue;
    ++result.components;
    component.clear();
    component.push_back(static_cast<int32_t>(root));
    visited[root] = 1;
    bool closed = true;
    for (size_t head = 0; head < component.size(); ++head) {
      BLENDSEG_RETURN_IF_ERROR(Poll(cancel, ++processed));
      const int32_t f = component[head];
      if (topo.on_boundary[f]) closed = false;
      for (int k = 0; k < 3; ++k) {
        const int32_t g = topo.neighbour[f][k];
        if (g < 0) continue;
        const uint8_t want = result.flip[f] ^ topo.same_direction[f][k];
        if (!visited[g]) {
          visited[g] = 1;
          result.flip[g] = want;
          component.push_back(g);
        } else if (result.flip[g] != want && f < g) {
          ++result.inconsistent_edges;
        }
      }
    }
    bool turn = false;
    if (closed) {
      // Signed volume (times 6) of the component as it will be oriented,
      // relative to one of its vertices to limit cancellation.
      const Eigen::Vector3d origin = mesh.positions[mesh.faces[root][0]];
      double volume = 0;
      for (const int32_t f : component) {
        const Triangle& t = mesh.faces[f];
        const Eigen::Vector3d a = mesh.positions[t[0]] - origin;
        const Eigen::Vector3d b = mesh.positions[t[1]] - origin;
        const Eigen::Vector3d c = mesh.positions[t[2]] - origin;
        const double det = a.dot(b.cross(c));
        volume += result.flip[f] ? -det : det;
      }
      turn = volume < 0;
      if (turn) ++result.closed_components_turned;
    } else {
      size_t flipped = 0;
      for (const int32_t f : component) flipped += result.flip[f];
      turn = 2 * flipped > component.size();
    }
    if (turn) {
      for (const int32_t f : component) result.flip[f] ^= 1;
    }
  }
  return result;
}

// NonManifoldVertices lists the vertices whose incident faces form more than
// one fan (faces linked through shared edges at the vertex).
absl::StatusOr<std::vector<int32_t>> NonManifoldVertices(const Mesh& mesh,
                                                         const CancelToken* cancel) {
  const size_t nv = mesh.positions.size();
  const size_t nf = mesh.faces.size();
  std::vector<size_t> offset(nv + 1, 0);
  for (const Triangle& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) ++offset[t[k] + 1];
  }
  for (size_t v = 0; v < nv; ++v) offset[v + 1] += offset[v];
  // Per vertex: (face, corner) of each incidence.
  std::vector<std::pair<int32_t, int32_t>> incidences(offset[nv]);
  {
    std::vector<size_t> fill(offset.begin(), offset.end() - 1);
    for (size_t f = 0; f < nf; ++f) {
      BLENDSEG_RETURN_IF_ERROR(Poll(cancel, f));
      for (int k = 0; k < 3; ++k) {
        incidences[fill[mesh.faces[f][k]]++] = {static_cast<int32_t>(f), k};
      }
    }
  }
  std::vector<int32_t> result;
  std::vector<std::pair<int32_t, int32_t>> links;  // (other vertex, local face slot)
  std::vector<int32_t> parent;
  auto find = [&parent](int32_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  };
  for (size_t v = 0; v < nv; ++v) {
    BLENDSEG_RETURN_IF_ERROR(Poll(cancel, v));
    const size_t begin = offset[v], end = offset[v + 1];
    if (end - begin < 2) continue;
    links.clear();
    parent.resize(end - begin);
    for (size_t i = begin; i < end; ++i) {
      const int32_t slot = static_cast<int32_t>(i - begin);
      parent[slot] = slot;
      const auto [f, k] = incidences[i];
      const Triangle& t = mesh.faces[f];
      for (const int32_t w : {t[(k + 1) % 3], t[(k + 2) % 3]}) {
        if (w != static_cast<int32_t>(v)) links.emplace_back(w, slot);
      }
    }
    std::sort(links.begin(), links.end());
    int32_t fans = static_cast<int32_t>(end - begin);
    for (size_t i = 1; i < links.size(); ++i) {
      if (links[i].first != links[i - 1].first) continue;
      const int32_t a = find(links[i].second), b = find(links[i - 1].second);
      if (a != b) {
        parent[a] = b;
        --fans;
      }
    }
    if (fans > 1) result.push_back(static_cast<int32_t>(v));
  }
  return result;
}

absl::StatusOr<RepairedMesh> Repair(const Mesh& input, const RepairOptions& options,
                                    const CancelToken* cancel) {
  const size_t nv = input.positions.size();
  const size_t nf = input.faces.size();

  // 1. Weld: canonical[v] is the first vertex with v's position.
  std::vector<int32_t> canonical(nv);
  ActionBuilder welded;
  int64_t weld_targets = 0;
  if (options.weld_duplicate_vertices) {
    absl::flat_hash_map<std::array<uint64_t, 3>, int32_t> first;
    first.reserve(nv);
    std::vector<uint8_t> is_target(nv, 0);
    for (size_t v = 0; v < nv; ++v) {
      BLENDSEG_RETURN_IF_ERROR(Poll(cancel, v));
      const auto [it, inserted] =
          first.try_emplace(PositionKey(input.positions[v]), static_cast<int32_t>(v));
      canonical[v] = it->second;
      if (!inserted) {
        welded.Add(v);
        if (!is_target[it->second]) {
          is_target[it->second] = 1;
          ++weld_targets;
        }
      }
    }
  } else {
    for (size_t v = 0; v < nv; ++v) canonical[v] = static_cast<int32_t>(v);
  }

  // 2. Zero-area and 3. duplicate faces, on the welded corners.
  // The bounding box of the part's vertices (mesh/part_scale.h): a vertex no
  // face uses, or a far outlier, would make every face of the part "zero".
  const double diagonal = PartBoxDiagonal(input);
  const double area_limit = options.zero_area_tolerance * diagonal * diagonal;
  ActionBuilder zero_area, duplicates;
  int64_t repeated_corner_faces = 0;
  std::vector<Triangle> welded_faces(nf);
  std::vector<uint8_t> keep(nf, 1);
  absl::flat_hash_set<std::array<int32_t, 3>> seen_faces;
  if (options.drop_duplicate_faces) seen_faces.reserve(nf);
  for (size_t f = 0; f < nf; ++f) {
    BLENDSEG_RETURN_IF_ERROR(Poll(cancel, f));
    const Triangle& in = input.faces[f];
    Triangle t = {canonical[in[0]], canonical[in[1]], canonical[in[2]]};
    welded_faces[f] = t;
    if (options.drop_zero_area_faces) {
      const bool repeated = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
      const Eigen::Vector3d& p0 = input.positions[t[0]];
      const double area =
          repeated ? 0.0
                   : 0.5 * (input.positions[t[1]] - p0).cross(input.positions[t[2]] - p0).norm();
      if (repeated || area <= area_limit) {
        keep[f] = 0;
        zero_area.Add(f);
        if (repeated) ++repeated_corner_faces;
        continue;
      }
    }
    if (options.drop_duplicate_faces) {
      std::array<int32_t, 3> key = t;
      std::sort(key.begin(), key.end());
      if (!seen_faces.insert(key).second) {
        keep[f] = 0;
        duplicates.Add(f);
      }
    }
  }
  seen_faces = {};

  RepairedMesh out;
  out.working_face.assign(nf, -1);
  for (size_t f = 0; f < nf; ++f) {
    if (!keep[f]) continue;
    out.working_face[f] = static_cast<int32_t>(out.input_face.size());
    out.input_face.push_back(static_cast<int32_t>(f));
  }
  if (out.input_face.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "no face is left after repair: all ", nf, " faces were dropped (", zero_area.count,
        " with zero area, ", duplicates.count, " duplicates)"));
  }

  // 4. Compact the vertices: keep the referenced canonical vertices in input
  // order.
  std::vector<int32_t> new_index(nv, -1);
  for (const int32_t f : out.input_face) {
    for (const int32_t v : welded_faces[f]) new_index[v] = 0;
  }
  ActionBuilder unreferenced;
  std::vector<int32_t> input_vertex;  // working vertex -> input vertex
  input_vertex.reserve(nv);
  for (size_t v = 0; v < nv; ++v) {
    if (new_index[v] == 0) {
      new_index[v] = static_cast<int32_t>(input_vertex.size());
      input_vertex.push_back(static_cast<int32_t>(v));
    } else if (canonical[v] == static_cast<int32_t>(v)) {
      unreferenced.Add(v);
    }
  }
  out.mesh.positions.resize(input_vertex.size());
  for (size_t w = 0; w < input_vertex.size(); ++w) {
    out.mesh.positions[w] = input.positions[input_vertex[w]];
  }
  out.mesh.faces.resize(out.input_face.size());
  for (size_t w = 0; w < out.input_face.size(); ++w) {
    const Triangle& t = welded_faces[out.input_face[w]];
    out.mesh.faces[w] = {new_index[t[0]], new_index[t[1]], new_index[t[2]]};
  }
  welded_faces = {};

  // 5. Edge topology, orientation and non-manifold reports.
  BLENDSEG_ASSIGN_OR_RETURN(const EdgeTopology topo, ComputeEdgeTopology(out.mesh, cancel));
  ActionBuilder reoriented;
  std::string orient_detail;
  if (options.orient_faces) {
    BLENDSEG_ASSIGN_OR_RETURN(const OrientResult orient, Orient(out.mesh, topo, cancel));
    for (size_t w = 0; w < out.mesh.faces.size(); ++w) {
      if (!orient.flip[w]) continue;
      std::swap(out.mesh.faces[w][1], out.mesh.faces[w][2]);
      reoriented.Add(out.input_face[w]);
    }
    orient_detail = absl::StrCat("flipped ", reoriented.count, " faces so that faces sharing an "
                                 "edge traverse it in opposite directions and closed components "
                                 "face outwards (", orient.components, " components, ",
                                 orient.closed_components_turned, " closed ones turned inside out)");
    if (orient.inconsistent_edges > 0) {
      absl::StrAppend(&orient_detail, "; ", orient.inconsistent_edges,
                      " edges stay inconsistent because a component is not orientable");
    }
  }
  ActionBuilder non_manifold_edges;
  for (const int32_t w : topo.non_manifold_edge_faces) non_manifold_edges.Add(out.input_face[w]);
  BLENDSEG_ASSIGN_OR_RETURN(const std::vector<int32_t> pinched,
                            NonManifoldVertices(out.mesh, cancel));
  ActionBuilder non_manifold_vertices;
  for (const int32_t w : pinched) non_manifold_vertices.Add(input_vertex[w]);

  const uint64_t welded_count = welded.count;
  const uint64_t zero_count = zero_area.count;
  const uint64_t duplicate_count = duplicates.count;
  const uint64_t nm_edge_count = non_manifold_edges.count;
  const uint64_t nm_vertex_count = non_manifold_vertices.count;
  const uint64_t unreferenced_count = unreferenced.count;
  Emit(RepairKind::kWeldedVertices, std::move(welded),
       absl::StrCat("welded ", welded_count, " duplicate vertices onto ", weld_targets,
                    " positions"),
       &out.actions);
  Emit(RepairKind::kDroppedZeroAreaFaces, std::move(zero_area),
       absl::StrCat("dropped ", zero_count, " zero-area faces (", repeated_corner_faces,
                    " with a repeated corner after welding, the others with area <= ",
                    area_limit, ")"),
       &out.actions);
  Emit(RepairKind::kDroppedDuplicateFaces, std::move(duplicates),
       absl::StrCat("dropped ", duplicate_count,
                    " faces with the same three vertices as an earlier face"),
       &out.actions);
  Emit(RepairKind::kReorientedFaces, std::move(reoriented), orient_detail, &out.actions);
  Emit(RepairKind::kNonManifoldEdges, std::move(non_manifold_edges),
       absl::StrCat(nm_edge_count,
                    " edges are shared by more than two faces (left unchanged; the face graph "
                    "treats them as cuts)"),
       &out.actions);
  Emit(RepairKind::kNonManifoldVertices, std::move(non_manifold_vertices),
       absl::StrCat(nm_vertex_count,
                    " vertices join faces that form more than one fan around them (left "
                    "unchanged)"),
       &out.actions);
  Emit(RepairKind::kUnreferencedVertices, std::move(unreferenced),
       absl::StrCat("removed ", unreferenced_count, " vertices that no face uses"),
       &out.actions);
  return out;
}

}  // namespace

absl::Status ValidateMesh(const Mesh& mesh, const MeshLimits& limits) {
  const size_t nv = mesh.positions.size();
  const size_t nf = mesh.faces.size();
  if (nf == 0) {
    if (nv == 0) return absl::InvalidArgumentError("mesh has no faces");
    return absl::InvalidArgumentError(absl::StrCat(
        "mesh has 0 faces and ", nv, " vertices; a point cloud is not accepted"));
  }
  if (nf > limits.max_faces) {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh has ", nf, " faces, more than the limit of ", limits.max_faces));
  }
  constexpr size_t kMaxElements = std::numeric_limits<int32_t>::max();
  if (nv > kMaxElements || nf > kMaxElements) {
    return absl::InvalidArgumentError(absl::StrCat("mesh has ", nv, " vertices and ", nf,
                                                   " faces, more than 32-bit indices can address"));
  }
  for (size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int32_t v = mesh.faces[f][k];
      if (v < 0 || static_cast<size_t>(v) >= nv) {
        return absl::InvalidArgumentError(absl::StrCat("face ", f, " corner ", k,
                                                       " refers to vertex ", v,
                                                       " but the mesh has ", nv, " vertices"));
      }
    }
  }
  for (size_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d& p = mesh.positions[v];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z())) {
      return absl::InvalidArgumentError(absl::StrCat("vertex ", v,
                                                     " has a non-finite coordinate (", p.x(),
                                                     ", ", p.y(), ", ", p.z(), ")"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<RepairedMesh> RepairMesh(const Mesh& input, const RepairOptions& options,
                                        const MeshLimits& limits, const CancelToken* cancel) {
  BLENDSEG_RETURN_IF_ERROR(ValidateMesh(input, limits));
  BLENDSEG_RETURN_IF_ERROR(CheckCancelled(cancel, kWhere));
  if (!(options.zero_area_tolerance >= 0) || !std::isfinite(options.zero_area_tolerance)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "zero_area_tolerance is ", options.zero_area_tolerance, "; expected a finite value >= 0"));
  }
  try {
    return Repair(input, options, cancel);
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat("out of memory repairing a mesh of ", input.faces.size(), " faces"));
  }
}

}  // namespace blendseg
