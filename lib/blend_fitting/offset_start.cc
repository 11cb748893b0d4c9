#include "blend_fitting/offset_start.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/union_find.h"

namespace blendseg {
namespace {

using Eigen::Vector3d;
using Cell = std::array<int64_t, 3>;

// A uniform grid over points, for neighbour queries within one cell size.
class PointGrid {
 public:
  explicit PointGrid(double cell) : cell_(cell) {}
  Cell CellOf(const Vector3d& p) const {
    return {static_cast<int64_t>(std::floor(p.x() / cell_)),
            static_cast<int64_t>(std::floor(p.y() / cell_)),
            static_cast<int64_t>(std::floor(p.z() / cell_))};
  }
  void Insert(const Vector3d& p, int32_t id) { cells_[CellOf(p)].push_back(id); }
  // Calls visit(id) for every id in the 27 cells around p.
  template <typename Visit>
  void ForNear(const Vector3d& p, Visit visit) const {
    const Cell c = CellOf(p);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dz = -1; dz <= 1; ++dz) {
          auto it = cells_.find(Cell{c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == cells_.end()) continue;
          for (int32_t id : it->second) visit(id);
        }
      }
    }
  }

 private:
  double cell_;
  absl::flat_hash_map<Cell, std::vector<int32_t>> cells_;
};

// Nodes covering the points: a point farther than `spacing` from every
// node so far starts a node; then each node moves to the mean of the points
// nearest to it.
std::vector<Vector3d> CoverByNodes(const std::vector<Vector3d>& points, double spacing) {
  std::vector<Vector3d> nodes;
  PointGrid grid(spacing);
  const double spacing2 = spacing * spacing;
  for (const Vector3d& p : points) {
    bool covered = false;
    grid.ForNear(
        p, [&](int32_t id) { covered = covered || (nodes[id] - p).squaredNorm() <= spacing2; });
    if (!covered) {
      grid.Insert(p, static_cast<int32_t>(nodes.size()));
      nodes.push_back(p);
    }
  }
  std::vector<Vector3d> sum(nodes.size(), Vector3d::Zero());
  std::vector<int> count(nodes.size(), 0);
  for (const Vector3d& p : points) {
    int32_t best = -1;
    double best_d2 = std::numeric_limits<double>::infinity();
    grid.ForNear(p, [&](int32_t id) {
      const double d2 = (nodes[id] - p).squaredNorm();
      if (d2 < best_d2 || (d2 == best_d2 && id < best)) best_d2 = d2, best = id;
    });
    if (best < 0) continue;
    sum[best] += p;
    ++count[best];
  }
  for (size_t i = 0; i < nodes.size(); ++i) {
    if (count[i] > 0) nodes[i] = sum[i] / count[i];
  }
  return nodes;
}

struct Tree {
  std::vector<std::vector<std::pair<int32_t, double>>> adjacency;  // (neighbour, length)
};

// The minimum spanning forest of the nodes over edges shorter than
// `max_edge`.
Tree SpanningForest(const std::vector<Vector3d>& nodes, double max_edge) {
  PointGrid grid(max_edge);
  for (size_t i = 0; i < nodes.size(); ++i) grid.Insert(nodes[i], static_cast<int32_t>(i));
  std::vector<std::tuple<double, int32_t, int32_t>> edges;
  for (size_t i = 0; i < nodes.size(); ++i) {
    grid.ForNear(nodes[i], [&](int32_t j) {
      if (j <= static_cast<int32_t>(i)) return;
      const double d = (nodes[j] - nodes[i]).norm();
      if (d <= max_edge) edges.emplace_back(d, static_cast<int32_t>(i), j);
    });
  }
  std::sort(edges.begin(), edges.end());
  UnionFind sets(static_cast<int32_t>(nodes.size()));
  Tree tree;
  tree.adjacency.resize(nodes.size());
  for (const auto& [d, a, b] : edges) {
    if (!sets.Union(a, b)) continue;
    tree.adjacency[a].emplace_back(b, d);
    tree.adjacency[b].emplace_back(a, d);
  }
  return tree;
}

// Farthest node from `source` through nodes with !blocked, and the path to
// it (source first).
std::vector<int32_t> FarthestPath(const Tree& tree, int32_t source,
                                  const std::vector<char>& blocked) {
  const size_t n = tree.adjacency.size();
  std::vector<double> dist(n, -1);
  std::vector<int32_t> parent(n, -1);
  std::vector<int32_t> stack = {source};
  dist[source] = 0;
  int32_t far = source;
  while (!stack.empty()) {
    const int32_t u = stack.back();
    stack.pop_back();
    if (dist[u] > dist[far] || (dist[u] == dist[far] && u < far)) far = u;
    for (const auto& [v, len] : tree.adjacency[u]) {
      if (blocked[v] || dist[v] >= 0) continue;
      dist[v] = dist[u] + len;
      parent[v] = u;
      stack.push_back(v);
    }
  }
  std::vector<int32_t> path;
  for (int32_t v = far; v >= 0; v = parent[v]) path.push_back(v);
  std::reverse(path.begin(), path.end());
  return path;
}

double PathLength(const std::vector<Vector3d>& nodes, const std::vector<int32_t>& path) {
  double length = 0;
  for (size_t i = 1; i < path.size(); ++i) length += (nodes[path[i]] - nodes[path[i - 1]]).norm();
  return length;
}

// Splits a chain where it turns by more than `split_angle`; the split node
// ends one piece and starts the next. The turn at a node is measured between
// the chords to the nodes two steps away, so that the jitter of single nodes
// (a node pulled aside by a few stray points) does not split; of adjacent
// sharp nodes only the sharpest splits.
std::vector<BallChain> SplitAtTurns(const BallChain& chain, double split_angle) {
  const int m = static_cast<int>(chain.nodes.size());
  constexpr int kReach = 2;
  auto node = [&](int i) -> const Vector3d& { return chain.nodes[((i % m) + m) % m]; };
  std::vector<double> turn(m, 0.0);
  for (int i = 0; i < m; ++i) {
    if (!chain.closed && (i == 0 || i == m - 1)) continue;
    const int back = chain.closed ? kReach : std::min(kReach, i);
    const int ahead = chain.closed ? kReach : std::min(kReach, m - 1 - i);
    if (chain.closed && m < 2 * kReach + 2) continue;
    const Vector3d e1 = node(i) - node(i - back);
    const Vector3d e2 = node(i + ahead) - node(i);
    const double l = e1.norm() * e2.norm();
    if (l > 0) turn[i] = std::acos(std::clamp(e1.dot(e2) / l, -1.0, 1.0));
  }
  std::vector<int> splits;
  for (int i = 0; i < m; ++i) {
    if (!(turn[i] > split_angle)) continue;
    bool sharpest = true;
    for (int o = -kReach; o <= kReach && sharpest; ++o) {
      if (o == 0) continue;
      const int j = i + o;
      if (!chain.closed && (j < 0 || j >= m)) continue;
      const int jj = ((j % m) + m) % m;
      sharpest = turn[jj] < turn[i] || (turn[jj] == turn[i] && jj > i);
    }
    if (sharpest) splits.push_back(i);
  }
  if (splits.empty()) return {chain};
  // Walk the nodes as an open sequence from the first split (closed) or from
  // node 0 (open), cutting at every split.
  std::vector<Vector3d> walk;
  if (chain.closed) {
    for (int j = 0; j <= m; ++j) walk.push_back(chain.nodes[(splits[0] + j) % m]);
    for (int& s : splits) s = (s - splits[0] + m) % m;
    splits.push_back(m);
  } else {
    walk = chain.nodes;
    splits.push_back(m - 1);
  }
  std::vector<BallChain> pieces;
  int begin = 0;
  for (int s : splits) {
    if (s <= begin) continue;
    BallChain piece;
    piece.nodes.assign(walk.begin() + begin, walk.begin() + s + 1);
    pieces.push_back(std::move(piece));
    begin = s;
  }
  return pieces;
}

// Drops the nodes a path detours through: a node whose two neighbours are
// within `max_edge` of each other while the way through it is 30 % longer
// than the direct step (a stray node that the spanning tree used as a
// stepping stone). One pass, so that a true corner loses at most a node.
void DropDetours(const std::vector<Vector3d>& nodes, double max_edge, std::vector<int32_t>* path) {
  if (path->size() < 3) return;
  std::vector<int32_t> kept = {path->front()};
  for (size_t i = 1; i + 1 < path->size(); ++i) {
    const Vector3d& a = nodes[kept.back()];
    const Vector3d& j = nodes[(*path)[i]];
    const Vector3d& b = nodes[(*path)[i + 1]];
    const double direct = (b - a).norm();
    if (direct <= max_edge && (j - a).norm() + (b - j).norm() > 1.3 * direct) continue;
    kept.push_back((*path)[i]);
  }
  kept.push_back(path->back());
  *path = std::move(kept);
}

}  // namespace

std::vector<BallChain> ChainsFromPoints(const std::vector<Vector3d>& points, double spacing,
                                        const ChainExtractionOptions& options) {
  std::vector<BallChain> chains;
  if (points.empty() || !(spacing > 0)) return chains;
  const std::vector<Vector3d> nodes = CoverByNodes(points, spacing);
  if (nodes.size() < 2) return chains;
  // Covering nodes lie between spacing and 2 spacing apart along a curve.
  const double max_edge = 2.5 * spacing;
  const Tree tree = SpanningForest(nodes, max_edge);
  const double min_branch = options.min_branch_spacings * spacing;

  std::vector<char> used(nodes.size(), 0);
  for (size_t root = 0; root < nodes.size(); ++root) {
    if (used[root]) continue;
    // The component's longest path is its main chain.
    const std::vector<int32_t> reach = FarthestPath(tree, static_cast<int32_t>(root), used);
    std::vector<int32_t> main = FarthestPath(tree, reach.back(), used);
    // Mark the whole component used; branches are taken from it below.
    std::vector<int32_t> component = {static_cast<int32_t>(root)};
    std::vector<char> in_component(nodes.size(), 0);
    in_component[root] = 1;
    for (size_t i = 0; i < component.size(); ++i) {
      for (const auto& [v, len] : tree.adjacency[component[i]]) {
        if (!used[v] && !in_component[v]) in_component[v] = 1, component.push_back(v);
      }
    }
    std::vector<char> taken(nodes.size(), 1);  // blocked for branch searches
    for (int32_t v : component) taken[v] = 0;
    for (int32_t v : component) used[v] = 1;
    if (main.size() < 2) continue;

    std::vector<std::vector<int32_t>> paths = {main};
    for (int32_t v : main) taken[v] = 1;
    // Branches: from every node of a kept path into the untaken subtrees.
    for (size_t p = 0; p < paths.size(); ++p) {
      const std::vector<int32_t> path = paths[p];
      for (int32_t attach : path) {
        for (const auto& [child, len] : tree.adjacency[attach]) {
          if (taken[child]) continue;
          std::vector<int32_t> branch = FarthestPath(tree, child, taken);
          branch.insert(branch.begin(), attach);
          if (PathLength(nodes, branch) >= min_branch) {
            for (int32_t v : branch) taken[v] = 1;
            paths.push_back(std::move(branch));
          } else {
            // A spur: drop its whole subtree.
            std::vector<int32_t> spur = {child};
            taken[child] = 1;
            for (size_t i = 0; i < spur.size(); ++i) {
              for (const auto& [v, l] : tree.adjacency[spur[i]]) {
                if (!taken[v]) taken[v] = 1, spur.push_back(v);
              }
            }
          }
        }
      }
    }
    for (size_t p = 0; p < paths.size(); ++p) {
      DropDetours(nodes, max_edge, &paths[p]);
      BallChain chain;
      for (int32_t v : paths[p]) chain.nodes.push_back(nodes[v]);
      // A main chain whose ends meet is a closed loop (the spanning tree
      // dropped the closing edge).
      chain.closed = p == 0 && chain.nodes.size() >= 4 &&
                     (chain.nodes.front() - chain.nodes.back()).norm() <= max_edge &&
                     PathLength(nodes, paths[p]) >= 6 * spacing;
      for (BallChain& piece : SplitAtTurns(chain, options.split_angle)) {
        chains.push_back(std::move(piece));
      }
    }
  }
  return chains;
}

absl::StatusOr<std::vector<BallChain>> OffsetStart(const std::vector<Vector3d>& points,
                                                   const std::vector<Vector3d>& normals,
                                                   const std::vector<double>& signed_radii,
                                                   double spacing,
                                                   const ChainExtractionOptions& options) {
  if (points.size() != normals.size() || points.size() != signed_radii.size()) {
    return absl::InvalidArgumentError(absl::StrCat("offset start: ", points.size(), " points, ",
                                                   normals.size(), " normals and ",
                                                   signed_radii.size(), " radii"));
  }
  for (double r : signed_radii) {
    if (!std::isfinite(r) || r == 0) {
      return absl::InvalidArgumentError(absl::StrCat("offset start: a radius estimate is ", r));
    }
  }
  if (!(spacing > 0) || !std::isfinite(spacing)) {
    return absl::InvalidArgumentError(absl::StrCat("offset start: node spacing ", spacing));
  }
  std::vector<Vector3d> centres(points.size());
  for (size_t k = 0; k < points.size(); ++k) centres[k] = points[k] - signed_radii[k] * normals[k];
  return ChainsFromPoints(centres, spacing, options);
}

}  // namespace blendseg
