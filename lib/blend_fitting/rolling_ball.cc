#include "blend_fitting/rolling_ball.h"

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

using Eigen::Vector3d;

int SegmentCount(const BallChain& chain) {
  const int m = static_cast<int>(chain.nodes.size());
  return chain.closed ? m : m - 1;
}

// Where a sample projects on the chain: segment i from node i to node
// i + 1 (mod m), at parameter s (outside [0, 1] only on the end rays of an
// open chain).
struct Projection {
  int segment = 0;
  double s = 0;
  double distance = 0;
  Vector3d direction = Vector3d::Zero();  // unit, from the projection to the sample
};

Projection ProjectOnSegment(const Vector3d& x, const BallChain& chain, int segment) {
  const int m = static_cast<int>(chain.nodes.size());
  const Vector3d& a = chain.nodes[segment];
  const Vector3d& b = chain.nodes[(segment + 1) % m];
  const Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  double s = len2 > 0 ? (x - a).dot(ab) / len2 : 0.0;
  const bool first = !chain.closed && segment == 0;
  const bool last = !chain.closed && segment == m - 2;
  if (!first) s = std::max(s, 0.0);
  if (!last) s = std::min(s, 1.0);
  Projection p;
  p.segment = segment;
  p.s = s;
  const Vector3d q = a + s * ab;
  const Vector3d d = x - q;
  p.distance = d.norm();
  p.direction = p.distance > 0 ? Vector3d(d / p.distance) : Vector3d::Zero();
  return p;
}

// Nearest segment to x: all segments when `hint` < 0, else the segments
// within `window` of the hint (the assignment moves little per iteration).
Projection Project(const Vector3d& x, const BallChain& chain, int hint, int window) {
  const int segments = SegmentCount(chain);
  Projection best;
  best.distance = std::numeric_limits<double>::infinity();
  auto consider = [&](int segment) {
    Projection p = ProjectOnSegment(x, chain, segment);
    if (p.distance < best.distance) best = p;
  };
  if (hint < 0 || 2 * window + 1 >= segments) {
    for (int i = 0; i < segments; ++i) consider(i);
  } else if (chain.closed) {
    for (int o = -window; o <= window; ++o) consider(((hint + o) % segments + segments) % segments);
  } else {
    for (int i = std::max(0, hint - window); i <= std::min(segments - 1, hint + window); ++i) {
      consider(i);
    }
  }
  return best;
}

double RadiusAt(const std::vector<double>& node_radius, const BallChain& chain,
                const Projection& p) {
  const int m = static_cast<int>(chain.nodes.size());
  const double s = std::clamp(p.s, 0.0, 1.0);
  return (1 - s) * node_radius[p.segment] + s * node_radius[(p.segment + 1) % m];
}

// Indices of the nodes that have a smoothness term (c_i vs. the midpoint of
// its neighbours): all of a closed chain, the interior of an open one.
std::vector<std::pair<int, int>> SmoothedNeighbours(const BallChain& chain, int i) {
  const int m = static_cast<int>(chain.nodes.size());
  if (chain.closed) return {{(i + m - 1) % m, (i + 1) % m}};
  if (i == 0 || i == m - 1) return {};
  return {{i - 1, i + 1}};
}

struct Energy {
  double data = 0;    // sum of w_k |d_k - r_k|, weights normalised to mean 1
  double smooth = 0;  // sum of |c_i - midpoint|
  double rms = 0;
  double max = 0;
  double total(double beta2) const { return data + beta2 * smooth; }
};

Energy Evaluate(const std::vector<Vector3d>& samples, const std::vector<double>& weights,
                const BallChain& chain, const std::vector<double>& node_radius,
                const std::vector<Projection>& projections) {
  Energy e;
  double sum_w = 0, sum_sq = 0;
  for (size_t k = 0; k < samples.size(); ++k) {
    const double residual = projections[k].distance - RadiusAt(node_radius, chain, projections[k]);
    e.data += weights[k] * std::abs(residual);
    e.max = std::max(e.max, std::abs(residual));
    sum_sq += weights[k] * residual * residual;
    sum_w += weights[k];
  }
  e.rms = sum_w > 0 ? std::sqrt(sum_sq / sum_w) : 0;
  const int m = static_cast<int>(chain.nodes.size());
  for (int i = 0; i < m; ++i) {
    for (const auto& [prev, next] : SmoothedNeighbours(chain, i)) {
      e.smooth += (chain.nodes[i] - 0.5 * (chain.nodes[prev] + chain.nodes[next])).norm();
    }
  }
  return e;
}

// ProjectAll projects every sample on the chain: on every segment when
// `full` (samples x nodes: a blend of most of the part takes hundreds of
// milliseconds, so it polls the token every 1024 samples), else near the
// segment of its last projection. Returns CANCELLED / DEADLINE_EXCEEDED from
// context.
absl::Status ProjectAll(const std::vector<Vector3d>& samples, const BallChain& chain, bool full,
                        const RunContext& context, std::vector<Projection>* projections) {
  constexpr int kWindow = 3;
  for (size_t k = 0; k < samples.size(); ++k) {
    if (full && k % 1024 == 1023) {
      if (absl::Status s = context.Check(Stage::kBlendFitting); !s.ok()) return s;
    }
    const int hint = full ? -1 : (*projections)[k].segment;
    (*projections)[k] = Project(samples[k], chain, hint, kWindow);
  }
  return absl::OkStatus();
}

// The weighted mean sample distance (the paper's radius update).
double MeanDistance(const std::vector<double>& weights,
                    const std::vector<Projection>& projections) {
  double sum = 0, sum_w = 0;
  for (size_t k = 0; k < projections.size(); ++k) {
    sum += weights[k] * projections[k].distance;
    sum_w += weights[k];
  }
  return sum_w > 0 ? sum / sum_w : 0;
}

// One reweighted Gauss-Newton step of E. Unknowns: 3 displacements per node
// and, unless the radius is held fixed (the paper's alternation), the
// radius: one for the whole chain, or one per node when it varies. Returns
// false when the system cannot be solved.
bool SolveStep(const std::vector<Vector3d>& samples, const std::vector<double>& weights,
               const BallChain& chain, const std::vector<double>& node_radius,
               const std::vector<Projection>& projections, const RollingBallOptions& options,
               bool solve_radius, double scale, std::vector<Vector3d>* node_step,
               std::vector<double>* radius_step) {
  const int m = static_cast<int>(chain.nodes.size());
  const bool variable = options.variable_radius;
  const int radius_unknowns = !solve_radius ? 0 : variable ? m : 1;
  const int n = 3 * m + radius_unknowns;
  auto radius_index = [&](int node) { return 3 * m + (variable ? node : 0); };
  // IRLS floors: below these a residual counts as this small, so that the
  // L1 weights stay bounded.
  const double data_floor = 1e-3 * scale;
  const double smooth_floor = 1e-3 * scale;

  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(samples.size() * 64 + static_cast<size_t>(m) * 36);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);

  for (size_t k = 0; k < samples.size(); ++k) {
    const Projection& p = projections[k];
    const int a = p.segment;
    const int b = (p.segment + 1) % m;
    const double s = p.s;
    const double sr = std::clamp(s, 0.0, 1.0);
    const double residual = p.distance - RadiusAt(node_radius, chain, p);
    const double omega = weights[k] / std::max(std::abs(residual), data_floor);
    // residual(step) ~ residual - u . ((1-s) da + s db) - ((1-sr) ra + sr rb)
    double coef[8];
    int index[8];
    int count = 0;
    for (int c = 0; c < 3; ++c) {
      index[count] = 3 * a + c;
      coef[count++] = -(1 - s) * p.direction[c];
      index[count] = 3 * b + c;
      coef[count++] = -s * p.direction[c];
    }
    if (solve_radius && variable) {
      index[count] = radius_index(a);
      coef[count++] = -(1 - sr);
      index[count] = radius_index(b);
      coef[count++] = -sr;
    } else if (solve_radius) {
      index[count] = radius_index(0);
      coef[count++] = -1;
    }
    for (int i = 0; i < count; ++i) {
      rhs[index[i]] -= omega * coef[i] * residual;
      for (int j = 0; j < count; ++j) {
        triplets.emplace_back(index[i], index[j], omega * coef[i] * coef[j]);
      }
    }
  }

  // Smoothness of the nodes: beta2 * |c_i - (c_prev + c_next) / 2|, reweighted.
  for (int i = 0; i < m; ++i) {
    for (const auto& [prev, next] : SmoothedNeighbours(chain, i)) {
      const Vector3d lap = chain.nodes[i] - 0.5 * (chain.nodes[prev] + chain.nodes[next]);
      const double omega = options.beta2 / std::max(lap.norm(), smooth_floor);
      const int nodes[3] = {i, prev, next};
      const double coef[3] = {1.0, -0.5, -0.5};
      for (int c = 0; c < 3; ++c) {
        for (int x = 0; x < 3; ++x) {
          rhs[3 * nodes[x] + c] -= omega * coef[x] * lap[c];
          for (int y = 0; y < 3; ++y) {
            triplets.emplace_back(3 * nodes[x] + c, 3 * nodes[y] + c, omega * coef[x] * coef[y]);
          }
        }
      }
    }
  }

  // Smoothness of the radii (least squares on the second difference).
  if (solve_radius && variable) {
    const double omega = options.beta2 * options.radius_smoothness / scale;
    for (int i = 0; i < m; ++i) {
      for (const auto& [prev, next] : SmoothedNeighbours(chain, i)) {
        const double lap = node_radius[i] - 0.5 * (node_radius[prev] + node_radius[next]);
        const int nodes[3] = {i, prev, next};
        const double coef[3] = {1.0, -0.5, -0.5};
        for (int x = 0; x < 3; ++x) {
          rhs[radius_index(nodes[x])] -= omega * coef[x] * lap;
          for (int y = 0; y < 3; ++y) {
            triplets.emplace_back(radius_index(nodes[x]), radius_index(nodes[y]),
                                  omega * coef[x] * coef[y]);
          }
        }
      }
    }
  }

  Eigen::SparseMatrix<double> normal(n, n);
  normal.setFromTriplets(triplets.begin(), triplets.end());
  // Levenberg damping: keeps the system regular where the data say nothing
  // (e.g. a node no sample projects onto).
  double mean_diagonal = 0;
  for (int i = 0; i < n; ++i) mean_diagonal += normal.coeff(i, i);
  mean_diagonal = std::max(mean_diagonal / n, 1e-12);
  for (int i = 0; i < n; ++i) normal.coeffRef(i, i) += 1e-6 * mean_diagonal;

  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(normal);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::VectorXd step = solver.solve(rhs);
  if (solver.info() != Eigen::Success || !step.allFinite()) return false;

  node_step->assign(m, Vector3d::Zero());
  radius_step->assign(m, 0.0);
  for (int i = 0; i < m; ++i) {
    (*node_step)[i] = step.segment<3>(3 * i);
    if (solve_radius) (*radius_step)[i] = step[radius_index(i)];
  }
  return true;
}

// Removes the along-the-chain part of each interior node's step: nodes that
// slide along the trajectory change nothing but their spacing.
void KeepNormalComponent(const BallChain& chain, std::vector<Vector3d>* node_step) {
  const int m = static_cast<int>(chain.nodes.size());
  for (int i = 0; i < m; ++i) {
    if (!chain.closed && (i == 0 || i == m - 1)) continue;
    const Vector3d tangent = chain.nodes[(i + 1) % m] - chain.nodes[(i + m - 1) % m];
    const double len = tangent.norm();
    if (len <= 0) continue;
    const Vector3d t = tangent / len;
    (*node_step)[i] -= t * t.dot((*node_step)[i]);
  }
}

// Moves the ends of an open chain to the extreme projections of the samples
// on the end segments' lines, so that the chain spans the blend.
void FitEnds(const std::vector<Vector3d>& samples, BallChain* chain) {
  const int m = static_cast<int>(chain->nodes.size());
  if (chain->closed || m < 2) return;
  const Vector3d a0 = chain->nodes[0], a1 = chain->nodes[1];
  const Vector3d b0 = chain->nodes[m - 2], b1 = chain->nodes[m - 1];
  const Vector3d ta = a1 - a0, tb = b1 - b0;
  const double la2 = ta.squaredNorm(), lb2 = tb.squaredNorm();
  if (la2 <= 0 || lb2 <= 0) return;
  double s_first = std::numeric_limits<double>::infinity();
  double s_last = -std::numeric_limits<double>::infinity();
  for (const Vector3d& x : samples) {
    s_first = std::min(s_first, (x - a0).dot(ta) / la2);
    s_last = std::max(s_last, (x - b0).dot(tb) / lb2);
  }
  // Keep the end segments from collapsing or flipping.
  constexpr double kMinFraction = 0.1;
  if (m == 2) {
    if (s_last - s_first > kMinFraction) {
      chain->nodes[0] = a0 + s_first * ta;
      chain->nodes[1] = a0 + s_last * ta;
    }
    return;
  }
  chain->nodes[0] = a0 + std::min(s_first, 1 - kMinFraction) * ta;
  chain->nodes[m - 1] = b0 + std::max(s_last, kMinFraction) * tb;
}

}  // namespace

double ChainLength(const BallChain& chain) {
  double length = 0;
  const int m = static_cast<int>(chain.nodes.size());
  for (int i = 0; i < SegmentCount(chain); ++i) {
    length += (chain.nodes[(i + 1) % m] - chain.nodes[i]).norm();
  }
  return length;
}

BallChain ResampleChain(const BallChain& chain, double spacing) {
  const int m = static_cast<int>(chain.nodes.size());
  const double length = ChainLength(chain);
  if (m < 2 || !(length > 0) || !(spacing > 0)) return chain;
  const int min_nodes = chain.closed ? 4 : 2;
  int count = static_cast<int>(std::lround(length / spacing));
  if (!chain.closed) ++count;
  count = std::max(count, min_nodes);
  const int intervals = chain.closed ? count : count - 1;
  BallChain out;
  out.closed = chain.closed;
  out.nodes.reserve(count);
  // Walk the polyline once, emitting a node every length / intervals.
  int segment = 0;
  double walked = 0;  // length before `segment`
  for (int j = 0; j < count; ++j) {
    const double target = length * j / intervals;
    while (segment < SegmentCount(chain) - 1) {
      const double seg_len = (chain.nodes[(segment + 1) % m] - chain.nodes[segment]).norm();
      if (walked + seg_len >= target) break;
      walked += seg_len;
      ++segment;
    }
    const Vector3d& a = chain.nodes[segment];
    const Vector3d& b = chain.nodes[(segment + 1) % m];
    const double seg_len = (b - a).norm();
    const double s = seg_len > 0 ? std::clamp((target - walked) / seg_len, 0.0, 1.0) : 0.0;
    out.nodes.push_back(a + s * (b - a));
  }
  return out;
}

absl::StatusOr<RollingBallFit> FitRollingBall(const std::vector<Vector3d>& samples,
                                              const std::vector<double>& weights,
                                              const BallChain& start,
                                              const RollingBallOptions& options,
                                              const RunContext& context) {
  const int m = static_cast<int>(start.nodes.size());
  if (m < 2 || (start.closed && m < 3)) {
    return absl::InvalidArgumentError(absl::StrCat("rolling-ball fit: the start trajectory has ", m,
                                                   " nodes (an open one needs 2, a closed one 3)"));
  }
  if (samples.size() < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("rolling-ball fit: ", samples.size(), " samples (needs 3)"));
  }
  if (!weights.empty() && weights.size() != samples.size()) {
    return absl::InvalidArgumentError(absl::StrCat("rolling-ball fit: ", weights.size(),
                                                   " weights for ", samples.size(), " samples"));
  }
  if (!(options.beta2 >= 0) || options.max_iterations < 1 || !(options.radius_tolerance > 0) ||
      !(options.radius_smoothness >= 0)) {
    return absl::InvalidArgumentError(
        "rolling-ball fit: beta2 and radius_smoothness must be >= 0, max_iterations >= 1, "
        "radius_tolerance > 0");
  }

  // Weights normalised to mean 1, so that the data term counts samples and
  // beta2 weighs the same against it for any units.
  std::vector<double> w(samples.size(), 1.0);
  if (!weights.empty()) {
    double sum = 0;
    for (double x : weights) sum += std::max(x, 0.0);
    if (!(sum > 0)) return absl::InvalidArgumentError("rolling-ball fit: all weights are 0");
    for (size_t k = 0; k < w.size(); ++k) w[k] = std::max(weights[k], 0.0) * w.size() / sum;
  }

  RollingBallFit fit;
  fit.chain = start;
  std::vector<Projection> projections(samples.size());
  if (absl::Status s = ProjectAll(samples, fit.chain, /*full=*/true, context, &projections);
      !s.ok()) {
    return s;
  }
  double radius = MeanDistance(w, projections);
  std::vector<double> node_radius(m, radius);
  // The length scale of the IRLS floors and convergence: the chain's own
  // length when the samples sit on it (radius ~ 0).
  const double scale = std::max(radius, 1e-6 * std::max(ChainLength(start), 1e-300));

  Energy energy = Evaluate(samples, w, fit.chain, node_radius, projections);
  for (int iteration = 1; iteration <= options.max_iterations; ++iteration) {
    if (absl::Status s = context.Check(Stage::kBlendFitting); !s.ok()) return s;
    fit.iterations = iteration;

    // The paper's radius update (alternating, constant radius): the mean
    // distance; the node update below then holds r fixed.
    const double previous_radius = radius;
    const bool alternate = options.alternate && !options.variable_radius;
    if (alternate) {
      radius = MeanDistance(w, projections);
      node_radius.assign(m, radius);
      energy = Evaluate(samples, w, fit.chain, node_radius, projections);
    }

    std::vector<Vector3d> node_step;
    std::vector<double> radius_step;
    if (!SolveStep(samples, w, fit.chain, node_radius, projections, options,
                   /*solve_radius=*/!alternate, scale, &node_step, &radius_step)) {
      break;
    }
    KeepNormalComponent(fit.chain, &node_step);

    // Step control: halve the step until E does not grow.
    double step_size = 1.0;
    bool accepted = false;
    for (int tries = 0; tries < 6; ++tries, step_size *= 0.5) {
      // On a blend of most of the part the solve and each trial take tens
      // of milliseconds: check between them, not only once an iteration.
      if (absl::Status s = context.Check(Stage::kBlendFitting); !s.ok()) return s;
      BallChain trial = fit.chain;
      std::vector<double> trial_radius = node_radius;
      for (int i = 0; i < m; ++i) {
        trial.nodes[i] += step_size * node_step[i];
        trial_radius[i] = std::max(0.0, trial_radius[i] + step_size * radius_step[i]);
      }
      std::vector<Projection> trial_projections = projections;
      ProjectAll(samples, trial, /*full=*/false, context, &trial_projections).IgnoreError();
      const Energy trial_energy = Evaluate(samples, w, trial, trial_radius, trial_projections);
      if (trial_energy.total(options.beta2) <= energy.total(options.beta2) * (1 + 1e-12)) {
        fit.chain = std::move(trial);
        node_radius = std::move(trial_radius);
        projections = std::move(trial_projections);
        energy = trial_energy;
        accepted = true;
        break;
      }
    }

    double max_move = 0;
    for (const Vector3d& d : node_step) max_move = std::max(max_move, step_size * d.norm());
    if (!alternate) {
      double sum = 0;
      for (double r : node_radius) sum += r;
      radius = sum / m;
    }
    const bool radius_settled =
        std::abs(radius - previous_radius) <= options.radius_tolerance * std::max(radius, scale);
    if (!accepted || (radius_settled && max_move <= options.radius_tolerance * scale * 10)) {
      fit.converged = radius_settled;
      break;
    }
  }

  FitEnds(samples, &fit.chain);
  if (absl::Status s = ProjectAll(samples, fit.chain, /*full=*/true, context, &projections);
      !s.ok()) {
    return s;
  }
  if (!options.variable_radius) {
    radius = MeanDistance(w, projections);
    node_radius.assign(m, radius);
  }
  energy = Evaluate(samples, w, fit.chain, node_radius, projections);
  fit.radius = radius;
  fit.node_radius = std::move(node_radius);
  fit.energy = energy.total(options.beta2) / samples.size();
  fit.rms_residual = energy.rms;
  fit.max_residual = energy.max;
  return fit;
}

}  // namespace blendseg
