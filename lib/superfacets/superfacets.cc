#include "superfacets/superfacets.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "mesh/part_scale.h"
#include "patches/components.h"

namespace blendseg {
namespace {

// Path lengths are rounded to multiples of 2^-32 of the part diameter, so
// that sums are exact and a rigid motion or uniform scale (which perturbs
// the last bits of every distance) cannot change which path or centre wins.
double Quantize(double x) {
  constexpr double kQuantum = 1.0 / 4294967296.0;
  return std::round(x / kQuantum) * kQuantum;
}


constexpr double kInfinity = std::numeric_limits<double>::infinity();

using HeapEntry = std::pair<double, int32_t>;
using MinHeap = std::priority_queue<HeapEntry, std::vector<HeapEntry>, std::greater<HeapEntry>>;


}  // namespace

absl::Status ValidateSuperfacetOptions(const SuperfacetOptions& o) {
  if (!(o.lambda >= 1) || !std::isfinite(o.lambda)) {
    return absl::InvalidArgumentError(absl::StrCat("superfacets.lambda must be >= 1, got ", o.lambda));
  }
  if (!(o.alpha >= 0) || !std::isfinite(o.alpha)) {
    return absl::InvalidArgumentError(absl::StrCat("superfacets.alpha must be >= 0, got ", o.alpha));
  }
  if (!(o.eps_same >= 0) || !(o.eps_different >= 0) || !std::isfinite(o.eps_same) ||
      !std::isfinite(o.eps_different)) {
    return absl::InvalidArgumentError("superfacets.eps_same and eps_different must be >= 0");
  }
  if (o.max_iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("superfacets.max_iterations must be >= 0, got ", o.max_iterations));
  }
  if (!(o.converged_fraction >= 0 && o.converged_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "superfacets.converged_fraction must be in [0, 1), got ", o.converged_fraction));
  }
  return absl::OkStatus();
}

absl::StatusOr<Superfacets> BuildSuperfacets(const Mesh& mesh, const FaceGraph& graph,
                                             const std::vector<InitialClass>& face_class,
                                             const SuperfacetOptions& options,
                                             const RunContext& context) {
  if (absl::Status status = ValidateSuperfacetOptions(options); !status.ok()) return status;
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  Superfacets out;
  if (num_faces == 0) return out;

  std::vector<Eigen::Vector3d> centroid(num_faces), normal(num_faces);
  std::vector<double> area(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) {
    centroid[f] = FaceCentroid(mesh, f);
    normal[f] = FaceNormal(mesh, f);
    area[f] = FaceArea(mesh, f);
  }
  const double diameter = std::max(PartDiameter(mesh), 1e-300);
  const double mean_edge = ComputeEdgeLengthStats(mesh).mean;

  // Arc lengths: geodesic (centroid distance) for seeding, eq. 4 for Lloyd.
  const size_t num_arcs = graph.arcs.size();
  std::vector<double> geo(num_arcs), weight(num_arcs);
  for (size_t a = 0; a < num_arcs; ++a) {
    const int32_t f = graph.arcs[a].f, g = graph.arcs[a].g;
    geo[a] = (centroid[f] - centroid[g]).norm();
    const double ang = 1.0 - std::clamp(normal[f].dot(normal[g]), -1.0, 1.0);
    const double eps = (face_class[f] == face_class[g] ? options.eps_same : options.eps_different) *
                       geo[a] / diameter;
    weight[a] = Quantize((geo[a] + options.alpha * ang * mean_edge) / diameter + eps);
    geo[a] = Quantize(geo[a] / diameter);
  }

  // Seeding: incremental farthest-point sampling with distances that never
  // cross a stage-1 region boundary.
  std::vector<int32_t> labels(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) labels[f] = static_cast<int32_t>(face_class[f]);
  const Components regions = LabelComponents(graph, labels);
  const int64_t target = std::max<int64_t>(
      regions.count, std::llround(static_cast<double>(num_faces) / options.lambda));

  std::vector<double> seed_distance(num_faces, kInfinity);
  std::vector<int32_t> seeds;
  seeds.reserve(static_cast<size_t>(target));
  std::priority_queue<HeapEntry> farthest;  // max-heap with lazy deletion
  MinHeap frontier;
  auto add_seed = [&](int32_t seed) {
    seeds.push_back(seed);
    seed_distance[seed] = 0;
    frontier.push({0.0, seed});
    while (!frontier.empty()) {
      const auto [d, f] = frontier.top();
      frontier.pop();
      if (d > seed_distance[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t a = graph.face_arcs[f][k];
        if (a < 0) continue;
        const int32_t g = graph.Neighbour(f, k);
        if (regions.face_component[g] != regions.face_component[f]) continue;
        const double nd = d + geo[a];
        if (nd < seed_distance[g]) {
          seed_distance[g] = nd;
          frontier.push({nd, g});
          farthest.push({nd, -g});  // ties: lowest face index first
        }
      }
    }
  };
  // First seed of each region: its lowest-index face (components are
  // numbered by lowest face, so scanning faces in order finds them).
  std::vector<bool> region_seeded(regions.count, false);
  for (int32_t f = 0; f < num_faces; ++f) {
    if (region_seeded[regions.face_component[f]]) continue;
    region_seeded[regions.face_component[f]] = true;
    add_seed(f);
  }
  const int64_t report_every = std::max<int64_t>(1, target / 10);
  while (static_cast<int64_t>(seeds.size()) < target && !farthest.empty()) {
    const auto [d, negative_face] = farthest.top();
    farthest.pop();
    const int32_t f = -negative_face;
    if (d != seed_distance[f] || d <= 0) continue;  // stale entry
    if (static_cast<int64_t>(seeds.size()) % report_every == 0) {
      if (absl::Status status = context.Check(Stage::kSuperfacets); !status.ok()) return status;
      context.Report(Stage::kSuperfacets, 0.2 * seeds.size() / static_cast<double>(target),
                     absl::StrCat("seeding ", seeds.size(), "/", target));
    }
    add_seed(f);
  }
  out.count = static_cast<int32_t>(seeds.size());

  // Lloyd iterations.
  std::vector<int32_t> centre = seeds;
  out.face_superfacet.assign(num_faces, -1);
  std::vector<double> distance(num_faces);
  std::vector<int32_t> assignment(num_faces);
  for (int iteration = 0; iteration <= options.max_iterations; ++iteration) {
    if (absl::Status status = context.Check(Stage::kSuperfacets); !status.ok()) return status;
    // Multi-source Dijkstra from the centres.
    std::fill(distance.begin(), distance.end(), kInfinity);
    std::fill(assignment.begin(), assignment.end(), -1);
    for (int32_t s = 0; s < out.count; ++s) {
      distance[centre[s]] = 0;
      assignment[centre[s]] = s;
      frontier.push({0.0, centre[s]});
    }
    while (!frontier.empty()) {
      const auto [d, f] = frontier.top();
      frontier.pop();
      if (d > distance[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t a = graph.face_arcs[f][k];
        if (a < 0) continue;
        const int32_t g = graph.Neighbour(f, k);
        const double nd = d + weight[a];
        // Strict: on a tie the face keeps the centre whose wave reached it
        // first (heap order is (distance, face), so this is deterministic).
        // Re-pushing on ties cascades across the equal-distance fronts of
        // structured grids.
        if (nd < distance[g]) {
          distance[g] = nd;
          assignment[g] = assignment[f];
          frontier.push({nd, g});
        }
      }
    }
    // Faces no centre reaches (cut off by non-manifold edges from every
    // seed) keep their previous superfacet, or become their own.
    int64_t changed = 0;
    for (int32_t f = 0; f < num_faces; ++f) {
      if (assignment[f] < 0) {
        assignment[f] = out.face_superfacet[f] >= 0 ? out.face_superfacet[f] : out.count++;
        if (static_cast<int32_t>(centre.size()) < out.count) centre.push_back(f);
      }
      changed += assignment[f] != out.face_superfacet[f];
    }
    out.face_superfacet = assignment;
    out.iterations = iteration;
    context.Report(Stage::kSuperfacets,
                   0.2 + 0.8 * (iteration + 1) / (options.max_iterations + 2.0),
                   absl::StrCat("iteration ", iteration, ": ", changed, " faces moved"));
    if (iteration > 0 && changed <= options.converged_fraction * num_faces) {
      out.converged = true;
      break;
    }
    if (iteration == options.max_iterations) break;
    // New centres: the face nearest to each superfacet's area-weighted mean
    // centroid.
    std::vector<Eigen::Vector3d> mean(out.count, Eigen::Vector3d::Zero());
    std::vector<double> weight_sum(out.count, 0.0);
    for (int32_t f = 0; f < num_faces; ++f) {
      mean[assignment[f]] += area[f] * centroid[f];
      weight_sum[assignment[f]] += area[f];
    }
    std::vector<double> best(out.count, kInfinity);
    for (int32_t f = 0; f < num_faces; ++f) {
      const int32_t s = assignment[f];
      const Eigen::Vector3d m = weight_sum[s] > 0 ? Eigen::Vector3d(mean[s] / weight_sum[s])
                                                  : centroid[centre[s]];
      const double d2 = Quantize((centroid[f] - m).squaredNorm() / (diameter * diameter));
      if (d2 < best[s]) {
        best[s] = d2;
        centre[s] = f;
      }
    }
  }
  return out;
}

}  // namespace blendseg
