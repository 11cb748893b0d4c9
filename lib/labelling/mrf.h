// mrf.h: multi-label Potts MRF minimisation by graph-cut alpha expansion
// (Boykov, Veksler & Zabih 2001) on CGAL's max-flow graph.
#ifndef BLENDSEG_LABELLING_MRF_H_
#define BLENDSEG_LABELLING_MRF_H_

#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/cancel.h"

namespace blendseg {

// PottsProblem: minimise E(l) = sum_i unary[i * num_labels + l_i] +
// sum_(i,j) in edges weight_ij * [l_i != l_j].
struct PottsProblem {
  int32_t num_nodes = 0;
  int32_t num_labels = 0;
  std::vector<double> unary;                   // num_nodes * num_labels, finite, >= 0
  std::vector<std::array<int32_t, 2>> edges;   // node pairs, i != j
  std::vector<double> edge_weights;            // per edge, finite, >= 0
};

// PottsSolverOptions: how SolvePotts bounds its work.
struct PottsSolverOptions {
  // Passes over the labels; the solver stops earlier once a pass no longer
  // lowers the energy. Default 10.
  int max_rounds = 10;
  // Most nodes in one min cut (a max-flow call cannot be interrupted); 0 =
  // no bound, one cut over the whole graph per move. A larger graph is split
  // into blocks of at most this many nodes, and each move is made block by
  // block (see SolvePotts). Default 30000: on the face graphs of CAD meshes
  // one such cut takes ~12 ms of CPU at most on a loaded core (the whole
  // graph of a 250K-face mesh: 200 ms), so a deadline frees the worker
  // quickly whatever the mesh size; the 22 ground-truth meshes (38-41K
  // faces), a 138K-face and a 253K-face one get the same labels as with
  // whole-graph cuts (tests/labelling/mrf_bench.cc).
  int32_t max_nodes_per_cut = 30000;
};

struct PottsSolution {
  std::vector<int32_t> labels;  // num_nodes
  double energy = 0;
  int expansion_rounds = 0;     // full passes over the labels
  int64_t cuts = 0;             // max-flow calls
  // The longest single max-flow call, in wall-clock time (what a deadline
  // waits for) and in the thread's CPU time (its own cost, without waits for
  // a core).
  double longest_cut_seconds = 0;
  double longest_cut_cpu_seconds = 0;
};

// PottsEnergy of a labelling.
double PottsEnergy(const PottsProblem& problem, const std::vector<int32_t>& labels);

// SolvePotts runs alpha expansion from the labelling that minimises the unary
// terms alone, cycling through the labels until a full pass lowers the energy
// by no more than a relative 1e-10 (or `options.max_rounds` passes).
//
// On graphs of at most `options.max_nodes_per_cut` nodes (or with no bound)
// every move is one min cut over the whole graph: with two labels the result
// is the exact optimum, with more it is within a factor 2 of it (Potts).
// Larger graphs are split into blocks grown breadth-first over the edges,
// twice with different seeds (deterministic), and the passes alternate
// between the two partitions, making every move block by block. A block move
// is the exact expansion move restricted to the block, the nodes outside it
// keeping their labels, so the energy never increases; but the result is
// only optimal against these block moves (hence against any single-node
// change). It misses a relabelling that only pays as a whole when the
// region does not fit in one block of either partition: boss_plate_sharp
// (41K faces) with blocks of 15K faces or fewer keeps a 2.7K-face cylinder
// wall that the whole-graph move relabels, 0.4% higher in energy. Passes
// stop once a pass on each partition found nothing; block moves are skipped
// while nothing in or next to their block changed since they last failed.
//
// Costs are rounded to multiples of 2^-30 first, so that sums are exact and
// the result does not depend on the order of floating-point additions
// (labels are then identical for inputs that differ only by rounding).
// Errors: INVALID_ARGUMENT for malformed problems (sizes, negative or
// non-finite costs, bad node index) or options; CANCELLED /
// DEADLINE_EXCEEDED from `cancel`, checked before every cut and between the
// steps of the set-up.
absl::StatusOr<PottsSolution> SolvePotts(const PottsProblem& problem,
                                         const PottsSolverOptions& options,
                                         const CancelToken* cancel = nullptr);

// SolvePotts with the default options but `max_rounds`.
absl::StatusOr<PottsSolution> SolvePotts(const PottsProblem& problem, int max_rounds = 10,
                                         const CancelToken* cancel = nullptr);

}  // namespace blendseg

#endif  // BLENDSEG_LABELLING_MRF_H_
