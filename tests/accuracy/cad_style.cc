// cad_style.cc: raw-CAD-style stand-ins for the iso ground-truth meshes.
//
//   blendseg-cad-style IN.ply OUT.ply (--faces N | --ratio R) [--deflection D]
//                      [--max-angle A] [--no-delaunay]
//
// The ground truth in ../shared/data/gt has only `iso` meshes (isotropic,
// ~40k faces), but the meshes we are scored on are raw OCCT tessellations:
// long slivers on planes, a few triangles across a fillet, a few hundred to a
// few thousand faces. Every iso vertex lies on its exact B-rep face, edge or
// vertex and every face carries its B-rep face id (`int patch`), so a coarse
// mesh built from iso vertices only, each face inside one patch, is still on
// the exact surface, and the same GT json scores it.
//
// Stage 1, the skeleton (CGAL Surface_mesh_simplification::edge_collapse, run
// until no collapse is admissible):
//  - The new position is always one of the two endpoints, so every vertex
//    stays an input vertex.
//  - A patch border (an edge between faces of different patches) is never
//    collapsed across. A border vertex never moves off its border: an
//    interior vertex collapses into a border neighbour, never the reverse; an
//    edge whose endpoints are both on borders but which is not a border edge
//    is refused. Corners (border valence != 2: B-rep vertices) never move.
//  - A border edge may be collapsed along its border (removing a non-corner
//    endpoint) while every input border vertex the new segment replaces stays
//    within --deflection of it (OCCT's chord deflection; default 0.1 mm, its
//    usual linear deflection): straight borders become one segment per B-rep
//    edge, curved ones a deflection-bounded polyline.
//  - A collapse is refused if a resulting face has a corner angle below
//    0.057 degrees (degenerate) or if its normal differs by more than
//    --max-angle (default 20 degrees) from the input surface normal of its
//    patch at any of its corners (a bound on the angular span of a face,
//    like OCCT's angular deflection; it never accumulates because it compares
//    with the input, and it also rules out flips). The surface normal at a
//    vertex is the angle-weighted mean of its input faces in that patch; at a
//    border vertex of a small fillet it leans towards the patch interior by
//    about a third of an input face's angular span.
//  - Cost, cheapest first: for an interior collapse the deviation it causes,
//    i.e. the largest distance from the input vertices removed so far in the
//    star (each face holds the ones nearest to it) to the new faces; for a
//    border collapse its chord deviation. Plus a 1e-12 * length^2 tie-break.
//    Planes and straight borders cost nothing and empty completely; the
//    result is the coarsest CAD-like mesh the bounds allow (rounded_block:
//    356 faces, planes as 2 triangles, fillets as strips across).
// Collapsing only down to the target instead stalls half-way: a straight
// border keeps its nodes (and the plane beside it fans out from them) until
// the curved patch on its other side is coarse, which the cost order leaves
// for last.
//
// Stage 2, refinement to N faces (--faces N, or --ratio R of the input
// count): while below N, the removed input vertex farthest from the mesh
// goes back: an interior vertex into the face holding it (or the face
// across, or onto the nearest edge inside the patch), a border vertex onto
// its border edge; border candidates count 1.25 times their distance, so
// edges refine first as a CAD mesher refines an edge before a face. Then
// edges around it are flipped while a flip lowers the largest distance of the
// two faces' points. New faces must be admissible as above, with 1.5 times
// the angle bound (skeleton faces sit at the bound and their parts lean a
// little more). Planes and straight edges have nothing to put back and stay
// as they are. If the skeleton already has more than N faces (many curved
// borders, e.g. the flange at 0.1 mm), it is the output; if every vertex
// that matters is back before N (a mostly planar part), refinement stops
// there. The output says whether the target was reached.
//
// Last, planar patches are flipped to a Delaunay triangulation of their
// nodes (OCCT meshes a plane as a Delaunay triangulation of its boundary
// nodes; collapses leave fans). --no-delaunay keeps the fans.
//
// The input must have the GT layout: binary_little_endian, `vertex` float
// x,y,z, `face` `list uchar int vertex_indices` and `int patch`, one closed
// oriented manifold. OUT.ply is written in the same layout.
//
// Before writing, the result is checked: closed edge-manifold and vertex-
// manifold, consistently oriented (every directed edge once, its opposite
// once), outward (positive volume), every vertex bit-identical to an input
// vertex, every face's corners on its patch in the input, every input patch
// still present. A failed check is an error (exit 1) and nothing is written.
//
// stdout: one json object with the counts and measurements: `skeleton_faces`
// (stage 1), `put_back` (vertices stage 2 returned), `faces`,
// `reached_target` (within 2 faces of N), min-angle shares (faces with min
// angle < 5 degrees: all / planar / curved patches), `dev_max`/`dev_mean`
// (distance of the input vertices, which lie on the exact surface, to the
// output mesh), relative volume and area change, `ms` (wall time).
//
// Exit status: 0 on success, 1 on a runtime error, 2 on a usage error.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <map>
#include <queue>
#include <string>
#include <utility>
#include <vector>

#include <boost/optional.hpp>
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/boost/graph/Euler_operations.h>
#include <CGAL/boost/graph/helpers.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Edge_collapse_visitor_base.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"

namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using Point = Kernel::Point_3;
using Vector = Kernel::Vector_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using VertexIndex = SurfaceMesh::Vertex_index;
using FaceIndex = SurfaceMesh::Face_index;
using HalfedgeIndex = SurfaceMesh::Halfedge_index;
namespace SMS = CGAL::Surface_mesh_simplification;
using Clock = std::chrono::steady_clock;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDefaultDeflection = 0.1;  // mm; OCCT's customary linear deflection
constexpr double kDefaultMaxAngleDeg = 20;
// sin(0.057 deg): below this a corner angle counts as degenerate. CAD slivers
// on planes go down to about a degree, well above it.
constexpr double kMinCornerSine = 1e-3;
// A patch is planar when all its input face normals agree to 1e-3 rad; the
// GT's float coordinates put ~1e-5 rad of noise on exact planes.
constexpr double kPlanarCos = 0.9999995;
constexpr double kTieBreak = 1e-12;
// Costs up to this share of the bbox diagonal count as exact (the float
// coordinates of points on a plane or a straight edge are off by ~1e-7 of it).
constexpr double kExactCost = 1e-6;
constexpr double kSliverAngleDeg = 5;
// Refinement: the angle bound's factor, and the priority factor of border
// candidates (see the header).
constexpr double kRefineAngleFactor = 1.5;
constexpr double kBorderPreference = 1.25;

int Usage(const std::string& message) {
  if (!message.empty()) std::cerr << "error: " << message << "\n";
  std::cerr << "usage: blendseg-cad-style IN.ply OUT.ply (--faces N | --ratio R)"
               " [--deflection D] [--max-angle A] [--no-delaunay]\n"
               "  --faces N       target face count (N >= 4)\n"
               "  --ratio R       target face count as a share of the input (0 < R < 1)\n"
               "  --deflection D  chord deflection bound of the skeleton's patch borders,\n"
               "                  model units (default "
            << kDefaultDeflection
            << ")\n"
               "  --max-angle A   max angle between a face's normal and the input surface\n"
               "                  normal at its corners, degrees (default "
            << kDefaultMaxAngleDeg
            << ")\n"
               "  --no-delaunay   keep the collapse fans on planes (no Delaunay flips)\n";
  return 2;
}

// A finite number (absl::SimpleAtod also takes inf and nan).
bool ParseDouble(const std::string& s, double* out) {
  return absl::SimpleAtod(s, out) && std::isfinite(*out);
}

std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

// The GT mesh as stored: float positions, triangles and one patch id a face.
struct GtMesh {
  std::vector<std::array<float, 3>> positions;
  std::vector<std::array<int32_t, 3>> faces;
  std::vector<int32_t> patch;
};

// ReadGtPly accepts exactly the GT layout (comments and obj_info allowed);
// anything else is an error naming the offending header line, so a file the
// tool would misread is never half-read.
absl::StatusOr<GtMesh> ReadGtPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::vector<std::string> expected = {"ply",
                                             "format binary_little_endian 1.0",
                                             "element vertex #",
                                             "property float x",
                                             "property float y",
                                             "property float z",
                                             "element face #",
                                             "property list uchar int vertex_indices",
                                             "property int patch",
                                             "end_header"};
  std::size_t pos = 0;
  std::size_t next_expected = 0;
  std::array<std::size_t, 2> counts = {0, 0};
  std::size_t count_index = 0;
  while (next_expected < expected.size()) {
    const std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos)
      return absl::InvalidArgumentError(absl::StrCat(path, ": truncated PLY header"));
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.rfind("comment", 0) == 0 || line.rfind("obj_info", 0) == 0) continue;
    const std::string& want = expected[next_expected];
    bool ok = false;
    if (want.back() == '#') {
      const std::string prefix = want.substr(0, want.size() - 1);
      ok =
          line.rfind(prefix, 0) == 0 && absl::SimpleAtoi(line.substr(prefix.size()), &counts[count_index]);
      if (ok) ++count_index;
    } else {
      ok = line == want;
    }
    if (!ok) {
      if (line.size() > 80) line = line.substr(0, 80) + "...";
      return absl::InvalidArgumentError(absl::StrCat(path, ": header line '", line, "', expected '",
                                                     want, "' (only the GT layout is read)"));
    }
    ++next_expected;
  }
  const std::size_t nv = counts[0];
  const std::size_t nf = counts[1];
  constexpr std::size_t kFaceBytes = 1 + 3 * 4 + 4;
  if (bytes.size() - pos < 12 * nv + kFaceBytes * nf) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": ", bytes.size() - pos, " data bytes, need ", 12 * nv + kFaceBytes * nf));
  }
  GtMesh mesh;
  mesh.positions.resize(nv);
  std::memcpy(mesh.positions.data(), bytes.data() + pos, 12 * nv);
  pos += 12 * nv;
  mesh.faces.resize(nf);
  mesh.patch.resize(nf);
  for (std::size_t f = 0; f < nf; ++f, pos += kFaceBytes) {
    if (static_cast<unsigned char>(bytes[pos]) != 3) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": face ", f, " has ", static_cast<int>(bytes[pos]), " corners"));
    }
    std::memcpy(mesh.faces[f].data(), bytes.data() + pos + 1, 12);
    std::memcpy(&mesh.patch[f], bytes.data() + pos + 13, 4);
    for (int32_t v : mesh.faces[f]) {
      if (v < 0 || static_cast<std::size_t>(v) >= nv)
        return absl::InvalidArgumentError(absl::StrCat(path, ": face ", f, " has vertex ", v));
    }
    if (mesh.patch[f] < 0)
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": face ", f, " has patch ", mesh.patch[f]));
  }
  return mesh;
}

Vector UnitOrZero(const Vector& v) {
  const double len = std::sqrt(v.squared_length());
  return len > 0 ? v / len : Vector(0, 0, 0);
}

double CornerAngle(const Point& at, const Point& a, const Point& b) {
  const Vector u = a - at;
  const Vector w = b - at;
  return std::atan2(std::sqrt(CGAL::cross_product(u, w).squared_length()), u * w);
}

// Smallest sine of the three corner angles; 0 for a degenerate triangle.
double MinCornerSine(const Point& p, const Point& q, const Point& r) {
  const double twice_area = std::sqrt(CGAL::cross_product(q - p, r - p).squared_length());
  const double a = std::sqrt((q - p).squared_length());
  const double b = std::sqrt((r - q).squared_length());
  const double c = std::sqrt((p - r).squared_length());
  const double longest_pair = std::max({a * b, b * c, c * a});
  return longest_pair > 0 ? twice_area / longest_pair : 0.0;
}

double MinAngleDeg(const Point& p, const Point& q, const Point& r) {
  return std::min({CornerAngle(p, q, r), CornerAngle(q, r, p), CornerAngle(r, p, q)}) * 180 / kPi;
}

double SquaredDistanceToSegment(const Point& p, const Point& a, const Point& b) {
  const Vector ab = b - a;
  const double len2 = ab.squared_length();
  double t = len2 > 0 ? ((p - a) * ab) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return (p - (a + t * ab)).squared_length();
}

// What the input tells about each vertex, by input vertex index.
struct InputTopology {
  // (patch, unit surface normal of that patch at the vertex), one per patch
  // the vertex touches.
  std::vector<std::vector<std::pair<int32_t, Vector>>> patch_normals;
  std::vector<uint8_t> on_border;
  std::vector<uint8_t> corner;
  // The two border neighbours of a non-corner border vertex, else -1.
  std::vector<std::array<int32_t, 2>> border_neighbours;
  std::vector<uint8_t> planar_patch;  // by patch id
  int32_t num_patches = 0;

  const Vector* Normal(int32_t v, int32_t patch) const {
    for (const auto& [p, n] : patch_normals[static_cast<std::size_t>(v)])
      if (p == patch) return &n;
    return nullptr;
  }
};

InputTopology AnalyseInput(const GtMesh& gt) {
  const std::size_t nv = gt.positions.size();
  InputTopology topo;
  topo.patch_normals.resize(nv);
  topo.on_border.assign(nv, 0);
  topo.corner.assign(nv, 0);
  topo.border_neighbours.assign(nv, {-1, -1});
  for (int32_t p : gt.patch) topo.num_patches = std::max(topo.num_patches, p + 1);

  auto point = [&](int32_t v) {
    const auto& c = gt.positions[static_cast<std::size_t>(v)];
    return Point(c[0], c[1], c[2]);
  };
  // Angle-weighted normals per (vertex, patch); patch planarity from the
  // spread of face normals around the patch's mean normal.
  std::vector<Vector> patch_mean(static_cast<std::size_t>(topo.num_patches), Vector(0, 0, 0));
  std::vector<Vector> face_normal(gt.faces.size());
  for (std::size_t f = 0; f < gt.faces.size(); ++f) {
    const auto& t = gt.faces[f];
    const Point p[3] = {point(t[0]), point(t[1]), point(t[2])};
    const Vector cross = CGAL::cross_product(p[1] - p[0], p[2] - p[0]);
    face_normal[f] = UnitOrZero(cross);
    patch_mean[static_cast<std::size_t>(gt.patch[f])] =
        patch_mean[static_cast<std::size_t>(gt.patch[f])] + cross;
    for (int c = 0; c < 3; ++c) {
      const double w = CornerAngle(p[c], p[(c + 1) % 3], p[(c + 2) % 3]);
      auto& list = topo.patch_normals[static_cast<std::size_t>(t[c])];
      auto it = std::find_if(list.begin(), list.end(),
                             [&](const auto& e) { return e.first == gt.patch[f]; });
      if (it == list.end()) {
        list.emplace_back(gt.patch[f], w * face_normal[f]);
      } else {
        it->second = it->second + w * face_normal[f];
      }
    }
  }
  for (auto& list : topo.patch_normals)
    for (auto& entry : list) entry.second = UnitOrZero(entry.second);
  topo.planar_patch.assign(static_cast<std::size_t>(topo.num_patches), 1);
  for (auto& m : patch_mean) m = UnitOrZero(m);
  for (std::size_t f = 0; f < gt.faces.size(); ++f) {
    const auto p = static_cast<std::size_t>(gt.patch[f]);
    if (face_normal[f] * patch_mean[p] < kPlanarCos) topo.planar_patch[p] = 0;
  }

  // Border edges: the two faces on an undirected edge carry different ids.
  std::map<std::pair<int32_t, int32_t>, std::vector<int32_t>> edge_patches;
  for (std::size_t f = 0; f < gt.faces.size(); ++f) {
    const auto& t = gt.faces[f];
    for (int c = 0; c < 3; ++c) {
      const int32_t a = t[c];
      const int32_t b = t[(c + 1) % 3];
      edge_patches[{std::min(a, b), std::max(a, b)}].push_back(gt.patch[f]);
    }
  }
  std::vector<std::vector<int32_t>> border_adjacent(nv);
  for (const auto& [edge, patches] : edge_patches) {
    const bool border = patches.size() != 2 || patches[0] != patches[1];
    if (!border) continue;
    border_adjacent[static_cast<std::size_t>(edge.first)].push_back(edge.second);
    border_adjacent[static_cast<std::size_t>(edge.second)].push_back(edge.first);
  }
  for (std::size_t v = 0; v < nv; ++v) {
    const auto& adj = border_adjacent[v];
    if (adj.empty()) continue;
    topo.on_border[v] = 1;
    if (adj.size() == 2) {
      topo.border_neighbours[v] = {adj[0], adj[1]};
    } else {
      topo.corner[v] = 1;
    }
  }
  return topo;
}

struct Options {
  std::size_t target_faces = 0;
  double deflection = kDefaultDeflection;
  double max_angle_deg = kDefaultMaxAngleDeg;
  bool delaunay = true;
};

// What both stages keep on the mesh.
struct Tracking {
  SurfaceMesh::Property_map<VertexIndex, int32_t> input_index;  // the input vertex it is
  // Interior and border input vertices no longer in the mesh, each held
  // by the face nearest to it (see CadDecimation).
  SurfaceMesh::Property_map<FaceIndex, std::vector<int32_t>> represented;
  SurfaceMesh::Property_map<FaceIndex, int32_t> patch;
  std::vector<uint8_t> alive;  // by input vertex: in the mesh
};

// A face a stage would create: the mesh face it becomes and its triangle.
struct NewFace {
  FaceIndex face;
  int32_t patch = -1;
  Kernel::Triangle_3 triangle;
};

// The rules every created face must meet, and the nearest-face rule.
class FaceRules {
 public:
  FaceRules(const GtMesh& gt, const InputTopology& topo, double max_angle_deg, double factor)
      : gt_(gt),
        topo_(topo),
        cos_max_angle_(std::cos(std::min(max_angle_deg * factor, 89.0) * kPi / 180)) {}

  Point InputPoint(int32_t v) const {
    const auto& c = gt_.positions[static_cast<std::size_t>(v)];
    return Point(c[0], c[1], c[2]);
  }

  // Face (a, b, c) of input vertices in `patch`: not degenerate, every
  // corner on the patch, its normal within the angle bound of the patch's
  // input surface normal at each corner (which also rules out flips).
  bool Admissible(int32_t a, int32_t b, int32_t c, int32_t patch) const {
    const Point p[3] = {InputPoint(a), InputPoint(b), InputPoint(c)};
    if (MinCornerSine(p[0], p[1], p[2]) < kMinCornerSine) return false;
    const Vector normal = UnitOrZero(CGAL::cross_product(p[1] - p[0], p[2] - p[0]));
    for (int32_t v : {a, b, c}) {
      const Vector* surface = topo_.Normal(v, patch);
      if (surface == nullptr || normal * *surface < cos_max_angle_) return false;
    }
    return true;
  }

  // Index in `faces` of the face nearest to input vertex `point`, among the
  // faces of a patch the point lies on if there are any; *d2 = its squared
  // distance. With `enough` >= 0, may stop at the first face within it.
  std::size_t Nearest(int32_t point, const std::vector<NewFace>& faces, double* d2,
                      double enough = -1) const {
    const Point q = InputPoint(point);
    double best = std::numeric_limits<double>::infinity();
    std::size_t best_index = 0;
    for (int own = 1; own >= 0 && !std::isfinite(best); --own) {
      for (std::size_t i = 0; i < faces.size(); ++i) {
        if (own && topo_.Normal(point, faces[i].patch) == nullptr) continue;
        const double d = CGAL::squared_distance(q, faces[i].triangle);
        if (d < best) {
          best = d;
          best_index = i;
          if (best <= enough) break;
        }
      }
    }
    *d2 = best;
    return best_index;
  }

  const InputTopology& topo() const { return topo_; }

 private:
  const GtMesh& gt_;
  const InputTopology& topo_;
  const double cos_max_angle_;
};

// Walks the input border from the removed border vertex `start` both ways
// to the first vertices still in the mesh; returns them (or -1 where the
// walk fails) and, in `between`, the removed vertices from ends[0] to
// ends[1] in order, `start` included.
std::array<int32_t, 2> WalkBorder(const InputTopology& topo, const std::vector<uint8_t>& alive,
                                  int32_t start, std::vector<int32_t>* between) {
  std::array<int32_t, 2> ends = {-1, -1};
  std::array<std::vector<int32_t>, 2> sides;
  const auto& first = topo.border_neighbours[static_cast<std::size_t>(start)];
  if (first[0] < 0) return ends;  // a corner: not on one border
  for (std::size_t side = 0; side < 2; ++side) {
    int32_t prev = start;
    int32_t cur = first[side];
    for (std::size_t steps = 0;
         cur >= 0 && steps < alive.size() && !alive[static_cast<std::size_t>(cur)]; ++steps) {
      sides[side].push_back(cur);
      const auto& nb = topo.border_neighbours[static_cast<std::size_t>(cur)];
      const int32_t next = nb[0] == prev ? nb[1] : nb[0];
      prev = cur;
      cur = next;
    }
    if (cur >= 0 && alive[static_cast<std::size_t>(cur)]) ends[side] = cur;
  }
  between->assign(sides[0].rbegin(), sides[0].rend());
  between->push_back(start);
  between->insert(between->end(), sides[1].begin(), sides[1].end());
  return ends;
}

// Stage 1, the skeleton: every admissible collapse, cheapest first (the
// rules and costs of the header), down to the coarsest mesh they allow.
// Shared by the placement, cost and visitor policies (CGAL copies those, so
// they hold a pointer to this).
//
// Error tracking: each face holds the input vertices that collapses removed
// from its area. A collapse hands the points of the removed vertex's star,
// and the removed vertex itself, to the nearest new star face; its cost is
// the largest such distance (a one-sided Hausdorff distance from the input
// vertices to the new faces), so errors never accumulate unseen.
class CadDecimation {
 public:
  CadDecimation(SurfaceMesh* mesh, Tracking* tracking, const FaceRules& rules,
                const Options& options)
      : mesh_(*mesh),
        tracking_(*tracking),
        rules_(rules),
        topo_(rules.topo()),
        deflection_(options.deflection) {}

  template <typename Profile>
  boost::optional<Point> Placement(const Profile& profile) const {
    const VertexIndex v0 = profile.v0();
    const VertexIndex v1 = profile.v1();
    const auto i0 = static_cast<std::size_t>(tracking_.input_index[v0]);
    const auto i1 = static_cast<std::size_t>(tracking_.input_index[v1]);
    const bool border0 = topo_.on_border[i0] != 0;
    const bool border1 = topo_.on_border[i1] != 0;
    const bool border_edge = IsBorderEdge(profile.v0_v1());
    // Candidates as (removed, kept).
    std::array<std::pair<VertexIndex, VertexIndex>, 2> candidates;
    std::size_t n = 0;
    if (!border0 && !border1) {
      candidates[n++] = {v0, v1};
      candidates[n++] = {v1, v0};
    } else if (border0 != border1) {
      candidates[n++] = border0 ? std::make_pair(v1, v0) : std::make_pair(v0, v1);
    } else {
      if (!border_edge) return boost::none;
      if (!topo_.corner[i0]) candidates[n++] = {v0, v1};
      if (!topo_.corner[i1]) candidates[n++] = {v1, v0};
    }
    double best_cost = std::numeric_limits<double>::infinity();
    boost::optional<Point> best;
    for (std::size_t k = 0; k < n; ++k) {
      const auto [removed, kept] = candidates[k];
      const boost::optional<double> cost = Evaluate(removed, kept, border_edge, nullptr);
      if (cost && *cost < best_cost) {
        best_cost = *cost;
        best = mesh_.point(kept);
        last_ = {removed, kept, *cost};
      }
    }
    return best;
  }

  // CGAL asks for the cost of the placement it just got; it was computed
  // there, so this only recomputes when asked out of turn.
  template <typename Profile>
  boost::optional<double> Cost(const Profile& profile,
                               const boost::optional<Point>& placement) const {
    if (!placement) return boost::none;
    const bool keep_v0 = *placement == profile.p0();
    const VertexIndex kept = keep_v0 ? profile.v0() : profile.v1();
    const VertexIndex removed = keep_v0 ? profile.v1() : profile.v0();
    if (last_.removed == removed && last_.kept == kept) return last_.cost;
    return Evaluate(removed, kept, IsBorderEdge(profile.v0_v1()), nullptr);
  }

  template <typename Profile>
  void OnCollapsing(const Profile& profile, const boost::optional<Point>& placement) {
    const bool keep_v0 = placement && *placement == profile.p0();
    const VertexIndex kept = keep_v0 ? profile.v0() : profile.v1();
    const VertexIndex removed = keep_v0 ? profile.v1() : profile.v0();
    pending_kept_ = tracking_.input_index[kept];
    pending_removed_ = tracking_.input_index[removed];
    pending_.clear();
    Evaluate(removed, kept, IsBorderEdge(profile.v0_v1()), &pending_);
    // The star's faces give their points up: the survivors get theirs back
    // below, the two deleted faces are gone.
    for (HalfedgeIndex hr : mesh_.halfedges_around_target(mesh_.halfedge(removed)))
      std::vector<int32_t>().swap(tracking_.represented[mesh_.face(hr)]);
  }

  void OnCollapsed(VertexIndex kept) {
    tracking_.input_index[kept] = pending_kept_;
    tracking_.alive[static_cast<std::size_t>(pending_removed_)] = 0;
    for (auto& [face, points] : pending_) tracking_.represented[face] = std::move(points);
    last_ = {};
  }

 private:
  struct LastEvaluation {
    VertexIndex removed;
    VertexIndex kept;
    double cost = 0;
  };

  bool IsBorderEdge(HalfedgeIndex h) const {
    return tracking_.patch[mesh_.face(h)] != tracking_.patch[mesh_.face(mesh_.opposite(h))];
  }

  // Checks collapsing `removed` into `kept` and returns its cost, or none if
  // a rule forbids it: the faces around `removed` that survive, with
  // `removed` replaced by `kept`, must be admissible, and a border collapse
  // must keep its chord within the deflection. With `assignment`, also says
  // which new face takes which point.
  boost::optional<double> Evaluate(
      VertexIndex removed, VertexIndex kept, bool border_edge,
      std::vector<std::pair<FaceIndex, std::vector<int32_t>>>* assignment) const {
    std::vector<NewFace>& new_faces = scratch_faces_;
    new_faces.clear();
    bool all_planar = true;
    for (HalfedgeIndex h : mesh_.halfedges_around_target(mesh_.halfedge(removed))) {
      const FaceIndex f = mesh_.face(h);
      if (f == SurfaceMesh::null_face()) return boost::none;  // open mesh: not ours to judge
      const int32_t patch = tracking_.patch[f];
      all_planar = all_planar && topo_.planar_patch[static_cast<std::size_t>(patch)];
      std::array<VertexIndex, 3> corners;
      std::size_t c = 0;
      for (VertexIndex v : mesh_.vertices_around_face(h)) corners[c++] = v == removed ? kept : v;
      if (std::count(corners.begin(), corners.end(), kept) == 2)
        continue;  // one of the two faces the collapse deletes
      const int32_t a = tracking_.input_index[corners[0]];
      const int32_t b = tracking_.input_index[corners[1]];
      const int32_t d = tracking_.input_index[corners[2]];
      if (!rules_.Admissible(a, b, d, patch)) return boost::none;
      new_faces.push_back(
          {f, patch,
           Kernel::Triangle_3(rules_.InputPoint(a), rules_.InputPoint(b), rules_.InputPoint(d))});
    }
    if (new_faces.empty()) return boost::none;
    if (border_edge) {
      // A border collapse is the discretisation of a B-rep edge, as a CAD
      // mesher does it first: its cost is its chord deviation only.
      const boost::optional<double> chord = BorderChordDeviation(removed, kept);
      if (!chord || *chord > deflection_) return boost::none;
      if (assignment == nullptr) return *chord + TieBreak(removed, kept);
    } else if (all_planar && assignment == nullptr) {
      // Inside a plane the star keeps its area and plane: nothing moves off it.
      return TieBreak(removed, kept);
    }

    double max_d2 = 0;
    if (assignment != nullptr) {
      assignment->clear();
      for (const NewFace& nf : new_faces) assignment->emplace_back(nf.face, std::vector<int32_t>());
    }
    auto place = [&](int32_t point) {
      double d2 = 0;
      // Only the largest nearest distance counts for the cost.
      const std::size_t i = rules_.Nearest(point, new_faces, &d2, assignment ? -1.0 : max_d2);
      max_d2 = std::max(max_d2, d2);
      if (assignment != nullptr) (*assignment)[i].second.push_back(point);
    };
    place(tracking_.input_index[removed]);
    for (HalfedgeIndex h : mesh_.halfedges_around_target(mesh_.halfedge(removed)))
      for (int32_t point : tracking_.represented[mesh_.face(h)]) place(point);
    return std::sqrt(max_d2) + TieBreak(removed, kept);
  }

  double TieBreak(VertexIndex a, VertexIndex b) const {
    return kTieBreak * CGAL::squared_distance(mesh_.point(a), mesh_.point(b));
  }

  // Collapsing border edge removed->kept replaces the border polyline
  // other..removed..kept by the segment other-kept: the largest distance of
  // the input border vertices in between from that segment; none if the
  // collapse would break the border.
  boost::optional<double> BorderChordDeviation(VertexIndex removed, VertexIndex kept) const {
    const int32_t k = tracking_.input_index[kept];
    std::vector<int32_t>& between = scratch_points_;
    const std::array<int32_t, 2> ends =
        WalkBorder(topo_, tracking_.alive, tracking_.input_index[removed], &between);
    int32_t other = -1;
    if (ends[0] == k && ends[1] != k) other = ends[1];
    if (ends[1] == k && ends[0] != k) other = ends[0];
    if (other < 0) return boost::none;  // a border loop down to two vertices, or inconsistent
    const Point a = rules_.InputPoint(k);
    const Point b = rules_.InputPoint(other);
    double max_d2 = 0;
    for (int32_t v : between)
      max_d2 = std::max(max_d2, SquaredDistanceToSegment(rules_.InputPoint(v), a, b));
    return std::sqrt(max_d2);
  }

  SurfaceMesh& mesh_;
  Tracking& tracking_;
  const FaceRules& rules_;
  const InputTopology& topo_;
  const double deflection_;
  int32_t pending_kept_ = -1;
  int32_t pending_removed_ = -1;
  std::vector<std::pair<FaceIndex, std::vector<int32_t>>> pending_;
  mutable LastEvaluation last_;
  // Reused buffers; the policies run on one thread.
  mutable std::vector<NewFace> scratch_faces_;
  mutable std::vector<int32_t> scratch_points_;
};

struct CadPlacement {
  const CadDecimation* decimation;
  template <typename Profile>
  boost::optional<Point> operator()(const Profile& profile) const {
    return decimation->Placement(profile);
  }
};

struct CadCost {
  const CadDecimation* decimation;
  template <typename Profile>
  boost::optional<double> operator()(const Profile& profile,
                                     const boost::optional<Point>& placement) const {
    return decimation->Cost(profile, placement);
  }
};

struct CadVisitor : SMS::Edge_collapse_visitor_base<SurfaceMesh> {
  CadDecimation* decimation;
  explicit CadVisitor(CadDecimation* d) : decimation(d) {}
  void OnCollapsing(const Profile& profile, const boost::optional<Point>& placement) {
    decimation->OnCollapsing(profile, placement);
  }
  void OnCollapsed(const Profile&, const vertex_descriptor& kept) { decimation->OnCollapsed(kept); }
};

struct NeverStop {
  template <typename Profile>
  bool operator()(const double&, const Profile&, std::size_t, std::size_t) const {
    return false;
  }
};

// Stage 2: greedy refinement of the skeleton up to the target (see the
// header). Only input vertices come back, each inside its own patch or on
// its own border, so the output checks hold as for the skeleton; planes and
// straight edges have nothing to put back and stay as they are. A vertex
// that cannot go back (no admissible split) waits until its face or edge
// changes.
class CadRefinement {
 public:
  CadRefinement(SurfaceMesh* mesh, Tracking* tracking, const FaceRules& rules, double exact_cost)
      : mesh_(*mesh),
        tracking_(*tracking),
        rules_(rules),
        topo_(rules.topo()),
        exact_cost_(exact_cost),
        blocked_(tracking->alive.size(), 0) {
    stamp_ = mesh_.add_property_map<FaceIndex, uint32_t>("f:stamp", 0).first;
  }

  // Returns the number of vertices put back.
  std::size_t Run(std::size_t target_faces) {
    // Border vertices come back through their border runs only.
    for (FaceIndex f : mesh_.faces()) {
      auto& points = tracking_.represented[f];
      points.erase(std::remove_if(points.begin(), points.end(),
                                  [&](int32_t v) {
                                    return topo_.on_border[static_cast<std::size_t>(v)] != 0;
                                  }),
                   points.end());
    }
    CollectBorderRuns();
    for (FaceIndex f : mesh_.faces()) PushFace(f);
    for (const auto& [key, run] : runs_) PushRun(key);
    std::size_t inserted = 0;
    while (mesh_.number_of_faces() < target_faces && !queue_.empty()) {
      const Candidate c = queue_.top();
      queue_.pop();
      if (c.border) {
        auto it = runs_.find(c.edge);
        if (it == runs_.end() || it->second.stamp != c.stamp) continue;
      } else if (stamp_[c.face] != c.stamp) {
        continue;
      }
      if (c.deviation <= exact_cost_) break;  // nothing left worth a vertex
      const bool done = c.border ? SplitBorder(c.edge, c.point) : InsertInterior(c.face, c.point);
      if (done) {
        ++inserted;
        continue;
      }
      blocked_[static_cast<std::size_t>(c.point)] = 1;
      if (c.border) {
        PushRun(c.edge);
      } else {
        PushFace(c.face);
      }
    }
    return inserted;
  }

 private:
  using EdgeKey = std::pair<uint32_t, uint32_t>;  // sorted vertex indices
  struct Candidate {
    double deviation = 0;
    bool border = false;
    FaceIndex face;
    EdgeKey edge;
    uint32_t stamp = 0;
    int32_t point = -1;
    bool operator<(const Candidate& o) const { return deviation < o.deviation; }
  };
  // Removed input vertices of one border edge, ordered from key.first.
  struct BorderRun {
    std::vector<int32_t> points;
    uint32_t stamp = 0;
  };

  static EdgeKey Key(VertexIndex a, VertexIndex b) {
    return {std::min(a.idx(), b.idx()), std::max(a.idx(), b.idx())};
  }

  bool IsBorderEdge(HalfedgeIndex h) const {
    return tracking_.patch[mesh_.face(h)] != tracking_.patch[mesh_.face(mesh_.opposite(h))];
  }

  int32_t Input(VertexIndex v) const { return tracking_.input_index[v]; }

  void CollectBorderRuns() {
    std::vector<VertexIndex> handle(tracking_.alive.size());
    for (VertexIndex v : mesh_.vertices()) handle[static_cast<std::size_t>(Input(v))] = v;
    std::vector<uint8_t> seen(tracking_.alive.size(), 0);
    std::vector<int32_t> between;
    for (std::size_t v = 0; v < tracking_.alive.size(); ++v) {
      if (tracking_.alive[v] || !topo_.on_border[v] || topo_.corner[v] || seen[v]) continue;
      const auto ends = WalkBorder(topo_, tracking_.alive, static_cast<int32_t>(v), &between);
      for (int32_t b : between) seen[static_cast<std::size_t>(b)] = 1;
      if (ends[0] < 0 || ends[1] < 0) continue;  // cannot happen on a closed border
      SetRun(handle[static_cast<std::size_t>(ends[0])], handle[static_cast<std::size_t>(ends[1])],
             std::move(between));
      between = {};
    }
  }

  // Stores `points`, ordered from `from` to `to`, as the run of edge from-to.
  void SetRun(VertexIndex from, VertexIndex to, std::vector<int32_t> points) {
    const EdgeKey key = Key(from, to);
    if (from.idx() != key.first) std::reverse(points.begin(), points.end());
    BorderRun& run = runs_[key];
    run.points = std::move(points);
    run.stamp = ++run_stamps_;  // unique, so a recreated key never revives old entries
  }

  void PushRun(const EdgeKey& key) {
    const BorderRun& run = runs_.at(key);
    const Point a = mesh_.point(VertexIndex(key.first));
    const Point b = mesh_.point(VertexIndex(key.second));
    Candidate c;
    c.border = true;
    c.edge = key;
    c.stamp = run.stamp;
    for (int32_t v : run.points) {
      if (blocked_[static_cast<std::size_t>(v)]) continue;
      const double d = std::sqrt(SquaredDistanceToSegment(rules_.InputPoint(v), a, b));
      if (c.point < 0 || d > c.deviation) {
        c.deviation = d;
        c.point = v;
      }
    }
    // Edges first among near-equal errors (see the header).
    c.deviation *= kBorderPreference;
    if (c.point >= 0) queue_.push(c);
  }

  Kernel::Triangle_3 Triangle(FaceIndex f) const {
    const HalfedgeIndex h = mesh_.halfedge(f);
    return Kernel::Triangle_3(mesh_.point(mesh_.source(h)), mesh_.point(mesh_.target(h)),
                              mesh_.point(mesh_.target(mesh_.next(h))));
  }

  void PushFace(FaceIndex f) {
    Candidate c;
    c.face = f;
    c.stamp = ++stamp_[f];
    const Kernel::Triangle_3 t = Triangle(f);
    for (int32_t v : tracking_.represented[f]) {
      if (blocked_[static_cast<std::size_t>(v)]) continue;
      const double d = std::sqrt(CGAL::squared_distance(rules_.InputPoint(v), t));
      if (c.point < 0 || d > c.deviation) {
        c.deviation = d;
        c.point = v;
      }
    }
    if (c.point >= 0) queue_.push(c);
  }

  NewFace Describe(FaceIndex f) const { return {f, tracking_.patch[f], Triangle(f)}; }

  // Hands `points` to the nearest of `faces` and requeues those faces.
  void Reassign(const std::vector<int32_t>& points, const std::vector<FaceIndex>& faces) {
    std::vector<NewFace> described;
    for (FaceIndex f : faces) {
      described.push_back(Describe(f));
      tracking_.represented[f].clear();
    }
    for (int32_t p : points) {
      double d2 = 0;
      tracking_.represented[faces[rules_.Nearest(p, described, &d2)]].push_back(p);
      blocked_[static_cast<std::size_t>(p)] = 0;  // its surroundings changed: worth a new try
    }
  }

  void MakeVertex(VertexIndex v, int32_t input) {
    mesh_.point(v) = rules_.InputPoint(input);
    tracking_.input_index[v] = input;
    tracking_.alive[static_cast<std::size_t>(input)] = 1;
  }

  // Splits the edge of halfedge h (x->y, faces f = (x, y, z) and
  // g = (y, x, w)) at input vertex q: faces (x,q,z), (q,y,z), (y,q,w),
  // (q,x,w), each keeping its side's patch. Returns the new vertex, or
  // null if a new face would not be admissible.
  VertexIndex SplitEdge(HalfedgeIndex h, int32_t q, std::vector<FaceIndex>* faces,
                        std::vector<int32_t>* points) {
    const HalfedgeIndex o = mesh_.opposite(h);
    const FaceIndex f = mesh_.face(h);
    const FaceIndex g = mesh_.face(o);
    const int32_t pf = tracking_.patch[f];
    const int32_t pg = tracking_.patch[g];
    const int32_t x = Input(mesh_.source(h));
    const int32_t y = Input(mesh_.target(h));
    const int32_t z = Input(mesh_.target(mesh_.next(h)));
    const int32_t w = Input(mesh_.target(mesh_.next(o)));
    if (!rules_.Admissible(x, q, z, pf) || !rules_.Admissible(q, y, z, pf) ||
        !rules_.Admissible(y, q, w, pg) || !rules_.Admissible(q, x, w, pg))
      return SurfaceMesh::null_vertex();
    for (FaceIndex old : {f, g})
      for (int32_t p : tracking_.represented[old]) points->push_back(p);
    const HalfedgeIndex hnew = CGAL::Euler::split_edge(h, mesh_);  // x->v, then h: v->y
    const VertexIndex v = mesh_.target(hnew);
    MakeVertex(v, q);
    const HalfedgeIndex hf = CGAL::Euler::split_face(hnew, mesh_.next(h), mesh_);  // v->z
    const HalfedgeIndex hg = CGAL::Euler::split_face(
        mesh_.opposite(h), mesh_.next(mesh_.opposite(hnew)), mesh_);  // v->w
    for (HalfedgeIndex e : {hf, mesh_.opposite(hf)}) {
      tracking_.patch[mesh_.face(e)] = pf;
      faces->push_back(mesh_.face(e));
    }
    for (HalfedgeIndex e : {hg, mesh_.opposite(hg)}) {
      tracking_.patch[mesh_.face(e)] = pg;
      faces->push_back(mesh_.face(e));
    }
    return v;
  }

  bool CentreAdmissible(FaceIndex f, int32_t q) const {
    for (HalfedgeIndex e : mesh_.halfedges_around_face(mesh_.halfedge(f)))
      if (!rules_.Admissible(Input(mesh_.source(e)), Input(mesh_.target(e)), q, tracking_.patch[f]))
        return false;
    return true;
  }

  // Puts interior point q (held by face f) back: into f or, when q lies
  // past one of f's edges, into the face across it; else onto the edge
  // nearest to it, if that edge is inside the patch.
  bool InsertInterior(FaceIndex f, int32_t q) {
    const int32_t patch = tracking_.patch[f];
    std::vector<FaceIndex> faces;
    std::vector<int32_t> points;
    VertexIndex v = SurfaceMesh::null_vertex();
    FaceIndex host = CentreAdmissible(f, q) ? f : FaceIndex();
    HalfedgeIndex nearest;
    double best = std::numeric_limits<double>::infinity();
    for (HalfedgeIndex e : mesh_.halfedges_around_face(mesh_.halfedge(f))) {
      const double d = SquaredDistanceToSegment(rules_.InputPoint(q), mesh_.point(mesh_.source(e)),
                                                mesh_.point(mesh_.target(e)));
      if (d < best) {
        best = d;
        nearest = e;
      }
      const FaceIndex across = mesh_.face(mesh_.opposite(e));
      if (host == FaceIndex() && tracking_.patch[across] == patch && CentreAdmissible(across, q))
        host = across;
    }
    if (host != FaceIndex()) {
      points = tracking_.represented[host];
      const HalfedgeIndex in = CGAL::Euler::add_center_vertex(mesh_.halfedge(host), mesh_);
      v = mesh_.target(in);
      MakeVertex(v, q);
      for (HalfedgeIndex e : mesh_.halfedges_around_target(mesh_.halfedge(v))) {
        tracking_.patch[mesh_.face(e)] = patch;
        faces.push_back(mesh_.face(e));
      }
    } else {
      if (IsBorderEdge(nearest)) return false;
      v = SplitEdge(nearest, q, &faces, &points);
      if (v == SurfaceMesh::null_vertex()) return false;
    }
    if (std::find(faces.begin(), faces.end(), f) == faces.end()) {
      auto& held = tracking_.represented[f];
      held.erase(std::remove(held.begin(), held.end(), q), held.end());
      faces.push_back(f);  // requeued with the rest; Reassign keeps its other points
      for (int32_t p : held) points.push_back(p);
    }
    points.erase(std::remove(points.begin(), points.end(), q), points.end());
    Settle(v, faces, points);
    return true;
  }

  bool SplitBorder(const EdgeKey& key, int32_t q) {
    const VertexIndex a(key.first);
    const VertexIndex b(key.second);
    const HalfedgeIndex h = mesh_.halfedge(a, b);
    if (h == SurfaceMesh::null_halfedge()) return false;
    std::vector<FaceIndex> faces;
    std::vector<int32_t> points;
    const VertexIndex v = SplitEdge(h, q, &faces, &points);
    if (v == SurfaceMesh::null_vertex()) return false;
    std::vector<int32_t> run = std::move(runs_.at(key).points);
    runs_.erase(key);
    for (int32_t p : run) blocked_[static_cast<std::size_t>(p)] = 0;
    const auto at = std::find(run.begin(), run.end(), q);
    SetRun(a, v, std::vector<int32_t>(run.begin(), at));
    SetRun(v, b, std::vector<int32_t>(at + 1, run.end()));
    PushRun(Key(a, v));
    PushRun(Key(v, b));
    Settle(v, faces, points);
    return true;
  }

  // After putting back vertex v: hand the displaced points to the new faces,
  // flip around v while it lowers the error, requeue what changed.
  void Settle(VertexIndex v, const std::vector<FaceIndex>& faces,
              const std::vector<int32_t>& points) {
    Reassign(points, faces);
    std::vector<FaceIndex> touched = faces;
    std::vector<HalfedgeIndex> pending;
    for (HalfedgeIndex h : mesh_.halfedges_around_target(mesh_.halfedge(v)))
      pending.push_back(mesh_.prev(h));  // the link edge opposite v
    // Each accepted flip lowers the error of its pair; the cap bounds the
    // work per insertion.
    for (int budget = 64; !pending.empty() && budget > 0;) {
      const HalfedgeIndex h = pending.back();
      pending.pop_back();
      if (!FlipLowersError(h)) continue;
      --budget;
      const HalfedgeIndex o = mesh_.opposite(h);
      std::vector<int32_t> pair_points = tracking_.represented[mesh_.face(h)];
      const auto& more = tracking_.represented[mesh_.face(o)];
      pair_points.insert(pair_points.end(), more.begin(), more.end());
      CGAL::Euler::flip_edge(h, mesh_);
      const std::vector<FaceIndex> pair = {mesh_.face(h), mesh_.face(o)};
      Reassign(pair_points, pair);
      touched.insert(touched.end(), pair.begin(), pair.end());
      for (HalfedgeIndex e : {mesh_.next(h), mesh_.prev(h), mesh_.next(o), mesh_.prev(o)})
        pending.push_back(e);
    }
    std::sort(touched.begin(), touched.end());
    touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    for (FaceIndex f : touched) PushFace(f);
  }

  // Edge h = a->b with faces (a, b, c) and (b, a, d) of one curved patch:
  // would (a, d, c), (d, b, c) be admissible and bring the largest distance
  // of the pair's points down?
  bool FlipLowersError(HalfedgeIndex h) const {
    const HalfedgeIndex o = mesh_.opposite(h);
    if (IsBorderEdge(h)) return false;
    const int32_t patch = tracking_.patch[mesh_.face(h)];
    if (topo_.planar_patch[static_cast<std::size_t>(patch)]) return false;
    const VertexIndex va = mesh_.source(h), vb = mesh_.target(h);
    const VertexIndex vc = mesh_.target(mesh_.next(h)), vd = mesh_.target(mesh_.next(o));
    if (vc == vd || mesh_.halfedge(vc, vd) != SurfaceMesh::null_halfedge()) return false;
    const int32_t a = Input(va), b = Input(vb), c = Input(vc), d = Input(vd);
    if (!rules_.Admissible(a, d, c, patch) || !rules_.Admissible(d, b, c, patch)) return false;
    const std::vector<NewFace> now = {Describe(mesh_.face(h)), Describe(mesh_.face(o))};
    const std::vector<NewFace> flipped = {
        {FaceIndex(), patch,
         Kernel::Triangle_3(rules_.InputPoint(a), rules_.InputPoint(d), rules_.InputPoint(c))},
        {FaceIndex(), patch,
         Kernel::Triangle_3(rules_.InputPoint(d), rules_.InputPoint(b), rules_.InputPoint(c))}};
    double err_now = 0, err_flipped = 0;
    for (FaceIndex f : {mesh_.face(h), mesh_.face(o)}) {
      for (int32_t p : tracking_.represented[f]) {
        double d2 = 0;
        rules_.Nearest(p, now, &d2);
        err_now = std::max(err_now, d2);
        rules_.Nearest(p, flipped, &d2);
        err_flipped = std::max(err_flipped, d2);
      }
    }
    // Strictly lower (squared distances; 1e-6 relative against float ties).
    return err_flipped < err_now * (1 - 1e-6);
  }

  SurfaceMesh& mesh_;
  Tracking& tracking_;
  const FaceRules& rules_;
  const InputTopology& topo_;
  const double exact_cost_;
  // By input vertex: could not be put back, until its face or edge changes.
  std::vector<uint8_t> blocked_;
  SurfaceMesh::Property_map<FaceIndex, uint32_t> stamp_;  // invalidates queued entries
  std::map<EdgeKey, BorderRun> runs_;
  uint32_t run_stamps_ = 0;
  std::priority_queue<Candidate> queue_;
};

// Flips edges inside planar patches until their triangulation is Delaunay
// (opposite angles sum to at most pi). Flips keep vertices and patch ids;
// returns the number of flips.
std::size_t DelaunayFlipPlanes(SurfaceMesh* mesh, const InputTopology& topo) {
  auto patch = mesh->property_map<FaceIndex, int32_t>("f:patch").first;
  std::size_t flips = 0;
  // Each pass fixes every non-Delaunay edge it meets; Lawson flips
  // terminate, the cap only guards against float ties cycling.
  for (int pass = 0; pass < 1000; ++pass) {
    std::size_t pass_flips = 0;
    for (SurfaceMesh::Edge_index e : mesh->edges()) {
      const HalfedgeIndex h = mesh->halfedge(e);
      const HalfedgeIndex o = mesh->opposite(h);
      if (mesh->is_border(h) || mesh->is_border(o)) continue;
      const int32_t p = patch[mesh->face(h)];
      if (p != patch[mesh->face(o)] || !topo.planar_patch[static_cast<std::size_t>(p)]) continue;
      const VertexIndex a = mesh->source(h);
      const VertexIndex b = mesh->target(h);
      const VertexIndex c = mesh->target(mesh->next(h));
      const VertexIndex d = mesh->target(mesh->next(o));
      const Point& pa = mesh->point(a);
      const Point& pb = mesh->point(b);
      const Point& pc = mesh->point(c);
      const Point& pd = mesh->point(d);
      if (CornerAngle(pc, pa, pb) + CornerAngle(pd, pb, pa) <= kPi + 1e-9) continue;
      if (mesh->halfedge(c, d) != SurfaceMesh::null_halfedge()) continue;
      // Faces after the flip: (a, d, c) and (d, b, c); both must keep the
      // orientation of the old pair (a convex quad) and not be degenerate.
      const Vector n = CGAL::cross_product(pb - pa, pc - pa);
      const Vector n1 = CGAL::cross_product(pd - pa, pc - pa);
      const Vector n2 = CGAL::cross_product(pb - pd, pc - pd);
      if (n * n1 <= 0 || n * n2 <= 0) continue;
      if (MinCornerSine(pa, pd, pc) < kMinCornerSine || MinCornerSine(pd, pb, pc) < kMinCornerSine)
        continue;
      CGAL::Euler::flip_edge(h, *mesh);
      ++pass_flips;
    }
    flips += pass_flips;
    if (pass_flips == 0) break;
  }
  return flips;
}

// Closed, edge- and vertex-manifold and consistently oriented, checked on the
// plain face list that is written: every directed edge occurs once and its
// opposite once, and each vertex's faces form one fan.
absl::Status CheckClosedOrientedManifold(const std::vector<blendseg::Triangle>& faces,
                                         std::size_t num_vertices) {
  std::map<std::pair<int32_t, int32_t>, int32_t> directed;  // edge -> face
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const std::pair<int32_t, int32_t> e = {faces[f][c], faces[f][(c + 1) % 3]};
      if (!directed.emplace(e, static_cast<int32_t>(f)).second)
        return absl::InternalError(absl::StrCat("directed edge ", e.first, "->", e.second,
                                                " used twice (not oriented or not manifold)"));
    }
  }
  for (const auto& [e, f] : directed) {
    if (directed.count({e.second, e.first}) == 0)
      return absl::InternalError(absl::StrCat("edge ", e.first, "-", e.second, " of face ", f,
                                              " has no opposite (not closed)"));
  }
  // Fan walk: from a face at v, step to the face across the edge leaving v
  // ... until back; the fan must hold all of v's faces.
  std::vector<int32_t> incident(num_vertices, 0);
  std::vector<int32_t> some_face(num_vertices, -1);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (int32_t v : faces[f]) {
      ++incident[static_cast<std::size_t>(v)];
      some_face[static_cast<std::size_t>(v)] = static_cast<int32_t>(f);
    }
  }
  for (std::size_t v = 0; v < num_vertices; ++v) {
    if (incident[v] == 0)
      return absl::InternalError(absl::StrCat("vertex ", v, " is unreferenced"));
    int32_t f = some_face[v];
    int32_t fan = 0;
    do {
      const auto& t = faces[static_cast<std::size_t>(f)];
      const int c = t[0] == static_cast<int32_t>(v) ? 0 : t[1] == static_cast<int32_t>(v) ? 1 : 2;
      const int32_t prev = t[(c + 2) % 3];
      f = directed.at({static_cast<int32_t>(v), prev});  // face with edge v->prev
      ++fan;
    } while (f != some_face[v] && fan <= incident[v]);
    if (fan != incident[v])
      return absl::InternalError(absl::StrCat("vertex ", v, " is not manifold (fan of ", fan,
                                              " of its ", incident[v], " faces)"));
  }
  return absl::OkStatus();
}

double SignedVolume(const std::vector<Point>& p, const std::vector<blendseg::Triangle>& faces) {
  double v = 0;
  for (const auto& t : faces) {
    v +=
        CGAL::scalar_product(p[static_cast<std::size_t>(t[0])] - CGAL::ORIGIN,
                             CGAL::cross_product(p[static_cast<std::size_t>(t[1])] - CGAL::ORIGIN,
                                                 p[static_cast<std::size_t>(t[2])] - CGAL::ORIGIN));
  }
  return v / 6;
}

double Area(const std::vector<Point>& p, const std::vector<blendseg::Triangle>& faces) {
  double a = 0;
  for (const auto& t : faces) {
    a += std::sqrt(
        CGAL::cross_product(p[static_cast<std::size_t>(t[1])] - p[static_cast<std::size_t>(t[0])],
                            p[static_cast<std::size_t>(t[2])] - p[static_cast<std::size_t>(t[0])])
            .squared_length());
  }
  return a / 2;
}

using Primitive = CGAL::AABB_face_graph_triangle_primitive<SurfaceMesh>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  Options options;
  double ratio = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (arg == "--faces") {
      const char* v = value();
      if (v == nullptr || !absl::SimpleAtoi(v, &options.target_faces) || options.target_faces < 4)
        return Usage("--faces needs an integer >= 4");
    } else if (arg == "--ratio") {
      const char* v = value();
      if (v == nullptr || !ParseDouble(v, &ratio) || !(ratio > 0 && ratio < 1))
        return Usage("--ratio needs a number in (0, 1)");
    } else if (arg == "--deflection") {
      const char* v = value();
      if (v == nullptr || !ParseDouble(v, &options.deflection) || !(options.deflection >= 0))
        return Usage("--deflection needs a number >= 0");
    } else if (arg == "--max-angle") {
      const char* v = value();
      if (v == nullptr || !ParseDouble(v, &options.max_angle_deg) ||
          !(options.max_angle_deg > 0 && options.max_angle_deg < 90))
        return Usage("--max-angle needs degrees in (0, 90)");
    } else if (arg == "--no-delaunay") {
      options.delaunay = false;
    } else if (arg == "-h" || arg == "--help") {
      Usage("");
      return 0;
    } else if (!arg.empty() && arg[0] == '-') {
      return Usage("unknown flag " + arg);
    } else {
      positional.push_back(arg);
    }
  }
  if (positional.size() != 2) return Usage("need IN.ply and OUT.ply");
  if ((options.target_faces > 0) == (ratio > 0))
    return Usage("give exactly one of --faces, --ratio");
  const std::string& in_path = positional[0];
  const std::string& out_path = positional[1];
  const Clock::time_point t0 = Clock::now();

  absl::StatusOr<GtMesh> read = ReadGtPly(in_path);
  if (!read.ok()) {
    std::cerr << "error: " << read.status().ToString() << "\n";
    return 1;
  }
  const GtMesh& gt = *read;
  const std::size_t nf_in = gt.faces.size();
  if (ratio > 0)
    options.target_faces = std::max<std::size_t>(
        4, static_cast<std::size_t>(std::lround(ratio * static_cast<double>(nf_in))));
  const InputTopology topo = AnalyseInput(gt);

  SurfaceMesh mesh;
  std::vector<Point> in_points;
  in_points.reserve(gt.positions.size());
  for (const auto& c : gt.positions) {
    in_points.emplace_back(c[0], c[1], c[2]);
    mesh.add_vertex(in_points.back());
  }
  auto patch = mesh.add_property_map<FaceIndex, int32_t>("f:patch", -1).first;
  for (std::size_t f = 0; f < nf_in; ++f) {
    const auto& t = gt.faces[f];
    const FaceIndex fi = mesh.add_face(VertexIndex(static_cast<SurfaceMesh::size_type>(t[0])),
                                       VertexIndex(static_cast<SurfaceMesh::size_type>(t[1])),
                                       VertexIndex(static_cast<SurfaceMesh::size_type>(t[2])));
    if (fi == SurfaceMesh::null_face()) {
      std::cerr << "error: " << in_path << ": face " << f
                << " does not fit a manifold oriented surface\n";
      return 1;
    }
    patch[fi] = gt.patch[f];
  }
  if (!CGAL::is_closed(mesh)) {
    std::cerr << "error: " << in_path << " is not closed\n";
    return 1;
  }

  const CGAL::Bbox_3 box = CGAL::bbox_3(in_points.begin(), in_points.end());
  const double exact_cost =
      kExactCost * std::sqrt(CGAL::squared_distance(Point(box.xmin(), box.ymin(), box.zmin()),
                                                    Point(box.xmax(), box.ymax(), box.zmax())));

  Tracking tracking;
  tracking.input_index = mesh.add_property_map<VertexIndex, int32_t>("v:input", -1).first;
  for (VertexIndex v : mesh.vertices()) tracking.input_index[v] = static_cast<int32_t>(v.idx());
  tracking.represented =
      mesh.add_property_map<FaceIndex, std::vector<int32_t>>("f:represented").first;
  tracking.patch = patch;
  tracking.alive.assign(in_points.size(), 1);
  const FaceRules rules(gt, topo, options.max_angle_deg, 1.0);
  const FaceRules refine_rules(gt, topo, options.max_angle_deg, kRefineAngleFactor);

  // The two stages of the header.
  CadDecimation decimation(&mesh, &tracking, rules, options);
  SMS::edge_collapse(mesh, NeverStop(),
                     CGAL::parameters::get_cost(CadCost{&decimation})
                         .get_placement(CadPlacement{&decimation})
                         .visitor(CadVisitor(&decimation)));
  const std::size_t skeleton_faces = mesh.number_of_faces();
  CadRefinement refinement(&mesh, &tracking, refine_rules, exact_cost);
  const std::size_t put_back = refinement.Run(options.target_faces);
  const std::size_t flips = options.delaunay ? DelaunayFlipPlanes(&mesh, topo) : 0;

  // Compact output in the input's vertex order.
  const auto input_index = tracking.input_index;
  std::vector<VertexIndex> kept_vertices(mesh.vertices().begin(), mesh.vertices().end());
  std::sort(kept_vertices.begin(), kept_vertices.end(),
            [&](VertexIndex a, VertexIndex b) { return input_index[a] < input_index[b]; });
  std::vector<int32_t> out_index(mesh.num_vertices(), -1);  // by index, removed included
  blendseg::Mesh out;
  std::vector<Point> out_points;
  std::vector<int32_t> out_input;  // output vertex -> input vertex
  for (VertexIndex v : kept_vertices) {
    out_index[v.idx()] = static_cast<int32_t>(out_points.size());
    out_points.push_back(mesh.point(v));
    out_input.push_back(input_index[v]);
    out.positions.emplace_back(mesh.point(v).x(), mesh.point(v).y(), mesh.point(v).z());
  }
  std::vector<int32_t> out_patch;
  for (FaceIndex f : mesh.faces()) {
    blendseg::Triangle t;
    std::size_t c = 0;
    for (VertexIndex v : mesh.vertices_around_face(mesh.halfedge(f))) t[c++] = out_index[v.idx()];
    out.faces.push_back(t);
    out_patch.push_back(patch[f]);
  }

  // The checks of the header; any failure means a bug here, so nothing is written.
  std::vector<std::string> failures;
  if (absl::Status s = CheckClosedOrientedManifold(out.faces, out_points.size()); !s.ok())
    failures.push_back(std::string(s.message()));
  {
    std::vector<uint8_t> used(in_points.size(), 0);
    for (std::size_t v = 0; v < out_points.size(); ++v) {
      const int32_t iv = out_input[v];
      if (iv < 0 || used[static_cast<std::size_t>(iv)]++ ||
          !(out_points[v] == in_points[static_cast<std::size_t>(iv)])) {
        failures.push_back(absl::StrCat("output vertex ", v, " is not a distinct input vertex"));
        break;
      }
    }
  }
  std::vector<int32_t> patch_faces(static_cast<std::size_t>(topo.num_patches), 0);
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    ++patch_faces[static_cast<std::size_t>(out_patch[f])];
    for (int32_t v : out.faces[f]) {
      if (topo.Normal(out_input[static_cast<std::size_t>(v)], out_patch[f]) == nullptr) {
        failures.push_back(absl::StrCat("face ", f, " (patch ", out_patch[f],
                                        ") has a corner that was not on that patch"));
        break;
      }
    }
  }
  std::vector<int32_t> in_patch_faces(static_cast<std::size_t>(topo.num_patches), 0);
  for (int32_t p : gt.patch) ++in_patch_faces[static_cast<std::size_t>(p)];
  for (std::size_t p = 0; p < patch_faces.size(); ++p) {
    if (in_patch_faces[p] > 0 && patch_faces[p] == 0)
      failures.push_back(absl::StrCat("patch ", p, " lost all its faces"));
  }
  std::vector<blendseg::Triangle> in_faces(gt.faces.begin(), gt.faces.end());
  const double volume_in = SignedVolume(in_points, in_faces);
  const double volume_out = SignedVolume(out_points, out.faces);
  if (!(volume_out > 0)) failures.push_back("output volume is not positive (inward orientation)");
  if (!failures.empty()) {
    for (const std::string& f : failures) std::cerr << "error: check failed: " << f << "\n";
    return 1;
  }

  // Measurements: min angles, and deviation both ways (output face samples
  // to the input surface; input vertices to the output surface).
  std::size_t slivers = 0, planar_faces = 0, planar_slivers = 0;
  double min_angle = 180;
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    const auto& t = out.faces[f];
    const double a = MinAngleDeg(out_points[static_cast<std::size_t>(t[0])],
                                 out_points[static_cast<std::size_t>(t[1])],
                                 out_points[static_cast<std::size_t>(t[2])]);
    min_angle = std::min(min_angle, a);
    const bool planar = topo.planar_patch[static_cast<std::size_t>(out_patch[f])] != 0;
    planar_faces += planar;
    if (a < kSliverAngleDeg) {
      ++slivers;
      planar_slivers += planar;
    }
  }
  const std::size_t curved_faces = out.faces.size() - planar_faces;
  const std::size_t curved_slivers = slivers - planar_slivers;
  auto share = [](std::size_t part, std::size_t whole) {
    return whole > 0 ? static_cast<double>(part) / static_cast<double>(whole) : 0.0;
  };

  // Input vertices lie on the exact surface, 1.2 mm apart: their distance to
  // the output is its chord error at that sampling. (Distances of the output
  // to the input *mesh* would mix in the input's own chord error, up to
  // 0.17 mm across the r=3 fillets.)
  double dev_max = 0, dev_sum = 0;
  {
    Tree tree(faces(mesh).first, faces(mesh).second, mesh);
    tree.accelerate_distance_queries();
    for (const Point& p : in_points) {
      const double d = std::sqrt(tree.squared_distance(p));
      dev_max = std::max(dev_max, d);
      dev_sum += d;
    }
  }
  const double area_in = Area(in_points, in_faces);
  const double area_out = Area(out_points, out.faces);
  const double total_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();

  blendseg::PlyFaceProperties properties;
  properties.int_properties.emplace_back("patch", out_patch);
  if (absl::Status s = blendseg::WritePlyFile(out_path, out, properties); !s.ok()) {
    std::cerr << "error: " << s.ToString() << "\n";
    return 1;
  }
  std::size_t patches_in = 0;
  for (int32_t c : in_patch_faces) patches_in += c > 0;
  std::cout << "{\"in\": \"" << in_path << "\", \"out\": \"" << out_path
            << "\", \"faces_in\": " << nf_in << ", \"target_faces\": " << options.target_faces
            << ", \"skeleton_faces\": " << skeleton_faces << ", \"put_back\": " << put_back
            << ", \"faces\": " << out.faces.size() << ", \"vertices\": " << out_points.size()
            << ", \"reached_target\": "
            << (out.faces.size() + 2 >= options.target_faces &&
                        out.faces.size() <= options.target_faces + 2
                    ? "true"
                    : "false")
            << ", \"patches\": " << patches_in << ", \"deflection\": " << Num(options.deflection)
            << ", \"max_angle_deg\": " << Num(options.max_angle_deg)
            << ", \"delaunay_flips\": " << flips << ", \"min_angle_deg\": " << Num(min_angle)
            << ", \"lt5deg_share\": " << Num(share(slivers, out.faces.size()))
            << ", \"lt5deg_share_planar\": " << Num(share(planar_slivers, planar_faces))
            << ", \"lt5deg_share_curved\": " << Num(share(curved_slivers, curved_faces))
            << ", \"planar_faces\": " << planar_faces << ", \"curved_faces\": " << curved_faces
            << ", \"dev_max\": " << Num(dev_max)
            << ", \"dev_mean\": " << Num(dev_sum / static_cast<double>(in_points.size()))
            << ", \"volume_rel_change\": " << Num((volume_out - volume_in) / volume_in)
            << ", \"area_rel_change\": " << Num((area_out - area_in) / area_in)
            << ", \"ms\": " << Num(total_ms) << "}\n";
  return 0;
}
