#include "shapes/shapes.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <tuple>

namespace blendseg {
namespace {

constexpr double kPi = 3.14159265358979323846;

// One axis of a rounded-box face grid: a flat run of half-length `half`
// flanked by two arcs of 45 degrees each (the other half of each quarter
// fillet belongs to the neighbouring face).
struct AxisLayout {
  double half = 0;    // flat half-length (inner box half extent)
  double radius = 0;  // fillet radius
  int flat_steps = 1;
  int arc_steps = 0;

  int steps() const { return flat_steps + 2 * arc_steps; }
  // Parameter value at grid line i: flat coordinate, plus arc angle when in
  // an arc (signed; 0 on the flat run).
  void At(int i, double* coord, double* angle) const {
    if (i < arc_steps) {
      *coord = -half;
      *angle = -(kPi / 4) * (arc_steps - i) / arc_steps;
    } else if (i <= arc_steps + flat_steps) {
      *coord = -half + 2 * half * (i - arc_steps) / flat_steps;
      *angle = 0;
    } else {
      *coord = half;
      *angle = (kPi / 4) * (i - arc_steps - flat_steps) / arc_steps;
    }
  }
  // Region of cell i: -1 low arc, 0 flat, +1 high arc.
  int CellRegion(int i) const {
    if (i < arc_steps) return -1;
    if (i < arc_steps + flat_steps) return 0;
    return 1;
  }
};

// Welds vertices generated more than once (along face seams) by their
// position rounded to a tolerance far below the grid spacing.
class VertexWelder {
 public:
  explicit VertexWelder(double tolerance) : inverse_tolerance_(1.0 / tolerance) {}
  int32_t Add(const Eigen::Vector3d& p, std::vector<Eigen::Vector3d>* positions) {
    const auto key = std::make_tuple(std::llround(p.x() * inverse_tolerance_),
                                     std::llround(p.y() * inverse_tolerance_),
                                     std::llround(p.z() * inverse_tolerance_));
    auto [it, inserted] = index_.emplace(key, static_cast<int32_t>(positions->size()));
    if (inserted) positions->push_back(p);
    return it->second;
  }

 private:
  double inverse_tolerance_;
  std::map<std::tuple<long long, long long, long long>, int32_t> index_;
};

}  // namespace

LabelledMesh MakeRoundedBox(const RoundedBoxSpec& spec) {
  LabelledMesh out;
  const double r = std::max(0.0, spec.radius);
  const double h = spec.edge_length;
  const Eigen::Vector3d inner = 0.5 * spec.size - Eigen::Vector3d::Constant(r);
  std::array<AxisLayout, 3> axes;
  for (int a = 0; a < 3; ++a) {
    axes[a].half = inner[a];
    axes[a].radius = r;
    axes[a].flat_steps = std::max(1, static_cast<int>(std::ceil(2 * inner[a] / h)));
    axes[a].arc_steps = r > 0 ? std::max(1, static_cast<int>(std::ceil(r * kPi / 4 / h))) : 0;
  }

  // Patch numbering: planes 0..5, edge fillets 6..17, corners 18..25.
  out.patch_class.assign(6, PatchClass::kPlane);
  std::map<std::array<int, 3>, int32_t> region_patch;  // sign pattern -> patch
  auto patch_of = [&](const std::array<int, 3>& sign) {
    int nonzero = 0;
    for (int s : sign) nonzero += s != 0;
    if (nonzero == 1) {
      for (int a = 0; a < 3; ++a) {
        if (sign[a] != 0) return static_cast<int32_t>(2 * a + (sign[a] > 0 ? 1 : 0));
      }
    }
    auto [it, inserted] = region_patch.emplace(sign, 0);
    if (inserted) {
      it->second = static_cast<int32_t>(out.patch_class.size());
      out.patch_class.push_back(PatchClass::kBlend);
    }
    return it->second;
  };
  // Edge fillets get ids before corners, whatever order faces visit them.
  for (int a = 0; a < 3 && r > 0; ++a) {
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for (int sb : {-1, 1}) {
      for (int sc : {-1, 1}) {
        std::array<int, 3> sign{};
        sign[b] = sb;
        sign[c] = sc;
        patch_of(sign);
      }
    }
  }
  for (int sx : {-1, 1}) {
    for (int sy : {-1, 1}) {
      for (int sz : {-1, 1}) {
        if (r > 0) patch_of({sx, sy, sz});
      }
    }
  }

  VertexWelder welder(1e-9 * spec.size.norm());
  for (int axis = 0; axis < 3; ++axis) {
    for (int side : {-1, 1}) {
      // (u, v) span the face with u x v = side * e_axis (outward).
      int u = (axis + 1) % 3, v = (axis + 2) % 3;
      if (side < 0) std::swap(u, v);
      const AxisLayout& lu = axes[u];
      const AxisLayout& lv = axes[v];
      std::vector<int32_t> grid((lu.steps() + 1) * (lv.steps() + 1));
      for (int i = 0; i <= lu.steps(); ++i) {
        for (int j = 0; j <= lv.steps(); ++j) {
          double cu, au, cv, av;
          lu.At(i, &cu, &au);
          lv.At(j, &cv, &av);
          Eigen::Vector3d q, n;
          q[axis] = side * inner[axis];
          q[u] = cu;
          q[v] = cv;
          n[axis] = side;
          n[u] = std::tan(au);
          n[v] = std::tan(av);
          grid[i * (lv.steps() + 1) + j] = welder.Add(q + r * n.normalized(), &out.mesh.positions);
        }
      }
      for (int i = 0; i < lu.steps(); ++i) {
        for (int j = 0; j < lv.steps(); ++j) {
          std::array<int, 3> sign{};
          sign[axis] = side;
          sign[u] = lu.CellRegion(i);
          sign[v] = lv.CellRegion(j);
          const int32_t patch = patch_of(sign);
          const int32_t a = grid[i * (lv.steps() + 1) + j];
          const int32_t b = grid[(i + 1) * (lv.steps() + 1) + j];
          const int32_t c = grid[(i + 1) * (lv.steps() + 1) + j + 1];
          const int32_t d = grid[i * (lv.steps() + 1) + j + 1];
          out.mesh.faces.push_back({a, b, c});
          out.mesh.faces.push_back({a, c, d});
          out.face_patch.push_back(patch);
          out.face_patch.push_back(patch);
        }
      }
    }
  }
  return out;
}

Mesh MakeIcosphere(double radius, int subdivisions) {
  Mesh mesh;
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  const double base[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                              {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                              {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (const auto& p : base) mesh.positions.push_back(Eigen::Vector3d(p[0], p[1], p[2]).normalized());
  mesh.faces = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int32_t, int32_t>, int32_t> midpoint;
    auto mid = [&](int32_t a, int32_t b) {
      const auto key = std::minmax(a, b);
      auto [it, inserted] = midpoint.emplace(key, static_cast<int32_t>(mesh.positions.size()));
      if (inserted) mesh.positions.push_back((mesh.positions[a] + mesh.positions[b]).normalized());
      return it->second;
    };
    std::vector<Triangle> faces;
    faces.reserve(mesh.faces.size() * 4);
    for (const Triangle& f : mesh.faces) {
      const int32_t ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      faces.push_back({f[0], ab, ca});
      faces.push_back({f[1], bc, ab});
      faces.push_back({f[2], ca, bc});
      faces.push_back({ab, bc, ca});
    }
    mesh.faces = std::move(faces);
  }
  for (Eigen::Vector3d& p : mesh.positions) p *= radius;
  return mesh;
}

Mesh MakeCylinderTube(double radius, double height, int segments, int rings) {
  Mesh mesh;
  for (int j = 0; j <= rings; ++j) {
    for (int i = 0; i < segments; ++i) {
      const double phi = 2 * kPi * i / segments;
      mesh.positions.emplace_back(radius * std::cos(phi), radius * std::sin(phi),
                                  height * j / rings);
    }
  }
  for (int j = 0; j < rings; ++j) {
    for (int i = 0; i < segments; ++i) {
      const int32_t a = j * segments + i;
      const int32_t b = j * segments + (i + 1) % segments;
      const int32_t c = a + segments;
      const int32_t d = b + segments;
      mesh.faces.push_back({a, b, d});
      mesh.faces.push_back({a, d, c});
    }
  }
  return mesh;
}

Mesh MakeGridPlane(double size, int n) {
  Mesh mesh;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      mesh.positions.emplace_back(size * (static_cast<double>(i) / n - 0.5),
                                  size * (static_cast<double>(j) / n - 0.5), 0.0);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int32_t a = j * (n + 1) + i;
      mesh.faces.push_back({a, a + 1, a + n + 2});
      mesh.faces.push_back({a, a + n + 2, a + n + 1});
    }
  }
  return mesh;
}

}  // namespace blendseg
