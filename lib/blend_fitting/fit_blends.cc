#include "blend_fitting/fit_blends.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "blend_fitting/bspline.h"
#include "common/parallel.h"
#include "common/status_macros.h"
#include "common/union_find.h"

namespace blendseg {
namespace {

using Eigen::Vector3d;

// Faces of one blend with what the fit needs of them. The fit samples the
// blend at its vertices, which lie on the surface, rather than at the face
// centroids the paper uses: a centroid lies inside a curved surface by up to
// a few per cent of r when a face spans a tenth of a turn, and that bias
// goes straight into the radius. The offset start uses the faces.
struct BlendSamples {
  std::vector<int32_t> faces;
  std::vector<Vector3d> centroids, normals;
  std::vector<double> areas, k1;
  std::vector<Vector3d> vertices;
  std::vector<double> vertex_areas;  // a third of the patch faces around each
  double mean_edge = 0;
};

BlendSamples GatherSamples(const Mesh& mesh, const std::vector<int32_t>& faces,
                           const FaceCurvature& curvature) {
  BlendSamples s;
  s.faces = faces;
  double edge_sum = 0;
  for (int32_t f : faces) {
    s.centroids.push_back(FaceCentroid(mesh, f));
    s.normals.push_back(FaceNormal(mesh, f));
    s.areas.push_back(FaceArea(mesh, f));
    s.k1.push_back(curvature.k1[f]);
    const auto& tri = mesh.faces[f];
    for (int c = 0; c < 3; ++c) {
      edge_sum += (mesh.positions[tri[(c + 1) % 3]] - mesh.positions[tri[c]]).norm();
    }
  }
  s.mean_edge = faces.empty() ? 0 : edge_sum / (3.0 * faces.size());
  std::vector<std::pair<int32_t, double>> corner_area;
  corner_area.reserve(3 * faces.size());
  for (size_t k = 0; k < faces.size(); ++k) {
    for (int c = 0; c < 3; ++c) corner_area.emplace_back(mesh.faces[faces[k]][c], s.areas[k] / 3);
  }
  std::sort(corner_area.begin(), corner_area.end());
  for (size_t i = 0; i < corner_area.size();) {
    const int32_t v = corner_area[i].first;
    double area = 0;
    for (; i < corner_area.size() && corner_area[i].first == v; ++i) area += corner_area[i].second;
    s.vertices.push_back(mesh.positions[v]);
    s.vertex_areas.push_back(area);
  }
  return s;
}

// The radius and side of the ball from curvature: the area-weighted median
// of 1/|k1|, positive when the blend is convex (centre at p - r n).
double SignedRadiusFromCurvature(const BlendSamples& s) {
  std::vector<std::pair<double, double>> radius_weight;
  double signed_area = 0, area = 0;
  for (size_t k = 0; k < s.k1.size(); ++k) {
    if (s.k1[k] == 0 || !std::isfinite(s.k1[k])) continue;
    radius_weight.emplace_back(1.0 / std::abs(s.k1[k]), s.areas[k]);
    signed_area += s.k1[k] > 0 ? s.areas[k] : -s.areas[k];
    area += s.areas[k];
  }
  if (radius_weight.empty() || !(area > 0)) return 0;
  std::sort(radius_weight.begin(), radius_weight.end());
  double acc = 0;
  double median = radius_weight.back().first;
  for (const auto& [r, w] : radius_weight) {
    acc += w;
    if (acc >= 0.5 * area) {
      median = r;
      break;
    }
  }
  return signed_area >= 0 ? median : -median;
}

// The side of the ball for a known radius: the sign for which the offset
// points p -/+ r n gather closest to the trajectory `chain` (both sides are
// tried because the curvature's sign is unreliable on a blend only a few
// faces wide).
double SideFromTrajectory(const BlendSamples& s, const BallChain& chain, double radius) {
  auto spread = [&](double signed_radius) {
    double sum = 0;
    for (size_t k = 0; k < s.centroids.size(); ++k) {
      const Vector3d c = s.centroids[k] - signed_radius * s.normals[k];
      double best = std::numeric_limits<double>::infinity();
      for (const Vector3d& n : chain.nodes) best = std::min(best, (c - n).squaredNorm());
      sum += best;
    }
    return sum;
  };
  return spread(radius) <= spread(-radius) ? radius : -radius;
}

// Distance of a point to a chain's polyline.
double DistanceToChain(const Vector3d& x, const BallChain& chain) {
  const int m = static_cast<int>(chain.nodes.size());
  const int segments = chain.closed ? m : m - 1;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < segments; ++i) {
    const Vector3d& a = chain.nodes[i];
    const Vector3d& b = chain.nodes[(i + 1) % m];
    const Vector3d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((x - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (x - (a + t * ab)).norm());
  }
  if (m == 1) best = (x - chain.nodes[0]).norm();
  return best;
}

// The arclength fraction of every node along the chain.
std::vector<double> NodeFractions(const BallChain& chain) {
  const int m = static_cast<int>(chain.nodes.size());
  std::vector<double> t(m, 0.0);
  for (int i = 1; i < m; ++i) t[i] = t[i - 1] + (chain.nodes[i] - chain.nodes[i - 1]).norm();
  const double total = ChainLength(chain);
  if (total > 0) {
    for (double& x : t) x /= total;
  }
  return t;
}

// Fills a section from one fitted chain: the B-spline through the nodes, the
// polyline sampled from it, and the radius or its profile.
BlendSection SectionOf(const RollingBallFit& fit, bool report_profile, double spacing) {
  BlendSection section;
  section.radius = fit.radius;
  section.trajectory_closed = fit.chain.closed;
  absl::StatusOr<BSplineCurve> spline = InterpolateCubicBSpline(fit.chain.nodes, fit.chain.closed);
  if (spline.ok()) {
    section.bspline = *std::move(spline);
    section.trajectory = SampleBSpline(section.bspline, spacing);
  } else {
    section.trajectory = ResampleChain(fit.chain, spacing).nodes;
  }
  if (report_profile) {
    const std::vector<double> t = NodeFractions(fit.chain);
    for (size_t i = 0; i < t.size(); ++i)
      section.radius_profile.push_back({t[i], fit.node_radius[i]});
    // A closed chain's profile also ends where it began.
    if (fit.chain.closed) section.radius_profile.push_back({1.0, fit.node_radius.front()});
  }
  return section;
}

bool WantsProfile(const RollingBallFit& fit, double threshold) {
  if (fit.node_radius.empty() || !(fit.radius > 0)) return false;
  const auto [lo, hi] = std::minmax_element(fit.node_radius.begin(), fit.node_radius.end());
  return (*hi - *lo) > threshold * fit.radius;
}

// Loops over a blend's vertices that measure distances to its chains poll
// the token once per this many vertices.
constexpr size_t kVerticesPerCheck = 1024;

// A cylinder or torus blend under the AUTO start: the primitive's exact axis
// or centre circle and radius, which a least-squares fit of the whole
// surface gives more precisely than the eq. 10 polyline (on a blend whose
// cross-section arc is short, moving the centre towards the arc and growing
// r fit the distances almost alike, and the polyline's smoothness term then
// shrinks a circle for free: cone_shaft's r = 3 torus blend came out 3.08
// after eq. 10 against 3.005 from the torus fit). Only the B-spline is
// added, and the residual reported. Returns CANCELLED / DEADLINE_EXCEEDED
// from context (a blend of most of the part has many vertices and nodes).
absl::Status KeepPrimitiveTrajectory(const BlendSamples& s, const RunContext& context,
                                     BlendParams* blend) {
  BallChain chain{blend->trajectory, blend->trajectory_closed};
  absl::StatusOr<BSplineCurve> spline = InterpolateCubicBSpline(chain.nodes, chain.closed);
  if (spline.ok()) blend->bspline = *std::move(spline);
  double sum_sq = 0, weight = 0;
  for (size_t k = 0; k < s.vertices.size(); ++k) {
    if (k % kVerticesPerCheck == 0) BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
    const double residual = DistanceToChain(s.vertices[k], chain) - blend->radius;
    sum_sq += s.vertex_areas[k] * residual * residual;
    weight += s.vertex_areas[k];
  }
  blend->convergence = BlendConvergence{};
  blend->convergence.start = BlendStart::kPrimitive;
  blend->convergence.converged = true;
  blend->convergence.rms_residual = weight > 0 ? std::sqrt(sum_sq / weight) : 0;
  return absl::OkStatus();
}

// The start chains of one blend.
absl::StatusOr<std::vector<BallChain>> StartChains(const Mesh& mesh, const BlendSamples& s,
                                                   const BlendParams& blend, BlendStart start,
                                                   const BlendFitOptions& options,
                                                   const RunContext& context,
                                                   double* signed_radius) {
  const bool has_primitive = blend.radius > 0 && blend.trajectory.size() >= 2;
  if (start == BlendStart::kPrimitive) {
    if (!has_primitive) return std::vector<BallChain>{};
    BallChain chain;
    chain.nodes = blend.trajectory;
    chain.closed = blend.trajectory_closed;
    *signed_radius = SideFromTrajectory(s, chain, blend.radius);
    return std::vector<BallChain>{std::move(chain)};
  }
  if (start == BlendStart::kSkeleton) {
    BLENDSEG_ASSIGN_OR_RETURN(std::vector<SkeletonChain> skeleton,
                              SkeletonStart(mesh, s.faces, options.skeleton, context));
    std::vector<BallChain> chains;
    for (SkeletonChain& c : skeleton) {
      if (c.nodes.size() < 2) continue;
      chains.push_back(BallChain{std::move(c.nodes), c.closed});
    }
    *signed_radius = SignedRadiusFromCurvature(s);
    return chains;
  }
  // Offset start: the radius of the fitted primitive when there is one,
  // else from curvature.
  double r = SignedRadiusFromCurvature(s);
  if (has_primitive) {
    BallChain axis{blend.trajectory, blend.trajectory_closed};
    r = SideFromTrajectory(s, axis, blend.radius);
  }
  if (r == 0) return std::vector<BallChain>{};
  *signed_radius = r;
  const double spacing = std::max(options.node_spacing * std::abs(r), 1.5 * s.mean_edge);
  // A primitive's radius is constant; without one each face offsets by its
  // own curvature radius.
  return OffsetStart(s.centroids, s.normals, std::vector<double>(s.centroids.size(), r), spacing,
                     options.chains);
}

// Fits one blend patch; leaves it untouched when it cannot be fitted.
// `merged_start`, when not empty, is the trajectory fitted while merging the
// blend's pieces; it replaces the offset start.
absl::Status FitOneBlend(const Mesh& mesh, const std::vector<int32_t>& faces,
                         const FaceCurvature& curvature, const BlendFitOptions& options,
                         const BallChain& merged_start, const RunContext& context,
                         BlendParams* blend) {
  // A sphere blend is a corner: the ball sits still at the centre.
  const bool is_sphere = blend->radius > 0 && blend->trajectory.size() < 2;
  if (is_sphere || faces.size() < 6) return absl::OkStatus();
  const BlendSamples s = GatherSamples(mesh, faces, curvature);
  const bool has_primitive = blend->radius > 0;

  BlendStart start = options.start;
  if (start == BlendStart::kAuto && has_primitive && blend->trajectory.size() >= 2) {
    return KeepPrimitiveTrajectory(s, context, blend);
  }
  if (start == BlendStart::kAuto)
    start = has_primitive ? BlendStart::kPrimitive : BlendStart::kOffset;
  double signed_radius = 0;
  std::vector<BallChain> chains;
  if (start == BlendStart::kOffset && merged_start.nodes.size() >= 2) {
    chains = {merged_start};
    signed_radius = SignedRadiusFromCurvature(s);
  } else {
    BLENDSEG_ASSIGN_OR_RETURN(
        chains, StartChains(mesh, s, *blend, start, options, context, &signed_radius));
  }
  if (chains.empty()) return absl::OkStatus();

  const double radius_guess = signed_radius != 0 ? std::abs(signed_radius) : blend->radius;
  const double spacing =
      std::max(options.node_spacing * std::max(radius_guess, 0.0), 1.5 * s.mean_edge);
  for (BallChain& chain : chains) chain = ResampleChain(chain, spacing);

  // Each vertex belongs to the chain it is nearest to, after taking off
  // the radius (the chain whose ball it lies on).
  std::vector<std::vector<Vector3d>> chain_samples(chains.size());
  std::vector<std::vector<double>> chain_weights(chains.size());
  for (size_t k = 0; k < s.vertices.size(); ++k) {
    if (k % kVerticesPerCheck == 0) BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
    size_t best = 0;
    if (chains.size() > 1) {
      double best_d = std::numeric_limits<double>::infinity();
      for (size_t c = 0; c < chains.size(); ++c) {
        const double d = std::abs(DistanceToChain(s.vertices[k], chains[c]) - radius_guess);
        if (d < best_d) best_d = d, best = c;
      }
    }
    chain_samples[best].push_back(s.vertices[k]);
    chain_weights[best].push_back(s.vertex_areas[k]);
  }

  RollingBallOptions ball = options.rolling_ball;
  ball.variable_radius = options.radius_mode == BlendRadiusMode::kVariable ||
                         (options.radius_mode == BlendRadiusMode::kAuto && !has_primitive);
  std::vector<BlendSection> sections;
  std::vector<double> section_weight;
  BlendConvergence convergence;
  convergence.start = start;
  convergence.converged = true;
  double rms_sq = 0, weight_sum = 0;
  for (size_t c = 0; c < chains.size(); ++c) {
    if (chain_samples[c].size() < 6) continue;
    absl::StatusOr<RollingBallFit> fit =
        FitRollingBall(chain_samples[c], chain_weights[c], chains[c], ball, context);
    if (absl::IsCancelled(fit.status()) || absl::IsDeadlineExceeded(fit.status())) {
      return fit.status();
    }
    if (!fit.ok() || !(fit->radius > 0)) continue;
    double w = 0;
    for (double a : chain_weights[c]) w += a;
    sections.push_back(SectionOf(
        *fit, ball.variable_radius && WantsProfile(*fit, options.profile_threshold), s.mean_edge));
    section_weight.push_back(w);
    convergence.iterations = std::max(convergence.iterations, fit->iterations);
    convergence.energy += fit->energy;
    convergence.max_residual = std::max(convergence.max_residual, fit->max_residual);
    convergence.converged = convergence.converged && fit->converged;
    rms_sq += w * fit->rms_residual * fit->rms_residual;
    weight_sum += w;
  }
  if (sections.empty()) return absl::OkStatus();

  // The main section (most area) first; the patch's radius is the
  // area-weighted mean over sections.
  std::vector<size_t> order(sections.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return section_weight[a] > section_weight[b]; });
  double radius = 0;
  for (size_t i = 0; i < sections.size(); ++i) radius += section_weight[i] * sections[i].radius;
  radius /= weight_sum;
  convergence.rms_residual = std::sqrt(rms_sq / weight_sum);

  const BlendSection& main = sections[order.front()];
  blend->radius = radius;
  blend->radius_profile = main.radius_profile;
  blend->trajectory = main.trajectory;
  blend->trajectory_closed = main.trajectory_closed;
  blend->bspline = main.bspline;
  blend->sections.clear();
  if (sections.size() > 1) {
    for (size_t i : order) blend->sections.push_back(std::move(sections[i]));
  }
  blend->convergence = convergence;
  return absl::OkStatus();
}

// A blend whose fitted cylinder or torus is a credible rolling ball: a
// sphere corner, or a radius at most twice the patch's extent. Refinement
// cuts a blend that fits no primitive (a variable-radius fillet) into
// pieces, some of which fit a cylinder locally; those have radii of
// hundreds of times their size and are not balls that roll.
bool IsCredibleAnalyticBlend(const Mesh& mesh, const std::vector<int32_t>& faces,
                             const BlendParams& blend) {
  if (!(blend.radius > 0)) return false;
  Eigen::AlignedBox3d box;
  for (int32_t f : faces) {
    for (int c = 0; c < 3; ++c) box.extend(mesh.positions[mesh.faces[f][c]]);
  }
  return blend.radius <= 2 * box.diagonal().norm();
}

// Fits one rolling ball with a variable radius to the faces from `start`
// (from the offset start when `start` is empty: the fit of its only chain, or
// none when it gives several).
absl::StatusOr<std::optional<RollingBallFit>> FitPiece(
    const Mesh& mesh, const std::vector<int32_t>& faces, const FaceCurvature& curvature,
    const BallChain& start, const BlendFitOptions& options, const RunContext& context) {
  const BlendSamples s = GatherSamples(mesh, faces, curvature);
  const double r = SignedRadiusFromCurvature(s);
  if (r == 0 || faces.size() < 6) return std::optional<RollingBallFit>();
  const double spacing = std::max(options.node_spacing * std::abs(r), 1.5 * s.mean_edge);
  BallChain chain = start;
  if (chain.nodes.size() < 2) {
    BLENDSEG_ASSIGN_OR_RETURN(
        std::vector<BallChain> chains,
        OffsetStart(s.centroids, s.normals, std::vector<double>(s.centroids.size(), r), spacing,
                    options.chains));
    if (chains.size() != 1) return std::optional<RollingBallFit>();
    chain = std::move(chains[0]);
  }
  RollingBallOptions ball = options.rolling_ball;
  ball.variable_radius = options.radius_mode != BlendRadiusMode::kConstant;
  absl::StatusOr<RollingBallFit> fit =
      FitRollingBall(s.vertices, s.vertex_areas, ResampleChain(chain, spacing), ball, context);
  if (absl::IsCancelled(fit.status()) || absl::IsDeadlineExceeded(fit.status())) {
    return fit.status();
  }
  if (!fit.ok()) return std::optional<RollingBallFit>();
  return std::optional<RollingBallFit>(*std::move(fit));
}

// Joins two open chains end to end, at the pair of ends closest together;
// empty when those ends are more than `max_gap` apart.
BallChain JoinChains(const BallChain& a, const BallChain& b, double max_gap) {
  if (a.closed || b.closed || a.nodes.size() < 2 || b.nodes.size() < 2) return {};
  const Vector3d ends_a[2] = {a.nodes.front(), a.nodes.back()};
  const Vector3d ends_b[2] = {b.nodes.front(), b.nodes.back()};
  int best_a = 0, best_b = 0;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      const double d = (ends_a[i] - ends_b[j]).norm();
      if (d < best) best = d, best_a = i, best_b = j;
    }
  }
  if (best > max_gap) return {};
  BallChain joined;
  joined.nodes = a.nodes;
  if (best_a == 0) std::reverse(joined.nodes.begin(), joined.nodes.end());
  std::vector<Vector3d> tail = b.nodes;
  if (best_b == 1) std::reverse(tail.begin(), tail.end());
  // Where the two overlap, drop b's nodes that lie behind a's end, so that
  // the joined chain does not fold back.
  const Vector3d end = joined.nodes.back();
  const Vector3d outward = (end - joined.nodes[joined.nodes.size() - 2]).normalized();
  size_t skip = 0;
  while (skip < tail.size() && (tail[skip] - end).dot(outward) <= 0) ++skip;
  if (tail.size() - skip < 1) return joined;
  joined.nodes.insert(joined.nodes.end(), tail.begin() + static_cast<std::ptrdiff_t>(skip),
                      tail.end());
  return joined;
}

// The rms residual, relative to the ball radius, within which one rolling
// ball fits a union of blend pieces.
constexpr double kMergeRelativeRms = 0.015;

// Merges adjacent blend patches that are pieces of one rolling-ball blend:
// pairs of groups, at least one holding a piece that is not a credible
// analytic blend, joined (longest shared boundary first) when the offset
// start finds one trajectory for their union (no sharp turn, no branch) and
// one variable-radius rolling ball fits it with an rms residual within
// max(`tolerance`, 1 % of r). Patch ids are renumbered 0..n-1 in the order of their lowest
// old id, and supports are mapped to the new ids.
absl::Status MergeBlendPieces(const Mesh& mesh, const FaceGraph& graph,
                              const FaceCurvature& curvature, double tolerance,
                              const BlendFitOptions& options, const RunContext& context,
                              std::vector<int32_t>* face_patch, std::vector<Patch>* patches,
                              std::vector<BallChain>* merged_starts) {
  const int32_t count = static_cast<int32_t>(patches->size());
  std::vector<std::vector<int32_t>> patch_faces(count);
  for (size_t f = 0; f < face_patch->size(); ++f) {
    patch_faces[(*face_patch)[f]].push_back(static_cast<int32_t>(f));
  }
  // Free-form pieces take part too: on a coarse tessellation a variable
  // fillet, a few triangles across, fits no primitive in pieces that do not
  // join two surfaces tangentially each, and so are not called blends. A
  // free-form piece joins a group that holds a blend, never another
  // free-form piece alone.
  std::vector<char> is_blend(count, 0), credible(count, 0), is_freeform(count, 0);
  for (int32_t p = 0; p < count; ++p) {
    is_freeform[p] = (*patches)[p].patch_class == PatchClass::kFreeform;
    const auto* blend = std::get_if<BlendParams>(&(*patches)[p].params);
    if ((*patches)[p].patch_class != PatchClass::kBlend || blend == nullptr) continue;
    is_blend[p] = 1;
    credible[p] = IsCredibleAnalyticBlend(mesh, patch_faces[p], *blend);
  }
  // Shared boundary length between pairs of blend patches, and of a blend
  // and a free-form patch.
  absl::flat_hash_map<std::pair<int32_t, int32_t>, double> shared;
  for (const FaceGraph::Arc& arc : graph.arcs) {
    const int32_t a = (*face_patch)[arc.f], b = (*face_patch)[arc.g];
    if (a == b || !(is_blend[a] || is_freeform[a]) || !(is_blend[b] || is_freeform[b]) ||
        (!is_blend[a] && !is_blend[b]) || (credible[a] && credible[b])) {
      continue;
    }
    shared[{std::min(a, b), std::max(a, b)}] +=
        (mesh.positions[arc.v1] - mesh.positions[arc.v0]).norm();
  }
  if (shared.empty()) return absl::OkStatus();
  std::vector<std::tuple<double, int32_t, int32_t>> pairs;
  for (const auto& [key, length] : shared) pairs.emplace_back(-length, key.first, key.second);
  std::sort(pairs.begin(), pairs.end());

  UnionFind groups(count);
  std::vector<std::vector<int32_t>> group_faces = patch_faces;
  std::vector<char> group_has_piece(count), group_has_blend(count);
  for (int32_t p = 0; p < count; ++p) {
    group_has_piece[p] = (is_blend[p] && !credible[p]) || is_freeform[p];
    group_has_blend[p] = is_blend[p];
  }
  // Each group's trajectory: the union's start is the two trajectories
  // joined, which holds where one offset radius for the whole union would
  // not (a radius running from 3 to 9 scatters the offsets of the thin end).
  std::vector<std::optional<BallChain>> group_chain(count);
  std::vector<double> group_radius(count, 0);
  auto chain_of = [&](int32_t g) -> absl::StatusOr<std::optional<BallChain>> {
    if (group_chain[g]) return group_chain[g];
    const auto* blend = std::get_if<BlendParams>(&(*patches)[g].params);
    if (blend != nullptr && credible[g] && blend->trajectory.size() >= 2) {
      group_chain[g] = BallChain{blend->trajectory, blend->trajectory_closed};
      group_radius[g] = blend->radius;
      return group_chain[g];
    }
    BLENDSEG_ASSIGN_OR_RETURN(std::optional<RollingBallFit> fit,
                              FitPiece(mesh, group_faces[g], curvature, {}, options, context));
    if (fit) {
      group_chain[g] = fit->chain;
      group_radius[g] = fit->radius;
    }
    return group_chain[g];
  };
  // Passes over the pairs until nothing merges: a pair that failed may fit
  // once one side has grown (its trajectory then reaches the other).
  bool merged_any = false;
  constexpr int kMaxPasses = 4;
  for (int pass = 0, merged_in_pass = 1; pass < kMaxPasses && merged_in_pass > 0; ++pass) {
    merged_in_pass = 0;
    for (const auto& [negative_length, a, b] : pairs) {
      BLENDSEG_RETURN_IF_ERROR(context.Check(Stage::kBlendFitting));
      const int32_t ga = groups.Find(a), gb = groups.Find(b);
      if (ga == gb || !(group_has_piece[ga] || group_has_piece[gb]) ||
          !(group_has_blend[ga] || group_has_blend[gb])) {
        continue;
      }
      BLENDSEG_ASSIGN_OR_RETURN(std::optional<BallChain> chain_a, chain_of(ga));
      BLENDSEG_ASSIGN_OR_RETURN(std::optional<BallChain> chain_b, chain_of(gb));
      if (!chain_a || !chain_b) continue;
      BallChain start =
          JoinChains(*chain_a, *chain_b, 2 * std::max(group_radius[ga], group_radius[gb]));
      // An island inside a blend (a piece that fit a cylinder locally) does
      // not join end to end: the larger side's trajectory is the start.
      if (start.nodes.empty()) {
        start = group_faces[ga].size() >= group_faces[gb].size() ? *chain_a : *chain_b;
      }
      std::vector<int32_t> faces = group_faces[ga];
      faces.insert(faces.end(), group_faces[gb].begin(), group_faces[gb].end());
      std::sort(faces.begin(), faces.end());
      BLENDSEG_ASSIGN_OR_RETURN(std::optional<RollingBallFit> fit,
                                FitPiece(mesh, faces, curvature, start, options, context));
      // The polyline-and-linear-radius model of a variable blend itself misses
      // the surface by a few thousandths of r, which the noise tolerance of a
      // clean mesh does not allow for.
      if (!fit || !(fit->radius > 0) ||
          fit->rms_residual > std::max(tolerance, kMergeRelativeRms * fit->radius)) {
        continue;
      }
      groups.Union(ga, gb);
      const int32_t root = groups.Find(ga);
      group_faces[root] = std::move(faces);
      group_faces[root == ga ? gb : ga].clear();
      group_has_piece[root] = 1;
      group_has_blend[root] = 1;
      group_chain[root] = fit->chain;
      group_radius[root] = fit->radius;
      merged_any = true;
      ++merged_in_pass;
    }
  }
  if (!merged_any) return absl::OkStatus();

  // Renumber: each group takes the place of its lowest id (the root).
  std::vector<int32_t> new_id(count, -1);
  std::vector<Patch> merged;
  for (int32_t p = 0; p < count; ++p) {
    if (groups.Find(p) != p) continue;
    new_id[p] = static_cast<int32_t>(merged.size());
    merged.push_back((*patches)[p]);
    // A group rooted at a free-form piece is a blend now.
    if (group_has_blend[p] && merged.back().patch_class != PatchClass::kBlend) {
      merged.back().patch_class = PatchClass::kBlend;
      merged.back().params = BlendParams{};
    }
  }
  for (int32_t p = 0; p < count; ++p) new_id[p] = new_id[groups.Find(p)];
  for (int32_t p = 0; p < count; ++p) {
    const int32_t root = groups.Find(p);
    if (root == p) continue;
    Patch& target = merged[new_id[p]];
    target.area += (*patches)[p].area;
    target.face_count += (*patches)[p].face_count;
    // The union is a free-form blend: its radius comes from the fit below.
    BlendParams& blend = std::get<BlendParams>(target.params);
    std::vector<int32_t> supports = std::move(blend.supports);
    blend = BlendParams{};
    blend.supports = std::move(supports);
    target.rms_error = target.max_error = 0;
    if (const auto* other = std::get_if<BlendParams>(&(*patches)[p].params)) {
      blend.supports.insert(blend.supports.end(), other->supports.begin(), other->supports.end());
    }
  }
  for (size_t i = 0; i < merged.size(); ++i) {
    Patch& patch = merged[i];
    patch.id = static_cast<int32_t>(i);
    if (auto* blend = std::get_if<BlendParams>(&patch.params)) {
      std::vector<int32_t> supports;
      for (int32_t old : blend->supports) {
        const int32_t id = new_id[old];
        if (id != patch.id) supports.push_back(id);
      }
      std::sort(supports.begin(), supports.end());
      supports.erase(std::unique(supports.begin(), supports.end()), supports.end());
      blend->supports = std::move(supports);
    }
  }
  merged_starts->assign(merged.size(), BallChain{});
  for (int32_t p = 0; p < count; ++p) {
    if (groups.Find(p) == p && group_faces[p].size() != patch_faces[p].size() && group_chain[p]) {
      (*merged_starts)[new_id[p]] = *group_chain[p];
    }
  }
  for (int32_t& p : *face_patch) p = new_id[p];
  *patches = std::move(merged);
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateBlendFitOptions(const BlendFitOptions& options) {
  auto bad = [](const char* name, double value) {
    return absl::InvalidArgumentError(
        absl::StrCat("blend_fitting.", name, " is out of range: ", value));
  };
  if (!(options.node_spacing > 0)) return bad("node_spacing", options.node_spacing);
  if (!(options.profile_threshold >= 0)) return bad("profile_threshold", options.profile_threshold);
  if (!(options.rolling_ball.beta2 >= 0)) return bad("beta2", options.rolling_ball.beta2);
  if (options.rolling_ball.max_iterations < 1 || options.rolling_ball.max_iterations > 10000) {
    return bad("max_iterations", options.rolling_ball.max_iterations);
  }
  if (!(options.rolling_ball.radius_tolerance > 0)) {
    return bad("radius_tolerance", options.rolling_ball.radius_tolerance);
  }
  if (!(options.chains.split_angle > 0)) return bad("split_angle", options.chains.split_angle);
  return absl::OkStatus();
}

absl::Status FitBlends(const Mesh& mesh, const FaceGraph& graph, const FaceCurvature& curvature,
                       double merge_tolerance, const BlendFitOptions& options,
                       const RunContext& context, std::vector<int32_t>* face_patch,
                       std::vector<Patch>* patches) {
  BLENDSEG_RETURN_IF_ERROR(ValidateBlendFitOptions(options));
  if (face_patch->size() != mesh.faces.size() || curvature.k1.size() != mesh.faces.size()) {
    return absl::InvalidArgumentError(
        "blend fitting: face_patch or curvature size differs from the mesh");
  }
  for (size_t f = 0; f < face_patch->size(); ++f) {
    const int32_t p = (*face_patch)[f];
    if (p < 0 || p >= static_cast<int32_t>(patches->size())) {
      return absl::InvalidArgumentError(absl::StrCat("blend fitting: face ", f, " has patch ", p));
    }
  }
  std::vector<BallChain> merged_starts;
  if (merge_tolerance > 0) {
    BLENDSEG_RETURN_IF_ERROR(MergeBlendPieces(mesh, graph, curvature, merge_tolerance, options,
                                              context, face_patch, patches, &merged_starts));
  }
  merged_starts.resize(patches->size());
  std::vector<std::vector<int32_t>> patch_faces(patches->size());
  for (size_t f = 0; f < face_patch->size(); ++f) {
    patch_faces[(*face_patch)[f]].push_back(static_cast<int32_t>(f));
  }
  std::vector<int32_t> blends;
  for (size_t p = 0; p < patches->size(); ++p) {
    if ((*patches)[p].patch_class == PatchClass::kBlend) blends.push_back(static_cast<int32_t>(p));
  }
  // Blends are independent: fit them side by side, one task each.
  std::vector<absl::Status> status(blends.size());
  BLENDSEG_RETURN_IF_ERROR(ParallelFor(
      static_cast<int64_t>(blends.size()), context, Stage::kBlendFitting,
      [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          Patch& patch = (*patches)[blends[i]];
          BlendParams* blend = std::get_if<BlendParams>(&patch.params);
          if (blend == nullptr) continue;
          status[i] = FitOneBlend(mesh, patch_faces[blends[i]], curvature, options,
                                  merged_starts[blends[i]], context, blend);
          // A free-form blend's fit is its rolling ball.
          if (status[i].ok() && blend->convergence.iterations > 0 && patch.rms_error == 0) {
            patch.rms_error = blend->convergence.rms_residual;
            patch.max_error = blend->convergence.max_residual;
          }
        }
      },
      /*rounds=*/1));
  for (const absl::Status& s : status) BLENDSEG_RETURN_IF_ERROR(s);
  return context.Check(Stage::kBlendFitting);
}

}  // namespace blendseg
