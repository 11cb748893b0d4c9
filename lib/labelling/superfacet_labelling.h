// superfacet_labelling.h: stage 3 of the paper (4.2, eq. 5-9): every
// superfacet is labelled plane, sphere, cylinder, other quadric, cone or
// blend by a multi-label MRF on the superfacet adjacency graph, and the
// labels are split into connected instances.
#ifndef BLENDSEG_LABELLING_SUPERFACET_LABELLING_H_
#define BLENDSEG_LABELLING_SUPERFACET_LABELLING_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/stage.h"
#include "curvature/curvature.h"
#include "labelling/initial_labelling.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"
#include "superfacets/superfacets.h"

namespace blendseg {

// Labels of eq. 5 (1..5) plus the blends kept from stage 1.
enum class SurfaceLabel : uint8_t {
  kPlane = 1,
  kSphere = 2,
  kCylinder = 3,
  kOtherQuadric = 4,
  kCone = 5,
  kBlend = 6,
};

struct SuperfacetLabellingOptions {
  // sigma of the Gaussians of eq. 5 on the normalised K1, K3, K4. The paper
  // gives no value. Default 0.3.
  double sigma = 0.3;
  // beta: weight of the smoothness term of eq. 6 (paper: 0.8).
  double beta = 0.8;
  // xi of eq. 8 in multiples of the mean edge length. Default 1.0.
  double xi = 1.0;
  // K3 normalisation (the paper says "variance of k1"; on curvatures
  // normalised to [0, 1] a variance is tiny): K3 = min(1, var(kappa1) /
  // k3_variance_scale). Default 0.01 (a standard deviation of 0.1).
  double k3_variance_scale = 0.01;
  // Instances: adjacent superfacets of one label are split when the mean
  // dihedral angle along their shared boundary exceeds instance_angle
  // (radians, default 0.35 = 20 degrees) or their K1 differ by more than
  // instance_curvature (normalised, default 0.3).
  double instance_angle = 0.35;
  double instance_curvature = 0.3;
};

// Per-superfacet geometric properties of 4.2.1 (over the faces of the
// superfacet's majority stage-1 class).
struct SuperfacetProperties {
  InitialClass majority = InitialClass::kQuadric;
  double k1 = 0, k2 = 0;  // K1, K2: mean normalised |k1|, |k2|
  double k3 = 0;          // K3: normalised variance of kappa1
  double k4 = 0;          // K4 = K1 - K2
  Eigen::Vector3d w1 = Eigen::Vector3d::UnitX(), w2 = Eigen::Vector3d::UnitY();  // mean directions
  double raw_k1 = 0, raw_k2 = 0;  // mean signed curvatures, 1/length
};

struct SuperfacetLabelling {
  std::vector<SuperfacetProperties> properties;  // per superfacet
  std::vector<SurfaceLabel> superfacet_label;    // per superfacet
  std::vector<int32_t> superfacet_instance;      // per superfacet, 0..instance_count-1
  std::vector<SurfaceLabel> instance_label;      // per instance
  int32_t instance_count = 0;
  double energy = 0;                             // U'(l) of eq. 6
};

// RunSuperfacetLabelling computes the properties, minimises eq. 6 (data term
// eq. 7 = 1 - eq. 5; smoothness eq. 8 on W of eq. 9, as a Potts model like
// stage 1) with superfacets of majority class blend fixed to kBlend, and
// splits each label into instances. Curvatures are normalised as in stage 1
// (options.curvature_length of `initial`). Errors: INVALID_ARGUMENT for
// options out of range; CANCELLED / DEADLINE_EXCEEDED from the context.
absl::StatusOr<SuperfacetLabelling> RunSuperfacetLabelling(
    const Mesh& mesh, const FaceGraph& graph, const FaceCurvature& curvature,
    const std::vector<InitialClass>& face_class, const Superfacets& superfacets,
    const InitialLabellingOptions& initial, const SuperfacetLabellingOptions& options,
    const RunContext& context);

// ValidateSuperfacetLabellingOptions names the first option out of range (INVALID_ARGUMENT).
absl::Status ValidateSuperfacetLabellingOptions(const SuperfacetLabellingOptions& options);

}  // namespace blendseg

#endif  // BLENDSEG_LABELLING_SUPERFACET_LABELLING_H_
