#include "labelling/superfacet_labelling.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "common/union_find.h"
#include "labelling/mrf.h"
#include "mesh/part_scale.h"

namespace blendseg {
namespace {

constexpr int kNumLabels = 6;
// Unary cost that pins a superfacet to (or away from) the blend label: far
// above any smoothness weight, which is at most beta.
constexpr double kPinnedCost = 1e3;

double Gaussian(double x, double sigma) { return std::exp(-x * x / (2 * sigma * sigma)); }


Eigen::Vector3d Aligned(const Eigen::Vector3d& v, const Eigen::Vector3d& reference) {
  return v.dot(reference) >= 0 ? v : Eigen::Vector3d(-v);
}


}  // namespace

absl::Status ValidateSuperfacetLabellingOptions(const SuperfacetLabellingOptions& o) {
  auto positive = [](double v) { return v > 0 && std::isfinite(v); };
  auto non_negative = [](double v) { return v >= 0 && std::isfinite(v); };
  if (!positive(o.sigma)) return absl::InvalidArgumentError("superfacet_labelling.sigma must be > 0");
  if (!non_negative(o.beta)) return absl::InvalidArgumentError("superfacet_labelling.beta must be >= 0");
  if (!non_negative(o.xi)) return absl::InvalidArgumentError("superfacet_labelling.xi must be >= 0");
  if (!positive(o.k3_variance_scale)) {
    return absl::InvalidArgumentError("superfacet_labelling.k3_variance_scale must be > 0");
  }
  if (!non_negative(o.instance_angle) || !non_negative(o.instance_curvature)) {
    return absl::InvalidArgumentError(
        "superfacet_labelling.instance_angle and instance_curvature must be >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<SuperfacetLabelling> RunSuperfacetLabelling(
    const Mesh& mesh, const FaceGraph& graph, const FaceCurvature& curvature,
    const std::vector<InitialClass>& face_class, const Superfacets& superfacets,
    const InitialLabellingOptions& initial, const SuperfacetLabellingOptions& options,
    const RunContext& context) {
  if (absl::Status status = ValidateSuperfacetLabellingOptions(options); !status.ok()) return status;
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  const int32_t count = superfacets.count;
  const double length = initial.curvature_length * PartDiameter(mesh);
  const double xi = options.xi * ComputeEdgeLengthStats(mesh).mean;
  SuperfacetLabelling out;
  out.properties.resize(count);

  // 4.2.1: majority class, then means over the faces of that class.
  std::vector<std::array<int32_t, 4>> class_count(count, {0, 0, 0, 0});
  for (int32_t f = 0; f < num_faces; ++f) {
    ++class_count[superfacets.face_superfacet[f]][static_cast<int>(face_class[f])];
  }
  for (int32_t s = 0; s < count; ++s) {
    int best = 1;
    for (int c = 2; c <= 3; ++c) {
      if (class_count[s][c] > class_count[s][best]) best = c;
    }
    out.properties[s].majority = static_cast<InitialClass>(best);
  }
  std::vector<double> sum_k1(count, 0), sum_k2(count, 0), sum_k1_sq(count, 0), sum_raw1(count, 0),
      sum_raw2(count, 0);
  std::vector<Eigen::Vector3d> sum_w1(count, Eigen::Vector3d::Zero()),
      sum_w2(count, Eigen::Vector3d::Zero());
  std::vector<int32_t> members(count, 0), first_member(count, -1);
  for (int32_t f = 0; f < num_faces; ++f) {
    const int32_t s = superfacets.face_superfacet[f];
    if (face_class[f] != out.properties[s].majority) continue;
    if (first_member[s] < 0) first_member[s] = f;
    const double kappa1 = std::min(1.0, std::abs(curvature.k1[f]) * length);
    const double kappa2 = std::min(1.0, std::abs(curvature.k2[f]) * length);
    sum_k1[s] += kappa1;
    sum_k2[s] += kappa2;
    sum_k1_sq[s] += kappa1 * kappa1;
    sum_raw1[s] += curvature.k1[f];
    sum_raw2[s] += curvature.k2[f];
    sum_w1[s] += Aligned(curvature.d1[f], curvature.d1[first_member[s]]);
    sum_w2[s] += Aligned(curvature.d2[f], curvature.d2[first_member[s]]);
    ++members[s];
  }
  for (int32_t s = 0; s < count; ++s) {
    SuperfacetProperties& p = out.properties[s];
    if (members[s] == 0) continue;
    const double n = members[s];
    p.k1 = sum_k1[s] / n;
    p.k2 = sum_k2[s] / n;
    p.k3 = std::min(1.0, std::max(0.0, sum_k1_sq[s] / n - p.k1 * p.k1) / options.k3_variance_scale);
    p.k4 = std::max(0.0, p.k1 - p.k2);
    p.raw_k1 = sum_raw1[s] / n;
    p.raw_k2 = sum_raw2[s] / n;
    if (sum_w1[s].squaredNorm() > 0) p.w1 = sum_w1[s].normalized();
    if (sum_w2[s].squaredNorm() > 0) p.w2 = sum_w2[s].normalized();
  }
  if (absl::Status status = context.Check(Stage::kSuperfacetLabelling); !status.ok()) return status;

  // Superfacet adjacency with the mean dihedral angle along each boundary.
  struct Boundary {
    double angle_sum = 0;
    int32_t edges = 0;
  };
  absl::flat_hash_map<int64_t, Boundary> boundaries;
  for (size_t a = 0; a < graph.arcs.size(); ++a) {
    const int32_t s = superfacets.face_superfacet[graph.arcs[a].f];
    const int32_t t = superfacets.face_superfacet[graph.arcs[a].g];
    if (s == t) continue;
    Boundary& b = boundaries[static_cast<int64_t>(std::min(s, t)) * count + std::max(s, t)];
    b.angle_sum += std::abs(SignedDihedralAngle(mesh, graph, static_cast<int32_t>(a)));
    ++b.edges;
  }
  std::vector<std::pair<int64_t, Boundary>> adjacency(boundaries.begin(), boundaries.end());
  std::sort(adjacency.begin(), adjacency.end(),
            [](const auto& x, const auto& y) { return x.first < y.first; });

  // Eq. 5-8 as a Potts problem.
  PottsProblem problem;
  problem.num_nodes = count;
  problem.num_labels = kNumLabels;
  problem.unary.assign(static_cast<size_t>(count) * kNumLabels, kPinnedCost);
  for (int32_t s = 0; s < count; ++s) {
    const SuperfacetProperties& p = out.properties[s];
    double* u = &problem.unary[static_cast<size_t>(s) * kNumLabels];
    if (p.majority == InitialClass::kBlend) {
      u[5] = 0;
      continue;
    }
    const double sg = options.sigma;
    const double g1 = Gaussian(p.k1, sg), h1 = Gaussian(1 - p.k1, sg);
    const double g3 = Gaussian(p.k3, sg), h3 = Gaussian(1 - p.k3, sg);
    const double g4 = Gaussian(p.k4, sg), h4 = Gaussian(1 - p.k4, sg);
    u[0] = 1 - g1 * g3 * g4;  // plane
    u[1] = 1 - h1 * g3 * g4;  // sphere
    u[2] = 1 - h1 * g3 * h4;  // cylinder
    u[3] = 1 - h1 * h3 * g4;  // other quadric
    u[4] = 1 - h1 * h3 * h4;  // cone
  }
  double constant_energy = 0;
  for (const auto& [key, boundary] : adjacency) {
    const int32_t s = static_cast<int32_t>(key / count), t = static_cast<int32_t>(key % count);
    const SuperfacetProperties& p = out.properties[s];
    const SuperfacetProperties& q = out.properties[t];
    const double distance = std::sqrt(
        (p.raw_k1 * p.w1 - q.raw_k1 * Aligned(q.w1, p.w1)).squaredNorm() +
        (p.raw_k2 * p.w2 - q.raw_k2 * Aligned(q.w2, p.w2)).squaredNorm());
    const double same_label_cost = std::min(1.0, xi * distance);
    problem.edges.push_back({s, t});
    problem.edge_weights.push_back(options.beta * (1 - same_label_cost));
    constant_energy += options.beta * same_label_cost;
  }
  context.Report(Stage::kSuperfacetLabelling, 0.3, "solving 6-label MRF");
  auto solution = SolvePotts(problem, /*max_rounds=*/10, context.cancel);
  if (!solution.ok()) return solution.status();
  out.energy = solution->energy + constant_energy;
  out.superfacet_label.resize(count);
  for (int32_t s = 0; s < count; ++s) {
    out.superfacet_label[s] = static_cast<SurfaceLabel>(solution->labels[s] + 1);
  }

  // Instances: same label, a smooth shared boundary and similar curvature.
  UnionFind sets(count);
  for (const auto& [key, boundary] : adjacency) {
    const int32_t s = static_cast<int32_t>(key / count), t = static_cast<int32_t>(key % count);
    if (out.superfacet_label[s] != out.superfacet_label[t]) continue;
    if (boundary.angle_sum / boundary.edges > options.instance_angle) continue;
    if (std::abs(out.properties[s].k1 - out.properties[t].k1) > options.instance_curvature) continue;
    sets.Union(s, t);
  }
  out.superfacet_instance.assign(count, -1);
  std::vector<int32_t> instance_of_root(count, -1);
  for (int32_t s = 0; s < count; ++s) {
    const int32_t root = sets.Find(s);
    if (instance_of_root[root] < 0) {
      instance_of_root[root] = out.instance_count++;
      out.instance_label.push_back(out.superfacet_label[s]);
    }
    out.superfacet_instance[s] = instance_of_root[root];
  }
  return out;
}

}  // namespace blendseg
