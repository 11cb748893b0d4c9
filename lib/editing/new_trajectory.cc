// new_trajectory.cc: see new_trajectory.h.
#include "editing/new_trajectory.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

namespace blendseg {

Eigen::Vector3d SolveBallCentre(const std::vector<const SupportSurface*>& surfaces,
                                const std::vector<double>& targets,
                                const Eigen::Vector3d& start) {
  const int m = static_cast<int>(surfaces.size());
  Eigen::Vector3d x = start;
  Eigen::MatrixXd J(m, 3);
  Eigen::VectorXd r(m);
  for (int it = 0; it < 30; ++it) {
    for (int k = 0; k < m; ++k) {
      J.row(k) = surfaces[k]->Normal(x).transpose();
      r(k) = surfaces[k]->SignedDistance(x) - targets[k];
    }
    if (r.cwiseAbs().maxCoeff() < 1e-13 * (1 + x.norm())) break;
    const Eigen::MatrixXd JJt = J * J.transpose() + 1e-12 * Eigen::MatrixXd::Identity(m, m);
    const Eigen::Vector3d step = J.transpose() * JJt.ldlt().solve(r);
    x -= step;
    if (step.norm() < 1e-14 * (1 + x.norm())) break;
  }
  return x;
}

std::vector<double> ArclengthFractions(const std::vector<Eigen::Vector3d>& nodes, bool closed) {
  const size_t n = nodes.size();
  std::vector<double> s(n, 0.0);
  for (size_t i = 1; i < n; ++i) s[i] = s[i - 1] + (nodes[i] - nodes[i - 1]).norm();
  double total = n > 0 ? s[n - 1] : 0;
  if (closed && n > 1) total += (nodes[0] - nodes[n - 1]).norm();
  if (total > 0) {
    for (double& v : s) v /= total;
  }
  return s;
}

namespace {

// Resample a polyline at about `spacing` (closed: around the loop).
std::vector<Eigen::Vector3d> Resample(const std::vector<Eigen::Vector3d>& nodes, bool closed,
                                      double spacing) {
  std::vector<Eigen::Vector3d> path = nodes;
  if (closed) path.push_back(nodes.front());
  std::vector<double> s(path.size(), 0.0);
  for (size_t i = 1; i < path.size(); ++i) s[i] = s[i - 1] + (path[i] - path[i - 1]).norm();
  const double total = s.back();
  if (total <= 0) return nodes;
  const int segments = std::max(closed ? 3 : 1, static_cast<int>(std::ceil(total / spacing)));
  std::vector<Eigen::Vector3d> out;
  size_t j = 0;
  const int count = closed ? segments : segments + 1;
  for (int i = 0; i < count; ++i) {
    const double target = total * i / segments;
    while (j + 2 < path.size() && s[j + 1] < target) ++j;
    const double len = s[j + 1] - s[j];
    const double t = len > 0 ? std::clamp((target - s[j]) / len, 0.0, 1.0) : 0.0;
    out.push_back((1 - t) * path[j] + t * path[j + 1]);
  }
  return out;
}

double Target(bool convex, double radius) { return convex ? -radius : radius; }

}  // namespace

NewTrajectory SolveTrajectory(const TrajectoryProblem& problem) {
  const std::vector<const SupportSurface*> two = {problem.support[0], problem.support[1]};
  auto solve_two = [&](const Eigen::Vector3d& start, double radius) {
    const double t = Target(problem.convex, radius);
    return SolveBallCentre(two, {t, t}, start);
  };
  // 1. Every fitted node onto the constraint curve, at its own fraction's radius.
  const std::vector<double> t_start = ArclengthFractions(problem.start, problem.closed);
  std::vector<Eigen::Vector3d> moved(problem.start.size());
  for (size_t i = 0; i < problem.start.size(); ++i) {
    moved[i] = solve_two(problem.start[i], problem.radius(t_start[i]));
  }
  std::vector<Eigen::Vector3d> path;
  if (problem.closed) {
    path = moved;
  } else {
    // 2. Ends: where the ball meets the third surface, then the path between.
    Eigen::Vector3d ends[2];
    for (int e = 0; e < 2; ++e) {
      const TrajectoryEnd& end = problem.ends[e];
      const Eigen::Vector3d& from = e == 0 ? moved.front() : moved.back();
      const double radius = problem.radius(e == 0 ? 0.0 : 1.0);
      const double t = Target(problem.convex, radius);
      if (end.kind == TrajectoryEnd::Kind::kCorner) {
        ends[e] = SolveBallCentre({two[0], two[1], end.third}, {t, t, t}, from);
      } else if (end.kind == TrajectoryEnd::Kind::kOnFace) {
        ends[e] = SolveBallCentre({two[0], two[1], end.third}, {t, t, 0.0}, from);
      } else {
        ends[e] = from;
      }
    }
    // Keep the moved nodes strictly between the two ends (along the local
    // direction at each end), which trims or extends the trajectory.
    const Eigen::Vector3d dir0 = (moved[std::min<size_t>(1, moved.size() - 1)] - moved[0]).normalized();
    const Eigen::Vector3d dir1 =
        (moved.back() - moved[moved.size() >= 2 ? moved.size() - 2 : 0]).normalized();
    path.push_back(ends[0]);
    for (const Eigen::Vector3d& c : moved) {
      if ((c - ends[0]).dot(dir0) > 0 && (c - ends[1]).dot(dir1) < 0) path.push_back(c);
    }
    path.push_back(ends[1]);
  }
  // 3. Resample evenly and put the interior nodes back on the curve.
  NewTrajectory out;
  out.nodes = Resample(path, problem.closed, problem.node_spacing);
  const std::vector<double> t_new = ArclengthFractions(out.nodes, problem.closed);
  out.radii.resize(out.nodes.size());
  for (size_t i = 0; i < out.nodes.size(); ++i) {
    out.radii[i] = problem.radius(t_new[i]);
    const bool end_node = !problem.closed && (i == 0 || i + 1 == out.nodes.size());
    if (!end_node) out.nodes[i] = solve_two(out.nodes[i], out.radii[i]);
    for (const SupportSurface* s : two) {
      out.max_residual =
          std::max(out.max_residual,
                   std::abs(s->SignedDistance(out.nodes[i]) - Target(problem.convex, out.radii[i])));
    }
  }
  return out;
}

}  // namespace blendseg
