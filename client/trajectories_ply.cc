#include "trajectories_ply.h"

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "segmentation_ply.h"

namespace blendseg::client {
namespace {

struct Polyline {
  uint32_t patch = 0;
  const v1::Trajectory* trajectory = nullptr;
};

}  // namespace

absl::Status WriteTrajectoriesPly(const std::string& path, const std::vector<v1::Patch>& patches) {
  std::vector<Polyline> lines;
  for (const v1::Patch& patch : patches) {
    if (!patch.has_blend()) continue;
    const v1::BlendParams& blend = patch.blend();
    if (blend.sections_size() > 0) {
      for (const v1::BlendSection& section : blend.sections()) {
        lines.push_back({patch.id(), &section.trajectory()});
      }
    } else if (blend.has_trajectory()) {
      lines.push_back({patch.id(), &blend.trajectory()});
    }
  }
  size_t vertex_count = 0, edge_count = 0;
  for (const Polyline& line : lines) {
    const size_t n = static_cast<size_t>(line.trajectory->points_size());
    vertex_count += n;
    if (n >= 2) edge_count += n - 1 + (line.trajectory->closed() && n >= 3 ? 1 : 0);
  }

  std::ofstream out(path, std::ios::trunc);
  if (!out) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", std::strerror(errno)));
  }
  out.precision(17);
  out << "ply\nformat ascii 1.0\ncomment blendseg rolling-ball centre trajectories\n"
      << "element vertex " << vertex_count << "\nproperty double x\nproperty double y\n"
      << "property double z\nelement edge " << edge_count
      << "\nproperty int vertex1\nproperty int vertex2\nproperty int patch\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (const Polyline& line : lines) {
    for (const v1::Vec3& p : line.trajectory->points()) {
      out << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
    }
  }
  size_t first = 0;
  for (const Polyline& line : lines) {
    const size_t n = static_cast<size_t>(line.trajectory->points_size());
    const std::array<uint8_t, 3> color = PatchColor(line.patch);
    auto edge = [&](size_t a, size_t b) {
      out << a << ' ' << b << ' ' << line.patch << ' ' << int{color[0]} << ' ' << int{color[1]}
          << ' ' << int{color[2]} << '\n';
    };
    for (size_t i = 0; n >= 2 && i + 1 < n; ++i) edge(first + i, first + i + 1);
    if (line.trajectory->closed() && n >= 3) edge(first + n - 1, first);
    first += n;
  }
  out.close();
  if (!out) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace blendseg::client
