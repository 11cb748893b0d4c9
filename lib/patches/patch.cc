#include "patches/patch.h"

namespace blendseg {

std::string_view PatchClassName(PatchClass patch_class) {
  switch (patch_class) {
    case PatchClass::kPlane: return "plane";
    case PatchClass::kCylinder: return "cylinder";
    case PatchClass::kCone: return "cone";
    case PatchClass::kSphere: return "sphere";
    case PatchClass::kTorus: return "torus";
    case PatchClass::kBlend: return "blend";
    case PatchClass::kFreeform: return "freeform";
  }
  return "freeform";
}

}  // namespace blendseg
