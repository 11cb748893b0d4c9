#include "labelling/mrf.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <time.h>
#include <utility>

#include <boost/property_map/property_map.hpp>
#include <CGAL/boost/graph/Alpha_expansion_MaxFlow_tag.h>

#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

constexpr double kQuantum = 1.0 / (1 << 30);
constexpr char kWhere[] = "MRF alpha expansion";

// CPU time of the calling thread: the cut's own cost, without the time it
// waited for a core.
double ThreadCpuSeconds() {
  timespec now{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
  return static_cast<double>(now.tv_sec) + 1e-9 * static_cast<double>(now.tv_nsec);
}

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

// Adjacency: for each node, the other ends of its edges of non-zero weight
// (edges of zero weight couple nothing), in compressed rows.
struct Adjacency {
  std::vector<int32_t> offsets;  // num_nodes + 1
  std::vector<int32_t> nodes;
};

Adjacency BuildAdjacency(const PottsProblem& p) {
  Adjacency out;
  out.offsets.assign(p.num_nodes + 1, 0);
  for (size_t e = 0; e < p.edges.size(); ++e) {
    if (p.edge_weights[e] == 0) continue;
    ++out.offsets[p.edges[e][0] + 1];
    ++out.offsets[p.edges[e][1] + 1];
  }
  for (int32_t i = 0; i < p.num_nodes; ++i) out.offsets[i + 1] += out.offsets[i];
  out.nodes.resize(out.offsets[p.num_nodes]);
  std::vector<int32_t> cursor(out.offsets.begin(), out.offsets.end() - 1);
  for (size_t e = 0; e < p.edges.size(); ++e) {
    if (p.edge_weights[e] == 0) continue;
    out.nodes[cursor[p.edges[e][0]]++] = p.edges[e][1];
    out.nodes[cursor[p.edges[e][1]]++] = p.edges[e][0];
  }
  return out;
}

// Block: the nodes of one block move and the edges it sees. Edge lists are
// in ascending edge order, which with one block makes the cut graph exactly
// the whole-graph one.
struct Block {
  std::vector<int32_t> nodes;           // ascending
  std::vector<int32_t> inner_edges;     // both ends in the block
  std::vector<int32_t> boundary_edges;  // one end in the block
};

struct Partition {
  std::vector<Block> blocks;
  std::vector<int32_t> node_block;  // per node
  std::vector<int32_t> node_slot;   // per node: index in its block's nodes
};

// PartitionNodes splits the nodes into blocks of at most `max_nodes` (0 = one
// block). Each block grows breadth-first over `adjacency` from the lowest
// (with `seed_from_last`, the highest) unassigned node, and when its
// component is used up, from the next unassigned one: compact blocks with
// short boundaries, the same for the same problem. The two seed orders put
// the boundaries in different places. `cancel` is checked after every block
// (a partition of 250K nodes takes tens of milliseconds).
absl::StatusOr<Partition> PartitionNodes(const PottsProblem& p, const Adjacency& adjacency,
                                         int32_t max_nodes, bool seed_from_last,
                                         const CancelToken* cancel) {
  const int32_t n = p.num_nodes;
  Partition out;
  out.node_block.assign(n, -1);
  if (max_nodes <= 0 || n <= max_nodes) {
    Block all;
    all.nodes.resize(n);
    for (int32_t i = 0; i < n; ++i) all.nodes[i] = i;
    out.blocks.push_back(std::move(all));
    std::fill(out.node_block.begin(), out.node_block.end(), 0);
  } else {
    int32_t scanned = 0;  // nodes below (above) the next seed are all assigned
    auto next_seed = [&]() -> int32_t {
      while (scanned < n) {
        const int32_t v = seed_from_last ? n - 1 - scanned : scanned;
        if (out.node_block[v] < 0) return v;
        ++scanned;
      }
      return -1;
    };
    std::vector<int32_t> queue;  // the block's nodes in breadth-first order
    queue.reserve(max_nodes);
    for (int32_t seed = next_seed(); seed >= 0; seed = next_seed()) {
      const int32_t id = static_cast<int32_t>(out.blocks.size());
      auto enqueue = [&](int32_t v) {
        out.node_block[v] = id;
        queue.push_back(v);
      };
      queue.clear();
      enqueue(seed);
      for (size_t head = 0; static_cast<int32_t>(queue.size()) < max_nodes; ++head) {
        if (head == queue.size()) {
          const int32_t v = next_seed();
          if (v < 0) break;
          enqueue(v);
        }
        const int32_t v = queue[head];
        for (int32_t k = adjacency.offsets[v];
             k < adjacency.offsets[v + 1] && static_cast<int32_t>(queue.size()) < max_nodes; ++k) {
          if (out.node_block[adjacency.nodes[k]] < 0) enqueue(adjacency.nodes[k]);
        }
      }
      Block block;
      block.nodes = queue;
      std::sort(block.nodes.begin(), block.nodes.end());
      out.blocks.push_back(std::move(block));
      if (absl::Status status = CheckCancelled(cancel, kWhere); !status.ok()) return status;
    }
  }
  out.node_slot.resize(n);
  for (const Block& block : out.blocks) {
    for (size_t k = 0; k < block.nodes.size(); ++k) {
      out.node_slot[block.nodes[k]] = static_cast<int32_t>(k);
    }
  }
  for (size_t e = 0; e < p.edges.size(); ++e) {
    if (p.edge_weights[e] == 0) continue;
    const int32_t ba = out.node_block[p.edges[e][0]], bb = out.node_block[p.edges[e][1]];
    if (ba == bb) {
      out.blocks[ba].inner_edges.push_back(static_cast<int32_t>(e));
    } else {
      out.blocks[ba].boundary_edges.push_back(static_cast<int32_t>(e));
      out.blocks[bb].boundary_edges.push_back(static_cast<int32_t>(e));
    }
  }
  return out;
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
  PottsSolverOptions options;
  options.max_rounds = max_rounds;
  return SolvePotts(input, options, cancel);
}

absl::StatusOr<PottsSolution> SolvePotts(const PottsProblem& input,
                                         const PottsSolverOptions& options,
                                         const CancelToken* cancel) {
  if (absl::Status status = ValidateProblem(input); !status.ok()) return status;
  if (options.max_rounds < 0 || options.max_nodes_per_cut < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("Potts solver: max_rounds and max_nodes_per_cut must be >= 0, got ",
                     options.max_rounds, " and ", options.max_nodes_per_cut));
  }
  auto check = [&]() { return CheckCancelled(cancel, kWhere); };
  // The set-up below is linear, but takes tens of milliseconds on 250K
  // nodes: it checks between its steps too.
  if (absl::Status status = check(); !status.ok()) return status;
  PottsProblem problem = input;
  for (double& c : problem.unary) c = Quantize(c);
  for (double& w : problem.edge_weights) w = Quantize(w);
  if (absl::Status status = check(); !status.ok()) return status;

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
  if (absl::Status status = check(); !status.ok()) return status;

  // One partition, or two whose block boundaries lie apart, used in turns:
  // what a block move cannot do across one's boundaries, the other's can.
  const Adjacency adjacency = BuildAdjacency(problem);
  std::vector<Partition> partitions;
  for (bool seed_from_last : {false, true}) {
    if (seed_from_last && partitions[0].blocks.size() == 1) break;
    absl::StatusOr<Partition> partition =
        PartitionNodes(problem, adjacency, options.max_nodes_per_cut, seed_from_last, cancel);
    if (!partition.ok()) return partition.status();
    partitions.push_back(*std::move(partition));
  }
  std::vector<int32_t>& labels = solution.labels;
  auto unary = [&](int32_t i, int32_t l) {
    return problem.unary[static_cast<size_t>(i) * num_labels + l];
  };

  // Each expansion move "keep current label (sink side) or switch to alpha
  // (source side)" is one s-t min cut per block; the graph construction is
  // the one of CGAL::alpha_expansion_graphcut, with our own loop around it
  // so that we can check cancellation between cuts. An edge to a node
  // outside the block, whose label is fixed, is a unary term: it costs its
  // weight if the block node keeps a different label, or switches to alpha
  // while the outside node is not alpha. The Boykov-Kolmogorov max-flow
  // (CGAL's MaxFlow implementation) took 0.85 s on boss_plate_250k, against
  // 6.0 s for the Boost adjacency-list one; the graph is cleared, not rebuilt,
  // per cut.
  using Graph = CGAL::Alpha_expansion_MaxFlow_impl;
  Graph graph;
  size_t largest_block = 0;
  for (const Partition& partition : partitions) {
    for (const Block& block : partition.blocks) {
      largest_block = std::max(largest_block, block.nodes.size());
    }
  }
  std::vector<Graph::Vertex_descriptor> vertices(largest_block);
  std::vector<double> keep_cost(largest_block), switch_cost(largest_block);
  std::vector<std::size_t> moved(largest_block);  // block slot -> label after the move
  std::vector<int32_t> changed;                   // nodes the last move relabelled
  // settled[q][b * num_labels + alpha]: the move of block b of partition q
  // cannot lower the energy, as no node in or next to the block changed
  // since it was last made.
  std::vector<std::vector<char>> settled;
  for (const Partition& partition : partitions) {
    settled.emplace_back(partition.blocks.size() * num_labels, 0);
  }
  auto unsettle = [&](size_t q, int32_t b) {
    std::fill_n(settled[q].begin() + static_cast<size_t>(b) * num_labels, num_labels, 0);
  };
  int idle_rounds = 0;
  for (int round = 0; round < options.max_rounds; ++round) {
    const size_t q = round % partitions.size();
    const Partition& partition = partitions[q];
    bool improved = false;
    for (int32_t alpha = 0; alpha < num_labels; ++alpha) {
      for (int32_t b = 0; b < static_cast<int32_t>(partition.blocks.size()); ++b) {
        if (settled[q][static_cast<size_t>(b) * num_labels + alpha]) continue;
        if (absl::Status status = check(); !status.ok()) return status;
        const Block& block = partition.blocks[b];
        const int32_t size = static_cast<int32_t>(block.nodes.size());
        for (int32_t k = 0; k < size; ++k) {
          const int32_t i = block.nodes[k];
          switch_cost[k] = unary(i, alpha);
          keep_cost[k] = unary(i, labels[i]);
        }
        for (int32_t e : block.boundary_edges) {
          const auto [a, c] = problem.edges[e];
          const bool a_inside = partition.node_block[a] == b;
          const int32_t inside = a_inside ? a : c, outside = a_inside ? c : a;
          const int32_t k = partition.node_slot[inside];
          const double w = problem.edge_weights[e];
          if (labels[outside] != alpha) switch_cost[k] += w;
          if (labels[outside] != labels[inside]) keep_cost[k] += w;
        }
        graph.clear_graph();
        for (int32_t k = 0; k < size; ++k) {
          vertices[k] = graph.add_vertex();
          graph.add_tweight(vertices[k], switch_cost[k],
                            labels[block.nodes[k]] == alpha ? std::numeric_limits<double>::max()
                                                            : keep_cost[k]);
        }
        for (int32_t e : block.inner_edges) {
          const int32_t a = problem.edges[e][0], c = problem.edges[e][1];
          Graph::Vertex_descriptor& va = vertices[partition.node_slot[a]];
          Graph::Vertex_descriptor& vc = vertices[partition.node_slot[c]];
          const double w = problem.edge_weights[e];
          const int32_t la = labels[a], lc = labels[c];
          if (la == lc) {
            if (la != alpha) graph.add_edge(va, vc, w, w);
          } else {
            Graph::Vertex_descriptor between = graph.add_vertex();
            const double wa = la == alpha ? 0 : w;
            const double wc = lc == alpha ? 0 : w;
            graph.add_edge(between, va, wa, wa);
            graph.add_edge(between, vc, wc, wc);
            graph.add_tweight(between, 0., w);
          }
        }
        graph.init_vertices();
        // The max-flow is one call that cannot be interrupted: do not start
        // it for a cancelled job.
        if (absl::Status status = check(); !status.ok()) return status;
        const auto cut_start = std::chrono::steady_clock::now();
        const double cut_start_cpu = ThreadCpuSeconds();
        graph.max_flow();
        const std::chrono::duration<double> cut_time = std::chrono::steady_clock::now() - cut_start;
        ++solution.cuts;
        solution.longest_cut_seconds = std::max(solution.longest_cut_seconds, cut_time.count());
        solution.longest_cut_cpu_seconds =
            std::max(solution.longest_cut_cpu_seconds, ThreadCpuSeconds() - cut_start_cpu);

        // The energy change of the move, summed exactly (quantised costs):
        // the move is kept only if it lowers the energy.
        for (int32_t k = 0; k < size; ++k) {
          moved[k] = static_cast<std::size_t>(labels[block.nodes[k]]);
          graph.update(boost::make_iterator_property_map(moved.begin(),
                                                         boost::identity_property_map()),
                       vertices, static_cast<std::size_t>(k), static_cast<std::size_t>(k),
                       static_cast<std::size_t>(alpha));
        }
        auto moved_label = [&](int32_t i) {
          return partition.node_block[i] == b ? static_cast<int32_t>(moved[partition.node_slot[i]])
                                              : labels[i];
        };
        double delta = 0;
        changed.clear();
        for (int32_t k = 0; k < size; ++k) {
          const int32_t i = block.nodes[k];
          if (static_cast<int32_t>(moved[k]) == labels[i]) continue;
          delta += unary(i, alpha) - unary(i, labels[i]);
          changed.push_back(i);
        }
        for (const std::vector<int32_t>* edges : {&block.inner_edges, &block.boundary_edges}) {
          for (int32_t e : *edges) {
            const int32_t a = problem.edges[e][0], c = problem.edges[e][1];
            const double w = problem.edge_weights[e];
            delta += w * ((moved_label(a) != moved_label(c)) - (labels[a] != labels[c]));
          }
        }
        const double energy = solution.energy + delta;
        if (energy < solution.energy - 1e-10 * std::abs(solution.energy)) {
          for (int32_t i : changed) labels[i] = alpha;
          solution.energy = energy;
          improved = true;
          // A relabelled node changes the moves of its block and of the
          // blocks its edges lead to, in every partition.
          for (size_t r = 0; r < partitions.size(); ++r) {
            const std::vector<int32_t>& node_block = partitions[r].node_block;
            for (int32_t i : changed) {
              unsettle(r, node_block[i]);
              for (int32_t k = adjacency.offsets[i]; k < adjacency.offsets[i + 1]; ++k) {
                unsettle(r, node_block[adjacency.nodes[k]]);
              }
            }
          }
        }
        // Repeating the move (or the improvement just made) cannot help
        // until something changes in or around the block.
        settled[q][static_cast<size_t>(b) * num_labels + alpha] = 1;
      }
    }
    solution.expansion_rounds = round + 1;
    // Stop once a round on each partition found nothing.
    idle_rounds = improved ? 0 : idle_rounds + 1;
    if (idle_rounds == static_cast<int>(partitions.size())) break;
  }
  // The energy from the exact per-move changes equals this sum unless the
  // energy is too large (> 2^23) to be held exactly.
  solution.energy = PottsEnergy(problem, labels);
  return solution;
}

}  // namespace blendseg
