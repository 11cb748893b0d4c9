#include "mesh/mesh.h"

#include <algorithm>

namespace blendseg {

BoundingBox ComputeBoundingBox(const Mesh& mesh) {
  BoundingBox box;
  if (mesh.positions.empty()) return box;
  box.min = box.max = mesh.positions[0];
  for (const Eigen::Vector3d& p : mesh.positions) {
    box.min = box.min.cwiseMin(p);
    box.max = box.max.cwiseMax(p);
  }
  return box;
}

Eigen::Vector3d FaceNormal(const Mesh& mesh, int32_t f) {
  const Triangle& t = mesh.faces[f];
  const Eigen::Vector3d n = (mesh.positions[t[1]] - mesh.positions[t[0]])
                                .cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
  const double len = n.norm();
  return len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
}

double FaceArea(const Mesh& mesh, int32_t f) {
  const Triangle& t = mesh.faces[f];
  return 0.5 * (mesh.positions[t[1]] - mesh.positions[t[0]])
                   .cross(mesh.positions[t[2]] - mesh.positions[t[0]])
                   .norm();
}

Eigen::Vector3d FaceCentroid(const Mesh& mesh, int32_t f) {
  const Triangle& t = mesh.faces[f];
  return (mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.0;
}

EdgeLengthStats ComputeEdgeLengthStats(const Mesh& mesh) {
  EdgeLengthStats stats;
  if (mesh.faces.empty()) return stats;
  std::vector<double> lengths;
  lengths.reserve(mesh.faces.size() * 3);
  double sum = 0;
  for (const Triangle& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      const double len = (mesh.positions[t[(k + 1) % 3]] - mesh.positions[t[k]]).norm();
      lengths.push_back(len);
      sum += len;
    }
  }
  stats.mean = sum / static_cast<double>(lengths.size());
  auto [min_it, max_it] = std::minmax_element(lengths.begin(), lengths.end());
  stats.min = *min_it;
  stats.max = *max_it;
  std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
  stats.median = lengths[lengths.size() / 2];
  return stats;
}

}  // namespace blendseg
