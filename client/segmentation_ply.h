// segmentation_ply.h: the coloured segmentation mesh the CLI writes next to
// result.json, for viewing in MeshLab & co.
#ifndef BLENDSEG_CLIENT_SEGMENTATION_PLY_H_
#define BLENDSEG_CLIENT_SEGMENTATION_PLY_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "blendseg/v1/blendseg.pb.h"
#include "mesh/mesh.h"

namespace blendseg::client {

// PatchColor is the display colour of patch `id`: hues step by the golden
// ratio (0.618...) around the colour wheel, so consecutive ids get far-apart
// hues and any number of patches stays well spread; saturation and value
// alternate over three levels so that hues that come close again still
// differ. Deterministic: the same id always gives the same colour.
std::array<uint8_t, 3> PatchColor(uint32_t id);

// WriteSegmentationPly writes `mesh` (the input as read, in its face order)
// as binary PLY with per-face uchar red/green/blue (PatchColor of the face's
// patch) and int face properties `patch` (face_patch[f]) and `class` (the
// PatchClass number of that patch; 0 when the id is not in `patches`).
// Preconditions: face_patch.size() == mesh.num_faces(), else
// INVALID_ARGUMENT. Write errors come from WritePlyFile (with the path).
absl::Status WriteSegmentationPly(const std::string& path, const Mesh& mesh,
                                  const std::vector<uint32_t>& face_patch,
                                  const std::vector<v1::Patch>& patches);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_SEGMENTATION_PLY_H_
