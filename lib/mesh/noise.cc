#include "mesh/noise.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <tbb/enumerable_thread_specific.h>

#include "common/parallel.h"
#include "common/status_macros.h"
#include "mesh/part_scale.h"

namespace blendseg {
namespace {

// Lower quartile of sqrt(chi^2_k / k) for k around 12 (the typical two-ring
// minus six parameters): the factor that turns the quartile of per-vertex
// residual rms values into sigma.
constexpr double kQuartileOfUnitRms = 0.83;
constexpr int kMinRingPoints = 10;
// A two-ring wider than this share of the part diameter is not a local
// sample of the surface: on a raw CAD tessellation (planes without inner
// vertices, fillets as strips) every vertex sits on an edge or a corner and
// its two-ring spans whole faces; its residual measures the part's shape,
// not noise (a 36-face chamfered block came out at sigma = 14 mm, and
// every face then fitted one sphere). Scans are dense: their rings span a
// few edge lengths.
constexpr double kMaxRingExtent = 0.1;
// Tenth percentile of |z| for z standard normal.
constexpr double kTenthOfAbsNormal = 0.1257;
// The arc estimate replaces the quadric one below this share of it.
constexpr double kArcOverrides = 0.5;

// The arc estimate: across each interior edge, how far the far vertex of
// one face lies from the plane of the other, divided by its standard
// deviation under unit noise (sqrt(1 + sum of squared barycentric
// coordinates of its projection), as the plane itself moves with its
// vertices' noise); the lowest tenth, turned into sigma. On an exact
// tessellation some arcs join coplanar faces (the two triangles of a quad
// on a plane or a cylinder strip), which read 0 however coarse the mesh;
// the quadric estimate reads a coarse part's shape as noise (two sharp
// boxes at 5 mm spacing: their two-rings all reach over an edge). The
// tenth, not the quartile: a raw 874-face elbow pipe has too few such arcs
// (its torus strips none) and read 0.13 mm at the quartile, 0 at the tenth.
double ArcNoiseTenth(const Mesh& mesh, const FaceGraph& graph) {
  std::vector<double> scaled;
  scaled.reserve(graph.arcs.size());
  for (const FaceGraph::Arc& e : graph.arcs) {
    const Triangle& tf = mesh.faces[e.f];
    const Triangle& tg = mesh.faces[e.g];
    int32_t far = -1;
    for (int32_t w : tg) {
      if (w != e.v0 && w != e.v1) far = w;
    }
    if (far < 0) continue;
    const Eigen::Vector3d& p0 = mesh.positions[tf[0]];
    const Eigen::Vector3d u = mesh.positions[tf[1]] - p0, v = mesh.positions[tf[2]] - p0;
    const Eigen::Vector3d n = u.cross(v);
    const double n2 = n.squaredNorm();
    if (!(n2 > 0)) continue;
    const Eigen::Vector3d q = mesh.positions[far] - p0;
    const double height = q.dot(n) / std::sqrt(n2);
    // Barycentric coordinates of q's projection: q = s u + t v + h n.
    const double s_coord = q.cross(v).dot(n) / n2, t_coord = u.cross(q).dot(n) / n2;
    const double r_coord = 1 - s_coord - t_coord;
    const double spread =
        std::sqrt(1 + r_coord * r_coord + s_coord * s_coord + t_coord * t_coord);
    scaled.push_back(std::abs(height) / spread);
  }
  if (scaled.empty()) return -1;
  const size_t tenth = scaled.size() / 10;
  std::nth_element(scaled.begin(), scaled.begin() + tenth, scaled.end());
  return scaled[tenth] / kTenthOfAbsNormal;
}

}  // namespace

absl::StatusOr<double> EstimateNoiseSigma(const Mesh& mesh, const FaceGraph& graph,
                                          const RunContext& context,
                                          Stage stage) {
  const int32_t num_vertices = static_cast<int32_t>(mesh.positions.size());
  if (num_vertices == 0 || mesh.faces.empty()) return 0.0;

  // Vertex -> incident faces (CSR).
  std::vector<int32_t> start(num_vertices + 1, 0);
  for (const Triangle& t : mesh.faces) {
    for (int32_t v : t) ++start[v + 1];
  }
  for (int32_t v = 0; v < num_vertices; ++v) start[v + 1] += start[v];
  std::vector<int32_t> incident(start.back());
  {
    std::vector<int32_t> fill(start.begin(), start.end() - 1);
    for (int32_t f = 0; f < static_cast<int32_t>(mesh.faces.size()); ++f) {
      for (int32_t v : mesh.faces[f]) incident[fill[v]++] = f;
    }
  }
  std::vector<Eigen::Vector3d> face_normal_area(mesh.faces.size());
  for (int32_t f = 0; f < static_cast<int32_t>(mesh.faces.size()); ++f) {
    const Triangle& t = mesh.faces[f];
    face_normal_area[f] = (mesh.positions[t[1]] - mesh.positions[t[0]])
                              .cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
  }

  const double max_extent = kMaxRingExtent * PartDiameter(mesh);
  std::vector<double> residual(num_vertices, -1.0);
  struct Scratch {
    std::vector<int32_t> stamp;
    std::vector<int32_t> ring;
  };
  tbb::enumerable_thread_specific<Scratch> scratch;
  auto fit_range = [&](int64_t begin, int64_t end) {
    Scratch& local = scratch.local();
    if (local.stamp.empty()) local.stamp.assign(num_vertices, -1);
    for (int32_t v = static_cast<int32_t>(begin); v < static_cast<int32_t>(end); ++v) {
      std::vector<int32_t>& ring = local.ring;
      ring.clear();
      ring.push_back(v);
      local.stamp[v] = v;
      Eigen::Vector3d normal = Eigen::Vector3d::Zero();
      for (int depth = 0, head = 0; depth < 2; ++depth) {
        const int tail = static_cast<int>(ring.size());
        for (; head < tail; ++head) {
          const int32_t u = ring[head];
          for (int32_t i = start[u]; i < start[u + 1]; ++i) {
            const int32_t f = incident[i];
            if (u == v) normal += face_normal_area[f];
            for (int32_t w : mesh.faces[f]) {
              if (local.stamp[w] == v) continue;
              local.stamp[w] = v;
              ring.push_back(w);
            }
          }
        }
      }
      if (static_cast<int>(ring.size()) < kMinRingPoints || normal.squaredNorm() == 0) continue;
      const Eigen::Vector3d n = normal.normalized();
      const Eigen::Vector3d a = n.unitOrthogonal();
      const Eigen::Vector3d b = n.cross(a);
      // Scale the frame by the ring's extent so the normal equations are
      // well conditioned at any unit.
      double extent = 0;
      for (int32_t w : ring) extent = std::max(extent, (mesh.positions[w] - mesh.positions[v]).norm());
      if (extent <= 0 || extent > max_extent) continue;
      Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> atz = Eigen::Matrix<double, 6, 1>::Zero();
      for (int32_t w : ring) {
        const Eigen::Vector3d d = (mesh.positions[w] - mesh.positions[v]) / extent;
        const double x = d.dot(a), y = d.dot(b), z = d.dot(n);
        Eigen::Matrix<double, 6, 1> row;
        row << x * x, x * y, y * y, x, y, 1;
        ata += row * row.transpose();
        atz += row * z;
      }
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> solver(ata);
      if (solver.info() != Eigen::Success) continue;
      const Eigen::Matrix<double, 6, 1> c = solver.solve(atz);
      if (!c.allFinite()) continue;
      double sum2 = 0;
      for (int32_t w : ring) {
        const Eigen::Vector3d d = (mesh.positions[w] - mesh.positions[v]) / extent;
        const double x = d.dot(a), y = d.dot(b), z = d.dot(n);
        const double r = z - (c[0] * x * x + c[1] * x * y + c[2] * y * y + c[3] * x + c[4] * y + c[5]);
        sum2 += r * r;
      }
      residual[v] = extent * std::sqrt(sum2 / (static_cast<double>(ring.size()) - 6));
    }
  };
  // Cancellation only: the caller's stage reports its own progress.
  RunContext quiet;
  quiet.cancel = context.cancel;
  if (absl::Status status = ParallelFor(num_vertices, quiet, stage, fit_range, 4); !status.ok()) {
    return status;
  }
  std::vector<double> valid;
  valid.reserve(residual.size());
  for (double r : residual) {
    if (r >= 0) valid.push_back(r);
  }
  // No local two-ring (a raw tessellation): no evidence of noise; the arcs
  // there measure chords.
  if (valid.empty()) return 0.0;
  const size_t quartile = valid.size() / 4;
  std::nth_element(valid.begin(), valid.begin() + quartile, valid.end());
  const double quadric = valid[quartile] / kQuartileOfUnitRms;
  BLENDSEG_RETURN_IF_ERROR(context.Check(stage));
  const double arc = ArcNoiseTenth(mesh, graph);
  // On a dense scan both read the noise, the arc estimate 10-20 % low (the
  // quadric's is the one calibrated: 0.067 against a true 0.064, the arcs'
  // 0.053). Only an arc estimate under half the quadric's means that the
  // two-rings read the part's shape: then it is the better bound.
  return arc >= 0 && arc < kArcOverrides * quadric ? arc : quadric;
}

}  // namespace blendseg
