#include "refinement/blend_roles.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

// Shared boundary of two regions: total length and tangent length.
struct Boundary {
  double length = 0;
  double tangent = 0;
};

// Angular span (radians) of a set of angles: 2 pi minus the largest gap.
double AngularSpan(std::vector<double> angles) {
  if (angles.size() < 2) return 0;
  std::sort(angles.begin(), angles.end());
  double largest_gap = angles.front() + 2 * kPi - angles.back();
  for (size_t i = 1; i < angles.size(); ++i) {
    largest_gap = std::max(largest_gap, angles[i] - angles[i - 1]);
  }
  return 2 * kPi - largest_gap;
}

// Range [lo, hi] (hi - lo = span, lo may be negative) of angles around the
// circle, taken as the complement of the largest gap.
std::pair<double, double> AngularRange(std::vector<double> angles) {
  std::sort(angles.begin(), angles.end());
  size_t gap_end = 0;  // angles[gap_end] starts the range
  double largest_gap = angles.front() + 2 * kPi - angles.back();
  for (size_t i = 1; i < angles.size(); ++i) {
    if (angles[i] - angles[i - 1] > largest_gap) {
      largest_gap = angles[i] - angles[i - 1];
      gap_end = i;
    }
  }
  const double lo = angles[gap_end];
  return {lo, lo + 2 * kPi - largest_gap};
}

// An orthonormal frame (u, v) perpendicular to the unit axis.
std::pair<Vec3, Vec3> Frame(const Vec3& axis) {
  const Vec3 u = axis.unitOrthogonal();
  return {u, axis.cross(u)};
}

std::vector<int32_t> DistinctVertices(const Mesh& mesh, const std::vector<int32_t>& faces) {
  std::vector<int32_t> vertices;
  vertices.reserve(faces.size() * 3);
  for (int32_t f : faces) {
    for (int32_t v : mesh.faces[f]) vertices.push_back(v);
  }
  std::sort(vertices.begin(), vertices.end());
  vertices.erase(std::unique(vertices.begin(), vertices.end()), vertices.end());
  return vertices;
}

// Cross-section arc of a curved region: around the axis for cylinders and
// cones, around the tube for tori. Spheres and planes: 0 (not used).
double CrossSectionArc(const Mesh& mesh, const std::vector<int32_t>& vertices,
                       const PrimitiveFit& fit) {
  std::vector<double> angles;
  angles.reserve(vertices.size());
  if (const auto* cylinder = std::get_if<CylinderParams>(&fit.params)) {
    const auto [u, v] = Frame(cylinder->axis_dir);
    for (int32_t i : vertices) {
      const Vec3 d = mesh.positions[i] - cylinder->axis_point;
      angles.push_back(std::atan2(d.dot(v), d.dot(u)));
    }
  } else if (const auto* cone = std::get_if<ConeParams>(&fit.params)) {
    const auto [u, v] = Frame(cone->axis_dir);
    for (int32_t i : vertices) {
      const Vec3 d = mesh.positions[i] - cone->apex;
      angles.push_back(std::atan2(d.dot(v), d.dot(u)));
    }
  } else if (const auto* torus = std::get_if<TorusParams>(&fit.params)) {
    for (int32_t i : vertices) {
      const Vec3 d = mesh.positions[i] - torus->center;
      const double z = d.dot(torus->axis_dir);
      const double rho = (d - z * torus->axis_dir).norm();
      angles.push_back(std::atan2(z, rho - torus->major_radius));
    }
  } else {
    return 0;
  }
  return AngularSpan(std::move(angles));
}

// Ball-centre polyline of a cylinder or torus blend, sampled at about
// `spacing`.
std::vector<Vec3> Trajectory(const Mesh& mesh, const std::vector<int32_t>& vertices,
                             const PrimitiveFit& fit, double spacing, bool* closed) {
  std::vector<Vec3> points;
  *closed = false;
  if (const auto* cylinder = std::get_if<CylinderParams>(&fit.params)) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int32_t i : vertices) {
      const double t = (mesh.positions[i] - cylinder->axis_point).dot(cylinder->axis_dir);
      lo = std::min(lo, t);
      hi = std::max(hi, t);
    }
    const int n = std::max(2, static_cast<int>(std::ceil((hi - lo) / spacing)) + 1);
    for (int k = 0; k < n; ++k) {
      const double t = lo + (hi - lo) * k / (n - 1);
      points.push_back(cylinder->axis_point + t * cylinder->axis_dir);
    }
  } else if (const auto* torus = std::get_if<TorusParams>(&fit.params)) {
    const auto [u, v] = Frame(torus->axis_dir);
    std::vector<double> angles;
    for (int32_t i : vertices) {
      const Vec3 d = mesh.positions[i] - torus->center;
      angles.push_back(std::atan2(d.dot(v), d.dot(u)));
    }
    auto [lo, hi] = AngularRange(angles);
    const double arc_spacing = spacing / std::max(torus->major_radius, 1e-300);
    // A tube that goes all the way round (largest gap about one sample).
    if (2 * kPi - (hi - lo) < 3 * arc_spacing) {
      *closed = true;
      lo = 0;
      hi = 2 * kPi;
    }
    const int n = std::max(2, static_cast<int>(std::ceil((hi - lo) / arc_spacing)) + 1);
    for (int k = 0; k < n - (*closed ? 1 : 0); ++k) {
      const double a = lo + (hi - lo) * k / (n - 1);
      points.push_back(torus->center +
                       torus->major_radius * (std::cos(a) * u + std::sin(a) * v));
    }
  }
  return points;
}

PrimitiveParams ParamsOf(const PrimitiveFit& fit) {
  return std::visit([](const auto& p) -> PrimitiveParams { return p; }, fit.params);
}

}  // namespace

absl::StatusOr<std::vector<Patch>> ClassifyPatches(const Mesh& mesh, const FaceGraph& graph,
                                                   const FitRegions& regions,
                                                   const BlendRoleOptions& options,
                                                   const RunContext& context) {
  const int32_t count = static_cast<int32_t>(regions.regions.size());
  const double cos_mesh = std::cos(options.tangent_angle_mesh);

  // Where the boundary between a blend of radius r and its support lies is
  // only known to within the distance tolerance: a surface that departs
  // from its tangent plane by at most `tolerance` has turned by up to
  // sqrt(2 tolerance / r) there. That much is added to the tangent angle
  // of a boundary with a sphere, cylinder or torus (exact meshes: a few
  // degrees; noisy scans: much more).
  std::vector<double> slack(count, 0.0);
  for (int32_t r = 0; r < count; ++r) {
    const std::optional<PrimitiveFit>& fit = regions.regions[r].fit;
    if (!fit) continue;
    double radius = 0;
    if (const auto* c = std::get_if<CylinderParams>(&fit->params)) radius = c->radius;
    if (const auto* t = std::get_if<TorusParams>(&fit->params)) radius = t->minor_radius;
    if (const auto* q = std::get_if<SphereParams>(&fit->params)) radius = q->radius;
    if (radius > 0) slack[r] = std::sqrt(2 * regions.tolerance / radius);
  }

  // Boundaries between regions, with their tangent part.
  std::vector<std::map<int32_t, Boundary>> boundaries(count);
  for (size_t a = 0; a < graph.arcs.size(); ++a) {
    // A large mesh's arcs take tens of milliseconds: poll as the loop goes.
    if (a % 16384 == 16383) {
      if (absl::Status s = context.Check(Stage::kFitting); !s.ok()) return s;
    }
    const FaceGraph::Arc& arc = graph.arcs[a];
    const int32_t r = regions.face_region[arc.f], s = regions.face_region[arc.g];
    if (r == s) continue;
    const Vec3& p0 = mesh.positions[arc.v0];
    const Vec3& p1 = mesh.positions[arc.v1];
    const double length = (p1 - p0).norm();
    const std::optional<PrimitiveFit>& fr = regions.regions[r].fit;
    const std::optional<PrimitiveFit>& fs = regions.regions[s].fit;
    bool tangent;
    if (fr && fs) {
      const Vec3 m = 0.5 * (p0 + p1);
      const double limit = options.tangent_angle + std::max(slack[r], slack[s]);
      tangent = std::abs(PrimitiveNormal(*fr, m).dot(PrimitiveNormal(*fs, m))) >=
                std::cos(std::min(limit, 1.2));
    } else {
      tangent = FaceNormal(mesh, arc.f).dot(FaceNormal(mesh, arc.g)) >= cos_mesh;
    }
    for (const auto& [x, y] : {std::make_pair(r, s), std::make_pair(s, r)}) {
      Boundary& b = boundaries[x][y];
      b.length += length;
      if (tangent) b.tangent += length;
    }
  }
  if (absl::Status s = context.Check(Stage::kFitting); !s.ok()) return s;

  const double spacing = ComputeEdgeLengthStats(mesh).mean;
  std::vector<Patch> patches(count);
  for (int32_t r = 0; r < count; ++r) {
    // A region's work is proportional to its faces; one may be the part.
    if (absl::Status s = context.Check(Stage::kFitting); !s.ok()) return s;
    const FittedRegion& region = regions.regions[r];
    Patch& patch = patches[r];
    patch.id = r;
    patch.area = region.area;
    patch.face_count = static_cast<int64_t>(region.faces.size());

    std::vector<int32_t> tangent_neighbours;
    for (const auto& [s, b] : boundaries[r]) {
      if (b.length > 0 && b.tangent >= options.tangent_fraction * b.length) {
        tangent_neighbours.push_back(s);
      }
    }
    const std::vector<int32_t> vertices = DistinctVertices(mesh, region.faces);

    bool blend = false;
    if (!region.fit) {
      blend = region.majority == InitialClass::kBlend && tangent_neighbours.size() >= 2;
    } else {
      switch (region.fit->type) {
        case PrimitiveType::kPlane: blend = false; break;
        case PrimitiveType::kSphere: {
          // Corner patches where blends meet: tangent to two or more
          // surfaces and less than a hemisphere.
          const double radius = std::get<SphereParams>(region.fit->params).radius;
          blend = tangent_neighbours.size() >= 2 && region.area < 2 * kPi * radius * radius;
          break;
        }
        case PrimitiveType::kCylinder:
        case PrimitiveType::kCone:
        case PrimitiveType::kTorus:
          blend = tangent_neighbours.size() >= 2 &&
                  CrossSectionArc(mesh, vertices, *region.fit) < options.max_arc;
          break;
      }
    }

    if (region.fit) {
      patch.rms_error = region.fit->rms;
      patch.max_error = region.fit->max;
    }
    if (!blend) {
      patch.patch_class = region.fit ? PatchClassOf(region.fit->type) : PatchClass::kFreeform;
      if (region.fit) patch.params = ParamsOf(*region.fit);
      continue;
    }
    patch.patch_class = PatchClass::kBlend;
    BlendParams params;
    params.supports = tangent_neighbours;
    if (region.fit) {
      if (const auto* c = std::get_if<CylinderParams>(&region.fit->params)) params.radius = c->radius;
      if (const auto* t = std::get_if<TorusParams>(&region.fit->params)) {
        params.radius = t->minor_radius;
      }
      if (const auto* s = std::get_if<SphereParams>(&region.fit->params)) params.radius = s->radius;
      params.trajectory =
          Trajectory(mesh, vertices, *region.fit, spacing, &params.trajectory_closed);
    }
    patch.params = std::move(params);
  }
  return patches;
}

}  // namespace blendseg
