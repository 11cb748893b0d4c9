#include "mesh/part_scale.h"

#include <vector>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Min_sphere_of_points_d_traits_3.h>
#include <CGAL/Min_sphere_of_spheres_d.h>

namespace blendseg {

double PartDiameter(const Mesh& mesh) {
  using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Traits = CGAL::Min_sphere_of_points_d_traits_3<Kernel, double>;
  using MinSphere = CGAL::Min_sphere_of_spheres_d<Traits>;
  std::vector<bool> referenced(mesh.positions.size(), false);
  for (const Triangle& t : mesh.faces) {
    for (int32_t v : t) referenced[v] = true;
  }
  std::vector<Kernel::Point_3> points;
  points.reserve(mesh.positions.size());
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    if (!referenced[v]) continue;
    const Eigen::Vector3d& p = mesh.positions[v];
    points.emplace_back(p.x(), p.y(), p.z());
  }
  if (points.empty()) return 0.0;
  MinSphere sphere(points.begin(), points.end());
  return 2.0 * sphere.radius();
}

}  // namespace blendseg
