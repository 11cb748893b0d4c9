// skeleton_start.cc: patch -> manifold pieces -> closed shells -> CGAL
// mean-curvature-flow skeleton -> chains. The CGAL instantiation is heavy
// (~1.5 GB to compile), so this file holds nothing else.
#include "blend_fitting/skeleton_start.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <CGAL/Mean_curvature_flow_skeletonization.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/boost/graph/helpers.h>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "common/union_find.h"

namespace blendseg {
namespace {

using Vec3 = Eigen::Vector3d;
using Kernel = CGAL::Simple_cartesian<double>;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using Skeletonization = CGAL::Mean_curvature_flow_skeletonization<SurfaceMesh>;

constexpr double kPi = 3.14159265358979323846;
// Faces with area <= this times the squared patch diagonal are ignored (the
// tolerance mesh repair uses for zero-area faces).
constexpr double kZeroAreaTolerance = 1e-14;
// Percentile of the per-vertex cross curvature taken as the piece's
// curvature: high, so the shell stays short of the tightest focal curve.
constexpr double kCurvaturePercentile = 0.9;
// The shell is at most offset_fraction times this many widths thick: only
// (nearly) flat pieces reach it, which would otherwise get an unbounded
// offset; it is loose enough not to thin the shell of narrow fillets.
constexpr double kWidthCap = 2;
// Contraction collapses edges shorter than CGAL's 0.002 of the bounding-box
// diagonal but at most this many piece widths. On strips over ~50 widths
// long CGAL's value collapsed the shell before it was centred (a strip 50
// widths long kept a chain over 70 % of it, 24 nodes); much smaller values
// let a ring fillet round a shaft shrink as a whole before its tube
// collapses (0.03: up to 0.99 r off on cone_shaft's).
constexpr double kMinEdgeLength = 0.05;

// Piece is one edge-connected, consistently oriented manifold part of the
// patch with its own vertices (split where the patch is non-manifold).
struct Piece {
  int32_t first_face = 0;  // lowest mesh face id, for messages and order
  // The first face's centroid and its corner 0 -> 1 direction in the mesh:
  // where chains start and which way closed ones run.
  Vec3 reference_point = Vec3::Zero();
  Vec3 reference_direction = Vec3::Zero();
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
};

// Shell is a closed, outward-oriented triangle mesh.
struct Shell {
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
};

// Graph is the skeleton: node positions and adjacency (no loops, no
// parallel edges).
struct Graph {
  std::vector<Vec3> nodes;
  std::vector<std::vector<int>> adjacent;
};

absl::Status ValidateOptions(const SkeletonStartOptions& o) {
  auto bad = [](const char* what, double value, const char* rule) {
    return absl::InvalidArgumentError(
        absl::StrCat("SkeletonStartOptions.", what, " is ", value, "; it must be ", rule));
  };
  if (!(o.offset_fraction > 0 && o.offset_fraction < 1)) {
    return bad("offset_fraction", o.offset_fraction, "in (0, 1)");
  }
  if (!(o.split_angle_deg > 0 && o.split_angle_deg <= 180)) {
    return bad("split_angle_deg", o.split_angle_deg, "in (0, 180]");
  }
  if (!(o.angle_window >= 0 && std::isfinite(o.angle_window))) {
    return bad("angle_window", o.angle_window, ">= 0");
  }
  if (!(o.spur_length >= 0 && std::isfinite(o.spur_length))) {
    return bad("spur_length", o.spur_length, ">= 0");
  }
  if (!(o.area_variation > 0 && o.area_variation < 1)) {
    return bad("area_variation", o.area_variation, "in (0, 1)");
  }
  if (o.max_iterations < 1) return bad("max_iterations", o.max_iterations, ">= 1");
  if (!(o.quality_speed_tradeoff > 0 && std::isfinite(o.quality_speed_tradeoff))) {
    return bad("quality_speed_tradeoff", o.quality_speed_tradeoff, "> 0");
  }
  if (!(o.medially_centered_speed_tradeoff > 0 &&
        std::isfinite(o.medially_centered_speed_tradeoff))) {
    return bad("medially_centered_speed_tradeoff", o.medially_centered_speed_tradeoff, "> 0");
  }
  return absl::OkStatus();
}

uint64_t EdgeKey(int32_t a, int32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

// BuildPieces validates the patch and splits it into oriented manifold
// pieces (see SkeletonStart in the header).
absl::StatusOr<std::vector<Piece>> BuildPieces(const Mesh& mesh,
                                               const std::vector<int32_t>& face_ids) {
  if (face_ids.empty()) return absl::InvalidArgumentError("blend patch has no faces");
  const int64_t num_faces = static_cast<int64_t>(mesh.num_faces());
  const int64_t num_vertices = static_cast<int64_t>(mesh.num_vertices());
  std::vector<int32_t> ids = face_ids;
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  Eigen::Vector3d lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const int32_t f : ids) {
    if (f < 0 || f >= num_faces) {
      return absl::InvalidArgumentError(absl::StrCat(
          "blend patch face ", f, " is out of range: the mesh has ", num_faces, " faces"));
    }
    for (int k = 0; k < 3; ++k) {
      const int32_t v = mesh.faces[f][k];
      if (v < 0 || v >= num_vertices) {
        return absl::InvalidArgumentError(
            absl::StrCat("face ", f, " corner ", k, " refers to vertex ", v, " but the mesh has ",
                         num_vertices, " vertices"));
      }
      if (!mesh.positions[v].allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat("vertex ", v, " of blend patch face ", f, " has a non-finite coordinate"));
      }
      lo = lo.cwiseMin(mesh.positions[v]);
      hi = hi.cwiseMax(mesh.positions[v]);
    }
  }
  const double min_area = kZeroAreaTolerance * (hi - lo).squaredNorm();
  std::vector<int32_t> kept;
  kept.reserve(ids.size());
  for (const int32_t f : ids) {
    const Triangle& t = mesh.faces[f];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
    if (FaceArea(mesh, f) > min_area) kept.push_back(f);
  }
  if (kept.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("all ", ids.size(), " faces of the blend patch have zero area"));
  }

  // Edge -> incident kept faces (local indices). Two faces on an edge are
  // neighbours; of more than two, only the pair whose planes agree best (a
  // strip rather than the fin standing on it), and the edge is a border of
  // the others.
  const int32_t n = static_cast<int32_t>(kept.size());
  absl::flat_hash_map<uint64_t, std::vector<int32_t>> edge_faces;
  edge_faces.reserve(3 * kept.size());
  for (int32_t i = 0; i < n; ++i) {
    const Triangle& t = mesh.faces[kept[i]];
    for (int k = 0; k < 3; ++k) edge_faces[EdgeKey(t[k], t[(k + 1) % 3])].push_back(i);
  }
  absl::flat_hash_map<uint64_t, std::pair<int32_t, int32_t>> edge_pair;
  edge_pair.reserve(edge_faces.size());
  for (const auto& [key, list] : edge_faces) {
    if (list.size() == 2) {
      edge_pair[key] = {list[0], list[1]};
    } else if (list.size() > 2) {
      double best = -1;
      std::pair<int32_t, int32_t> pair;
      for (size_t x = 0; x < list.size(); ++x) {
        for (size_t y = x + 1; y < list.size(); ++y) {
          const double agree =
              std::abs(FaceNormal(mesh, kept[list[x]]).dot(FaceNormal(mesh, kept[list[y]])));
          if (agree > best) {
            best = agree;
            pair = {list[x], list[y]};
          }
        }
      }
      edge_pair[key] = pair;
    }
  }
  // Traverses a -> b in face i's (possibly flipped) corner order?
  auto traverses = [&](const Triangle& t, int32_t a, int32_t b) {
    for (int k = 0; k < 3; ++k) {
      if (t[k] == a && t[(k + 1) % 3] == b) return true;
    }
    return false;
  };
  auto neighbour = [&](int32_t i, int32_t a, int32_t b) -> int32_t {
    const auto it = edge_pair.find(EdgeKey(a, b));
    if (it == edge_pair.end()) return -1;
    if (it->second.first == i) return it->second.second;
    return it->second.second == i ? it->second.first : -1;
  };

  std::vector<Triangle> oriented(n);
  for (int32_t i = 0; i < n; ++i) oriented[i] = mesh.faces[kept[i]];
  std::vector<int32_t> piece_of(n, -1);
  std::vector<std::vector<int32_t>> piece_faces;
  for (int32_t seed = 0; seed < n; ++seed) {
    if (piece_of[seed] >= 0) continue;
    const int32_t piece = static_cast<int32_t>(piece_faces.size());
    piece_faces.emplace_back();
    piece_of[seed] = piece;
    std::vector<int32_t> queue = {seed};
    for (size_t q = 0; q < queue.size(); ++q) {
      const int32_t i = queue[q];
      piece_faces[piece].push_back(i);
      const Triangle t = oriented[i];
      for (int k = 0; k < 3; ++k) {
        const int32_t a = t[k], b = t[(k + 1) % 3];
        const int32_t j = neighbour(i, a, b);
        if (j < 0) continue;
        if (piece_of[j] < 0) {
          // j must traverse the shared edge b -> a.
          if (traverses(oriented[j], a, b)) std::swap(oriented[j][1], oriented[j][2]);
          piece_of[j] = piece;
          queue.push_back(j);
        } else if (traverses(oriented[j], a, b)) {
          return absl::InvalidArgumentError(absl::StrCat(
              "blend patch piece with face ", kept[seed], " is not orientable (faces ", kept[i],
              " and ", kept[j], " cannot agree across edge ", a, "-", b, ")"));
        }
      }
    }
  }

  // Vertices: corners of faces in one piece that share a vertex through a
  // chain of manifold edges around it are one local vertex; everything else
  // (bow ties, faces on a non-manifold edge) gets its own copy.
  UnionFind corners(3 * n);
  for (int32_t i = 0; i < n; ++i) {
    const Triangle& t = oriented[i];
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[k], b = t[(k + 1) % 3];
      const int32_t j = neighbour(i, a, b);
      if (j < i) continue;  // each manifold edge once (j < 0: border)
      const Triangle& u = oriented[j];
      for (int m = 0; m < 3; ++m) {
        if (u[m] == a) corners.Union(3 * i + k, 3 * j + m);
        if (u[m] == b) corners.Union(3 * i + (k + 1) % 3, 3 * j + m);
      }
    }
  }
  std::vector<Piece> pieces(piece_faces.size());
  std::vector<int32_t> local(3 * static_cast<size_t>(n), -1);
  for (size_t p = 0; p < piece_faces.size(); ++p) {
    Piece& piece = pieces[p];
    std::sort(piece_faces[p].begin(), piece_faces[p].end());
    piece.first_face = kept[piece_faces[p].front()];
    piece.reference_point = FaceCentroid(mesh, piece.first_face);
    const Triangle& first = mesh.faces[piece.first_face];
    piece.reference_direction = mesh.positions[first[1]] - mesh.positions[first[0]];
    for (const int32_t i : piece_faces[p]) {
      Triangle t;
      for (int k = 0; k < 3; ++k) {
        const int32_t root = corners.Find(3 * i + k);
        if (local[root] < 0) {
          local[root] = static_cast<int32_t>(piece.positions.size());
          piece.positions.push_back(mesh.positions[oriented[i][k]]);
        }
        t[k] = local[root];
      }
      piece.faces.push_back(t);
    }
  }
  return pieces;
}

// PieceShape: the estimates the shell and the chain rules are scaled by.
struct PieceShape {
  std::vector<Vec3> normals;  // unit vertex normals
  double radius = 0;          // estimated ball radius (inf when flat)
  double width = 0;           // 2 area / boundary length
  double side = -1;           // offsetting along side * normal goes towards the ball
};

PieceShape EstimateShape(const Piece& piece) {
  PieceShape shape;
  const size_t nv = piece.positions.size();
  std::vector<Vec3> sum(nv, Vec3::Zero());
  double area = 0;
  absl::flat_hash_map<uint64_t, int> edge_count;
  for (const Triangle& t : piece.faces) {
    const Vec3& a = piece.positions[t[0]];
    const Vec3 cross = (piece.positions[t[1]] - a).cross(piece.positions[t[2]] - a);
    area += 0.5 * cross.norm();
    for (int k = 0; k < 3; ++k) {
      sum[t[k]] += cross;  // area-weighted
      ++edge_count[EdgeKey(t[k], t[(k + 1) % 3])];
    }
  }
  shape.normals.resize(nv);
  for (size_t v = 0; v < nv; ++v) {
    const double len = sum[v].norm();
    shape.normals[v] = len > 0 ? Vec3(sum[v] / len) : Vec3::UnitZ();
  }
  // Cross curvature: per vertex the normal curvature along the incident
  // edge where it is largest in magnitude, (n_a - n_b).(p_a - p_b) /
  // |p_a - p_b|^2 (exact on a circle). Its sign, summed over the vertices,
  // says which side the ball is on; the sum over all edges would not: along
  // a ring fillet round a shaft the surface bends the other way, gently but
  // over many more edges.
  std::vector<double> vertex_curvature(nv, 0.0);  // signed
  double boundary_length = 0;
  for (const auto& [key, count] : edge_count) {
    const int32_t a = static_cast<int32_t>(key >> 32);
    const int32_t b = static_cast<int32_t>(key & 0xffffffffu);
    const Vec3 d = piece.positions[a] - piece.positions[b];
    const double len2 = d.squaredNorm();
    if (count == 1) boundary_length += std::sqrt(len2);
    if (len2 <= 0) continue;
    const double k = (shape.normals[a] - shape.normals[b]).dot(d) / len2;
    for (const int32_t v : {a, b}) {
      if (std::abs(k) > std::abs(vertex_curvature[v])) vertex_curvature[v] = k;
    }
  }
  double signed_sum = 0;
  for (double& k : vertex_curvature) {
    signed_sum += k;
    k = std::abs(k);
  }
  // Convex (positive curvature w.r.t. the normals): the ball is behind the
  // surface. A flat piece goes behind too.
  shape.side = signed_sum >= 0 ? -1.0 : 1.0;
  std::sort(vertex_curvature.begin(), vertex_curvature.end());
  const size_t at = std::min(nv - 1, static_cast<size_t>(kCurvaturePercentile * nv));
  const double curvature = vertex_curvature[at];
  shape.radius = curvature > 0 ? 1.0 / curvature : std::numeric_limits<double>::infinity();
  shape.width = boundary_length > 0 ? 2 * area / boundary_length : std::sqrt(area);
  return shape;
}

// CloseShell glues to the piece a reversed copy offset by `offset` along
// side * normal, joined by a band over every border edge, and orients the
// result outwards.
Shell CloseShell(const Piece& piece, const PieceShape& shape, double offset) {
  Shell shell;
  const int32_t nv = static_cast<int32_t>(piece.positions.size());
  shell.positions = piece.positions;
  for (int32_t v = 0; v < nv; ++v) {
    shell.positions.push_back(piece.positions[v] + shape.side * offset * shape.normals[v]);
  }
  absl::flat_hash_map<uint64_t, int> edge_count;
  for (const Triangle& t : piece.faces) {
    for (int k = 0; k < 3; ++k) ++edge_count[EdgeKey(t[k], t[(k + 1) % 3])];
  }
  for (const Triangle& t : piece.faces) {
    shell.faces.push_back(t);
    shell.faces.push_back({t[0] + nv, t[2] + nv, t[1] + nv});
  }
  for (const Triangle& t : piece.faces) {
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[k], b = t[(k + 1) % 3];
      if (edge_count[EdgeKey(a, b)] != 1) continue;
      // Quad b, a, a', b': opposite to a -> b here and to b' -> a' on the copy.
      shell.faces.push_back({b, a, a + nv});
      shell.faces.push_back({b, a + nv, b + nv});
    }
  }
  double volume = 0;
  for (const Triangle& t : shell.faces) {
    volume += shell.positions[t[0]].dot(shell.positions[t[1]].cross(shell.positions[t[2]]));
  }
  if (volume < 0) {
    for (Triangle& t : shell.faces) std::swap(t[1], t[2]);
  }
  return shell;
}

// Contract runs CGAL's mean-curvature-flow skeletonization on the shell.
absl::StatusOr<Graph> Contract(const Shell& shell, const Piece& piece, double width,
                               const SkeletonStartOptions& options, const RunContext& context) {
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vertex;
  vertex.reserve(shell.positions.size());
  for (const Vec3& p : shell.positions) vertex.push_back(sm.add_vertex({p.x(), p.y(), p.z()}));
  for (const Triangle& t : shell.faces) {
    if (sm.add_face(vertex[t[0]], vertex[t[1]], vertex[t[2]]) == SurfaceMesh::null_face()) {
      return absl::InvalidArgumentError(
          absl::StrCat("blend patch piece with face ", piece.first_face,
                       " cannot be closed into a manifold shell (its border touches itself)"));
    }
  }
  if (!CGAL::is_closed(sm)) {
    return absl::InvalidArgumentError(
        absl::StrCat("closing blend patch piece with face ", piece.first_face, " left a hole"));
  }

  Graph graph;
  try {
    const double original_area = CGAL::Polygon_mesh_processing::area(sm);
    Skeletonization mcs(sm);
    mcs.set_quality_speed_tradeoff(options.quality_speed_tradeoff);
    mcs.set_medially_centered_speed_tradeoff(options.medially_centered_speed_tradeoff);
    mcs.set_is_medially_centered(options.medially_centered);
    mcs.set_min_edge_length(std::min(mcs.min_edge_length(), kMinEdgeLength * width));
    // contract_until_convergence(), one step at a time so that a job can be
    // cancelled between steps.
    double last_area = 0;
    for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
      BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
      mcs.contract();
      const double area = CGAL::Polygon_mesh_processing::area(mcs.meso_skeleton());
      if (std::abs(last_area - area) < options.area_variation * original_area) break;
      last_area = area;
    }
    BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
    Skeletonization::Skeleton skeleton;
    mcs.convert_to_skeleton(skeleton);

    const size_t count = boost::num_vertices(skeleton);
    graph.nodes.resize(count);
    graph.adjacent.resize(count);
    for (size_t v = 0; v < count; ++v) {
      const Kernel::Point_3& p = skeleton[v].point;
      graph.nodes[v] = Vec3(p.x(), p.y(), p.z());
    }
    auto [edge, edges_end] = boost::edges(skeleton);
    for (; edge != edges_end; ++edge) {
      const int a = static_cast<int>(boost::source(*edge, skeleton));
      const int b = static_cast<int>(boost::target(*edge, skeleton));
      if (a == b) continue;
      if (std::find(graph.adjacent[a].begin(), graph.adjacent[a].end(), b) !=
          graph.adjacent[a].end()) {
        continue;
      }
      graph.adjacent[a].push_back(b);
      graph.adjacent[b].push_back(a);
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("skeleton contraction of blend patch piece with face ",
                                            piece.first_face, " failed: ", e.what()));
  }
  if (graph.nodes.empty()) {
    return absl::InternalError(absl::StrCat("skeleton contraction of blend patch piece with face ",
                                            piece.first_face, " gave no skeleton"));
  }
  for (const Vec3& p : graph.nodes) {
    if (!p.allFinite()) {
      return absl::InternalError(
          absl::StrCat("skeleton contraction of blend patch piece with face ", piece.first_face,
                       " gave a non-finite node"));
    }
  }
  return graph;
}

// ---------------------------------------------------------------------------
// Graph -> chains.

int Degree(const Graph& g, int v) { return static_cast<int>(g.adjacent[v].size()); }

void RemoveEdge(Graph* g, int a, int b) {
  auto& la = g->adjacent[a];
  la.erase(std::find(la.begin(), la.end(), b));
  auto& lb = g->adjacent[b];
  lb.erase(std::find(lb.begin(), lb.end(), a));
}

// Walk follows the path that leaves `start` towards `next` through degree-2
// nodes and returns its nodes, ending at the first node of degree != 2 (or
// at `start` again when the path is a loop).
std::vector<int> Walk(const Graph& g, int start, int next) {
  std::vector<int> path = {start};
  int previous = start, current = next;
  while (true) {
    path.push_back(current);
    if (current == start || Degree(g, current) != 2) break;
    const int after =
        g.adjacent[current][0] == previous ? g.adjacent[current][1] : g.adjacent[current][0];
    previous = current;
    current = after;
  }
  return path;
}

double PathLength(const Graph& g, const std::vector<int>& path) {
  double length = 0;
  for (size_t i = 1; i < path.size(); ++i)
    length += (g.nodes[path[i]] - g.nodes[path[i - 1]]).norm();
  return length;
}

// PruneSpurs removes, shortest first, paths from a degree-1 node to a
// junction that are shorter than max_length.
void PruneSpurs(Graph* g, double max_length) {
  while (true) {
    std::vector<int> best;
    double best_length = max_length;
    for (int v = 0; v < static_cast<int>(g->nodes.size()); ++v) {
      if (Degree(*g, v) != 1) continue;
      std::vector<int> path = Walk(*g, v, g->adjacent[v][0]);
      if (Degree(*g, path.back()) < 3) continue;  // a free path, not a spur
      const double length = PathLength(*g, path);
      if (length < best_length) {
        best_length = length;
        best = std::move(path);
      }
    }
    if (best.empty()) return;
    for (size_t i = 1; i < best.size(); ++i) RemoveEdge(g, best[i - 1], best[i]);
  }
}

// SharpNodes are the indices of `nodes` (a polyline; cyclic when closed)
// where the direction turns by more than max_turn, measured over `window`
// of arclength on each side: one per run of sharp nodes (the sharpest), and
// of those the sharpest first with at least 2 windows of arclength between
// any two, because contraction rounds a corner over about a window and its
// nodes wiggle there.
std::vector<size_t> SharpNodes(const std::vector<Vec3>& nodes, bool closed, double window,
                               double max_turn) {
  const size_t n = nodes.size();
  std::vector<size_t> result;
  if (n < 3) return result;
  std::vector<double> turn(n, 0.0);
  const double cos_limit = std::cos(max_turn);
  auto at = [&](long i) -> const Vec3& {
    return nodes[static_cast<size_t>(((i % static_cast<long>(n)) + static_cast<long>(n)) %
                                     static_cast<long>(n))];
  };
  const long ln = static_cast<long>(n);
  for (long i = closed ? 0 : 1; i < (closed ? ln : ln - 1); ++i) {
    // Walk back / forward until the window is covered (or the end is hit).
    long back = i - 1;
    double length = (at(i) - at(back)).norm();
    while (length < window && (closed ? back > i - ln + 1 : back > 0)) {
      length += (at(back) - at(back - 1)).norm();
      --back;
    }
    long forward = i + 1;
    length = (at(forward) - at(i)).norm();
    while (length < window && (closed ? forward < i + ln - 1 : forward < ln - 1)) {
      length += (at(forward + 1) - at(forward)).norm();
      ++forward;
    }
    const Vec3 before = at(i) - at(back);
    const Vec3 after = at(forward) - at(i);
    const double denominator = before.norm() * after.norm();
    if (denominator <= 0) continue;
    const double c = before.dot(after) / denominator;
    if (c < cos_limit) turn[i] = std::acos(std::clamp(c, -1.0, 1.0));
  }
  // Runs of sharp nodes; on a closed polyline a run may wrap around.
  size_t start = 0;
  if (closed) {
    while (start < n && turn[start] > 0) ++start;
    if (start == n) start = 0;  // every node sharp: a single run
  }
  for (size_t k = 0; k < n;) {
    const size_t i = (start + k) % n;
    if (turn[i] == 0) {
      ++k;
      continue;
    }
    size_t sharpest = i;
    while (k < n && turn[(start + k) % n] > 0) {
      if (turn[(start + k) % n] > turn[sharpest]) sharpest = (start + k) % n;
      ++k;
    }
    result.push_back(sharpest);
  }
  if (result.size() < 2 || window <= 0) {
    std::sort(result.begin(), result.end());
    return result;
  }
  std::vector<double> arclength(n, 0.0);
  for (size_t i = 1; i < n; ++i) arclength[i] = arclength[i - 1] + (nodes[i] - nodes[i - 1]).norm();
  const double total = arclength[n - 1] + (closed ? (nodes[0] - nodes[n - 1]).norm() : 0.0);
  auto gap = [&](size_t a, size_t b) {
    const double d = std::abs(arclength[a] - arclength[b]);
    return closed ? std::min(d, total - d) : d;
  };
  std::sort(result.begin(), result.end(),
            [&](size_t a, size_t b) { return turn[a] != turn[b] ? turn[a] > turn[b] : a < b; });
  std::vector<size_t> kept;
  for (const size_t candidate : result) {
    bool clear = true;
    for (const size_t k : kept) clear = clear && gap(candidate, k) >= 2 * window;
    if (clear) kept.push_back(candidate);
  }
  std::sort(kept.begin(), kept.end());
  return kept;
}

// Part is a chain with whether its ends are free (degree-1 skeleton nodes).
struct Part {
  SkeletonChain chain;
  bool free_start = false;
  bool free_end = false;
};

double ChainLength(const SkeletonChain& chain) {
  double length = 0;
  for (size_t i = 1; i < chain.nodes.size(); ++i) {
    length += (chain.nodes[i] - chain.nodes[i - 1]).norm();
  }
  return length;
}

// SplitAtSharpTurns appends `part` to `out`, cut at its sharp nodes (each
// cut node ends one piece and starts the next; cut ends are not free).
void SplitAtSharpTurns(Part part, double window, double max_turn, std::vector<Part>* out) {
  const std::vector<Vec3>& nodes = part.chain.nodes;
  const std::vector<size_t> cuts = SharpNodes(nodes, part.chain.closed, window, max_turn);
  if (cuts.empty()) {
    out->push_back(std::move(part));
    return;
  }
  const size_t n = nodes.size();
  if (!part.chain.closed) {
    size_t begin = 0;
    for (size_t c = 0; c <= cuts.size(); ++c) {
      const size_t end = c < cuts.size() ? cuts[c] : n - 1;
      Part piece;
      piece.chain.nodes.assign(nodes.begin() + begin, nodes.begin() + end + 1);
      piece.free_start = c == 0 && part.free_start;
      piece.free_end = c == cuts.size() && part.free_end;
      out->push_back(std::move(piece));
      begin = end;
    }
    return;
  }
  // Closed: open pieces from cut to cut, the last one back to the first cut.
  for (size_t c = 0; c < cuts.size(); ++c) {
    const size_t begin = cuts[c];
    const size_t end = c + 1 < cuts.size() ? cuts[c + 1] : cuts[0] + n;
    Part piece;
    for (size_t i = begin; i <= end; ++i) piece.chain.nodes.push_back(nodes[i % n]);
    out->push_back(std::move(piece));
  }
}

// Chains cuts the pruned graph into paths between nodes of degree != 2 and
// cycles, then at sharp turns, and drops short pieces with a free end that
// the cuts left (unless nothing else is left).
std::vector<SkeletonChain> Chains(const Graph& g, double window, double max_turn,
                                  double spur_length) {
  std::vector<Part> parts;
  const int n = static_cast<int>(g.nodes.size());
  absl::flat_hash_map<uint64_t, bool> used;
  auto take = [&](const std::vector<int>& path, bool closed) {
    for (size_t i = 1; i < path.size(); ++i) used[EdgeKey(path[i - 1], path[i])] = true;
    Part part;
    part.chain.closed = closed;
    const size_t count = closed ? path.size() - 1 : path.size();  // closed: drop the repeat
    for (size_t i = 0; i < count; ++i) part.chain.nodes.push_back(g.nodes[path[i]]);
    part.free_start = !closed && Degree(g, path.front()) == 1;
    part.free_end = !closed && Degree(g, path.back()) == 1;
    SplitAtSharpTurns(std::move(part), window, max_turn, &parts);
  };
  for (int v = 0; v < n; ++v) {
    if (Degree(g, v) == 2 || Degree(g, v) == 0) continue;
    for (const int next : g.adjacent[v]) {
      if (used.contains(EdgeKey(v, next))) continue;
      const std::vector<int> path = Walk(g, v, next);
      take(path, path.back() == v);
    }
  }
  for (int v = 0; v < n; ++v) {  // what is left are cycles of degree-2 nodes
    if (Degree(g, v) != 2 || used.contains(EdgeKey(v, g.adjacent[v][0]))) continue;
    take(Walk(g, v, g.adjacent[v][0]), true);
  }

  std::vector<SkeletonChain> chains;
  if (parts.empty()) {
    // No edge at all: the piece contracted to a point (pruning never
    // removes a last edge, so this is the skeleton's only node).
    SkeletonChain chain;
    chain.nodes.push_back(g.nodes.front());
    chains.push_back(std::move(chain));
    return chains;
  }
  size_t longest = 0;
  std::vector<double> length(parts.size());
  for (size_t i = 0; i < parts.size(); ++i) {
    length[i] = ChainLength(parts[i].chain);
    if (length[i] > length[longest]) longest = i;
  }
  for (size_t i = 0; i < parts.size(); ++i) {
    const bool spur = (parts[i].free_start || parts[i].free_end) && length[i] < spur_length;
    if (spur && i != longest) continue;
    chains.push_back(std::move(parts[i].chain));
  }
  return chains;
}

// Canonicalize fixes where chains start and their order, which the
// skeleton graph's numbering (and CGAL's address-ordered collapses) would
// otherwise decide: see the header.
void Canonicalize(const Piece& piece, std::vector<SkeletonChain>* chains) {
  const Vec3& ref = piece.reference_point;
  for (SkeletonChain& chain : *chains) {
    std::vector<Vec3>& nodes = chain.nodes;
    if (nodes.size() < 2) continue;
    if (!chain.closed) {
      if ((nodes.back() - ref).norm() < (nodes.front() - ref).norm()) {
        std::reverse(nodes.begin(), nodes.end());
      }
      continue;
    }
    size_t nearest = 0;
    for (size_t i = 1; i < nodes.size(); ++i) {
      if ((nodes[i] - ref).norm() < (nodes[nearest] - ref).norm()) nearest = i;
    }
    std::rotate(nodes.begin(), nodes.begin() + static_cast<std::ptrdiff_t>(nearest), nodes.end());
    const Vec3& e = piece.reference_direction;
    if ((nodes.back() - nodes.front()).dot(e) > (nodes[1] - nodes.front()).dot(e)) {
      std::reverse(nodes.begin() + 1, nodes.end());
    }
  }
  std::stable_sort(chains->begin(), chains->end(),
                   [&](const SkeletonChain& a, const SkeletonChain& b) {
                     return (a.nodes.front() - ref).norm() < (b.nodes.front() - ref).norm();
                   });
}

}  // namespace

absl::StatusOr<std::vector<SkeletonChain>> SkeletonStart(const Mesh& mesh,
                                                         const std::vector<int32_t>& faces,
                                                         const SkeletonStartOptions& options,
                                                         const RunContext& context) {
  BLENDSEG_RETURN_IF_ERROR(ValidateOptions(options));
  BLENDSEG_ASSIGN_OR_RETURN(std::vector<Piece> pieces, BuildPieces(mesh, faces));
  std::vector<SkeletonChain> chains;
  for (const Piece& piece : pieces) {
    BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
    const PieceShape shape = EstimateShape(piece);
    const double offset = options.offset_fraction * std::min(shape.radius, kWidthCap * shape.width);
    const Shell shell = CloseShell(piece, shape, offset);
    BLENDSEG_ASSIGN_OR_RETURN(Graph graph, Contract(shell, piece, shape.width, options, context));
    PruneSpurs(&graph, options.spur_length * shape.width);
    std::vector<SkeletonChain> piece_chains =
        Chains(graph, options.angle_window * shape.width, options.split_angle_deg * kPi / 180,
               options.spur_length * shape.width);
    Canonicalize(piece, &piece_chains);
    for (SkeletonChain& chain : piece_chains) chains.push_back(std::move(chain));
  }
  return chains;
}

}  // namespace blendseg
