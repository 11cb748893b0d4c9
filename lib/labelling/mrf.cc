#include "labelling/mrf.h"

#include <cmath>
#include <limits>
#include <string>

#include <boost/property_map/property_map.hpp>
#include <CGAL/boost/graph/Alpha_expansion_MaxFlow_tag.h>

#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

constexpr double kQuantum = 1.0 / (1 << 30);

double Quantize(double x) { return std::round(x / kQuantum) * kQuantum; }

absl::Status ValidateProblem(const PottsProblem& p) {
  if (p.num_nodes < 0 || p.num_labels <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("Potts problem needs >= 0 nodes and > 0 labels, got ", p.num_nodes, " and ",
                     p.num_labels));
  }
  if (p.unary.size() != static_cast<size_t>(p.num_nodes) * p.num_labels) {
    return absl::InvalidArgumentError(absl::StrCat("Potts problem has ", p.unary.size(),
                                                   " unary costs, expected ",
                                                   static_cast<int64_t>(p.num_nodes) * p.num_labels));
  }
  if (p.edges.size() != p.edge_weights.size()) {
    return absl::InvalidArgumentError("Potts problem: edges and edge_weights differ in size");
  }
  for (size_t i = 0; i < p.unary.size(); ++i) {
    if (!std::isfinite(p.unary[i]) || p.unary[i] < 0) {
      return absl::InvalidArgumentError(absl::StrCat("Potts problem: unary cost ", i,
                                                     " is negative or not finite"));
    }
  }
  for (size_t e = 0; e < p.edges.size(); ++e) {
    const auto& [a, b] = p.edges[e];
    if (a < 0 || b < 0 || a >= p.num_nodes || b >= p.num_nodes || a == b) {
      return absl::InvalidArgumentError(absl::StrCat("Potts problem: edge ", e, " joins ", a,
                                                     " and ", b));
    }
    if (!std::isfinite(p.edge_weights[e]) || p.edge_weights[e] < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("Potts problem: weight of edge ", e, " is negative or not finite"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

double PottsEnergy(const PottsProblem& problem, const std::vector<int32_t>& labels) {
  double energy = 0;
  for (int32_t i = 0; i < problem.num_nodes; ++i) {
    energy += problem.unary[static_cast<size_t>(i) * problem.num_labels + labels[i]];
  }
  for (size_t e = 0; e < problem.edges.size(); ++e) {
    if (labels[problem.edges[e][0]] != labels[problem.edges[e][1]]) {
      energy += problem.edge_weights[e];
    }
  }
  return energy;
}

absl::StatusOr<PottsSolution> SolvePotts(const PottsProblem& input, int max_rounds,
                                         const CancelToken* cancel) {
  if (absl::Status status = ValidateProblem(input); !status.ok()) return status;
  PottsProblem problem = input;
  for (double& c : problem.unary) c = Quantize(c);
  for (double& w : problem.edge_weights) w = Quantize(w);

  const int32_t n = problem.num_nodes;
  const int32_t num_labels = problem.num_labels;
  PottsSolution solution;
  solution.labels.assign(n, 0);
  for (int32_t i = 0; i < n; ++i) {
    const double* costs = &problem.unary[static_cast<size_t>(i) * num_labels];
    for (int32_t l = 1; l < num_labels; ++l) {
      if (costs[l] < costs[solution.labels[i]]) solution.labels[i] = l;
    }
  }
  solution.energy = PottsEnergy(problem, solution.labels);
  if (n == 0 || num_labels == 1) return solution;

  // Each expansion move "keep current label (sink side) or switch to alpha
  // (source side)" is one s-t min cut; the graph construction is the one of
  // CGAL::alpha_expansion_graphcut, with our own loop around it so that we
  // can check cancellation between moves. The Boykov-Kolmogorov max-flow
  // (CGAL's MaxFlow implementation) took 0.85 s on boss_plate_250k, against
  // 6.0 s for the Boost adjacency-list one; the graph is cleared, not rebuilt,
  // per move.
  using Graph = CGAL::Alpha_expansion_MaxFlow_impl;
  std::vector<Graph::Vertex_descriptor> nodes(n);
  Graph graph;
  for (int round = 0; round < max_rounds; ++round) {
    bool improved = false;
    for (int32_t alpha = 0; alpha < num_labels; ++alpha) {
      if (cancel != nullptr) {
        if (absl::Status status = cancel->Check("MRF alpha expansion"); !status.ok()) {
          return status;
        }
      }
      graph.clear_graph();
      for (int32_t i = 0; i < n; ++i) {
        nodes[i] = graph.add_vertex();
        const double* costs = &problem.unary[static_cast<size_t>(i) * num_labels];
        const int32_t current = solution.labels[i];
        graph.add_tweight(nodes[i], costs[alpha],
                          current == alpha ? std::numeric_limits<double>::max() : costs[current]);
      }
      for (size_t e = 0; e < problem.edges.size(); ++e) {
        const int32_t a = problem.edges[e][0], b = problem.edges[e][1];
        const double w = problem.edge_weights[e];
        if (w == 0) continue;
        const int32_t la = solution.labels[a], lb = solution.labels[b];
        if (la == lb) {
          if (la != alpha) graph.add_edge(nodes[a], nodes[b], w, w);
        } else {
          Graph::Vertex_descriptor between = graph.add_vertex();
          const double wa = la == alpha ? 0 : w;
          const double wb = lb == alpha ? 0 : w;
          graph.add_edge(between, nodes[a], wa, wa);
          graph.add_edge(between, nodes[b], wb, wb);
          graph.add_tweight(between, 0., w);
        }
      }
      graph.init_vertices();
      // The max-flow is one call that cannot be interrupted (tens of
      // milliseconds on 100k nodes): do not start it for a cancelled job.
      if (cancel != nullptr) {
        if (absl::Status status = cancel->Check("MRF alpha expansion"); !status.ok()) {
          return status;
        }
      }
      graph.max_flow();
      // Apply the move, then keep it only if the energy went down (the cut
      // value equals the move's energy, but recomputing keeps this exact).
      std::vector<std::size_t> moved_labels(solution.labels.begin(), solution.labels.end());
      for (int32_t i = 0; i < n; ++i) {
        graph.update(boost::make_iterator_property_map(moved_labels.begin(),
                                                       boost::identity_property_map()),
                     nodes, static_cast<std::size_t>(i),
                     static_cast<std::size_t>(i), static_cast<std::size_t>(alpha));
      }
      std::vector<int32_t> moved(moved_labels.begin(), moved_labels.end());
      const double energy = PottsEnergy(problem, moved);
      if (energy < solution.energy - 1e-10 * std::abs(solution.energy)) {
        solution.labels = std::move(moved);
        solution.energy = energy;
        improved = true;
      }
    }
    solution.expansion_rounds = round + 1;
    if (!improved) break;
  }
  return solution;
}

}  // namespace blendseg
