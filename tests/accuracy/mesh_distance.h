// mesh_distance.h: surface-to-surface distances between two triangle meshes
// and the "kept vertices" check of an edit, for the accuracy tests
// (tests/accuracy/run_edit_accuracy.py through blendseg-mesh-distance).
//
// Sampling: each face of a source surface S (both ways, A -> B and B -> A)
// carries the lattice of its n x n split, n = ceil(longest edge / spacing),
// spacing = spacing_edge_frac * S's median edge length: points v0 + (i e1 +
// j e2) / n, i + j <= n, the mesh vertices among them (queried once). Each
// point's distance to the other surface is exact (closest point on its
// triangles, CGAL AABB tree).
//
// Hausdorff distance (symmetric) = the largest sampled distance. Every
// sample is a point of the surface, so it is a lower bound, and since the
// distance is 1-Lipschitz and every point of a face is within L / (n sqrt 3)
// of a lattice point (L its longest edge; the circumradius of a sub-triangle
// is at most its longest edge over sqrt 3), the true value lies in
// [hausdorff, hausdorff + hausdorff_bound], hausdorff_bound = the largest
// such covering radius (<= spacing / sqrt 3). The bound is loose: the
// extreme distances of two triangle meshes sit at or next to vertices in
// practice. Against CGAL's bounded-error value (--cgal): GT rounded block
// r = 6 vs r = 12, 4.395 both (CGAL 0.35 s); the analytic r = 12 block
// (shapes.h) vs GT r = 12, 0.0261139 both (CGAL 57 s); an edited block
// (r 6 -> 12) vs GT r = 12, 0.03189 sampled vs CGAL's [0.03247, 0.03247 +
// 0.0123] (CGAL 35 s): 6e-4 mm, 5e-6 of the diagonal, below. The sampling
// takes 1.1-1.5 s of CPU on two 40k-face meshes.
//
// Mean distance = the area-weighted mean of d(p, other surface) over S,
// integrated per sub-triangle as its area times the mean of its three
// corner values (exact where the distance is linear, e.g. between parallel
// or tilted planes). The error is at most the same covering radius
// (Lipschitz) and in practice orders of magnitude smaller: on the analytic
// r = 12 block vs GT r = 12, halving the spacing moves the mean by 3e-4 mm
// (2.4e-6 of the diagonal, 1 % of the edit test's limit). mean_coarse (the
// same rule on the faces themselves, vertex values only) is reported as a
// convergence check. Symmetric mean = the larger of the two one-sided means
// (like the Hausdorff distance, it sees missing as well as extra surface).
//
// Optionally, CGAL's bounded-error symmetric Hausdorff distance
// (PMP::bounded_error_symmetric_Hausdorff_distance: true value in [h, h +
// error bound]) as a cross-check; it is slow on nearly coincident meshes
// (tens of seconds on two 40k-face tessellations of one surface).
#ifndef BLENDSEG_TESTS_ACCURACY_MESH_DISTANCE_H_
#define BLENDSEG_TESTS_ACCURACY_MESH_DISTANCE_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "mesh/mesh.h"

namespace blendseg::accuracy {

struct DistanceOptions {
  // Lattice spacing as a fraction of the sampled surface's median edge
  // length (each side uses its own). > 0.
  double spacing_edge_frac = 0.5;
  // Also run CGAL's bounded-error Hausdorff distance and check that it
  // agrees with the sampled one.
  bool cgal_hausdorff = false;
  // Its error bound as a fraction of A's bounding-box diagonal. > 0.
  double cgal_error_frac = 1e-4;
};

// One direction, source surface S -> other surface O.
struct OneSidedDistance {
  double area = 0;             // area of S
  int64_t samples = 0;         // lattice points queried
  double spacing = 0;          // lattice spacing, mesh units
  double covering_radius = 0;  // every point of S is this close to a sample
  double mean = 0;             // area-weighted mean of d(p, O)
  double mean_coarse = 0;      // the same from the vertex values only
  double max = 0;              // largest sampled d(p, O): <= h(S, O)
};

struct DistanceReport {
  double bbox_diag = 0;        // of A; the relative values divide by it
  double hausdorff = 0;        // symmetric, sampled (a lower bound)
  double hausdorff_bound = 0;  // true value in [hausdorff, hausdorff + this]
  double mean = 0;             // max of the one-sided means
  OneSidedDistance a_to_b;
  OneSidedDistance b_to_a;
  int64_t degenerate_faces_a = 0;  // zero-area faces left out (they add no area)
  int64_t degenerate_faces_b = 0;
  double sampling_ms = 0;
  // With DistanceOptions::cgal_hausdorff only.
  double cgal_hausdorff = 0;  // true value in [cgal_hausdorff, + cgal_error]
  double cgal_error = 0;
  double cgal_ms = 0;
};

// ComputeMeshDistance of meshes `a` and `b` (triangle meshes, any
// connectivity: non-manifold input is split into manifold pieces for CGAL,
// which does not move any point). Zero-area faces are ignored.
// INVALID_ARGUMENT: a mesh without a face of positive area, a bad option;
// INTERNAL: a CGAL failure, or CGAL's Hausdorff interval and the sampled one
// do not overlap.
absl::StatusOr<DistanceReport> ComputeMeshDistance(const Mesh& a, const Mesh& b,
                                                   const DistanceOptions& options = {});

// A region around an edit: input vertices within `far` of `zone`'s surface
// (mesh units) may change; the others must be kept.
struct KeptZone {
  Mesh zone;
  double far = 0;
};

struct KeptReport {
  int64_t input_vertices = 0;
  int64_t kept = 0;         // input vertices whose position appears bit-identically in A
  int64_t far = 0;          // input vertices farther than `far` from every zone
  int64_t far_kept = 0;     // of those, kept
  int64_t far_missing = 0;  // of those, missing from A (must be 0)
  std::vector<Eigen::Vector3d> far_missing_examples;  // up to 10, for the report
};

// CheckKeptVertices compares the positions (all three doubles bit for bit)
// of `input` with those of `edited`. With no zone at all, every input vertex
// counts as far.
KeptReport CheckKeptVertices(const Mesh& input, const Mesh& edited,
                             const std::vector<KeptZone>& zones);

// NewVertexZone: the faces of `edited` that use a vertex whose position
// `input` does not have (the surface the edit created), as a mesh.
Mesh NewVertexZone(const Mesh& input, const Mesh& edited);

}  // namespace blendseg::accuracy

#endif  // BLENDSEG_TESTS_ACCURACY_MESH_DISTANCE_H_
