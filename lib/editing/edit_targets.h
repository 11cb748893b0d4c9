// edit_targets.h: what an edit changes, found from the segmentation: the
// blends to edit (or, for add-blends, the sharp edges to round), each with
// its two supporting surfaces, convexity, start trajectory and end
// conditions, and the corner patches that join them.
#ifndef BLENDSEG_EDITING_EDIT_TARGETS_H_
#define BLENDSEG_EDITING_EDIT_TARGETS_H_

#include <map>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "editing/edit_blends.h"
#include "editing/new_trajectory.h"
#include "editing/support_surface.h"
#include "mesh/face_graph.h"
#include "mesh/mesh.h"
#include "patches/patch.h"

namespace blendseg {

struct EditTarget {
  int32_t patch_id = -1;  // the blend patch; -1 for a sharp edge
  const SupportSurface* support[2] = {nullptr, nullptr};
  bool convex = true;
  bool closed = false;
  std::vector<Eigen::Vector3d> old_nodes;  // fitted trajectory or crease polyline
  std::vector<double> old_radii;           // per old node (0 on a crease)
  std::vector<double> old_fractions;       // arclength fraction of each old node
  double old_max_radius = 0;
  TrajectoryEnd ends[2];
  std::vector<int32_t> faces;  // the blend's faces; empty for a sharp edge
};

// Everything the edit needs to know about the segmented mesh.
struct EditScene {
  const Mesh* mesh = nullptr;
  const std::vector<int32_t>* face_patch = nullptr;
  const std::vector<Patch>* patches = nullptr;
  FaceGraph graph;
  std::vector<std::vector<int32_t>> patch_faces;  // per patch id
  // Primitive surfaces by patch id (only primitive patches), oriented outward.
  std::map<int32_t, std::unique_ptr<SupportSurface>> surfaces;
  std::vector<EditTarget> targets;
  std::vector<int32_t> corner_patches;  // blend patches joining targets at a corner
  std::vector<int32_t> end_faces;       // primitive patches targets end at
  double median_edge = 0;               // of the whole mesh
  double diagonal = 0;
};

// BuildEditScene finds the targets for `spec` (see EditBlends for errors).
absl::StatusOr<std::unique_ptr<EditScene>> BuildEditScene(const Mesh& mesh,
                                                          const std::vector<int32_t>& face_patch,
                                                          const std::vector<Patch>& patches,
                                                          const EditSpec& spec);

}  // namespace blendseg

#endif  // BLENDSEG_EDITING_EDIT_TARGETS_H_
