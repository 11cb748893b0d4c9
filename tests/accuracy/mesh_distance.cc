#include "accuracy/mesh_distance.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <string>
#include <unordered_set>
#include <utility>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/distance.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Surface_mesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace blendseg::accuracy {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Triangle3 = Kernel::Triangle_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using TriangleIterator = std::vector<Triangle3>::const_iterator;
using TreePrimitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, TreePrimitive>>;
namespace PMP = CGAL::Polygon_mesh_processing;
using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Point ToPoint(const Eigen::Vector3d& p) { return Point(p.x(), p.y(), p.z()); }

// The faces of positive area (CGAL's closest-point code and the Hausdorff
// subdivision want proper triangles; a zero-area face adds no surface).
struct ProperFaces {
  std::vector<Triangle3> triangles;
  std::vector<Triangle> indices;
  int64_t degenerate = 0;
};

ProperFaces CollectProperFaces(const Mesh& mesh) {
  ProperFaces out;
  out.triangles.reserve(mesh.num_faces());
  out.indices.reserve(mesh.num_faces());
  for (const Triangle& f : mesh.faces) {
    const Triangle3 t(ToPoint(mesh.positions[f[0]]), ToPoint(mesh.positions[f[1]]),
                      ToPoint(mesh.positions[f[2]]));
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2] || t.is_degenerate()) {
      ++out.degenerate;
      continue;
    }
    out.triangles.push_back(t);
    out.indices.push_back(f);
  }
  return out;
}

// A Surface_mesh of the faces. Non-manifold input is split into manifold
// pieces (orient_polygon_soup duplicates the offending vertices), which
// leaves every point where it was: distances do not change.
SurfaceMesh ToSurfaceMesh(const Mesh& mesh, const ProperFaces& faces) {
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vmap(mesh.num_vertices());
  for (size_t v = 0; v < mesh.num_vertices(); ++v)
    vmap[v] = sm.add_vertex(ToPoint(mesh.positions[v]));
  bool manifold = true;
  for (const Triangle& f : faces.indices) {
    if (sm.add_face(vmap[f[0]], vmap[f[1]], vmap[f[2]]) == SurfaceMesh::null_face()) {
      manifold = false;
      break;
    }
  }
  if (manifold) return sm;
  std::vector<Point> points;
  points.reserve(mesh.num_vertices());
  for (const Eigen::Vector3d& p : mesh.positions) points.push_back(ToPoint(p));
  std::vector<std::array<std::size_t, 3>> polygons;
  polygons.reserve(faces.indices.size());
  for (const Triangle& f : faces.indices)
    polygons.push_back({static_cast<std::size_t>(f[0]), static_cast<std::size_t>(f[1]),
                        static_cast<std::size_t>(f[2])});
  PMP::orient_polygon_soup(points, polygons);
  SurfaceMesh out;
  PMP::polygon_soup_to_polygon_mesh(points, polygons, out);
  return out;
}

double MedianEdgeLength(const std::vector<Triangle3>& triangles) {
  std::vector<double> lengths;
  lengths.reserve(3 * triangles.size());
  for (const Triangle3& t : triangles)
    for (int i = 0; i < 3; ++i)
      lengths.push_back(std::sqrt(CGAL::squared_distance(t.vertex(i), t.vertex((i + 1) % 3))));
  auto mid = lengths.begin() + static_cast<std::ptrdiff_t>(lengths.size() / 2);
  std::nth_element(lengths.begin(), mid, lengths.end());
  return *mid;
}

// The sampling of the header on the source faces (`faces`, corners indexed
// into `mesh`): mesh vertices are queried once, the other lattice points
// once per face. Faces are processed in parallel (the tree is only read);
// per-face results are summed in face order, so the figures do not depend
// on the thread count.
OneSidedDistance SampleOneSided(const Mesh& mesh, const ProperFaces& faces, const Tree& other,
                                double spacing) {
  OneSidedDistance out;
  out.spacing = spacing;
  auto distance = [&other](const Point& p) { return std::sqrt(other.squared_distance(p)); };

  std::vector<int32_t> used;
  std::vector<double> vertex_distance(mesh.num_vertices(), -1.0);
  {
    std::vector<char> is_used(mesh.num_vertices(), 0);
    for (const Triangle& f : faces.indices)
      for (int32_t v : f) is_used[v] = 1;
    for (size_t v = 0; v < is_used.size(); ++v)
      if (is_used[v]) used.push_back(static_cast<int32_t>(v));
  }
  tbb::parallel_for(tbb::blocked_range<size_t>(0, used.size()),
                    [&](const tbb::blocked_range<size_t>& r) {
                      for (size_t k = r.begin(); k != r.end(); ++k)
                        vertex_distance[used[k]] = distance(ToPoint(mesh.positions[used[k]]));
                    });

  struct FaceResult {
    double area = 0;
    double integral = 0;
    double coarse = 0;
    double max = 0;
    double covering_radius = 0;
    int64_t samples = 0;
  };
  std::vector<FaceResult> results(faces.triangles.size());
  tbb::parallel_for(
      tbb::blocked_range<size_t>(0, faces.triangles.size()),
      [&](const tbb::blocked_range<size_t>& r) {
        std::vector<double> lattice;
        for (size_t k = r.begin(); k != r.end(); ++k) {
          const Triangle3& t = faces.triangles[k];
          const Triangle& f = faces.indices[k];
          FaceResult& res = results[k];
          const Kernel::Vector_3 e1 = t.vertex(1) - t.vertex(0);
          const Kernel::Vector_3 e2 = t.vertex(2) - t.vertex(0);
          const double longest =
              std::sqrt(std::max({e1.squared_length(), e2.squared_length(),
                                  (t.vertex(2) - t.vertex(1)).squared_length()}));
          const int n = std::max(1, static_cast<int>(std::ceil(longest / spacing)));
          res.area = std::sqrt(t.squared_area());
          res.covering_radius = longest / n / std::sqrt(3.0);
          res.coarse = res.area *
                       (vertex_distance[f[0]] + vertex_distance[f[1]] + vertex_distance[f[2]]) / 3;
          // Lattice point (i, j) = v0 + (i e1 + j e2) / n, i + j <= n, row-major.
          auto index = [n](int i, int j) { return j * (n + 1) - j * (j - 1) / 2 + i; };
          lattice.assign(static_cast<size_t>((n + 1) * (n + 2) / 2), 0.0);
          for (int j = 0; j <= n; ++j) {
            for (int i = 0; i + j <= n; ++i) {
              double d;
              if (i == 0 && j == 0) {
                d = vertex_distance[f[0]];
              } else if (i == n) {
                d = vertex_distance[f[1]];
              } else if (j == n) {
                d = vertex_distance[f[2]];
              } else {
                d = distance(t.vertex(0) + (static_cast<double>(i) / n) * e1 +
                             (static_cast<double>(j) / n) * e2);
                ++res.samples;
              }
              lattice[index(i, j)] = d;
              res.max = std::max(res.max, d);
            }
          }
          // Up sub-triangles (i,j),(i+1,j),(i,j+1); down ones (i+1,j),(i+1,j+1),(i,j+1).
          double sum = 0;
          for (int j = 0; j < n; ++j) {
            for (int i = 0; i + j < n; ++i) {
              sum += lattice[index(i, j)] + lattice[index(i + 1, j)] + lattice[index(i, j + 1)];
              if (i + j < n - 1)
                sum += lattice[index(i + 1, j)] + lattice[index(i + 1, j + 1)] +
                       lattice[index(i, j + 1)];
            }
          }
          res.integral = res.area * sum / (3.0 * n * n);
        }
      });

  out.samples = static_cast<int64_t>(used.size());
  double integral = 0;
  double coarse = 0;
  for (const FaceResult& res : results) {
    out.area += res.area;
    integral += res.integral;
    coarse += res.coarse;
    out.max = std::max(out.max, res.max);
    out.covering_radius = std::max(out.covering_radius, res.covering_radius);
    out.samples += res.samples;
  }
  if (out.area > 0) {
    out.mean = integral / out.area;
    out.mean_coarse = coarse / out.area;
  }
  return out;
}

using PositionKey = std::array<uint64_t, 3>;

struct PositionKeyHash {
  size_t operator()(const PositionKey& k) const {
    uint64_t h = k[0] * 0x9E3779B97F4A7C15ull;
    h ^= k[1] + 0x7F4A7C159E3779B9ull + (h << 6) + (h >> 2);
    h ^= k[2] + 0x94D049BB133111EBull + (h << 6) + (h >> 2);
    return static_cast<size_t>(h);
  }
};

// The bits of the three coordinates: "bit-identical" means exactly that
// (0.0 and -0.0 differ).
PositionKey KeyOf(const Eigen::Vector3d& p) {
  PositionKey k;
  for (int i = 0; i < 3; ++i) std::memcpy(&k[i], &p[i], sizeof(double));
  return k;
}

std::unordered_set<PositionKey, PositionKeyHash> PositionSet(const Mesh& mesh) {
  std::unordered_set<PositionKey, PositionKeyHash> set;
  set.reserve(mesh.num_vertices());
  for (const Eigen::Vector3d& p : mesh.positions) set.insert(KeyOf(p));
  return set;
}

}  // namespace

absl::StatusOr<DistanceReport> ComputeMeshDistance(const Mesh& a, const Mesh& b,
                                                   const DistanceOptions& options) {
  if (!(options.spacing_edge_frac > 0))
    return absl::InvalidArgumentError(
        absl::StrCat("spacing_edge_frac must be > 0, got ", options.spacing_edge_frac));
  if (options.cgal_hausdorff && !(options.cgal_error_frac > 0))
    return absl::InvalidArgumentError(
        absl::StrCat("cgal_error_frac must be > 0, got ", options.cgal_error_frac));
  DistanceReport report;
  const ProperFaces fa = CollectProperFaces(a);
  const ProperFaces fb = CollectProperFaces(b);
  if (fa.triangles.empty() || fb.triangles.empty())
    return absl::InvalidArgumentError(absl::StrCat(
        "both meshes need a face of positive area (A has ", fa.triangles.size(), " of ",
        a.num_faces(), ", B ", fb.triangles.size(), " of ", b.num_faces(), ")"));
  report.degenerate_faces_a = fa.degenerate;
  report.degenerate_faces_b = fb.degenerate;
  report.bbox_diag = ComputeBoundingBox(a).Diagonal();

  try {
    const Clock::time_point t0 = Clock::now();
    Tree tree_a(fa.triangles.begin(), fa.triangles.end());
    Tree tree_b(fb.triangles.begin(), fb.triangles.end());
    tree_a.accelerate_distance_queries();
    tree_b.accelerate_distance_queries();
    report.a_to_b =
        SampleOneSided(a, fa, tree_b, options.spacing_edge_frac * MedianEdgeLength(fa.triangles));
    report.b_to_a =
        SampleOneSided(b, fb, tree_a, options.spacing_edge_frac * MedianEdgeLength(fb.triangles));
    report.sampling_ms = MsSince(t0);
    if (options.cgal_hausdorff) {
      const Clock::time_point t1 = Clock::now();
      const SurfaceMesh sa = ToSurfaceMesh(a, fa);
      const SurfaceMesh sb = ToSurfaceMesh(b, fb);
      report.cgal_error = options.cgal_error_frac * report.bbox_diag;
      report.cgal_hausdorff = PMP::bounded_error_symmetric_Hausdorff_distance<CGAL::Sequential_tag>(
          sa, sb, report.cgal_error);
      report.cgal_ms = MsSince(t1);
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("CGAL failed: ", e.what()));
  }
  report.hausdorff = std::max(report.a_to_b.max, report.b_to_a.max);
  report.hausdorff_bound = std::max(report.a_to_b.covering_radius, report.b_to_a.covering_radius);
  report.mean = std::max(report.a_to_b.mean, report.b_to_a.mean);

  // Every sample is a point of one surface, so its distance cannot exceed
  // the true Hausdorff distance; allow for the rounding of both computations.
  const double slack = 1e-9 * report.bbox_diag;
  if (options.cgal_hausdorff &&
      (report.hausdorff > report.cgal_hausdorff + report.cgal_error + slack ||
       report.cgal_hausdorff > report.hausdorff + report.hausdorff_bound + slack))
    return absl::InternalError(absl::StrCat("the sampled Hausdorff distance ", report.hausdorff,
                                            " (+ ", report.hausdorff_bound, ") contradicts CGAL's ",
                                            report.cgal_hausdorff, " (+ ", report.cgal_error, ")"));
  return report;
}

KeptReport CheckKeptVertices(const Mesh& input, const Mesh& edited,
                             const std::vector<KeptZone>& zones) {
  KeptReport report;
  report.input_vertices = static_cast<int64_t>(input.num_vertices());
  const auto edited_positions = PositionSet(edited);

  // One tree per zone; an empty zone has no points, so nothing is near it.
  std::vector<ProperFaces> zone_faces;
  zone_faces.reserve(zones.size());
  for (const KeptZone& z : zones) zone_faces.push_back(CollectProperFaces(z.zone));
  std::vector<Tree> trees(zones.size());
  for (size_t i = 0; i < zones.size(); ++i) {
    if (zone_faces[i].triangles.empty()) continue;
    trees[i].insert(zone_faces[i].triangles.begin(), zone_faces[i].triangles.end());
    trees[i].accelerate_distance_queries();
  }

  for (const Eigen::Vector3d& p : input.positions) {
    const bool kept = edited_positions.count(KeyOf(p)) > 0;
    report.kept += kept ? 1 : 0;
    bool far = true;
    for (size_t i = 0; i < zones.size() && far; ++i) {
      if (trees[i].empty()) continue;
      far = trees[i].squared_distance(ToPoint(p)) > zones[i].far * zones[i].far;
    }
    if (!far) continue;
    ++report.far;
    if (kept) {
      ++report.far_kept;
    } else {
      ++report.far_missing;
      if (report.far_missing_examples.size() < 10) report.far_missing_examples.push_back(p);
    }
  }
  return report;
}

Mesh NewVertexZone(const Mesh& input, const Mesh& edited) {
  const auto input_positions = PositionSet(input);
  std::vector<bool> is_new(edited.num_vertices());
  for (size_t v = 0; v < edited.num_vertices(); ++v)
    is_new[v] = input_positions.count(KeyOf(edited.positions[v])) == 0;
  Mesh zone;
  zone.positions = edited.positions;
  for (const Triangle& f : edited.faces)
    if (is_new[f[0]] || is_new[f[1]] || is_new[f[2]]) zone.faces.push_back(f);
  return zone;
}

}  // namespace blendseg::accuracy
