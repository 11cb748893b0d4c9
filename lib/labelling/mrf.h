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

struct PottsSolution {
  std::vector<int32_t> labels;  // num_nodes
  double energy = 0;
  int expansion_rounds = 0;     // full passes over the labels
};

// PottsEnergy of a labelling.
double PottsEnergy(const PottsProblem& problem, const std::vector<int32_t>& labels);

// SolvePotts runs alpha expansion from the labelling that minimises the unary
// terms alone, cycling through the labels until a full pass lowers the energy
// by no more than a relative 1e-10 (or `max_rounds` passes). With two labels
// the result is the exact optimum; with more it is within a factor 2 of it
// (Potts). Costs are rounded to multiples of 2^-30 first, so that sums are
// exact and the result does not depend on the order of floating-point
// additions (labels are then identical for inputs that differ only by
// rounding). Errors: INVALID_ARGUMENT for malformed problems (sizes,
// negative or non-finite costs, bad node index); CANCELLED /
// DEADLINE_EXCEEDED from `cancel`, checked before every expansion.
absl::StatusOr<PottsSolution> SolvePotts(const PottsProblem& problem, int max_rounds = 10,
                                         const CancelToken* cancel = nullptr);

}  // namespace blendseg

#endif  // BLENDSEG_LABELLING_MRF_H_
