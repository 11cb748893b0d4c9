// repair.h: validation of an input mesh and the safe repairs the pipeline
// makes before it runs.
#ifndef BLENDSEG_MESH_REPAIR_H_
#define BLENDSEG_MESH_REPAIR_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/cancel.h"
#include "mesh/mesh.h"

namespace blendseg {

struct MeshLimits {
  // Largest accepted face count. Default 5,000,000.
  uint64_t max_faces = 5'000'000;
  // Largest accepted vertex count (checked on Draco streams before they
  // are decoded, and on raw requests). Default 3 x the default max_faces.
  uint64_t max_vertices = 15'000'000;
};

// ValidateMesh checks what no repair can fix and returns INVALID_ARGUMENT
// with a message naming the first problem:
//  - no faces ("mesh has no faces" / "has 0 faces; a point cloud is not
//    accepted" when it has vertices);
//  - more faces than limits.max_faces;
//  - a corner index < 0 or >= #V ("face 12 corner 2 refers to vertex 99 but
//    the mesh has 40 vertices");
//  - a NaN or infinite coordinate ("vertex 7 has a non-finite coordinate");
//  - all faces degenerate (nothing left after repair is caught by
//    RepairMesh).
absl::Status ValidateMesh(const Mesh& mesh, const MeshLimits& limits = {});

// RepairKind numbers match blendseg.v1.RepairKind.
enum class RepairKind : int {
  kWeldedVertices = 1,
  kDroppedZeroAreaFaces = 2,
  kDroppedDuplicateFaces = 3,
  kReorientedFaces = 4,
  kNonManifoldEdges = 5,
  kNonManifoldVertices = 6,
  kUnreferencedVertices = 7,
};

struct RepairAction {
  RepairKind kind;
  uint64_t count = 0;      // elements touched
  std::string detail;      // e.g. "welded 120 vertices onto 40 positions"
  // Up to 16 affected element indices in the INPUT mesh (vertices for
  // welded/unreferenced/non-manifold vertices, faces for dropped/reoriented
  // faces, for non-manifold edges one face on each such edge).
  std::vector<uint64_t> examples;
};

struct RepairOptions {
  // Merge vertices with bitwise-identical positions. Default true.
  bool weld_duplicate_vertices = true;
  // Drop faces with repeated corners or (numerically) zero area: area <=
  // zero_area_tolerance * (bbox diagonal)^2, the box of the part's vertices
  // (PartVertices, mesh/part_scale.h: unreferenced vertices and far
  // outliers left out). Default true / 1e-14.
  bool drop_zero_area_faces = true;
  double zero_area_tolerance = 1e-14;
  // Drop a face whose three vertices (in any order) equal an earlier face's.
  // Default true.
  bool drop_duplicate_faces = true;
  // Flip faces so that faces sharing a manifold edge traverse it in opposite
  // directions (BFS per connected component, starting at its lowest face id),
  // then flip each closed component whose signed volume is negative so that
  // normals point outwards. Default true.
  bool orient_faces = true;
};

// RepairedMesh is the pipeline's working mesh and how it maps to the input.
struct RepairedMesh {
  Mesh mesh;  // welded, cleaned, oriented; unreferenced vertices removed
  // For every working face, the input face it came from (#F_working).
  std::vector<int32_t> input_face;
  // For every input face, its working face, or -1 when it was dropped
  // (#F_input).
  std::vector<int32_t> working_face;
  // What was done, one entry per kind that happened (in RepairKind order).
  // Non-manifold edges and vertices are reported, not changed: the face
  // graph treats a non-manifold edge as a cut.
  std::vector<RepairAction> actions;
};

// RepairMesh validates (as ValidateMesh) and repairs `input`. Returns
// INVALID_ARGUMENT when validation fails or when no face is left after
// dropping degenerate ones; CANCELLED/DEADLINE_EXCEEDED from `cancel`.
// Preconditions: none beyond those ValidateMesh checks. Runs in
// O(#F log #F).
absl::StatusOr<RepairedMesh> RepairMesh(const Mesh& input, const RepairOptions& options = {},
                                        const MeshLimits& limits = {},
                                        const CancelToken* cancel = nullptr);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_REPAIR_H_
