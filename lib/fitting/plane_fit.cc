#include "fitting/plane_fit.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include <Eigen/Eigenvalues>

namespace blendseg {

PlaneParams FitPlaneToFaces(const Mesh& mesh, const std::vector<int32_t>& faces) {
  PlaneParams plane;
  if (faces.empty()) return plane;
  // Area-weighted covariance of each triangle as a continuous distribution:
  // second moment of a triangle = A/12 * (sum v v^T + (sum v)(sum v)^T).
  double total_area = 0;
  Eigen::Vector3d first_moment = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second_moment = Eigen::Matrix3d::Zero();
  Eigen::Vector3d normal_sum = Eigen::Vector3d::Zero();
  // Shift by a reference point to keep the moments well conditioned.
  const Eigen::Vector3d origin = mesh.positions[mesh.faces[faces[0]][0]];
  for (int32_t f : faces) {
    const Triangle& t = mesh.faces[f];
    const Eigen::Vector3d a = mesh.positions[t[0]] - origin;
    const Eigen::Vector3d b = mesh.positions[t[1]] - origin;
    const Eigen::Vector3d c = mesh.positions[t[2]] - origin;
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    const double area = 0.5 * cross.norm();
    if (area <= 0) continue;
    const Eigen::Vector3d sum = a + b + c;
    total_area += area;
    first_moment += area * sum / 3.0;
    second_moment += area / 12.0 *
                     (a * a.transpose() + b * b.transpose() + c * c.transpose() +
                      sum * sum.transpose());
    normal_sum += 0.5 * cross;
  }
  if (total_area <= 0) {
    plane.point = origin;
    return plane;
  }
  const Eigen::Vector3d mean = first_moment / total_area;
  const Eigen::Matrix3d covariance = second_moment / total_area - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(covariance);
  Eigen::Vector3d normal = solver.eigenvectors().col(0);  // smallest eigenvalue
  if (!normal.allFinite() || normal.squaredNorm() == 0) normal = normal_sum;
  normal.normalize();
  if (normal.dot(normal_sum) < 0) normal = -normal;
  plane.point = origin + mean;
  plane.normal = normal;
  return plane;
}

FitErrors PlaneErrors(const Mesh& mesh, const std::vector<int32_t>& faces,
                      const PlaneParams& plane) {
  FitErrors errors;
  std::unordered_set<int32_t> seen;
  double sum2 = 0;
  for (int32_t f : faces) {
    for (int32_t v : mesh.faces[f]) {
      if (!seen.insert(v).second) continue;
      const double d = std::abs((mesh.positions[v] - plane.point).dot(plane.normal));
      sum2 += d * d;
      errors.max = std::max(errors.max, d);
    }
  }
  if (!seen.empty()) errors.rms = std::sqrt(sum2 / static_cast<double>(seen.size()));
  return errors;
}

}  // namespace blendseg
