#include "curvature/curvature.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include <Eigen/Eigenvalues>

#include <tbb/enumerable_thread_specific.h>

#include "common/parallel.h"

namespace blendseg {
namespace {

// Packed symmetric 3x3 tensor (xx, xy, xz, yy, yz, zz).
using Sym3 = Eigen::Matrix<double, 6, 1>;

Sym3 EdgeTensor(const Eigen::Vector3d& edge, double dihedral) {
  // beta(e) * |e| * e_hat e_hat^T = beta * e e^T / |e|
  const double len = edge.norm();
  Sym3 t = Sym3::Zero();
  if (len <= 0) return t;
  const double s = dihedral / len;
  t << s * edge.x() * edge.x(), s * edge.x() * edge.y(), s * edge.x() * edge.z(),
      s * edge.y() * edge.y(), s * edge.y() * edge.z(), s * edge.z() * edge.z();
  return t;
}

Eigen::Matrix3d Unpack(const Sym3& t) {
  Eigen::Matrix3d m;
  m << t[0], t[1], t[2], t[1], t[3], t[4], t[2], t[4], t[5];
  return m;
}

}  // namespace

absl::StatusOr<FaceCurvature> ComputeFaceCurvature(const Mesh& mesh, const FaceGraph& graph,
                                                   const CurvatureOptions& options,
                                                   const RunContext& context) {
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  FaceCurvature out;
  out.k1.assign(num_faces, 0.0);
  out.k2.assign(num_faces, 0.0);
  out.d1.assign(num_faces, Eigen::Vector3d::UnitX());
  out.d2.assign(num_faces, Eigen::Vector3d::UnitY());
  if (num_faces == 0) return out;

  // Per-face quantities and per-arc tensors, computed once.
  std::vector<Eigen::Vector3d> centroid(num_faces), normal(num_faces);
  std::vector<double> area(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) {
    centroid[f] = FaceCentroid(mesh, f);
    normal[f] = FaceNormal(mesh, f);
    area[f] = FaceArea(mesh, f);
  }
  // The serial set-up below takes tens of milliseconds on a large mesh:
  // check between its loops too, not only in the parallel part.
  if (absl::Status status = context.Check(Stage::kCurvature); !status.ok()) return status;
  // Each face holds half of the tensor of each of its arcs, so that a ball's
  // tensor is the sum over its faces (see below).
  std::vector<Sym3> face_half_tensor(num_faces, Sym3::Zero());
  for (size_t a = 0; a < graph.arcs.size(); ++a) {
    const FaceGraph::Arc& arc = graph.arcs[a];
    const Sym3 half = 0.5 * EdgeTensor(mesh.positions[arc.v1] - mesh.positions[arc.v0],
                                       SignedDihedralAngle(mesh, graph, static_cast<int32_t>(a)));
    face_half_tensor[arc.f] += half;
    face_half_tensor[arc.g] += half;
  }
  if (absl::Status status = context.Check(Stage::kCurvature); !status.ok()) return status;

  const double radius = options.neighbourhood_radius * ComputeEdgeLengthStats(mesh).median;
  const double radius2 = radius * radius;
  if (absl::Status status = context.Check(Stage::kCurvature); !status.ok()) return status;

  // A large radius makes one face's gather visit most of the mesh, and the
  // stage O(#F^2): each thread polls the token itself every kFacesPerCheck
  // faces its gathers visited (within a gather and across them), and the
  // first to see it set stops the rest (ParallelFor then returns the
  // token's status).
  constexpr int64_t kFacesPerCheck = 4096;
  std::atomic<bool> stop{false};
  auto StopNow = [&]() {
    if (context.cancel == nullptr || !context.cancel->IsCancelled()) return false;
    stop.store(true, std::memory_order_relaxed);
    return true;
  };
  auto EstimateAt = [&](int32_t f, std::vector<int32_t>& stamp, std::vector<int32_t>& ball,
                        int64_t& until_check) {
    if (stop.load(std::memory_order_relaxed)) return;
    ball.clear();
    ball.push_back(f);
    stamp[f] = f;
    for (size_t head = 0; head < ball.size(); ++head) {
      if (--until_check <= 0) {
        until_check = kFacesPerCheck;
        if (StopNow()) return;
      }
      const int32_t g = ball[head];
      for (int k = 0; k < 3; ++k) {
        const int32_t h = graph.Neighbour(g, k);
        if (h < 0 || stamp[h] == f) continue;
        if (g != f && (centroid[h] - centroid[f]).squaredNorm() > radius2) continue;
        stamp[h] = f;
        ball.push_back(h);
      }
    }
    // Arcs inside the ball count fully, arcs on its rim half (the rim edge
    // is shared with the area outside): the sum of every ball face's half
    // of its arcs.
    Sym3 tensor = Sym3::Zero();
    double ball_area = 0;
    Eigen::Vector3d ball_normal = Eigen::Vector3d::Zero();
    for (int32_t g : ball) {
      ball_area += area[g];
      ball_normal += area[g] * normal[g];
      tensor += face_half_tensor[g];
    }
    if (ball_area <= 0 || ball_normal.squaredNorm() == 0) return;
    const Eigen::Vector3d n = ball_normal.normalized();
    // Project onto the tangent plane and diagonalise.
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - n * n.transpose();
    const Eigen::Matrix3d t = projector * Unpack(tensor) * projector / ball_area;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
    solver.computeDirect(t);
    // The eigenvector closest to n carries the ~0 normal eigenvalue; the other
    // two carry the principal curvatures, each along the OTHER tangent
    // eigenvector (an edge along direction e bends the surface across e).
    int normal_index = 0;
    for (int i = 1; i < 3; ++i) {
      if (std::abs(solver.eigenvectors().col(i).dot(n)) >
          std::abs(solver.eigenvectors().col(normal_index).dot(n))) {
        normal_index = i;
      }
    }
    const int a = (normal_index + 1) % 3, b = (normal_index + 2) % 3;
    double ka = solver.eigenvalues()[a], kb = solver.eigenvalues()[b];
    Eigen::Vector3d va = solver.eigenvectors().col(a), vb = solver.eigenvectors().col(b);
    if (!(va.allFinite() && vb.allFinite())) {
      va = n.unitOrthogonal();
      vb = n.cross(va);
      ka = kb = 0;
    }
    // Strongest bending first: curvature ka bends along vb.
    if (std::abs(ka) >= std::abs(kb)) {
      out.k1[f] = ka;
      out.k2[f] = kb;
      out.d1[f] = vb.normalized();
      out.d2[f] = va.normalized();
    } else {
      out.k1[f] = kb;
      out.k2[f] = ka;
      out.d1[f] = va.normalized();
      out.d2[f] = vb.normalized();
    }
    };
  // Neighbourhood of f: faces reachable from f through faces whose centroid
  // lies within `radius` of f's centroid (a geodesic ball on the face graph),
  // always including f's edge neighbours so that coarse meshes still see the
  // dihedral angles around f. Faces are independent: run in parallel, each
  // range with its own visit stamps.
  // A face is stamped with the index of the ball it joined, so a thread's
  // stamp array never needs resetting.
  struct Scratch {
    std::vector<int32_t> stamp;
    std::vector<int32_t> ball;
    int64_t until_check = 0;  // faces to visit before the next poll
  };
  tbb::enumerable_thread_specific<Scratch> scratch;
  auto estimate_range = [&](int64_t begin, int64_t end) {
    Scratch& local = scratch.local();
    if (local.stamp.empty()) local.stamp.assign(num_faces, -1);
    std::vector<int32_t>& stamp = local.stamp;
    std::vector<int32_t>& ball = local.ball;
    for (int32_t f = static_cast<int32_t>(begin); f < static_cast<int32_t>(end); ++f) {
      EstimateAt(f, stamp, ball, local.until_check);
    }
  };
  if (absl::Status status = ParallelFor(num_faces, context, Stage::kCurvature, estimate_range);
      !status.ok()) {
    return status;
  }
  return out;
}

}  // namespace blendseg
