// edit_blends.cc: see edit_blends.h. The steps:
//  1. targets (edit_targets.cc): blends or sharp edges, supports, ends;
//  2. new trajectories (new_trajectory.cc) for the new radius;
//  3. the edit zone: blend faces, corner patches, the support bands between
//     the old and new contact lines, the end faces near trajectory ends,
//     grown until the zone's border does not move;
//  4. zone vertices moved onto the new surface; for a sharpening, zone
//     triangles cut along the new creases;
//  5. CGAL isotropic remeshing of the zone, projecting onto the new surface,
//     its border and creases fixed;
//  6. the output assembled (untouched vertices and faces first, in input
//     order) and checked: manifold, as closed as the input, no
//     self-intersection in or next to the zone.
#include "editing/edit_blends.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/boost/graph/Euler_operations.h>
#include <CGAL/boost/graph/helpers.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/memory_account.h"
#include "editing/ball_sweep.h"
#include "editing/edit_surface_mesh.h"
#include "editing/edit_targets.h"
#include "editing/edit_validation.h"
#include "editing/new_trajectory.h"
#include "editing/planar_region.h"
#include "editing/remesh_in_steps.h"
#include "editing/self_intersections.h"

namespace blendseg {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using SurfaceMesh = EditSurfaceMesh;
using VertexIndex = SurfaceMesh::Vertex_index;
using FaceIndex = SurfaceMesh::Face_index;
using EdgeIndex = SurfaceMesh::Edge_index;

constexpr int64_t kLoopCheckInterval = 1024;  // see Editor::CheckEvery
constexpr size_t kParallelCheckBlock = 4096;  // see Editor::ParallelForChecked

Point3 ToPoint(const Eigen::Vector3d& p) { return Point3(p.x(), p.y(), p.z()); }
Eigen::Vector3d ToVector(const Point3& p) { return Eigen::Vector3d(p.x(), p.y(), p.z()); }

double MinAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  auto angle = [](const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& r) {
    const Eigen::Vector3d u = q - p, v = r - p;
    const double nu = u.norm(), nv = v.norm();
    if (nu <= 0 || nv <= 0) return 0.0;
    return std::acos(std::clamp(u.dot(v) / (nu * nv), -1.0, 1.0));
  };
  return std::min({angle(a, b, c), angle(b, c, a), angle(c, a, b)});
}

class Editor {
 public:
  Editor(const EditScene& scene, const EditSpec& spec, const EditOptions& options,
         const RunContext& context)
      : scene_(scene), mesh_(*scene.mesh), spec_(spec), options_(options), context_(context) {}

  // Where a blend ends on a face, the zone's re-triangulation can still
  // fail its checks: a flat end face is rebuilt from its border
  // (RebuildPlanarEndFaces), a curved one only follows its moved border,
  // and either can meet the new blend end badly. Such edits are refused
  // with UNIMPLEMENTED rather than returned broken. The message names the
  // first such blend.
  absl::Status EndFaceLimitation(const absl::Status& status) const {
    for (const EditTarget& t : scene_.targets) {
      for (const TrajectoryEnd& end : t.ends) {
        if (end.kind == TrajectoryEnd::Kind::kOnFace) {
          return absl::UnimplementedError(absl::StrCat(
              DescribeTarget(t), " ends on face patch ", end.third->patch_id,
              "; re-triangulating a blend end on a face is not reliable yet and this edit failed "
              "its checks there (", status.message(), "), so nothing was changed"));
        }
      }
    }
    return status;
  }

  absl::StatusOr<EditResult> Run() {
    StageTimer timer(context_, Stage::kEdit, &result_.timings);
    EditStatistics& stats = result_.statistics;
    auto step = [&](double* ms, auto&& run) {
      const auto start = std::chrono::steady_clock::now();
      absl::Status s = run();
      *ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
      if (s.ok()) s = context_.Check(Stage::kEdit);
      return s;
    };
    absl::Status status = step(&stats.trajectories_ms, [&] {
      absl::Status s = SolveTrajectories();
      if (s.ok()) FindCorners();
      if (s.ok()) s = CheckBallsFit();
      return s;
    });
    if (status.ok()) {
      context_.Report(Stage::kEdit, 0.2, "edit zone");
      status = step(&stats.zone_ms, [&] { return BuildZone(); });
    }
    if (status.ok()) {
      context_.Report(Stage::kEdit, 0.4, "moving the zone onto the new surface");
      status = step(&stats.move_ms, [&] { return MoveZone(); });
    }
    if (status.ok()) {
      context_.Report(Stage::kEdit, 0.6, "re-triangulating the zone");
      status = step(&stats.remesh_ms, [&] { return Remesh(); });
    }
    if (status.ok()) {
      context_.Report(Stage::kEdit, 0.9, "checking the result");
      status = step(&stats.check_ms, [&] { return Assemble(); });
    }
    if (status.code() == absl::StatusCode::kInternal ||
        (status.code() == absl::StatusCode::kFailedPrecondition &&
         absl::StrContains(status.message(), "intersect itself"))) {
      return EndFaceLimitation(status);
    }
    if (!status.ok()) return status;
    timer.Finish(absl::StrCat("edited ", result_.blends.size(), " blends, ",
                              result_.statistics.zone_faces_in, " faces re-triangulated"));
    return std::move(result_);
  }

 private:
  // --- 2. new trajectories -------------------------------------------------

  double NewRadius(const EditTarget& t, double fraction) const {
    switch (spec_.operation) {
      case EditOperation::kSetRadius:
        return spec_.radius;
      case EditOperation::kScaleRadius: {
        const std::vector<double>& frac = t.old_fractions;
        const size_t i = std::lower_bound(frac.begin(), frac.end(), fraction) - frac.begin();
        return spec_.scale * t.old_radii[std::min(i, t.old_radii.size() - 1)];
      }
      case EditOperation::kSharpen:
        return 0;
      case EditOperation::kRadiusProfile:
      case EditOperation::kAddBlends: {
        const std::vector<RadiusSample>& p = spec_.profile;
        if (p.empty()) return spec_.radius;
        if (fraction <= p.front().t) return p.front().radius;
        for (size_t i = 1; i < p.size(); ++i) {
          if (fraction <= p[i].t) {
            const double span = p[i].t - p[i - 1].t;
            const double w = span > 0 ? (fraction - p[i - 1].t) / span : 0;
            return (1 - w) * p[i - 1].radius + w * p[i].radius;
          }
        }
        return p.back().radius;
      }
    }
    return 0;
  }

  absl::Status SolveTrajectories() {
    for (const EditTarget& t : scene_.targets) {
      const double old_max = t.old_max_radius;
      TrajectoryProblem problem;
      problem.support[0] = t.support[0];
      problem.support[1] = t.support[1];
      problem.convex = t.convex;
      problem.closed = t.closed;
      problem.start = t.old_nodes;
      problem.ends[0] = t.ends[0];
      problem.ends[1] = t.ends[1];
      problem.radius = [this, &t](double f) { return NewRadius(t, f); };
      double new_max = 0;
      for (int i = 0; i <= 20; ++i) new_max = std::max(new_max, NewRadius(t, i / 20.0));
      const double scale = std::max(old_max, new_max);
      problem.node_spacing = std::max(0.5 * scene_.median_edge,
                                      std::min(0.25 * scale, 2.0 * scene_.median_edge));
      NewTrajectory solved = SolveTrajectory(problem);
      if (solved.nodes.size() < 2 ||
          !(solved.max_residual <= 1e-6 * scene_.diagonal + 1e-3 * scale)) {
        return absl::FailedPreconditionError(absl::StrCat(
            DescribeTarget(t), ": no ball of the new radius touches both supports (residual ",
            solved.max_residual, ")"));
      }
      BallSweep sweep;
      sweep.support[0] = t.support[0];
      sweep.support[1] = t.support[1];
      sweep.convex = t.convex;
      sweep.closed = t.closed;
      sweep.nodes = solved.nodes;
      sweep.radii = solved.radii;
      sweep.margin = 2 * scene_.median_edge;
      new_sweeps_.push_back(std::move(sweep));
      max_radius_ = std::max(max_radius_, scale);
      EditedBlend edited;
      edited.patch_id = t.patch_id;
      double old_mean = 0;
      for (double r : t.old_radii) old_mean += r / t.old_radii.size();
      edited.old_radius = old_mean;
      for (double r : solved.radii) edited.new_radius += r / solved.radii.size();
      edited.supports = {t.support[0]->patch_id, t.support[1]->patch_id};
      edited.trajectory = solved.nodes;
      result_.blends.push_back(std::move(edited));
    }
    // A ring must close with the radius it starts with; blends meeting at a
    // corner must arrive there with one radius (one corner ball).
    for (size_t i = 0; i < new_sweeps_.size(); ++i) {
      const BallSweep& s = new_sweeps_[i];
      if (s.closed && std::abs(NewRadius(scene_.targets[i], 0) - NewRadius(scene_.targets[i], 1)) >
                          1e-9 * (1 + max_radius_)) {
        return absl::FailedPreconditionError(absl::StrCat(
            DescribeTarget(scene_.targets[i]),
            " is a closed ring: a radius profile must end with the radius it starts with"));
      }
    }
    // Corner ends: the ends at one corner (same corner key) share one
    // ball; fitted radii differ by a little, so they take their mean and the
    // end centres are solved again with it. Radii that differ by more than
    // 2 % are a request for a corner this edit cannot build.
    struct EndRef {
      size_t sweep;
      int end;
    };
    std::vector<std::vector<EndRef>> clusters;
    for (size_t i = 0; i < new_sweeps_.size(); ++i) {
      if (new_sweeps_[i].closed) continue;
      for (int e = 0; e < 2; ++e) {
        if (scene_.targets[i].ends[e].kind != TrajectoryEnd::Kind::kCorner) continue;
        const int64_t key = scene_.targets[i].ends[e].corner_key;
        bool placed = false;
        for (std::vector<EndRef>& cluster : clusters) {
          if (key != -1 && scene_.targets[cluster[0].sweep].ends[cluster[0].end].corner_key == key) {
            cluster.push_back({i, e});
            placed = true;
            break;
          }
        }
        if (!placed) clusters.push_back({{i, e}});
      }
    }
    for (const std::vector<EndRef>& cluster : clusters) {
      double lo = std::numeric_limits<double>::infinity(), hi = 0, mean = 0;
      for (const EndRef& r : cluster) {
        const BallSweep& s = new_sweeps_[r.sweep];
        const double radius = r.end == 0 ? s.radii.front() : s.radii.back();
        lo = std::min(lo, radius);
        hi = std::max(hi, radius);
        mean += radius / cluster.size();
      }
      if (hi - lo > 0.02 * hi) {
        return absl::FailedPreconditionError(absl::StrCat(
            DescribeTarget(scene_.targets[cluster[0].sweep]), " and ",
            DescribeTarget(scene_.targets[cluster.back().sweep]),
            " meet at a corner with different radii (", lo, " and ", hi,
            "); give them the same radius there"));
      }
      for (const EndRef& r : cluster) {
        BallSweep& s = new_sweeps_[r.sweep];
        const EditTarget& t = scene_.targets[r.sweep];
        Eigen::Vector3d& node = r.end == 0 ? s.nodes.front() : s.nodes.back();
        const double target = t.convex ? -mean : mean;
        node = SolveBallCentre({t.support[0], t.support[1], t.ends[r.end].third},
                               {target, target, target}, node);
        (r.end == 0 ? s.radii.front() : s.radii.back()) = mean;
        result_.blends[r.sweep].trajectory = s.nodes;
      }
    }
    return absl::OkStatus();
  }

  std::string DescribeTarget(const EditTarget& t) const {
    if (t.patch_id >= 0) return absl::StrCat("blend ", t.patch_id);
    return absl::StrCat("the sharp edge between patches ", t.support[0]->patch_id, " and ",
                        t.support[1]->patch_id);
  }

  // The ball must land on its supports: every new contact point lies on
  // the support's own faces (or the blend it replaces) and on no other
  // blend's new arc.
  absl::Status CheckBallsFit() {
    const std::vector<int32_t>& face_patch = *scene_.face_patch;
    const double cell = 2.5 * scene_.median_edge;
    auto key = [cell](const Eigen::Vector3d& p) {
      return std::array<int64_t, 3>{static_cast<int64_t>(std::floor(p.x() / cell)),
                                    static_cast<int64_t>(std::floor(p.y() / cell)),
                                    static_cast<int64_t>(std::floor(p.z() / cell))};
    };
    // Face centroids by grid cell, with their patch.
    std::map<std::array<int64_t, 3>, std::vector<int32_t>> grid;
    for (size_t f = 0; f < mesh_.faces.size(); ++f) {
      grid[key(FaceCentroid(mesh_, static_cast<int32_t>(f)))].push_back(static_cast<int32_t>(f));
    }
    for (size_t i = 0; i < scene_.targets.size(); ++i) {
      const EditTarget& t = scene_.targets[i];
      const BallSweep& sweep = new_sweeps_[i];
      std::set<int32_t> allowed = {t.support[0]->patch_id, t.support[1]->patch_id};
      if (t.patch_id >= 0) allowed.insert(t.patch_id);
      for (int32_t c : scene_.corner_patches) allowed.insert(c);
      for (const TrajectoryEnd& end : t.ends) {
        if (end.third != nullptr) allowed.insert(end.third->patch_id);
      }
      const size_t n = sweep.nodes.size();
      const size_t step = std::max<size_t>(1, n / 32);
      for (size_t node = 0; node < n; node += step) {
        const bool near_corner = !sweep.closed && (node < 2 || node + 2 >= n);
        for (int k = 0; k < 2; ++k) {
          const Eigen::Vector3d foot = t.support[k]->Project(sweep.nodes[node]);
          bool lands = false;
          const std::array<int64_t, 3> c = key(foot);
          for (int dx = -1; dx <= 1 && !lands; ++dx) {
            for (int dy = -1; dy <= 1 && !lands; ++dy) {
              for (int dz = -1; dz <= 1 && !lands; ++dz) {
                auto it = grid.find({c[0] + dx, c[1] + dy, c[2] + dz});
                if (it == grid.end()) continue;
                for (int32_t f : it->second) {
                  if (allowed.count(face_patch[f]) &&
                      (FaceCentroid(mesh_, f) - foot).norm() <= cell) {
                    lands = true;
                    break;
                  }
                }
              }
            }
          }
          // A ball no larger than the fitted one lands where it did.
          if (!lands && sweep.radii[node] > t.old_max_radius) {
            return absl::FailedPreconditionError(absl::StrCat(
                "radius ", sweep.radii[node], " is too large for ", DescribeTarget(t),
                ": the ball no longer fits on support patch ", t.support[k]->patch_id,
                " (its contact point falls off the patch)"));
          }
          if (near_corner || sweep.radii[node] <= 0) continue;
          const int32_t piece = PieceAt(foot);
          if (IsBlendLabel(piece) && BlendOfLabel(piece) != i) {
            const EditTarget& other = scene_.targets[BlendOfLabel(piece)];
            return absl::FailedPreconditionError(absl::StrCat(
                "radius ", sweep.radii[node], " is too large for ", DescribeTarget(t), ": on support patch ",
                t.support[k]->patch_id, " it would overlap ", DescribeTarget(other)));
          }
        }
      }
    }
    return absl::OkStatus();
  }

  // --- the new surface -------------------------------------------------------
  //
  // The new surface is made of pieces, each with a label: a primitive patch
  // (a support, or a face a blend ends at) by its patch id; the arc of the
  // ball of target i by BlendLabel(i); the sphere where blends meet at a
  // corner by CornerLabel(k). A vertex on a piece border carries the labels
  // of all pieces it lies on.

  static int32_t BlendLabel(size_t i) { return -1000 - static_cast<int32_t>(i); }
  static int32_t CornerLabel(int32_t k) { return -100000 - k; }
  static bool IsBlendLabel(int32_t l) { return l <= -1000 && l > -100000; }
  static bool IsCornerLabel(int32_t l) { return l <= -100000 && l > -200000; }
  static size_t BlendOfLabel(int32_t l) { return static_cast<size_t>(-1000 - l); }
  // Labels of faces outside the zone, never projected.
  static bool IsUntouchedLabel(int32_t l) { return l <= -200000; }

  bool IsEndFace(int32_t patch) const {
    return std::find(scene_.end_faces.begin(), scene_.end_faces.end(), patch) !=
               scene_.end_faces.end() &&
           !IsSupport(patch);
  }
  bool IsSupport(int32_t patch) const {
    for (const EditTarget& t : scene_.targets) {
      if (t.support[0]->patch_id == patch || t.support[1]->patch_id == patch) return true;
    }
    return false;
  }
  const SupportSurface* SurfaceOf(int32_t patch) const {
    auto it = scene_.surfaces.find(patch);
    return it == scene_.surfaces.end() ? nullptr : it->second.get();
  }
  bool sharpen() const { return spec_.operation == EditOperation::kSharpen; }

  // ParallelForChecked is tbb::parallel_for over [0, n) (grain 256) in
  // blocks of kParallelCheckBlock, cancellation checked before each: one
  // loop over the 19K vertices of rounded_block runs ~15-30 ms, longer on
  // larger meshes. `body` must be independent per item.
  template <typename Body>
  absl::Status ParallelForChecked(size_t n, const Body& body) const {
    for (size_t begin = 0; begin < n; begin += kParallelCheckBlock) {
      if (absl::Status s = context_.Check(Stage::kEdit); !s.ok()) return s;
      tbb::parallel_for(
          tbb::blocked_range<size_t>(begin, std::min(n, begin + kParallelCheckBlock), 256),
          WithCallersAccount(body));
    }
    return absl::OkStatus();
  }

  // The long per-face loops of the zone and the move check cancellation
  // every kLoopCheckInterval faces: 1024 faces take ~1-4 ms there on
  // rounded_block x2, a whole loop up to ~100 ms.
  absl::Status CheckEvery(int64_t* looped) const {
    return ++*looped % kLoopCheckInterval == 0 ? context_.Check(Stage::kEdit) : absl::OkStatus();
  }

  // Corners: trajectory ends of kind kCorner that share a ball centre.
  void FindCorners() {
    sweep_box_min_.clear();
    sweep_box_max_.clear();
    for (const BallSweep& sweep : new_sweeps_) {
      Eigen::Vector3d lo = sweep.nodes[0], hi = sweep.nodes[0];
      for (const Eigen::Vector3d& c : sweep.nodes) {
        lo = lo.cwiseMin(c);
        hi = hi.cwiseMax(c);
      }
      sweep_box_min_.push_back(lo);
      sweep_box_max_.push_back(hi);
    }
    corner_of_end_.assign(new_sweeps_.size(), {-1, -1});
    std::vector<Eigen::Vector3d> centres;
    for (size_t i = 0; i < new_sweeps_.size(); ++i) {
      if (new_sweeps_[i].closed) continue;
      for (int e = 0; e < 2; ++e) {
        if (scene_.targets[i].ends[e].kind != TrajectoryEnd::Kind::kCorner) continue;
        const Eigen::Vector3d& c = e == 0 ? new_sweeps_[i].nodes.front() : new_sweeps_[i].nodes.back();
        int32_t id = -1;
        for (size_t k = 0; k < centres.size(); ++k) {
          if ((centres[k] - c).norm() <= 1e-3 * std::max(max_radius_, scene_.median_edge)) {
            id = static_cast<int32_t>(k);
          }
        }
        if (id < 0) {
          id = static_cast<int32_t>(centres.size());
          centres.push_back(c);
        }
        corner_of_end_[i][e] = id;
      }
    }
  }

  // The end of sweep i beyond which p lies (its ball cap), or -1.
  int EndBeyond(size_t i, const Eigen::Vector3d& p) const {
    const BallSweep& s = new_sweeps_[i];
    if (s.closed || s.nodes.size() < 2) return -1;
    const Eigen::Vector3d t0 = (s.nodes[0] - s.nodes[1]).normalized();
    if ((p - s.nodes[0]).dot(t0) > 0) return 0;
    const size_t n = s.nodes.size();
    const Eigen::Vector3d t1 = (s.nodes[n - 1] - s.nodes[n - 2]).normalized();
    if ((p - s.nodes[n - 1]).dot(t1) > 0) return 1;
    return -1;
  }

  // Sweeps whose trajectory is about as near p as the nearest one.
  std::vector<size_t> NearSweeps(const Eigen::Vector3d& p, std::vector<SweepLocation>* locs) const {
    // Sweeps in order of the distance to their bounding boxes (a lower
    // bound of the distance to the trajectory); stop once that exceeds the
    // nearest trajectory plus the slack.
    const size_t n = new_sweeps_.size();
    locs->assign(n, SweepLocation{});
    std::vector<std::pair<double, size_t>> order(n);
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d d =
          (sweep_box_min_[i] - p).cwiseMax(p - sweep_box_max_[i]).cwiseMax(0.0);
      order[i] = {d.norm(), i};
      (*locs)[i].distance = std::numeric_limits<double>::infinity();
    }
    std::sort(order.begin(), order.end());
    // A sweep is near when its trajectory is about as near as the nearest,
    // or when p is within reach of its own ball (a point on a large ball's
    // arc can be nearer a small ball's trajectory than its own).
    const double slack = 0.5 * max_radius_ + 2 * scene_.median_edge;
    const double reach = 1.5 * max_radius_ + 2 * scene_.median_edge;
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& [box_distance, i] : order) {
      if (box_distance > nearest + slack && box_distance > reach) break;
      (*locs)[i] = LocateOnSweep(new_sweeps_[i], p);
      nearest = std::min(nearest, (*locs)[i].distance);
    }
    std::vector<size_t> near;
    for (size_t i = 0; i < n; ++i) {
      const SweepLocation& loc = (*locs)[i];
      if (loc.distance <= nearest + slack ||
          loc.distance <= 1.5 * loc.radius + 2 * scene_.median_edge) {
        near.push_back(i);
      }
    }
    return near;
  }

  // The piece of the new surface nearest p (p on or near the new surface
  // or the old one, inside the zone).
  int32_t PieceAt(const Eigen::Vector3d& p) const {
    std::vector<SweepLocation> locs;
    const std::vector<size_t> near = NearSweeps(p, &locs);
    if (sharpen()) {
      // Per near sweep the support bounding the material (largest signed
      // distance for a convex edge, smallest for a concave one), then the
      // one of those p is nearest. Across sweeps the rule alone picks, for
      // a point on one edge, a support of a concave edge on the other side
      // of a thin wall (bracket_cad: a crease of two parallel planes,
      // millions of units away, that the remeshing split without bound).
      int32_t best = -1;
      double best_d = std::numeric_limits<double>::infinity();
      for (size_t i : near) {
        const BallSweep& s = new_sweeps_[i];
        const SupportSurface* chosen = nullptr;
        double chosen_value = 0;
        for (const SupportSurface* support : s.support) {
          const double v = (s.convex ? 1 : -1) * support->SignedDistance(p);
          if (chosen == nullptr || v > chosen_value) {
            chosen = support;
            chosen_value = v;
          }
        }
        if (std::abs(chosen_value) < best_d) {
          best = chosen->patch_id;
          best_d = std::abs(chosen_value);
        }
      }
      return best;
    }
    // In a ball's wedge: that blend (or its corner).
    int wedge = -1;
    for (size_t i : near) {
      if (locs[i].piece == 2 && (wedge < 0 || locs[i].distance < locs[wedge].distance)) {
        wedge = static_cast<int>(i);
      }
    }
    if (wedge >= 0) {
      const int end = EndBeyond(wedge, p);
      if (end >= 0 && corner_of_end_[wedge][end] >= 0) {
        return CornerLabel(corner_of_end_[wedge][end]);
      }
      return BlendLabel(wedge);
    }
    // On a support: the one each near sweep points to that p is closest to.
    int32_t best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (size_t i : near) {
      const SupportSurface* s = new_sweeps_[i].support[locs[i].piece];
      const double d = std::abs(s->SignedDistance(p));
      if (d < best_d) {
        best_d = d;
        best = s->patch_id;
      }
    }
    return best;
  }

  // Projection onto one piece.
  Eigen::Vector3d ProjectOntoPiece(int32_t label, const Eigen::Vector3d& p) const {
    if (IsBlendLabel(label)) {
      const BallSweep& s = new_sweeps_[BlendOfLabel(label)];
      SweepLocation loc = LocateOnSweep(s, p);
      loc.piece = 2;
      return ProjectOntoSweep(s, loc, p);
    }
    if (IsCornerLabel(label)) {
      const auto [centre, radius] = CornerBall(label);
      const Eigen::Vector3d v = p - centre;
      return v.norm() > 0 ? Eigen::Vector3d(centre + radius * v.normalized()) : p;
    }
    if (const SupportSurface* s = SurfaceOf(label)) return s->Project(p);
    return p;
  }

  std::pair<Eigen::Vector3d, double> CornerBall(int32_t label) const {
    const int32_t k = -100000 - label;
    for (size_t i = 0; i < new_sweeps_.size(); ++i) {
      for (int e = 0; e < 2; ++e) {
        if (corner_of_end_[i][e] != k) continue;
        const BallSweep& s = new_sweeps_[i];
        return {e == 0 ? s.nodes.front() : s.nodes.back(), e == 0 ? s.radii.front() : s.radii.back()};
      }
    }
    return {Eigen::Vector3d::Zero(), 0};
  }

  // The sweep index of the blend or corner labels in a set (first found).
  int SweepOfLabels(const std::vector<int32_t>& labels, int32_t* corner) const {
    *corner = -1;
    int sweep = -1;
    for (int32_t l : labels) {
      if (IsBlendLabel(l)) sweep = static_cast<int>(BlendOfLabel(l));
      if (IsCornerLabel(l)) *corner = l;
    }
    return sweep;
  }

  // Projection onto where the pieces of `labels` meet. Tangent pieces (a
  // support and a ball, a ball and its corner) meet on contact curves given
  // in closed form; transversal ones (end faces, sharp creases) by
  // alternating projections.
  Eigen::Vector3d ProjectOntoLabels(const Eigen::Vector3d& p, const std::vector<int32_t>& labels) const {
    if (labels.empty()) return p;
    for (int32_t l : labels) {
      if (IsUntouchedLabel(l)) return p;
    }
    if (labels.size() == 1) return ProjectOntoPiece(labels[0], p);
    std::vector<int32_t> smooth, transversal;
    int32_t corner = -1;
    const int sweep = SweepOfLabels(labels, &corner);
    for (int32_t l : labels) {
      const bool support_of_ball =
          !IsBlendLabel(l) && !IsCornerLabel(l) && (sweep >= 0 || corner >= 0) &&
          [&] {
            for (size_t i = 0; i < new_sweeps_.size(); ++i) {
              const bool relevant = (sweep >= 0 && static_cast<int>(i) == sweep) ||
                                    (corner >= 0 && (corner_of_end_[i][0] == -100000 - corner ||
                                                     corner_of_end_[i][1] == -100000 - corner));
              if (!relevant) continue;
              for (const SupportSurface* s : new_sweeps_[i].support) {
                if (s->patch_id == l) return true;
              }
            }
            return false;
          }();
      if (IsBlendLabel(l) || IsCornerLabel(l) || support_of_ball) {
        smooth.push_back(l);
      } else {
        transversal.push_back(l);
      }
    }
    auto smooth_project = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d {
      if (smooth.empty()) return x;
      if (smooth.size() == 1) return ProjectOntoPiece(smooth[0], x);
      // A contact curve or point of a ball with its supports / corner.
      std::vector<const SupportSurface*> supports;
      for (int32_t l : smooth) {
        if (const SupportSurface* s = SurfaceOf(l)) supports.push_back(s);
      }
      Eigen::Vector3d centre;
      double radius;
      bool convex = true;
      if (corner >= 0) {
        std::tie(centre, radius) = CornerBall(corner);
        for (size_t i = 0; i < new_sweeps_.size(); ++i) {
          if (corner_of_end_[i][0] == -100000 - corner || corner_of_end_[i][1] == -100000 - corner) {
            convex = new_sweeps_[i].convex;
          }
        }
        if (sweep >= 0 && supports.empty()) {
          // Ball meets corner sphere: the circle in the end plane.
          const BallSweep& s = new_sweeps_[sweep];
          const bool front = (s.nodes.front() - centre).norm() < (s.nodes.back() - centre).norm();
          const Eigen::Vector3d t =
              front ? (s.nodes[0] - s.nodes[1]).normalized()
                    : (s.nodes.back() - s.nodes[s.nodes.size() - 2]).normalized();
          Eigen::Vector3d w = x - centre;
          w -= w.dot(t) * t;
          return w.norm() > 0 ? Eigen::Vector3d(centre + radius * w.normalized()) : x;
        }
      } else if (sweep >= 0) {
        // The ball's contact curve, continued straight past the trajectory
        // ends so that border points near an end stay distinct.
        const BallSweep& s = new_sweeps_[sweep];
        const SweepLocation loc = LocateOnSweep(s, x);
        centre = loc.centre;
        radius = loc.radius;
        convex = s.convex;
        const int end = EndBeyond(sweep, x);
        if (end >= 0) {
          const size_t n = s.nodes.size();
          const Eigen::Vector3d& e = end == 0 ? s.nodes[0] : s.nodes[n - 1];
          const Eigen::Vector3d t =
              (end == 0 ? s.nodes[0] - s.nodes[1] : s.nodes[n - 1] - s.nodes[n - 2]).normalized();
          centre = e + std::max(0.0, (x - e).dot(t)) * t;
          radius = end == 0 ? s.radii.front() : s.radii.back();
        }
      } else {
        return ProjectOntoPiece(smooth[0], x);
      }
      if (supports.empty()) return ProjectOntoPiece(smooth[0], x);
      return centre + radius * (convex ? 1.0 : -1.0) * supports[0]->Normal(centre);
    };
    Eigen::Vector3d x = p;
    if (transversal.empty()) return smooth_project(x);
    if (smooth.empty() && transversal.size() == 2) {
      return ProjectOntoIntersection(*SurfaceOf(transversal[0]), *SurfaceOf(transversal[1]), x);
    }
    if (smooth.empty() && transversal.size() >= 3) {
      return SolveBallCentre({SurfaceOf(transversal[0]), SurfaceOf(transversal[1]),
                              SurfaceOf(transversal[2])},
                             {0, 0, 0}, x);
    }
    for (int it = 0; it < 12; ++it) {
      x = smooth_project(x);
      for (int32_t l : transversal) x = ProjectOntoPiece(l, x);
    }
    return x;
  }

  // Where an input vertex goes. Faces outside the zone count for the border
  // check (a vertex next to an untouched face of another patch stays).
  Eigen::Vector3d TargetOfOriginal(int32_t v, bool border) const {
    const Eigen::Vector3d& p = mesh_.positions[v];
    bool stays = false;
    const std::vector<int32_t> labels = LabelsOfOriginal(v, p, border, &stays);
    if (stays) return p;
    bool end_only = true;
    for (int32_t l : labels) end_only = end_only && IsEndFace(l);
    if (end_only) {
      // Inside an end face: moved with the profile later (see MoveZone).
      return labels.size() == 1 ? SurfaceOf(labels[0])->Project(p) : ProjectOntoLabels(p, labels);
    }
    return ProjectOntoLabels(p, labels);
  }

  // The pieces an input vertex lies on when it sits at x: the end faces
  // of its faces, and either the ball arc or corner whose wedge holds x, or
  // the supports its own faces belong to (a vertex of a support stays on
  // it unless a ball swallows it), or for a vertex of an old blend the
  // support the new surface has there. `stays` is set for a vertex next to
  // a patch the edit does not change.
  std::vector<int32_t> LabelsOfOriginal(int32_t v, const Eigen::Vector3d& x, bool border,
                                        bool* stays) const {
    const std::vector<int32_t>& face_patch = *scene_.face_patch;
    std::vector<int32_t> ends, own;
    bool moving = false;
    *stays = false;
    for (int32_t f : vertex_faces_[v]) {
      if (!border && !in_zone_[f]) continue;
      const int32_t patch = face_patch[f];
      if (IsEndFace(patch)) {
        AddLabel(&ends, patch);
      } else if (IsSupport(patch)) {
        AddLabel(&own, patch);
        moving = true;
      } else if (IsAllowedInZone(patch)) {
        moving = true;
      } else {
        *stays = true;
        return {};
      }
    }
    std::vector<int32_t> labels = ends;
    if (!moving) return labels;
    const int32_t geometric = PieceAt(x);
    if (IsBlendLabel(geometric) || IsCornerLabel(geometric) || own.empty()) {
      AddLabel(&labels, geometric);
    } else {
      for (int32_t l : own) AddLabel(&labels, l);
    }
    return labels;
  }

  // --- 3. the zone -----------------------------------------------------------

  absl::Status BuildZone() {
    const std::vector<int32_t>& face_patch = *scene_.face_patch;
    const size_t nf = mesh_.faces.size(), nv = mesh_.positions.size();
    in_zone_.assign(nf, false);
    // Vertex -> faces.
    vertex_faces_.assign(nv, {});
    for (size_t f = 0; f < nf; ++f) {
      for (int32_t v : mesh_.faces[f]) vertex_faces_[v].push_back(static_cast<int32_t>(f));
    }
    const double margin = 2.5 * scene_.median_edge;
    for (const EditTarget& t : scene_.targets) {
      for (int32_t f : t.faces) in_zone_[f] = true;
    }
    for (int32_t c : scene_.corner_patches) {
      for (int32_t f : scene_.patch_faces[c]) in_zone_[f] = true;
    }
    // Support bands: within `margin` of the segment between the old and the
    // new contact point of the nearest ball.
    int64_t looped = 0;
    for (size_t i = 0; i < scene_.targets.size(); ++i) {
      const EditTarget& t = scene_.targets[i];
      for (const SupportSurface* support : t.support) {
        for (int32_t f : scene_.patch_faces[support->patch_id]) {
          if (absl::Status s = CheckEvery(&looped); !s.ok()) return s;
          if (in_zone_[f]) continue;
          for (int32_t v : mesh_.faces[f]) {
            const Eigen::Vector3d& p = mesh_.positions[v];
            const PolylinePoint old_c = NearestOnPolyline(t.old_nodes, t.closed, p);
            if (old_c.distance > 3 * max_radius_ + 2 * margin) continue;
            const PolylinePoint new_c =
                NearestOnPolyline(new_sweeps_[i].nodes, t.closed, p);
            const Eigen::Vector3d a = support->Project(old_c.point);
            const Eigen::Vector3d b = support->Project(new_c.point);
            const Eigen::Vector3d ab = b - a;
            const double len2 = ab.squaredNorm();
            const double s = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
            if ((p - (a + s * ab)).norm() <= margin) {
              in_zone_[f] = true;
              break;
            }
          }
        }
      }
      // End faces near the trajectory ends.
      for (int e = 0; e < 2 && !t.closed; ++e) {
        if (t.ends[e].kind != TrajectoryEnd::Kind::kOnFace) continue;
        const Eigen::Vector3d ends[2] = {e == 0 ? t.old_nodes.front() : t.old_nodes.back(),
                                         e == 0 ? new_sweeps_[i].nodes.front()
                                                : new_sweeps_[i].nodes.back()};
        // The end's profile changes within one ball radius (old or new) of
        // the end centres, and there only near the old or the new profile
        // or between them (where the material changes side).
        double reach = t.old_max_radius;
        for (double r : new_sweeps_[i].radii) reach = std::max(reach, r);
        reach += margin;
        BallSweep old_sweep = new_sweeps_[i];
        old_sweep.nodes = t.old_nodes;
        old_sweep.radii = t.old_radii;
        auto changes = [&](const Eigen::Vector3d& p) {
          const double before = LocateOnSweep(old_sweep, p).material_distance;
          const double after = LocateOnSweep(new_sweeps_[i], p).material_distance;
          return std::abs(before) <= margin || std::abs(after) <= margin || before * after < 0;
        };
        for (int32_t f : scene_.patch_faces[t.ends[e].third->patch_id]) {
          if (absl::Status s = CheckEvery(&looped); !s.ok()) return s;
          for (int32_t v : mesh_.faces[f]) {
            const Eigen::Vector3d& p = mesh_.positions[v];
            if (((p - ends[0]).norm() <= reach || (p - ends[1]).norm() <= reach) && changes(p)) {
              in_zone_[f] = true;
              break;
            }
          }
        }
      }
    }
    // Grow until no border vertex would move.
    for (int round = 0; round < 64; ++round) {
      absl::Status status = context_.Check(Stage::kEdit);
      if (!status.ok()) return status;
      std::vector<int32_t> add;
      for (size_t v = 0; v < nv; ++v) {
        bool zone = false, outside = false;
        for (int32_t f : vertex_faces_[v]) (in_zone_[f] ? zone : outside) = true;
        if (!zone || !outside) continue;
        const Eigen::Vector3d& p = mesh_.positions[v];
        const Eigen::Vector3d target = TargetOfOriginal(static_cast<int32_t>(v), /*border=*/true);
        double tolerance = 1e-7 * scene_.diagonal;
        for (int32_t f : vertex_faces_[v]) {
          tolerance = std::max(tolerance, 4 * (*scene_.patches)[face_patch[f]].rms_error);
        }
        if ((target - p).norm() <= tolerance) continue;
        for (int32_t f : vertex_faces_[v]) {
          if (!in_zone_[f]) add.push_back(f);
        }
      }
      if (add.empty()) break;
      for (int32_t f : add) {
        const int32_t p = face_patch[f];
        if (!IsAllowedInZone(p)) {
          const Patch& patch = (*scene_.patches)[p];
          return absl::FailedPreconditionError(absl::StrCat(
              "the edit reaches patch ", p, " (a ", std::string(PatchClassName(patch.patch_class)),
              ") that it cannot adapt: the new blend would run into other geometry"));
        }
        in_zone_[f] = true;
      }
      if (round == 63) {
        return absl::FailedPreconditionError("the edit zone does not settle");
      }
    }
    return absl::OkStatus();
  }

  bool IsAllowedInZone(int32_t patch) const {
    if (IsSupport(patch) || IsEndFace(patch)) return true;
    for (const EditTarget& t : scene_.targets) {
      if (t.patch_id == patch) return true;
    }
    return std::count(scene_.corner_patches.begin(), scene_.corner_patches.end(), patch) > 0;
  }

  // --- 4. move the zone ------------------------------------------------------

  absl::Status MoveZone() {
    const std::vector<int32_t>& face_patch = *scene_.face_patch;
    const size_t nv = mesh_.positions.size();
    positions_ = mesh_.positions;
    is_border_.assign(nv, false);
    in_zone_vertex_.assign(nv, false);
    std::vector<bool> end_interior(nv, false);
    for (size_t v = 0; v < nv; ++v) {
      bool zone = false, outside = false, all_end = true;
      for (int32_t f : vertex_faces_[v]) {
        (in_zone_[f] ? zone : outside) = true;
        all_end = all_end && IsEndFace(face_patch[f]);
      }
      in_zone_vertex_[v] = zone;
      is_border_[v] = zone && outside;
      end_interior[v] = zone && !is_border_[v] && all_end;
    }
    // Independent per vertex (reads the input, writes its own slot).
    absl::Status status = ParallelForChecked(nv, [&](const auto& range) {
      for (size_t v = range.begin(); v < range.end(); ++v) {
        if (in_zone_vertex_[v] && !is_border_[v] && !end_interior[v]) {
          positions_[v] = TargetOfOriginal(static_cast<int32_t>(v), false);
        }
      }
    });
    if (!status.ok()) return status;
    SmoothEndFaces(end_interior);
    status = context_.Check(Stage::kEdit);
    if (!status.ok()) return status;
    // Labels on the moved surface, then snap vertices that lie close to a
    // piece border onto it, and cut the triangles that still cross one.
    labels_.assign(nv, {});
    status = ParallelForChecked(nv, [&](const auto& range) {
      for (size_t v = range.begin(); v < range.end(); ++v) {
        if (!in_zone_vertex_[v]) continue;
        bool stays = false;
        labels_[v] = LabelsOfOriginal(static_cast<int32_t>(v), positions_[v], false, &stays);
      }
    });
    if (!status.ok()) return status;
    SnapToSpecialPoints();
    // The zone's triangles, refined where an edge spans more than one
    // border (a new blend narrower than the edges).
    std::vector<Triangle> tris;
    std::vector<int32_t> tri_end;
    for (size_t f = 0; f < mesh_.faces.size(); ++f) {
      if (!in_zone_[f]) continue;
      result_.statistics.zone_faces_in++;
      tris.push_back(mesh_.faces[f]);
      const int32_t patch = face_patch[f];
      tri_end.push_back(IsEndFace(patch) ? patch : -1);
    }
    status = RefineSpanningEdges(&tris, &tri_end);
    if (!status.ok()) return status;
    CollectSweepEdges(tris, tri_end);
    // Vertices that lie on a border already (within 2 % of an edge) take
    // its labels. (Moving those within 30 % onto borders was measured: it
    // left more collinear caps and failed more GT edits.)
    const double reach = 0.02;
    int64_t looped = 0;
    for (const Triangle& t : tris) {
      if (absl::Status s = CheckEvery(&looped); !s.ok()) return s;
      for (int k = 0; k < 3; ++k) TrySnap(t[k], t[(k + 1) % 3], reach);
    }
    for (size_t v = 0; v < positions_.size(); ++v) {
      if (v >= nv || in_zone_vertex_[v]) {
        vertex_grid_[Cell(positions_[v])].push_back(static_cast<int32_t>(v));
      }
    }
    for (size_t i = 0; i < tris.size(); ++i) {
      if (absl::Status s = CheckEvery(&looped); !s.ok()) return s;
      CutTriangle(tris[i], tri_end[i]);
    }
    return absl::OkStatus();
  }

  // Points where borders end: a corner sphere touching a support, a
  // contact curve meeting an end face, a crease meeting another. The zone
  // vertex nearest each (within 0.7 edge lengths) moves there, so that the
  // borders converging on it do not leave a cluster of tiny triangles.
  void SnapToSpecialPoints() {
    struct Special {
      Eigen::Vector3d point;
      std::vector<int32_t> labels;
    };
    std::vector<Special> specials;
    for (size_t i = 0; i < new_sweeps_.size(); ++i) {
      const BallSweep& s = new_sweeps_[i];
      if (s.closed) continue;
      for (int e = 0; e < 2; ++e) {
        const TrajectoryEnd& end = scene_.targets[i].ends[e];
        // Only corners: where a blend ends at a face, the border point on
        // the face's profile comes from the cut of the one profile edge that
        // crosses it (moving a vertex there could jump its neighbours).
        if (end.kind != TrajectoryEnd::Kind::kCorner) continue;
        const Eigen::Vector3d& c = e == 0 ? s.nodes.front() : s.nodes.back();
        const double r = e == 0 ? s.radii.front() : s.radii.back();
        const int32_t blend = corner_of_end_[i][e] >= 0 ? CornerLabel(corner_of_end_[i][e]) : -1;
        for (const SupportSurface* support : s.support) {
          Special sp;
          sp.point = c + r * (s.convex ? 1.0 : -1.0) * support->Normal(c);
          if (r > 0) {
            sp.labels = {support->patch_id, BlendLabel(i)};
            if (blend != -1) sp.labels.push_back(blend);
          } else {
            sp.labels = {s.support[0]->patch_id, s.support[1]->patch_id};
            if (end.third != nullptr && !IsEndFace(end.third->patch_id)) {
              sp.labels.push_back(end.third->patch_id);
            }
          }
          if (end.kind == TrajectoryEnd::Kind::kOnFace) sp.labels.push_back(end.third->patch_id);
          specials.push_back(sp);
        }
      }
    }
    // Merge specials at the same point (a corner is met by several blends).
    std::vector<Special> merged;
    for (const Special& sp : specials) {
      bool found = false;
      for (Special& m : merged) {
        if ((m.point - sp.point).norm() <= 1e-6 * scene_.diagonal) {
          for (int32_t l : sp.labels) AddLabel(&m.labels, l);
          found = true;
        }
      }
      if (!found) merged.push_back(sp);
    }
    std::set<int32_t> taken;
    for (const Special& sp : merged) {
      int32_t best = -1;
      double best_d = 0.7 * scene_.median_edge;
      for (size_t v = 0; v < mesh_.positions.size(); ++v) {
        if (!in_zone_vertex_[v] || is_border_[v] || taken.count(static_cast<int32_t>(v))) continue;
        // Only a vertex already on the borders meeting there: on each of
        // the point's end faces, and on one of its other pieces.
        bool fits = true, shares = false;
        for (int32_t l : sp.labels) {
          const bool has = std::count(labels_[v].begin(), labels_[v].end(), l) > 0;
          if (IsEndFace(l)) fits = fits && has;
          shares = shares || (!IsEndFace(l) && has);
        }
        if (!fits || !shares) continue;
        const double d = (positions_[v] - sp.point).norm();
        if (d < best_d) {
          best_d = d;
          best = static_cast<int32_t>(v);
        }
      }
      if (best < 0) continue;
      // Keep the labels the vertex has from end faces.
      std::vector<int32_t> labels = sp.labels;
      for (int32_t l : labels_[best]) {
        if (IsEndFace(l)) AddLabel(&labels, l);
      }
      positions_[best] = sp.point;
      labels_[best] = labels;
      taken.insert(best);
      snapped_.insert(best);
    }
  }

  static void AddLabel(std::vector<int32_t>* labels, int32_t l) {
    if (std::find(labels->begin(), labels->end(), l) == labels->end()) labels->push_back(l);
  }

  // Labels of pieces other than end faces.
  std::vector<int32_t> Pieces(const std::vector<int32_t>& labels) const {
    std::vector<int32_t> out;
    for (int32_t l : labels) {
      if (!IsEndFace(l)) out.push_back(l);
    }
    return out;
  }

  static bool Disjoint(const std::vector<int32_t>& a, const std::vector<int32_t>& b) {
    for (int32_t x : a) {
      if (std::find(b.begin(), b.end(), x) != b.end()) return false;
    }
    return true;
  }

  // Whether two pieces meet along a border curve (so one cut separates
  // them): a support and its ball, a ball and its corner, and when
  // sharpening the two supports of an edge.
  bool Adjacent(int32_t x, int32_t y) const {
    for (int pass = 0; pass < 2; ++pass, std::swap(x, y)) {
      if (IsBlendLabel(x)) {
        const size_t i = BlendOfLabel(x);
        const BallSweep& s = new_sweeps_[i];
        if (s.support[0]->patch_id == y || s.support[1]->patch_id == y) return true;
        if (IsCornerLabel(y) &&
            (corner_of_end_[i][0] == -100000 - y || corner_of_end_[i][1] == -100000 - y)) {
          return true;
        }
      }
    }
    if (sharpen()) {
      for (const BallSweep& s : new_sweeps_) {
        const int32_t a = s.support[0]->patch_id, b = s.support[1]->patch_id;
        if ((a == x && b == y) || (a == y && b == x)) return true;
      }
    }
    return false;
  }

  // Whether an edge joins pieces that no single border separates.
  bool Spans(int32_t a, int32_t b) const {
    if (!sweep_edges_.count(std::minmax(a, b))) return false;
    const std::vector<int32_t> pa = Pieces(labels_[a]), pb = Pieces(labels_[b]);
    if (pa.empty() || pb.empty() || !Disjoint(pa, pb) || IsZoneBorderEdge(a, b)) return false;
    for (int32_t x : pa) {
      for (int32_t y : pb) {
        if (Adjacent(x, y)) return false;
        if ((IsCornerLabel(x) && !IsBlendLabel(y)) || (IsCornerLabel(y) && !IsBlendLabel(x))) {
          return false;  // a corner touches a support in a point
        }
      }
    }
    return true;
  }

  // Splits edges that span several borders at their midpoints (put on the
  // new surface), and their triangles with them, until none does.
  absl::Status RefineSpanningEdges(std::vector<Triangle>* tris, std::vector<int32_t>* tri_end) {
    int64_t looped = 0;
    for (int round = 0; round < 8; ++round) {
      CollectSweepEdges(*tris, *tri_end);
      std::map<std::pair<int32_t, int32_t>, int32_t> mid;
      for (const Triangle& t : *tris) {
        if (absl::Status s = CheckEvery(&looped); !s.ok()) return s;
        for (int k = 0; k < 3; ++k) {
          const int32_t a = t[k], b = t[(k + 1) % 3];
          const auto key = std::minmax(a, b);
          if (mid.count(key) || !Spans(a, b)) continue;
          const Eigen::Vector3d m = 0.5 * (positions_[a] + positions_[b]);
          std::vector<int32_t> labels = {PieceAt(m)};
          AddEndLabels(a, b, &labels);
          const int32_t id = static_cast<int32_t>(positions_.size());
          positions_.push_back(ProjectOntoLabels(m, labels));
          labels_.push_back(labels);
          mid[key] = id;
        }
      }
      if (mid.empty()) return absl::OkStatus();
      std::vector<Triangle> out;
      std::vector<int32_t> out_end;
      for (size_t i = 0; i < tris->size(); ++i) {
        const Triangle& t = (*tris)[i];
        int32_t m[3];
        int splits = 0;
        for (int k = 0; k < 3; ++k) {
          auto it = mid.find(std::minmax(t[k], t[(k + 1) % 3]));
          m[k] = it == mid.end() ? -1 : it->second;
          splits += m[k] >= 0;
        }
        auto emit = [&](int32_t a, int32_t b, int32_t c) {
          out.push_back({a, b, c});
          out_end.push_back((*tri_end)[i]);
        };
        if (splits == 0) {
          emit(t[0], t[1], t[2]);
        } else if (splits == 3) {
          emit(t[0], m[0], m[2]);
          emit(m[0], t[1], m[1]);
          emit(m[2], m[1], t[2]);
          emit(m[0], m[1], m[2]);
        } else {
          for (int k = 0; k < 3; ++k) {
            const int32_t a = t[k], b = t[(k + 1) % 3], c = t[(k + 2) % 3];
            if (splits == 1 && m[k] >= 0) {
              emit(a, m[k], c);
              emit(m[k], b, c);
            } else if (splits == 2 && m[k] >= 0 && m[(k + 2) % 3] >= 0) {
              emit(a, m[k], m[(k + 2) % 3]);
              emit(m[k], b, c);
              emit(m[k], c, m[(k + 2) % 3]);
            } else {
              continue;
            }
            break;
          }
        }
      }
      *tris = std::move(out);
      *tri_end = std::move(out_end);
    }
    return absl::OkStatus();
  }

  // Whether the mesh edge a-b has a face outside the zone.
  bool IsZoneBorderEdge(int32_t a, int32_t b) const {
    const int32_t nv = static_cast<int32_t>(mesh_.positions.size());
    if (a >= nv || b >= nv) return false;
    for (int32_t f : vertex_faces_[a]) {
      if (in_zone_[f]) continue;
      const Triangle& t = mesh_.faces[f];
      if (t[0] == b || t[1] == b || t[2] == b) return true;
    }
    return false;
  }

  // Where the moved edge a-b leaves a's piece: bisection on the chord.
  double CrossingFraction(int32_t a, int32_t b, const std::vector<int32_t>& pa) const {
    double lo = 0, hi = 1;
    for (int it = 0; it < 12; ++it) {
      const double mid = 0.5 * (lo + hi);
      const int32_t piece = PieceAt((1 - mid) * positions_[a] + mid * positions_[b]);
      (std::find(pa.begin(), pa.end(), piece) != pa.end() ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  }

  void CollectSweepEdges(const std::vector<Triangle>& tris, const std::vector<int32_t>& tri_end) {
    sweep_edges_.clear();
    end_edges_.clear();
    for (size_t i = 0; i < tris.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        (tri_end[i] >= 0 ? end_edges_ : sweep_edges_)
            .insert(std::minmax(tris[i][k], tris[i][(k + 1) % 3]));
      }
    }
  }

  // The end faces a new point on edge a-b lies on: only where the edge is
  // on an end face's border (between an end triangle and another).
  void AddEndLabels(int32_t a, int32_t b, std::vector<int32_t>* labels) const {
    const auto key = std::minmax(a, b);
    if (!end_edges_.count(key) || !sweep_edges_.count(key)) return;
    for (int32_t l : labels_[a]) {
      if (IsEndFace(l) && std::count(labels_[b].begin(), labels_[b].end(), l)) AddLabel(labels, l);
    }
  }

  bool Crosses(int32_t a, int32_t b) const {
    if (!sweep_edges_.count(std::minmax(a, b))) return false;
    const std::vector<int32_t> pa = Pieces(labels_[a]), pb = Pieces(labels_[b]);
    if (pa.empty() || pb.empty() || !Disjoint(pa, pb) || IsZoneBorderEdge(a, b)) return false;
    // A corner sphere touches each support in one point only: an edge from
    // a support to a corner crosses no border curve.
    auto only = [this](const std::vector<int32_t>& p, bool corner) {
      for (int32_t l : p) {
        if (IsCornerLabel(l) != corner || IsBlendLabel(l)) return false;
      }
      return true;
    };
    if ((only(pa, true) && only(pb, false)) || (only(pa, false) && only(pb, true))) return false;
    return true;
  }

  std::vector<int32_t> CrossingLabels(int32_t a, int32_t b) const {
    std::vector<int32_t> labels = Pieces(labels_[a]);
    for (int32_t l : Pieces(labels_[b])) AddLabel(&labels, l);
    AddEndLabels(a, b, &labels);
    return labels;
  }

  // A vertex within `reach` (a fraction of the edge) of a piece border
  // moves onto it, so that the cut leaves no sliver.
  void TrySnap(int32_t a, int32_t b, double reach) {
    if (!Crosses(a, b)) return;
    const double w = CrossingFraction(a, b, Pieces(labels_[a]));
    const int32_t near = w < reach ? a : (w > 1 - reach ? b : -1);
    if (near < 0 || is_border_[near] || snapped_.count(near)) return;
    const Eigen::Vector3d x = (1 - w) * positions_[a] + w * positions_[b];
    std::vector<int32_t> labels = CrossingLabels(a, b);
    for (int32_t l : labels_[near]) AddLabel(&labels, l);
    if (Pieces(labels).size() >= 3) return;  // corner points are made once, by the cut
    positions_[near] = ProjectOntoLabels(x, labels);
    labels_[near] = labels;
    snapped_.insert(near);
  }

  // The vertex where edge a-b crosses a piece border, or -1.
  int32_t CrossingPoint(int32_t a, int32_t b) {
    if (!Crosses(a, b)) return -1;
    const auto key = std::minmax(a, b);
    auto it = border_points_.find(key);
    if (it != border_points_.end()) return it->second;
    const double w = CrossingFraction(a, b, Pieces(labels_[a]));
    const std::vector<int32_t> labels = CrossingLabels(a, b);
    const int32_t id =
        NewVertex(ProjectOntoLabels((1 - w) * positions_[a] + w * positions_[b], labels), labels);
    border_points_[key] = id;
    return id;
  }

  // A new zone vertex; where three or more pieces meet in one point, the
  // vertex already made there is reused.
  int32_t NewVertex(const Eigen::Vector3d& x, const std::vector<int32_t>& labels) {
    // Border points where pieces touch in a point (a corner sphere and a
    // support) come out the same from several edges: one vertex for them.
    const double tolerance = 1e-9 * scene_.diagonal;
    const std::array<int64_t, 3> cell = Cell(x);
    for (int dx = labels.size() >= 3 ? -1 : 2; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = vertex_grid_.find({cell[0] + dx, cell[1] + dy, cell[2] + dz});
          if (it == vertex_grid_.end()) continue;
          for (int32_t v : it->second) {
            if ((positions_[v] - x).norm() <= tolerance) {
              for (int32_t l : labels) AddLabel(&labels_[v], l);
              return v;
            }
          }
        }
      }
    }
    const int32_t id = static_cast<int32_t>(positions_.size());
    positions_.push_back(x);
    labels_.push_back(labels);
    vertex_grid_[cell].push_back(id);
    return id;
  }

  std::array<int64_t, 3> Cell(const Eigen::Vector3d& x) const {
    const double size = 1e-6 * scene_.diagonal;
    return {static_cast<int64_t>(std::floor(x.x() / size)),
            static_cast<int64_t>(std::floor(x.y() / size)),
            static_cast<int64_t>(std::floor(x.z() / size))};
  }

  // The label of a new zone triangle: its end face, or the piece all its
  // corners share.
  int32_t TriangleLabel(int32_t a, int32_t b, int32_t c, int32_t end_face) const {
    if (end_face >= 0) return end_face;
    for (int32_t l : Pieces(labels_[a])) {
      const std::vector<int32_t> pb = Pieces(labels_[b]), pc = Pieces(labels_[c]);
      if (std::count(pb.begin(), pb.end(), l) && std::count(pc.begin(), pc.end(), l)) return l;
    }
    return PieceAt((positions_[a] + positions_[b] + positions_[c]) / 3);
  }

  // Splits a zone triangle along the piece borders that cross it.
  void CutTriangle(const Triangle& tri, int32_t end_face) {
    int32_t m[3];
    int splits = 0;
    for (int k = 0; k < 3; ++k) {
      m[k] = CrossingPoint(tri[k], tri[(k + 1) % 3]);
      splits += m[k] >= 0;
    }
    auto emit = [&](int32_t a, int32_t b, int32_t c) {
      if (a == b || b == c || c == a) return;  // collapsed onto a shared corner point
      zone_triangles_.push_back({a, b, c});
      zone_labels_.push_back(TriangleLabel(a, b, c, end_face));
    };
    if (splits == 0) {
      emit(tri[0], tri[1], tri[2]);
      return;
    }
    if (splits == 3) {
      // Three pieces meet inside: a centre vertex at their common point.
      std::vector<int32_t> labels;
      for (int k = 0; k < 3; ++k) {
        for (int32_t l : labels_[m[k]]) AddLabel(&labels, l);
      }
      const Eigen::Vector3d guess = (positions_[m[0]] + positions_[m[1]] + positions_[m[2]]) / 3;
      const int32_t o = NewVertex(ProjectOntoLabels(guess, labels), labels);
      for (int k = 0; k < 3; ++k) {
        emit(tri[k], m[k], o);
        emit(m[k], tri[(k + 1) % 3], o);
      }
      return;
    }
    for (int k = 0; k < 3; ++k) {
      const int32_t a = tri[k], b = tri[(k + 1) % 3], c = tri[(k + 2) % 3];
      const int32_t mab = m[k], mbc = m[(k + 1) % 3], mca = m[(k + 2) % 3];
      if (splits == 2 && mab >= 0 && mca >= 0) {
        // a alone: (a, mab, mca) and the quad (mab, b, c, mca), split along
        // its shorter diagonal.
        emit(a, mab, mca);
        if ((positions_[mab] - positions_[c]).squaredNorm() <=
            (positions_[b] - positions_[mca]).squaredNorm()) {
          emit(mab, b, c);
          emit(mab, c, mca);
        } else {
          emit(mab, b, mca);
          emit(b, c, mca);
        }
        return;
      }
      if (splits == 1 && mab >= 0) {
        emit(a, mab, c);
        emit(mab, b, c);
        return;
      }
      (void)mbc;
    }
  }

  // The inside of an end face follows its moved border: each vertex gets
  // the harmonic interpolation (uniform weights) of the border's
  // displacements, then goes back onto the face.
  void SmoothEndFaces(const std::vector<bool>& end_interior) {
    std::vector<int32_t> free;
    for (size_t v = 0; v < end_interior.size(); ++v) {
      if (end_interior[v]) free.push_back(static_cast<int32_t>(v));
    }
    if (free.empty()) return;
    std::map<int32_t, std::set<int32_t>> neighbours;
    for (int32_t v : free) {
      for (int32_t f : vertex_faces_[v]) {
        for (int32_t w : mesh_.faces[f]) {
          if (w != v) neighbours[v].insert(w);
        }
      }
    }
    std::vector<Eigen::Vector3d> d(mesh_.positions.size(), Eigen::Vector3d::Zero());
    for (size_t v = 0; v < d.size(); ++v) d[v] = positions_[v] - mesh_.positions[v];
    for (int32_t v : free) d[v].setZero();
    for (int it = 0; it < 500; ++it) {
      // Cancelled: stop here, MoveZone returns the status right after.
      if (it % 50 == 49 && !context_.Check(Stage::kEdit).ok()) return;
      double change = 0;
      for (int32_t v : free) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int32_t w : neighbours[v]) sum += d[w];
        const Eigen::Vector3d next = sum / static_cast<double>(neighbours[v].size());
        change = std::max(change, (next - d[v]).norm());
        d[v] = next;
      }
      if (change < 1e-10 * scene_.diagonal) break;
    }
    const std::vector<int32_t>& face_patch = *scene_.face_patch;
    for (int32_t v : free) {
      const SupportSurface* face = SurfaceOf(face_patch[vertex_faces_[v][0]]);
      positions_[v] = face->Project(mesh_.positions[v] + d[v]);
    }
  }

  // --- 5. remesh ---------------------------------------------------------------

  absl::Status Remesh() {
    const size_t nv_in = mesh_.positions.size();
    // Surface mesh of everything: untouched faces, then the zone.
    vertex_of_.clear();
    vertex_of_.reserve(positions_.size());
    for (size_t v = 0; v < positions_.size(); ++v) {
      vertex_of_.push_back(sm_.add_vertex(ToPoint(positions_[v])));
    }
    auto original = sm_.add_property_map<VertexIndex, int32_t>("v:original", -1).first;
    for (size_t v = 0; v < nv_in; ++v) {
      if (!in_zone_vertex_[v] || is_border_[v]) original[vertex_of_[v]] = static_cast<int32_t>(v);
    }
    auto face_original = sm_.add_property_map<FaceIndex, int32_t>("f:original", -1).first;
    auto face_label = sm_.add_property_map<FaceIndex, int32_t>("f:label", -1).first;
    for (size_t f = 0; f < mesh_.faces.size(); ++f) {
      if (in_zone_[f]) continue;
      const Triangle& t = mesh_.faces[f];
      const FaceIndex fi = sm_.add_face(vertex_of_[t[0]], vertex_of_[t[1]], vertex_of_[t[2]]);
      if (fi == SurfaceMesh::null_face()) {
        return absl::InvalidArgumentError(
            absl::StrCat("editing needs a manifold mesh; face ", f, " makes it non-manifold"));
      }
      face_original[fi] = static_cast<int32_t>(f);
      face_label[fi] = -200000 - static_cast<int32_t>(f);  // IsUntouchedLabel
    }
    std::vector<FaceIndex> zone;
    for (size_t i = 0; i < zone_triangles_.size(); ++i) {
      const Triangle& t = zone_triangles_[i];
      const FaceIndex fi = sm_.add_face(vertex_of_[t[0]], vertex_of_[t[1]], vertex_of_[t[2]]);
      if (fi == SurfaceMesh::null_face()) {
        const Eigen::Vector3d& q = positions_[t[0]];
        // The new surfaces' triangles meet the kept faces in a way that is
        // not a manifold (e.g. new blends on a tessellation as coarse as
        // their radius): this edit cannot be made on this mesh.
        return absl::FailedPreconditionError(absl::StrCat(
            "the edit cannot be made on this tessellation: the new surfaces could not be "
            "stitched to the kept faces near (",
            q.x(), ", ", q.y(), ", ", q.z(), ") (try a smaller radius or a finer mesh)"));
      }
      face_label[fi] = zone_labels_[i];
      zone.push_back(fi);
    }
    // Creases inside the zone (labels that are not smooth continuations) are
    // constrained; so are corner vertices where three labels meet.
    auto edge_constrained = sm_.add_property_map<EdgeIndex, bool>("e:constrained", false).first;
    auto vertex_constrained =
        sm_.add_property_map<VertexIndex, bool>("v:constrained", false).first;
    for (EdgeIndex e : sm_.edges()) {
      const auto h = sm_.halfedge(e);
      const FaceIndex f0 = sm_.face(h), f1 = sm_.face(sm_.opposite(h));
      if (f0 == SurfaceMesh::null_face() || f1 == SurfaceMesh::null_face()) {
        edge_constrained[e] = true;
        continue;
      }
      // Only the zone's border is marked. Borders between pieces inside it
      // are patch borders to CGAL (face_patch_map), which protect_constraints
      // keeps from being split or collapsed; SplitLongPieceBorders splits
      // them to the target first.
      const int32_t l0 = face_label[f0], l1 = face_label[f1];
      if (IsUntouchedLabel(l0) != IsUntouchedLabel(l1)) edge_constrained[e] = true;
    }
    for (VertexIndex v : sm_.vertices()) {
      std::set<int32_t> labels;
      for (FaceIndex f : CGAL::faces_around_target(sm_.halfedge(v), sm_)) {
        if (f != SurfaceMesh::null_face()) labels.insert(face_label[f]);
      }
      if (labels.size() >= 3) vertex_constrained[v] = true;
    }
    // Target: the median edge of the replaced faces.
    std::vector<double> lengths;
    for (size_t f = 0; f < mesh_.faces.size(); ++f) {
      if (!in_zone_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        lengths.push_back((mesh_.positions[mesh_.faces[f][k]] -
                           mesh_.positions[mesh_.faces[f][(k + 1) % 3]]).norm());
      }
    }
    std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
    const double target = options_.edge_length_factor * lengths[lengths.size() / 2];
    // The zone comes back with about its area over an equilateral face of
    // edge `target` faces (a small edge_length_factor multiplies them):
    // that memory is asked for before the remeshing allocates it.
    double zone_area = 0;
    for (FaceIndex f : zone) zone_area += CGAL::Polygon_mesh_processing::face_area(f, sm_);
    const double expected_faces = zone_area / (0.43301270189 * target * target);
    if (absl::Status s = context_.ReserveFaces(
            mesh_.faces.size() + static_cast<uint64_t>(std::min(expected_faces, 1e15)));
        !s.ok()) {
      return s;
    }
    const Editor* self = this;
    auto project = [self, &face_label](VertexIndex v) {
      const SurfaceMesh& sm = self->sm_;
      std::vector<int32_t> labels;
      for (FaceIndex f : CGAL::faces_around_target(sm.halfedge(v), sm)) {
        if (f != SurfaceMesh::null_face()) AddLabel(&labels, face_label[f]);
      }
      return ToPoint(self->ProjectOntoLabels(ToVector(sm.point(v)), labels));
    };
    if (absl::Status s = context_.Check(Stage::kEdit); !s.ok()) return s;
    // The cut can leave slivers and caps where borders pass close to
    // vertices; clear them before CGAL sees them.
    CollapseShortEdges(edge_constrained, 0.25 * target);
    RemoveCaps(edge_constrained);
    SplitLongPieceBorders(edge_constrained, face_label, 4.0 / 3.0 * target);
    zone.clear();
    for (FaceIndex f : sm_.faces()) {
      if (!IsUntouchedLabel(face_label[f])) zone.push_back(f);
    }
    if (absl::Status s = RemeshFaces(zone, target, edge_constrained, vertex_constrained,
                                     face_label, project);
        !s.ok()) {
      return s;
    }
    if (absl::Status s = context_.Check(Stage::kEdit); !s.ok()) return s;
    // Narrow balls: their pieces again at their own target, then the two
    // rings of faces around them between that and the zone's, to grade the
    // step.
    std::set<int32_t> zone_labels;
    for (FaceIndex f : sm_.faces()) {
      if (!IsUntouchedLabel(face_label[f])) zone_labels.insert(face_label[f]);
    }
    const std::map<int32_t, double> narrow = NarrowPieceTargets(zone_labels, target);
    std::map<int32_t, double> piece_scale;
    for (const auto& [label, piece_target] : narrow) {
      piece_scale[label] = piece_target / target;
      SplitLongPieceBorders(edge_constrained, face_label, 4.0 / 3.0 * piece_target, label);
      std::vector<FaceIndex> piece;
      for (FaceIndex f : sm_.faces()) {
        if (face_label[f] == label) piece.push_back(f);
      }
      if (absl::Status s = RemeshFaces(piece, piece_target, edge_constrained, vertex_constrained,
                                       face_label, project);
          !s.ok()) {
        return s;
      }
      if (absl::Status s = context_.Check(Stage::kEdit); !s.ok()) return s;
    }
    if (!narrow.empty()) {
      std::set<VertexIndex> near_narrow;
      for (FaceIndex f : sm_.faces()) {
        if (!narrow.count(face_label[f])) continue;
        for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) near_narrow.insert(v);
      }
      std::vector<FaceIndex> around;
      for (FaceIndex f : sm_.faces()) {
        const int32_t l = face_label[f];
        if (IsUntouchedLabel(l) || narrow.count(l)) continue;
        bool touches = false;
        for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) {
          touches = touches || near_narrow.count(v) > 0;
        }
        if (touches) around.push_back(f);
      }
      // Two rings: the faces that touch the first ring too.
      std::set<VertexIndex> ring(near_narrow);
      for (FaceIndex f : around) {
        for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) ring.insert(v);
      }
      around.clear();
      for (FaceIndex f : sm_.faces()) {
        const int32_t l = face_label[f];
        if (IsUntouchedLabel(l) || narrow.count(l)) continue;
        bool touches = false;
        for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) {
          touches = touches || ring.count(v) > 0;
        }
        if (touches) around.push_back(f);
      }
      double finest = target;
      for (const auto& [label, piece_target] : narrow) finest = std::min(finest, piece_target);
      if (absl::Status s = RemeshFaces(around, std::sqrt(finest * target), edge_constrained,
                                       vertex_constrained, face_label, project);
          !s.ok()) {
        return s;
      }
    }
    CollapseShortEdges(edge_constrained, 0.4 * target, piece_scale);
    RemoveCaps(edge_constrained);
    if (SplitUnderCaps(edge_constrained, face_label) > 0) {
      CollapseShortEdges(edge_constrained, 0.4 * target, piece_scale);
      RemoveCaps(edge_constrained);
    }
    return RebuildPlanarEndFaces(face_label, target);
  }

  // Target edge lengths for blend and corner pieces whose ball is small
  // against the zone's target: half the radius (a chord then sags 3 % of
  // r), at least a quarter of the target. With the zone's target alone a
  // 1 mm fillet on a 1.2 mm mesh had one row of triangles across, sagging
  // 0.3 mm, and segmenting the result again missed its radius.
  std::map<int32_t, double> NarrowPieceTargets(const std::set<int32_t>& labels,
                                               double target) const {
    std::map<int32_t, double> out;
    for (int32_t label : labels) {
      double radius = 0;
      if (IsBlendLabel(label)) {
        const BallSweep& s = new_sweeps_[BlendOfLabel(label)];
        radius = std::numeric_limits<double>::infinity();
        for (double r : s.radii) {
          if (r > 0) radius = std::min(radius, r);
        }
      } else if (IsCornerLabel(label)) {
        radius = CornerBall(label).second;
      }
      if (!(radius > 0) || !std::isfinite(radius)) continue;
      const double piece_target = std::max(0.5 * radius, 0.25 * target);
      if (piece_target < 0.8 * target) out[label] = piece_target;
    }
    return out;
  }

  // RemeshFaces is CGAL's isotropic remeshing of `faces`, projecting onto
  // the new surface, every border between pieces and of the zone kept;
  // cancellation is checked between its steps (RemeshInSteps).
  template <typename Projection>
  absl::Status RemeshFaces(const std::vector<FaceIndex>& faces, double target,
                           SurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained,
                           SurfaceMesh::Property_map<VertexIndex, bool> vertex_constrained,
                           SurfaceMesh::Property_map<FaceIndex, int32_t> face_label,
                           const Projection& project) {
    if (faces.empty() || options_.remesh_iterations == 0) return absl::OkStatus();
    RemeshInStepsParams params;
    params.target_edge_length = target;
    params.iterations = options_.remesh_iterations;
    params.edge_constrained = edge_constrained;
    params.vertex_constrained = vertex_constrained;
    params.face_patch = face_label;
    params.project = project;
    try {
      return RemeshInSteps(faces, params, &sm_, [this] { return context_.Check(Stage::kEdit); });
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("re-triangulating the edit zone failed: ", e.what()));
    }
  }

  // The inside of a flat end face is rebuilt from its moved border: where
  // the face shrinks (a concave blend sharpened or made smaller), the
  // vertices moved with the border can fold over it. A border that cannot be
  // triangulated in the plane keeps the moved faces (the check then decides).
  absl::Status RebuildPlanarEndFaces(SurfaceMesh::Property_map<FaceIndex, int32_t> face_label,
                                     double target) {
    std::map<int32_t, std::vector<FaceIndex>> regions;
    for (FaceIndex f : sm_.faces()) {
      const int32_t l = face_label[f];
      if (!IsUntouchedLabel(l) && IsEndFace(l)) regions[l].push_back(f);
    }
    for (const auto& [patch, faces] : regions) {
      if (absl::Status s = context_.Check(Stage::kEdit); !s.ok()) return s;
      const SupportSurface* surface = SurfaceOf(patch);
      if (surface == nullptr || surface->fit.type != PrimitiveType::kPlane) continue;
      const auto& plane = std::get<PlaneParams>(surface->fit.params);
      absl::StatusOr<std::vector<FaceIndex>> rebuilt = RetriangulatePlanarRegion(
          faces, plane.point, surface->Normal(plane.point), target, patch, face_label, &sm_);
      if (!rebuilt.ok() && !absl::IsFailedPrecondition(rebuilt.status())) {
        return rebuilt.status();
      }
      if (rebuilt.ok()) result_.statistics.planar_faces_rebuilt++;
    }
    return absl::OkStatus();
  }

  // Piece borders inside the zone longer than `max_length` are halved,
  // the new vertex put onto the border curve, until none is longer: CGAL
  // does not split them (see Remesh), and a corner sphere shrunk from a
  // coarse input would otherwise keep its few large triangles (0.34 % of
  // the diagonal on rounded_block x0.5).
  // With `only_label`, only the borders of that piece.
  void SplitLongPieceBorders(SurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained,
                             SurfaceMesh::Property_map<FaceIndex, int32_t> face_label,
                             double max_length, std::optional<int32_t> only_label = {}) {
    for (int pass = 0; pass < 8; ++pass) {
      std::vector<EdgeIndex> long_edges;
      for (EdgeIndex e : sm_.edges()) {
        if (edge_constrained[e] || sm_.is_border(e)) continue;
        const auto h = sm_.halfedge(e);
        const int32_t l0 = face_label[sm_.face(h)], l1 = face_label[sm_.face(sm_.opposite(h))];
        if (l0 == l1 || IsUntouchedLabel(l0) || IsUntouchedLabel(l1)) continue;
        if (only_label && l0 != *only_label && l1 != *only_label) continue;
        if ((ToVector(sm_.point(sm_.source(h))) - ToVector(sm_.point(sm_.target(h)))).norm() >
            max_length) {
          long_edges.push_back(e);
        }
      }
      if (long_edges.empty()) return;
      for (EdgeIndex e : long_edges) {
        const auto h = sm_.halfedge(e);
        SplitPieceBorder(h, 0.5 * (ToVector(sm_.point(sm_.source(h))) +
                                   ToVector(sm_.point(sm_.target(h)))),
                         face_label);
      }
    }
  }

  // Splits the piece border edge of h (two zone faces of different pieces)
  // at `near`, put onto the border curve, and joins the new vertex to the
  // far corners of both faces.
  void SplitPieceBorder(SurfaceMesh::Halfedge_index h, const Eigen::Vector3d& near,
                        SurfaceMesh::Property_map<FaceIndex, int32_t> face_label) {
    const auto o = sm_.opposite(h);
    const int32_t l0 = face_label[sm_.face(h)], l1 = face_label[sm_.face(o)];
    std::vector<int32_t> labels;
    AddLabel(&labels, l0);
    AddLabel(&labels, l1);
    // split_edge: h now starts at the new vertex, `to_new` ends there.
    const auto to_new = CGAL::Euler::split_edge(h, sm_);
    sm_.point(sm_.target(to_new)) = ToPoint(ProjectOntoLabels(near, labels));
    // Each side is a quad now; join the new vertex to its far corner.
    const auto cut0 = CGAL::Euler::split_face(to_new, sm_.next(h), sm_);
    face_label[sm_.face(cut0)] = l0;
    face_label[sm_.face(sm_.opposite(cut0))] = l0;
    const auto cut1 = CGAL::Euler::split_face(o, sm_.next(sm_.opposite(to_new)), sm_);
    face_label[sm_.face(cut1)] = l1;
    face_label[sm_.face(sm_.opposite(cut1))] = l1;
  }

  // A cap whose long edge is a piece border (a crease, a contact curve)
  // cannot be flipped away: the flip would cut the border. Its border edge
  // is split under the wide corner instead, so that the wide corner is one
  // short edge from the border and collapses onto it. Returns the splits.
  int SplitUnderCaps(SurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained,
                     SurfaceMesh::Property_map<FaceIndex, int32_t> face_label) {
    std::vector<std::pair<SurfaceMesh::Halfedge_index, Eigen::Vector3d>> splits;
    std::set<EdgeIndex> taken;
    for (FaceIndex f : sm_.faces()) {
      if (IsUntouchedLabel(face_label[f])) continue;
      auto h = sm_.halfedge(f);
      for (int k = 0; k < 3; ++k, h = sm_.next(h)) {
        // h's target is the corner; the edge opposite it is prev(h).
        const VertexIndex corner = sm_.target(h);
        const auto opposite_edge = sm_.prev(h);
        const EdgeIndex e = sm_.edge(opposite_edge);
        if (edge_constrained[e] || sm_.is_border(e) || taken.count(e)) continue;
        const FaceIndex g = sm_.face(sm_.opposite(opposite_edge));
        if (face_label[g] == face_label[f] || IsUntouchedLabel(face_label[g])) continue;
        const Eigen::Vector3d p = ToVector(sm_.point(corner));
        const Eigen::Vector3d a = ToVector(sm_.point(sm_.source(opposite_edge)));
        const Eigen::Vector3d b = ToVector(sm_.point(sm_.target(opposite_edge)));
        const double cos_corner = (a - p).dot(b - p) / std::max((a - p).norm() * (b - p).norm(), 1e-300);
        if (cos_corner > -0.5) continue;  // below 120 degrees
        if (LabelsAround(corner).size() != 1) continue;  // the corner is on a border itself
        const double t = (p - a).dot(b - a) / (b - a).squaredNorm();
        if (t < 0.2 || t > 0.8) continue;
        taken.insert(e);
        splits.push_back({opposite_edge, a + t * (b - a)});
      }
    }
    for (const auto& [h, foot] : splits) SplitPieceBorder(h, foot, face_label);
    return static_cast<int>(splits.size());
  }

  // Labels of the faces around a vertex.
  std::vector<int32_t> LabelsAround(VertexIndex v) const {
    auto face_label = sm_.property_map<FaceIndex, int32_t>("f:label").first;
    std::vector<int32_t> labels;
    for (FaceIndex f : CGAL::faces_around_target(sm_.halfedge(v), sm_)) {
      if (f != SurfaceMesh::null_face()) AddLabel(&labels, face_label[f]);
    }
    return labels;
  }

  // Edges much shorter than the target (left where piece borders meet)
  // collapse onto the endpoint on more borders; never at the zone border,
  // never when a face around would turn over.
  // `piece_scale` shrinks min_length on the faces of pieces meshed finer
  // than the zone (see NarrowPieceTargets).
  void CollapseShortEdges(SurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained,
                          double min_length,
                          const std::map<int32_t, double>& piece_scale = {}) {
    auto face_label = sm_.property_map<FaceIndex, int32_t>("f:label").first;
    auto scale_of = [&](FaceIndex f) {
      if (f == SurfaceMesh::null_face()) return 1.0;
      auto it = piece_scale.find(face_label[f]);
      return it == piece_scale.end() ? 1.0 : it->second;
    };
    for (int pass = 0; pass < 4; ++pass) {
      int collapsed = 0;
      std::vector<EdgeIndex> short_edges;
      for (EdgeIndex e : sm_.edges()) {
        if (edge_constrained[e]) continue;
        const auto h = sm_.halfedge(e);
        const double scale =
            std::min(scale_of(sm_.face(h)), scale_of(sm_.face(sm_.opposite(h))));
        if ((ToVector(sm_.point(sm_.source(h))) - ToVector(sm_.point(sm_.target(h)))).norm() <
            scale * min_length) {
          short_edges.push_back(e);
        }
      }
      for (EdgeIndex e : short_edges) {
        if (sm_.is_removed(e)) continue;
        auto h = sm_.halfedge(e);
        VertexIndex keep = sm_.target(h), drop = sm_.source(h);
        auto fixed = [&](VertexIndex v) {
          for (auto g : CGAL::halfedges_around_target(v, sm_)) {
            if (edge_constrained[sm_.edge(g)]) return true;
          }
          return false;
        };
        std::vector<int32_t> lk = LabelsAround(keep), ld = LabelsAround(drop);
        for (int32_t l : lk) {
          if (IsUntouchedLabel(l)) lk = {l, l, l, l};  // zone border: keep it
        }
        if (fixed(drop) || ld.size() > lk.size()) {
          std::swap(keep, drop);
          h = sm_.opposite(h);
          std::swap(lk, ld);
        }
        if (fixed(drop)) continue;
        // Every label of the dropped vertex must be at the kept one, or the
        // collapse would pull a border off its curve.
        bool covered = true;
        for (int32_t l : ld) covered = covered && std::count(lk.begin(), lk.end(), l) > 0;
        if (!covered || !CGAL::Euler::does_satisfy_link_condition(e, sm_)) continue;
        // No face around the dropped vertex may turn over.
        const Eigen::Vector3d target_point = ToVector(sm_.point(keep));
        bool turns = false;
        for (FaceIndex f : CGAL::faces_around_target(sm_.halfedge(drop), sm_)) {
          if (f == SurfaceMesh::null_face()) continue;
          Eigen::Vector3d p[3], q[3];
          int k = 0;
          for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) {
            p[k] = ToVector(sm_.point(v));
            q[k] = v == drop ? target_point : p[k];
            ++k;
          }
          const Eigen::Vector3d n0 = (p[1] - p[0]).cross(p[2] - p[0]);
          const Eigen::Vector3d n1 = (q[1] - q[0]).cross(q[2] - q[0]);
          if (n1.squaredNorm() == 0) continue;  // the faces the collapse removes
          if (n0.dot(n1) <= 0.2 * n0.norm() * n1.norm()) turns = true;
        }
        if (turns) continue;
        // collapse_edge keeps the target of the halfedge it is given.
        const VertexIndex kept = CGAL::Euler::collapse_edge(sm_.edge(h), sm_);
        sm_.point(kept) = ToPoint(target_point);
        ++collapsed;
      }
      if (collapsed == 0) break;
    }
  }

  // Remeshing can leave a triangle whose three corners sit on one straight
  // piece border (a cap); flipping its long edge removes it.
  void RemoveCaps(SurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained) {
    auto face_label = sm_.property_map<FaceIndex, int32_t>("f:label").first;
    for (int pass = 0; pass < 6; ++pass) {
      int flipped = 0;
      for (FaceIndex f : sm_.faces()) {
        if (IsUntouchedLabel(face_label[f])) continue;
        // The corner with the largest angle (at target(wide_corner)) and
        // the edge opposite it (prev(wide_corner)).
        auto h = sm_.halfedge(f);
        double best_cos = 1;
        SurfaceMesh::Halfedge_index wide_corner = h;
        for (int k = 0; k < 3; ++k, h = sm_.next(h)) {
          const Eigen::Vector3d p = ToVector(sm_.point(sm_.target(h)));
          const Eigen::Vector3d a = ToVector(sm_.point(sm_.source(h))) - p;
          const Eigen::Vector3d b = ToVector(sm_.point(sm_.target(sm_.next(h)))) - p;
          const double c = a.dot(b) / std::max(a.norm() * b.norm(), 1e-300);
          if (c < best_cos) {
            best_cos = c;
            wide_corner = h;
          }
        }
        if (best_cos > -0.17) continue;  // largest angle below 100 degrees
        const SurfaceMesh::Halfedge_index long_edge = sm_.prev(wide_corner);
        const EdgeIndex le = sm_.edge(long_edge);
        if (edge_constrained[le] || sm_.is_border(le)) continue;
        const FaceIndex g = sm_.face(sm_.opposite(long_edge));
        // Never across a piece border: the flipped edge would cut a crease.
        if (g == SurfaceMesh::null_face() || face_label[g] != face_label[f]) continue;
        const VertexIndex wide = sm_.target(sm_.next(long_edge));
        const VertexIndex other = sm_.target(sm_.next(sm_.opposite(long_edge)));
        if (sm_.halfedge(wide, other) != SurfaceMesh::null_halfedge()) continue;
        // Flip only when it improves the smallest angle and keeps the
        // surface's orientation.
        const Eigen::Vector3d pw = ToVector(sm_.point(wide)), po = ToVector(sm_.point(other));
        const Eigen::Vector3d ps = ToVector(sm_.point(sm_.source(long_edge)));
        const Eigen::Vector3d pt = ToVector(sm_.point(sm_.target(long_edge)));
        const double before = std::min(MinAngle(ps, pt, pw), MinAngle(pt, ps, po));
        const double after = std::min(MinAngle(pw, po, pt), MinAngle(po, pw, ps));
        const Eigen::Vector3d n_old = (pt - ps).cross(pw - ps) + (ps - pt).cross(po - pt);
        const Eigen::Vector3d n1 = (po - pw).cross(pt - pw), n2 = (pw - po).cross(ps - po);
        if (after <= before || n1.dot(n_old) <= 0 || n2.dot(n_old) <= 0) continue;
        CGAL::Euler::flip_edge(long_edge, sm_);
        ++flipped;
      }
      if (flipped == 0) break;
    }
  }

  // --- 6. output ------------------------------------------------------------------

  absl::Status Assemble() {
    auto original = sm_.property_map<VertexIndex, int32_t>("v:original").first;
    auto face_original = sm_.property_map<FaceIndex, int32_t>("f:original").first;
    Mesh& out = result_.mesh;
    // Untouched input vertices first, in input order.
    std::vector<int32_t> out_index(sm_.number_of_vertices() + sm_.number_of_removed_vertices(), -1);
    std::vector<std::pair<int32_t, VertexIndex>> kept;
    for (VertexIndex v : sm_.vertices()) {
      if (original[v] >= 0) kept.push_back({original[v], v});
    }
    std::sort(kept.begin(), kept.end());
    for (auto& [orig, v] : kept) {
      out_index[v.idx()] = static_cast<int32_t>(out.positions.size());
      out.positions.push_back(mesh_.positions[orig]);  // exact input bits
    }
    for (VertexIndex v : sm_.vertices()) {
      if (out_index[v.idx()] >= 0 || sm_.is_isolated(v)) continue;
      out_index[v.idx()] = static_cast<int32_t>(out.positions.size());
      out.positions.push_back(ToVector(sm_.point(v)));
    }
    // Unreferenced input vertices (isolated) are kept too, so nothing
    // outside the zone changes.
    std::vector<std::pair<int32_t, FaceIndex>> untouched;
    std::vector<FaceIndex> zone;
    for (FaceIndex f : sm_.faces()) {
      if (face_original[f] >= 0) {
        untouched.push_back({face_original[f], f});
      } else {
        zone.push_back(f);
      }
    }
    std::sort(untouched.begin(), untouched.end());
    double min_zone_angle = M_PI;
    auto emit = [&](FaceIndex f) {
      Triangle t;
      int k = 0;
      for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) {
        t[k++] = out_index[v.idx()];
      }
      out.faces.push_back(t);
    };
    for (auto& [orig, f] : untouched) emit(f);
    for (FaceIndex f : zone) {
      emit(f);
      const Triangle& t = out.faces.back();
      min_zone_angle = std::min(
          min_zone_angle, MinAngle(out.positions[t[0]], out.positions[t[1]], out.positions[t[2]]));
    }
    result_.statistics.zone_faces_out = static_cast<int64_t>(zone.size());
    result_.statistics.kept_vertices = static_cast<int64_t>(kept.size());
    result_.statistics.min_angle_zone = min_zone_angle;
    double min_input = M_PI;
    for (const Triangle& t : mesh_.faces) {
      min_input = std::min(min_input, MinAngle(mesh_.positions[t[0]], mesh_.positions[t[1]],
                                               mesh_.positions[t[2]]));
    }
    result_.statistics.min_angle_input = min_input;
    // Checks: the zone and a ring around it do not intersect themselves
    // (FindSelfIntersections: CGAL's test, but a deadline stops it).
    if (options_.check_self_intersections) {
      std::vector<bool> checked(sm_.number_of_faces() + sm_.number_of_removed_faces(), false);
      for (FaceIndex f : zone) {
        for (VertexIndex v : CGAL::vertices_around_face(sm_.halfedge(f), sm_)) {
          for (FaceIndex g : CGAL::faces_around_target(sm_.halfedge(v), sm_)) {
            if (g != SurfaceMesh::null_face()) checked[g.idx()] = true;
          }
        }
      }
      std::vector<FaceIndex> check_faces;
      for (FaceIndex f : sm_.faces()) {
        if (checked[f.idx()]) check_faces.push_back(f);
      }
      absl::StatusOr<std::vector<FacePair>> intersections;
      try {
        intersections = FindSelfIntersections(check_faces, sm_, /*max_pairs=*/1,
                                              [this] { return context_.Check(Stage::kEdit); });
      } catch (const std::exception& e) {
        return absl::InternalError(absl::StrCat("checking the edited zone failed: ", e.what()));
      }
      if (!intersections.ok()) return intersections.status();
      if (!intersections->empty()) {
        return absl::FailedPreconditionError(
            "the edited surface would intersect itself (the new blends collide with other "
            "geometry)");
      }
    }
    if (!CGAL::is_valid_polygon_mesh(sm_)) {
      return absl::InternalError("the edited mesh is not a valid polygon mesh");
    }
    return absl::OkStatus();
  }

  const EditScene& scene_;
  const Mesh& mesh_;
  const EditSpec& spec_;
  const EditOptions& options_;
  const RunContext& context_;
  EditResult result_;
  std::vector<BallSweep> new_sweeps_;  // one per target, the new balls
  double max_radius_ = 0;
  std::vector<bool> in_zone_;
  std::vector<std::vector<int32_t>> vertex_faces_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<bool> is_border_, in_zone_vertex_;
  std::vector<std::vector<int32_t>> labels_;  // per vertex (input, then new)
  std::set<int32_t> snapped_;
  std::map<std::array<int64_t, 3>, std::vector<int32_t>> vertex_grid_;
  // Edges of zone triangles that are not inside an end face (only those
  // can cross a border: an end face is one flat piece).
  absl::flat_hash_set<std::pair<int32_t, int32_t>> sweep_edges_, end_edges_;
  std::vector<std::array<int32_t, 2>> corner_of_end_;
  std::vector<Eigen::Vector3d> sweep_box_min_, sweep_box_max_;  // of each new trajectory  // per target and end: corner id or -1
  absl::flat_hash_map<std::pair<int32_t, int32_t>, int32_t> border_points_;
  std::vector<Triangle> zone_triangles_;
  std::vector<int32_t> zone_labels_;
  SurfaceMesh sm_;
  std::vector<VertexIndex> vertex_of_;
};

}  // namespace

absl::StatusOr<EditResult> EditBlends(const Mesh& mesh, const std::vector<int32_t>& face_patch,
                                      const std::vector<Patch>& patches, const EditSpec& spec,
                                      const EditOptions& options, const RunContext& context) {
  if (absl::Status valid = ValidateEditSpec(spec); !valid.ok()) return valid;
  if (face_patch.size() != mesh.faces.size()) {
    return absl::InvalidArgumentError(absl::StrCat("face_patch has ", face_patch.size(),
                                                   " entries for ", mesh.faces.size(), " faces"));
  }
  if (absl::Status valid = ValidateEditOptions(options); !valid.ok()) return valid;
  absl::StatusOr<std::unique_ptr<EditScene>> scene =
      BuildEditScene(mesh, face_patch, patches, spec);
  if (!scene.ok()) return scene.status();
  Editor editor(**scene, spec, options, context);
  return editor.Run();
}

}  // namespace blendseg
