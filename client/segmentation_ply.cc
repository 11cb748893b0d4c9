#include "segmentation_ply.h"

#include <cmath>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "mesh/mesh_io.h"

namespace blendseg::client {

std::array<uint8_t, 3> PatchColor(uint32_t id) {
  constexpr double kGoldenRatioConjugate = 0.6180339887498949;
  const double h = std::fmod(0.11 + id * kGoldenRatioConjugate, 1.0) * 6.0;  // 0..6
  static constexpr double kSaturation[3] = {0.70, 0.50, 0.85};
  static constexpr double kValue[3] = {0.95, 0.80, 0.65};
  const double s = kSaturation[id % 3];
  const double v = kValue[(id / 3) % 3];
  const int sector = static_cast<int>(h) % 6;
  const double frac = h - std::floor(h);
  const double p = v * (1 - s);
  const double q = v * (1 - s * frac);
  const double t = v * (1 - s * (1 - frac));
  double r = 0, g = 0, b = 0;
  switch (sector) {
    case 0: r = v; g = t; b = p; break;
    case 1: r = q; g = v; b = p; break;
    case 2: r = p; g = v; b = t; break;
    case 3: r = p; g = q; b = v; break;
    case 4: r = t; g = p; b = v; break;
    default: r = v; g = p; b = q; break;
  }
  auto to_byte = [](double c) {
    return static_cast<uint8_t>(std::lround(std::fmin(1.0, std::fmax(0.0, c)) * 255.0));
  };
  return {to_byte(r), to_byte(g), to_byte(b)};
}

absl::Status WriteSegmentationPly(const std::string& path, const Mesh& mesh,
                                  const std::vector<uint32_t>& face_patch,
                                  const std::vector<v1::Patch>& patches) {
  if (face_patch.size() != mesh.num_faces()) {
    return absl::InvalidArgumentError(absl::StrCat("segmentation has ", face_patch.size(),
                                                   " face labels but the mesh has ",
                                                   mesh.num_faces(), " faces"));
  }
  std::unordered_map<uint32_t, int32_t> class_of;
  class_of.reserve(patches.size());
  for (const v1::Patch& p : patches) class_of.emplace(p.id(), static_cast<int32_t>(p.patch_class()));

  PlyFaceProperties props;
  props.colors.resize(face_patch.size());
  std::vector<int32_t> patch_values(face_patch.size());
  std::vector<int32_t> class_values(face_patch.size());
  for (size_t f = 0; f < face_patch.size(); ++f) {
    const uint32_t id = face_patch[f];
    props.colors[f] = PatchColor(id);
    patch_values[f] = static_cast<int32_t>(id);
    const auto it = class_of.find(id);
    class_values[f] = it == class_of.end() ? 0 : it->second;
  }
  props.int_properties.emplace_back("patch", std::move(patch_values));
  props.int_properties.emplace_back("class", std::move(class_values));
  return WritePlyFile(path, mesh, props);
}

}  // namespace blendseg::client
