// trajectories_ply.h: the rolling-ball centre curves of a segmentation as a
// PLY of polylines (vertices joined by edges), written next to
// segmentation.ply so that a viewer (MeshLab & co.) shows the ball paths
// over the mesh.
#ifndef BLENDSEG_CLIENT_TRAJECTORIES_PLY_H_
#define BLENDSEG_CLIENT_TRAJECTORIES_PLY_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "blendseg/v1/blendseg.pb.h"

namespace blendseg::client {

// WriteTrajectoriesPly writes every blend's trajectory (every section's, when
// the blend has sections) as ASCII PLY: vertex x, y, z (double) and edge
// vertex1, vertex2, int patch, uchar red/green/blue (PatchColor of the
// patch, as in segmentation.ply). A closed trajectory gets its closing edge.
// A result without trajectories gives a valid file with no vertices. Write
// errors name the path.
absl::Status WriteTrajectoriesPly(const std::string& path, const std::vector<v1::Patch>& patches);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_TRAJECTORIES_PLY_H_
