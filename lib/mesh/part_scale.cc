#include "mesh/part_scale.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Min_sphere_of_points_d_traits_3.h>
#include <CGAL/Min_sphere_of_spheres_d.h>

namespace blendseg {
namespace {

struct Sphere {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0;
};

// MinSphere of the marked vertices, in vertex order; none gives radius 0.
Sphere MinSphere(const Mesh& mesh, const std::vector<bool>& marked) {
  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Traits = CGAL::Min_sphere_of_points_d_traits_3<Kernel, double>;
  using MinSphereOf = CGAL::Min_sphere_of_spheres_d<Traits>;
  std::vector<Kernel::Point_3> points;
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    if (!marked[v]) continue;
    const Eigen::Vector3d& p = mesh.positions[v];
    points.emplace_back(p.x(), p.y(), p.z());
  }
  Sphere out;
  if (points.empty()) return out;
  MinSphereOf sphere(points.begin(), points.end());
  out.radius = sphere.radius();
  auto c = sphere.center_cartesian_begin();
  for (int i = 0; i < 3; ++i, ++c) out.centre[i] = *c;
  return out;
}

// MedianOf returns the median (the upper one of an even count) of `values`,
// which it reorders.
double MedianOf(std::vector<double>* values) {
  auto middle = values->begin() + values->size() / 2;
  std::nth_element(values->begin(), middle, values->end());
  return *middle;
}

// PartOf marks the part's vertices (see PartVertices) in *part and returns
// their smallest sphere. The mesh has faces.
Sphere PartOf(const Mesh& mesh, std::vector<bool>* part_out) {
  std::vector<bool>& part = *part_out;
  part.assign(mesh.positions.size(), false);
  for (const Triangle& t : mesh.faces) {
    for (int32_t v : t) part[v] = true;
  }
  std::vector<int32_t> referenced;
  for (size_t v = 0; v < part.size(); ++v) {
    if (part[v]) referenced.push_back(static_cast<int32_t>(v));
  }
  const Sphere all = MinSphere(mesh, part);
  // The robust centre and radius: the coordinate-wise median vertex, and the
  // median distance from it, of every k-th referenced vertex (at most
  // kSample of them: medians need no more).
  constexpr size_t kSample = 4096;
  const size_t step = (referenced.size() + kSample - 1) / kSample;
  std::vector<int32_t> sample;
  for (size_t k = 0; k < referenced.size(); k += step) sample.push_back(referenced[k]);
  std::vector<double> values(sample.size());
  Eigen::Vector3d centre;
  for (int i = 0; i < 3; ++i) {
    for (size_t k = 0; k < sample.size(); ++k) values[k] = mesh.positions[sample[k]][i];
    centre[i] = MedianOf(&values);
  }
  for (size_t k = 0; k < sample.size(); ++k) values[k] = (mesh.positions[sample[k]] - centre).norm();
  const double radius = MedianOf(&values);
  // The median lies in the bounding box, at most sqrt(3) radii from the
  // sphere's centre: then every vertex is within reach, and the part is all.
  if ((1 + std::sqrt(3.0)) * all.radius <= kPartFarRadii * radius) return all;

  for (int32_t v : referenced) {
    part[v] = (mesh.positions[v] - centre).norm() <= kPartFarRadii * radius;
  }
  // Grow by distance: a vertex joining grows the sphere by at least half its
  // distance, so a few rounds reach every part without a huge gap.
  for (;;) {
    const Sphere sphere = MinSphere(mesh, part);
    const double reach = kPartFarRadii * sphere.radius;
    bool grew = false;
    for (int32_t v : referenced) {
      if (!part[v] && (mesh.positions[v] - sphere.centre).norm() <= reach) {
        part[v] = true;
        grew = true;
      }
    }
    if (!grew) return sphere;
  }
}

}  // namespace

std::vector<bool> PartVertices(const Mesh& mesh) {
  std::vector<bool> part;
  if (!mesh.faces.empty()) PartOf(mesh, &part);
  return part;
}

double PartDiameter(const Mesh& mesh) {
  if (mesh.faces.empty()) return 0.0;
  std::vector<bool> part;
  return 2.0 * PartOf(mesh, &part).radius;
}

}  // namespace blendseg
