// initial_labelling.h: stage 1 of the paper (4.1.1, eq. 1-3): every face is
// labelled quadric (1), blend (2) or irregular (3) from its principal
// curvatures by a multi-label MRF solved with graph-cut alpha expansion.
#ifndef BLENDSEG_LABELLING_INITIAL_LABELLING_H_
#define BLENDSEG_LABELLING_INITIAL_LABELLING_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "curvature/curvature.h"
#include "labelling/mrf.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"

namespace blendseg {

enum class InitialClass : uint8_t { kQuadric = 1, kBlend = 2, kIrregular = 3 };

struct InitialLabellingOptions {
  // Curvature normalisation (the paper leaves it open): kappa = min(1, |k| *
  // curvature_length * D), D = PartDiameter (mesh/part_scale.h, the
  // rotation-invariant analogue of the bounding-box diagonal). A radius of
  // curvature of curvature_length * D or less counts as fully bent. Scale and
  // pose invariant by construction. Default 0.05.
  double curvature_length = 0.05;
  // sigma1 of the Gaussians G(k) = exp(-k^2 / 2 sigma1^2) in eq. 1, on
  // normalised curvature. Default 0.3.
  double sigma1 = 0.3;
  // beta1: weight of the smoothness term in eq. 2. Default 1.0.
  double beta1 = 1.0;
  // xi of eq. 8, in multiples of the mean edge length. Default 1.0.
  double xi = 1.0;
};

struct InitialLabelling {
  std::vector<InitialClass> face_class;  // #F
  double energy = 0;                     // U(l) of eq. 2 at the solution
};

// RunInitialLabelling minimises eq. 2 over the face graph: data term D_i(l) =
// 1 - P(l | kappa1, kappa2) (eq. 1, 3) and the smoothness term of eq. 8 on
// W = (k1 d1, k2 d2) (eq. 9), which for equal labels costs min(1, xi
// |W_i - W_j|) and 1 otherwise; as the equal-label cost does not depend on
// the labelling beyond a constant, it is solved as a Potts model with arc
// weight beta1 * (1 - min(1, xi |W_i - W_j|)) by CGAL's alpha expansion.
absl::StatusOr<InitialLabelling> RunInitialLabelling(const Mesh& mesh, const FaceGraph& graph,
                                                     const FaceCurvature& curvature,
                                                     const InitialLabellingOptions& options,
                                                     const RunContext& context);

// InitialLabellingProblem is eq. 2 as a Potts problem: one node per face,
// labels 0..2 = quadric, blend, irregular; eq. 2's energy is the Potts
// energy plus constant_energy (the label-independent part of the smoothness
// term). RunInitialLabelling solves it; it is exposed so that tests and
// benchmarks can run the solver on real problems with options of their own.
struct InitialLabellingProblem {
  PottsProblem problem;
  double constant_energy = 0;
};
InitialLabellingProblem BuildInitialLabellingProblem(const Mesh& mesh, const FaceGraph& graph,
                                                     const FaceCurvature& curvature,
                                                     const InitialLabellingOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_LABELLING_INITIAL_LABELLING_H_
