#include "fitting/face_sample.h"

namespace blendseg {

FitSample SampleFaceVertices(const Mesh& mesh, const std::vector<int32_t>& faces,
                             std::vector<int32_t>* vertex_slot) {
  std::vector<int32_t> own_slots;
  if (vertex_slot == nullptr) {
    own_slots.assign(mesh.positions.size(), -1);
    vertex_slot = &own_slots;
  }
  std::vector<int32_t>& slot_of = *vertex_slot;
  std::vector<int32_t> touched;
  FitSample sample;
  for (int32_t f : faces) {
    const Eigen::Vector3d normal = FaceNormal(mesh, f);
    const double area = FaceArea(mesh, f);
    for (int32_t v : mesh.faces[f]) {
      if (slot_of[v] < 0) {
        slot_of[v] = static_cast<int32_t>(sample.points.size());
        touched.push_back(v);
        sample.points.push_back(mesh.positions[v]);
        sample.normals.push_back(Eigen::Vector3d::Zero());
        sample.weights.push_back(0);
      }
      const int32_t slot = slot_of[v];
      sample.normals[slot] += area * normal;
      sample.weights[slot] += area / 3;
    }
  }
  for (int32_t v : touched) slot_of[v] = -1;
  for (Eigen::Vector3d& n : sample.normals) {
    const double len = n.norm();
    n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::UnitZ();
  }
  return sample;
}

}  // namespace blendseg
