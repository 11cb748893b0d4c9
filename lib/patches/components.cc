#include "patches/components.h"

namespace blendseg {

Components LabelComponents(const FaceGraph& graph, const std::vector<int32_t>& face_label) {
  const int32_t num_faces = static_cast<int32_t>(face_label.size());
  Components out;
  out.face_component.assign(num_faces, -1);
  std::vector<int32_t> stack;
  for (int32_t seed = 0; seed < num_faces; ++seed) {
    if (out.face_component[seed] >= 0) continue;
    const int32_t id = out.count++;
    out.face_component[seed] = id;
    stack.push_back(seed);
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int k = 0; k < 3; ++k) {
        const int32_t g = graph.Neighbour(f, k);
        if (g < 0 || out.face_component[g] >= 0 || face_label[g] != face_label[f]) continue;
        out.face_component[g] = id;
        stack.push_back(g);
      }
    }
  }
  return out;
}

}  // namespace blendseg
