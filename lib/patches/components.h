// components.h: connected components of equally labelled faces.
#ifndef BLENDSEG_PATCHES_COMPONENTS_H_
#define BLENDSEG_PATCHES_COMPONENTS_H_

#include <cstdint>
#include <vector>

#include "mesh/face_graph.h"

namespace blendseg {

struct Components {
  std::vector<int32_t> face_component;  // #F, 0..count-1
  int32_t count = 0;
};

// LabelComponents splits faces into maximal sets connected through face-graph
// arcs whose two faces have the same label. Components are numbered in order
// of their lowest face index, so the numbering depends only on connectivity
// and labels (not on positions, pose or scale). `face_label` has #F entries.
Components LabelComponents(const FaceGraph& graph, const std::vector<int32_t>& face_label);

}  // namespace blendseg

#endif  // BLENDSEG_PATCHES_COMPONENTS_H_
