// superfacets.h: stage 2 of the paper (4.1): clusters of ~lambda faces whose
// boundaries follow the stage-1 regions, by farthest-point seeding inside
// each stage-1 region and Lloyd iterations with multi-source Dijkstra on the
// face graph.
#ifndef BLENDSEG_SUPERFACETS_SUPERFACETS_H_
#define BLENDSEG_SUPERFACETS_SUPERFACETS_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "labelling/initial_labelling.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"

namespace blendseg {

struct SuperfacetOptions {
  // lambda: down-sampling scale; about #F / lambda superfacets (paper: 100).
  double lambda = 100;
  // alpha: weight of the angular term in the eq. 4 edge weight (paper: 100).
  // The angular term 1 - cos(normal angle) is measured in units of the mean
  // edge length so that the weight is scale invariant.
  double alpha = 100;
  // eps1 factors of eq. 4: eps1 = eps_same * geo / d between faces of the same
  // stage-1 class, eps_different * geo / d otherwise (paper: 0.2 and 1.2).
  double eps_same = 0.2;
  double eps_different = 1.2;
  // Lloyd iteration cap; iterations stop earlier once no face changes
  // superfacet. Default 20.
  int max_iterations = 20;
  // Iterations also stop once at most this fraction of the faces changed
  // superfacet in one iteration. The paper iterates until nothing changes
  // (0); the last iterations move a handful of faces along superfacet
  // borders, which the fitting stage redraws anyway. Default 0.002.
  double converged_fraction = 0.002;
};

struct Superfacets {
  std::vector<int32_t> face_superfacet;  // #F, 0..count-1
  int32_t count = 0;
  int iterations = 0;       // Lloyd iterations run
  bool converged = false;   // the last iteration moved at most converged_fraction
};

// BuildSuperfacets clusters the faces. Seeds: the first seed of every
// connected stage-1 region is its lowest-index face; further seeds are
// placed one at a time at the face farthest (geodesically along centroid
// paths, within its own region) from all seeds, ties to the lower face
// index, until round(#F / lambda) seeds (at least one per region); seeds
// number the superfacets in that order. Iterations: each superfacet's centre
// is its face nearest to the area-weighted mean of its centroids (ties: the
// lower face index); faces are reassigned to the nearest centre by
// multi-source Dijkstra with the eq. 4 weight
//   w(f, g) = (geo + alpha * ang * mean_edge) / d + eps1(f, g),
// geo = centroid distance, ang = 1 - cos(angle between normals), d = part
// diameter; a face at equal distance from several centres takes the
// superfacet of its neighbour on a shortest path that comes first in
// (distance, face index) order. Lengths are rounded to multiples of 2^-32 d
// (weights to at least one; a coarser power of two only if the arcs' total
// length reaches 2^19 d), so that path sums are exact. Every superfacet
// is edge-connected. Deterministic (the same for any thread count) and
// independent of pose and scale. Cost: seeding about #F ln(#F / lambda)
// Dijkstra steps, in parallel over regions; an iteration regrows only the
// superfacets whose centre moved. Errors: INVALID_ARGUMENT for options out
// of range, CANCELLED / DEADLINE_EXCEEDED from the context (checked during
// seeding and at every iteration).
absl::StatusOr<Superfacets> BuildSuperfacets(const Mesh& mesh, const FaceGraph& graph,
                                             const std::vector<InitialClass>& face_class,
                                             const SuperfacetOptions& options,
                                             const RunContext& context);

// ValidateSuperfacetOptions names the first option out of range (INVALID_ARGUMENT).
absl::Status ValidateSuperfacetOptions(const SuperfacetOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_SUPERFACETS_SUPERFACETS_H_
