#include "labelling/initial_labelling.h"

#include <algorithm>
#include <cmath>

#include "labelling/mrf.h"
#include "mesh/part_scale.h"

namespace blendseg {
namespace {

double Gaussian(double x, double sigma) { return std::exp(-x * x / (2 * sigma * sigma)); }

// Distance between the eq. 9 descriptors W = (k1 d1, k2 d2) of two faces.
// Principal directions are only defined up to sign, so each of j's is
// flipped to agree with i's before subtracting.
double DescriptorDistance(const FaceCurvature& c, int32_t i, int32_t j) {
  const Eigen::Vector3d d1j = c.d1[i].dot(c.d1[j]) >= 0 ? c.d1[j] : Eigen::Vector3d(-c.d1[j]);
  const Eigen::Vector3d d2j = c.d2[i].dot(c.d2[j]) >= 0 ? c.d2[j] : Eigen::Vector3d(-c.d2[j]);
  const double a = (c.k1[i] * c.d1[i] - c.k1[j] * d1j).squaredNorm();
  const double b = (c.k2[i] * c.d2[i] - c.k2[j] * d2j).squaredNorm();
  return std::sqrt(a + b);
}

}  // namespace

InitialLabellingProblem BuildInitialLabellingProblem(const Mesh& mesh, const FaceGraph& graph,
                                                     const FaceCurvature& curvature,
                                                     const InitialLabellingOptions& options) {
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  const double length = options.curvature_length * PartDiameter(mesh);
  const double xi = options.xi * ComputeEdgeLengthStats(mesh).mean;

  InitialLabellingProblem out;
  PottsProblem& problem = out.problem;
  problem.num_nodes = num_faces;
  problem.num_labels = 3;
  problem.unary.resize(static_cast<size_t>(num_faces) * 3);
  for (int32_t f = 0; f < num_faces; ++f) {
    const double kappa1 = std::min(1.0, std::abs(curvature.k1[f]) * length);
    const double kappa2 = std::min(1.0, std::abs(curvature.k2[f]) * length);
    const double s = options.sigma1;
    // Eq. 1: quadric = flat both ways, blend = bent one way, irregular = both.
    const double p_quadric = Gaussian(kappa1, s) * Gaussian(kappa2, s);
    const double p_blend = Gaussian(1 - kappa1, s) * Gaussian(kappa2, s);
    const double p_irregular = Gaussian(1 - kappa1, s) * Gaussian(1 - kappa2, s);
    problem.unary[3 * f + 0] = 1 - p_quadric;  // eq. 3
    problem.unary[3 * f + 1] = 1 - p_blend;
    problem.unary[3 * f + 2] = 1 - p_irregular;
  }
  problem.edges.reserve(graph.arcs.size());
  problem.edge_weights.reserve(graph.arcs.size());
  // V_ij = 1 for different labels, c_ij for equal ones: Potts weight
  // beta1 * (1 - c_ij) plus the label-independent constant beta1 * c_ij.
  for (const FaceGraph::Arc& arc : graph.arcs) {
    const double same_label_cost = std::min(1.0, xi * DescriptorDistance(curvature, arc.f, arc.g));
    problem.edges.push_back({arc.f, arc.g});
    problem.edge_weights.push_back(options.beta1 * (1.0 - same_label_cost));
    out.constant_energy += options.beta1 * same_label_cost;
  }
  return out;
}

absl::StatusOr<InitialLabelling> RunInitialLabelling(const Mesh& mesh, const FaceGraph& graph,
                                                     const FaceCurvature& curvature,
                                                     const InitialLabellingOptions& options,
                                                     const RunContext& context) {
  // The set-up takes tens of milliseconds on a large mesh before the
  // solver's first check.
  if (absl::Status status = context.Check(Stage::kInitialLabelling); !status.ok()) return status;
  const InitialLabellingProblem built = BuildInitialLabellingProblem(mesh, graph, curvature, options);
  if (absl::Status status = context.Check(Stage::kInitialLabelling); !status.ok()) return status;
  context.Report(Stage::kInitialLabelling, 0.1, "solving 3-label MRF");

  auto solution = SolvePotts(built.problem, /*max_rounds=*/10, context.cancel);
  if (!solution.ok()) return solution.status();

  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  InitialLabelling out;
  out.face_class.resize(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) {
    out.face_class[f] = static_cast<InitialClass>(solution->labels[f] + 1);
  }
  out.energy = solution->energy + built.constant_energy;
  return out;
}

}  // namespace blendseg
