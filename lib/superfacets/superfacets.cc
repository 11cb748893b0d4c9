#include "superfacets/superfacets.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/parallel.h"
#include "mesh/part_scale.h"

namespace blendseg {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// Arc lengths are rounded to multiples of a quantum (2^-32 of the part
// diameter), so that path sums are exact and a rigid motion or uniform scale
// (which perturbs the last bits of every distance) cannot change which path
// or centre wins. Exact sums also make shortest distances unique, so any
// shortest-path algorithm gives the same ones; the Lloyd step below relies
// on that.
constexpr double kQuantum = 1.0 / 4294967296.0;

double Quantize(double x, double quantum = kQuantum) { return std::round(x / quantum) * quantum; }

// QuantumFor returns kQuantum, or the smallest coarser power of two that
// keeps the arcs' total length (in part diameters, a bound on every path)
// below 2^51 quanta, so that path sums stay exact doubles (only for absurd
// alpha).
double QuantumFor(double total_length) {
  double quantum = kQuantum;
  while (!(total_length < std::ldexp(quantum, 51)) && std::isfinite(quantum * 2)) quantum *= 2;
  return quantum;
}

// MinHeap of (distance, face) for Dijkstra, ordered by distance alone: the
// order among equal distances does not matter, as every search below ends
// at the unique shortest distances. Its storage is reused.
class MinHeap {
 public:
  bool empty() const { return entries_.empty(); }
  void clear() { entries_.clear(); }

  void Push(double distance, int32_t face) {
    size_t hole = entries_.size();
    entries_.emplace_back();
    while (hole > 0) {
      const size_t parent = (hole - 1) / 2;
      if (entries_[parent].distance <= distance) break;
      entries_[hole] = entries_[parent];
      hole = parent;
    }
    entries_[hole] = {distance, face};
  }

  // Pop removes and returns the nearest entry; the heap must not be empty.
  std::pair<double, int32_t> Pop() {
    const Entry top = entries_.front();
    const Entry last = entries_.back();
    entries_.pop_back();
    const size_t n = entries_.size();
    if (n > 0) {
      size_t hole = 0;
      for (size_t child = 1; child < n; child = 2 * hole + 1) {
        if (child + 1 < n && entries_[child + 1].distance < entries_[child].distance) ++child;
        if (entries_[child].distance >= last.distance) break;
        entries_[hole] = entries_[child];
        hole = child;
      }
      entries_[hole] = last;
    }
    return {top.distance, top.face};
  }

 private:
  struct Entry {
    double distance;
    int32_t face;
  };
  std::vector<Entry> entries_;
};

// Cancellation for code running on TBB workers: it polls the token and
// stops; the calling thread then returns the status.
bool Cancelled(const RunContext& context) {
  return context.cancel != nullptr && context.cancel->IsCancelled();
}

// MeanEdgeLength is ComputeEdgeLengthStats(mesh).mean (the same sum in the
// same order) without the median's sort.
double MeanEdgeLength(const Mesh& mesh) {
  double sum = 0;
  for (const Triangle& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      sum += (mesh.positions[t[(k + 1) % 3]] - mesh.positions[t[k]]).norm();
    }
  }
  return sum / static_cast<double>(3 * mesh.faces.size());
}

// The faces renumbered for memory locality: every stage-1 region is one
// contiguous range of internal indices that starts with its lowest input
// face, made of compact patches of consecutive indices, so that the
// Dijkstra waves below walk nearby memory instead of the input's face
// order. The numbering affects speed only: every tie is broken by input
// face index.
struct Layout {
  std::vector<int32_t> input_face;    // internal index -> input face
  std::vector<int32_t> internal;      // input face -> internal index
  std::vector<int32_t> region_begin;  // #regions + 1 internal offsets
  // Per internal face and edge: the neighbour across it (internal, -1 where
  // there is no arc), the seeding (geodesic) length and the eq. 4 weight.
  std::vector<std::array<int32_t, 3>> neighbour;
  std::vector<std::array<double, 3>> geo, weight;
  std::vector<Eigen::Vector3d> centroid;  // internal order
  std::vector<double> area;
  double diameter = 0;  // of the part, the unit of every length

  int32_t num_regions() const { return static_cast<int32_t>(region_begin.size()) - 1; }
  // Ties between faces go to the lower input index.
  bool InputBefore(int32_t i, int32_t j) const { return input_face[i] < input_face[j]; }
};

// ForEachRegion runs task(r) for every region, in parallel. ParallelFor
// splits an index range with a grain of 256, so it runs over the internal
// faces and each region is done by the range holding its first face.
absl::Status ForEachRegion(const Layout& layout, const RunContext& cancel_only,
                           const std::function<void(int32_t)>& task) {
  const std::vector<int32_t>& begins = layout.region_begin;
  return ParallelFor(
      begins.back(), cancel_only, Stage::kSuperfacets,
      [&](int64_t begin, int64_t end) {
        int32_t r = static_cast<int32_t>(
            std::lower_bound(begins.begin(), begins.end() - 1, begin) - begins.begin());
        for (; r < layout.num_regions() && begins[r] < end; ++r) task(r);
      },
      1);
}

absl::StatusOr<Layout> BuildLayout(const Mesh& mesh, const FaceGraph& graph,
                                   const std::vector<InitialClass>& face_class,
                                   const SuperfacetOptions& options,
                                   const RunContext& cancel_only) {
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  Layout layout;
  // Regions (connected faces of one stage-1 class), numbered as
  // LabelComponents numbers them: by lowest face. Each is listed breadth
  // first from that face.
  std::vector<int32_t> region_of(num_faces, -1), breadth_first(num_faces);
  int32_t tail = 0;
  for (int32_t start = 0; start < num_faces; ++start) {
    if (region_of[start] >= 0) continue;
    const int32_t r = static_cast<int32_t>(layout.region_begin.size());
    layout.region_begin.push_back(tail);
    region_of[start] = r;
    breadth_first[tail++] = start;
    for (int32_t head = layout.region_begin[r]; head < tail; ++head) {
      const int32_t f = breadth_first[head];
      for (int k = 0; k < 3; ++k) {
        const int32_t g = graph.Neighbour(f, k);
        if (g < 0 || region_of[g] >= 0 || face_class[g] != face_class[f]) continue;
        region_of[g] = r;
        breadth_first[tail++] = g;
      }
    }
  }
  layout.region_begin.push_back(tail);
  // Patches of up to kPatch faces, each grown breadth first from the first
  // unplaced face in the region's breadth-first list, are consecutive
  // internal indices: a compact group of faces is a few ranges of memory.
  constexpr int32_t kPatch = 64;
  layout.input_face.resize(num_faces);
  layout.internal.assign(num_faces, -1);
  auto place_region = [&](int32_t r) {
    int32_t placed = layout.region_begin[r];
    for (int32_t h = layout.region_begin[r]; h < layout.region_begin[r + 1]; ++h) {
      const int32_t start = breadth_first[h];
      if (layout.internal[start] >= 0) continue;
      const int32_t patch_begin = placed;
      layout.internal[start] = placed;
      layout.input_face[placed++] = start;
      for (int32_t head = patch_begin; head < placed && placed - patch_begin < kPatch; ++head) {
        const int32_t f = layout.input_face[head];
        for (int k = 0; k < 3 && placed - patch_begin < kPatch; ++k) {
          const int32_t g = graph.Neighbour(f, k);
          if (g < 0 || region_of[g] != r || layout.internal[g] >= 0) continue;
          layout.internal[g] = placed;
          layout.input_face[placed++] = g;
        }
      }
    }
  };
  if (absl::Status s = ForEachRegion(layout, cancel_only, place_region); !s.ok()) return s;

  // Per-face geometry, then per face and edge the arc lengths of the header.
  const double diameter = std::max(PartDiameter(mesh), 1e-300);
  layout.diameter = diameter;
  const double mean_edge = MeanEdgeLength(mesh);
  std::vector<Eigen::Vector3d> normal(num_faces);
  std::vector<InitialClass> internal_class(num_faces);
  layout.centroid.resize(num_faces);
  layout.area.resize(num_faces);
  layout.neighbour.resize(num_faces);
  auto face_range = [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const int32_t f = layout.input_face[i];
      const Triangle& t = mesh.faces[f];
      const Eigen::Vector3d& p0 = mesh.positions[t[0]];
      const Eigen::Vector3d& p1 = mesh.positions[t[1]];
      const Eigen::Vector3d& p2 = mesh.positions[t[2]];
      // As FaceCentroid, FaceNormal and FaceArea, with one cross product.
      const Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);
      const double length = n.norm();
      layout.centroid[i] = (p0 + p1 + p2) / 3.0;
      normal[i] = length > 0 ? Eigen::Vector3d(n / length) : Eigen::Vector3d::Zero();
      layout.area[i] = 0.5 * length;
      internal_class[i] = face_class[f];
      for (int k = 0; k < 3; ++k) {
        const int32_t g = graph.Neighbour(f, k);
        layout.neighbour[i][k] = g < 0 ? -1 : layout.internal[g];
      }
    }
  };
  if (absl::Status s = ParallelFor(num_faces, cancel_only, Stage::kSuperfacets, face_range, 1);
      !s.ok()) {
    return s;
  }
  // Each arc is computed from the side of its lower internal face, then
  // copied to the other side.
  layout.geo.assign(num_faces, {kInfinity, kInfinity, kInfinity});
  layout.weight.assign(num_faces, {kInfinity, kInfinity, kInfinity});
  auto arc_range = [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        const int32_t j = layout.neighbour[i][k];
        if (j <= i) continue;
        const double length = (layout.centroid[i] - layout.centroid[j]).norm();
        const double ang = 1.0 - std::clamp(normal[i].dot(normal[j]), -1.0, 1.0);
        const double eps = (internal_class[i] == internal_class[j] ? options.eps_same
                                                                   : options.eps_different) *
                           length / diameter;
        layout.weight[i][k] = (length + options.alpha * ang * mean_edge) / diameter + eps;
        layout.geo[i][k] = length / diameter;
      }
    }
  };
  if (absl::Status s = ParallelFor(num_faces, cancel_only, Stage::kSuperfacets, arc_range, 1);
      !s.ok()) {
    return s;
  }
  // A sequential sum (deterministic) over the arcs bounds every path.
  double total_geo = 0, total_weight = 0;
  for (int32_t i = 0; i < num_faces; ++i) {
    for (int k = 0; k < 3; ++k) {
      if (layout.neighbour[i][k] <= i) continue;
      total_geo += layout.geo[i][k];
      total_weight += layout.weight[i][k];
    }
  }
  const double geo_quantum = QuantumFor(total_geo);
  const double weight_quantum = QuantumFor(total_weight);
  auto quantize_range = [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        if (layout.neighbour[i][k] <= i) continue;
        layout.geo[i][k] = Quantize(layout.geo[i][k], geo_quantum);
        // Positive weights make every face's Lloyd predecessor strictly
        // nearer to its centre (see Lloyd); a zero weight needs coincident
        // centroids.
        layout.weight[i][k] =
            std::max(Quantize(layout.weight[i][k], weight_quantum), weight_quantum);
      }
    }
  };
  if (absl::Status s = ParallelFor(num_faces, cancel_only, Stage::kSuperfacets, quantize_range, 1);
      !s.ok()) {
    return s;
  }
  auto mirror_range = [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        const int32_t j = layout.neighbour[i][k];
        if (j < 0 || j > i) continue;
        // Any arc between the two faces has the same length and weight.
        for (int back = 0; back < 3; ++back) {
          if (layout.neighbour[j][back] != i) continue;
          layout.geo[i][k] = layout.geo[j][back];
          layout.weight[i][k] = layout.weight[j][back];
          break;
        }
      }
    }
  };
  if (absl::Status s = ParallelFor(num_faces, cancel_only, Stage::kSuperfacets, mirror_range, 1);
      !s.ok()) {
    return s;
  }
  return layout;
}

// Seeding order: the farther face first, ties to the lower input face.
struct PickKey {
  double distance = 0;
  int32_t input_face = 0;
};
bool Before(const PickKey& a, const PickKey& b) {
  return a.distance > b.distance || (a.distance == b.distance && a.input_face < b.input_face);
}

// RegionSampler is farthest-point sampling inside one stage-1 region
// (internal faces [begin, end)). distance[] is the geodesic distance to the
// region's nearest seed so far; a new seed grows by a Dijkstra that stops
// where it no longer shortens distance[], so all seeds together cost about
// #faces * ln(#seeds) steps. The farthest face is kept by a tournament tree
// over blocks of kBlock consecutive faces; a new seed rescans the blocks it
// reached. owner[] is the seed number (0 for the region's first seed, k for
// the k-th pick) whose distance each face has.
class RegionSampler {
 public:
  RegionSampler(const Layout& layout, int32_t region, std::vector<double>& distance,
                std::vector<int32_t>& owner)
      : layout_(layout),
        begin_(layout.region_begin[region]),
        end_(layout.region_begin[region + 1]),
        distance_(distance),
        owner_(owner) {
    const int32_t num_blocks = (end_ - begin_ + kBlock - 1) / kBlock;
    while (leaves_ < num_blocks) leaves_ *= 2;
    tree_.assign(2 * leaves_, -1);
    marked_.assign(2 * leaves_, 0);
    for (int32_t i = begin_; i < end_; ++i) distance_[i] = kInfinity;
    // The first seed is the region's lowest input face, first in the layout.
    Grow(begin_, 0);
  }

  // Next is the face the next pick takes, or -1 when every face is at
  // distance 0.
  int32_t Next() const {
    const int32_t f = tree_[1];
    return f >= 0 && distance_[f] > 0 ? f : -1;
  }
  PickKey KeyOf(int32_t f) const { return {distance_[f], layout_.input_face[f]}; }

  // PickWhile picks up to max_picks faces while the next one comes Before
  // `bound`; it stops early, resumable, once `context` is cancelled.
  void PickWhile(const PickKey& bound, int64_t max_picks, const RunContext& context) {
    for (int64_t n = 0; n < max_picks; ++n) {
      const int32_t f = Next();
      if (f < 0 || !Before(KeyOf(f), bound)) return;
      // Every pick: an early pick's Dijkstra covers much of its region, so
      // 256 of them can take longer than a cancelled job may keep running.
      if (Cancelled(context)) return;
      picks_.push_back({KeyOf(f), f});
      Grow(f, static_cast<int32_t>(picks_.size()));
    }
  }

  struct Pick {
    PickKey key;
    int32_t face;  // internal
  };
  const std::vector<Pick>& picks() const { return picks_; }

 private:
  static constexpr int32_t kBlock = 64;

  bool Better(int32_t i, int32_t j) const {
    if (i < 0 || j < 0) return j < 0 && i >= 0;
    return distance_[i] > distance_[j] ||
           (distance_[i] == distance_[j] && layout_.InputBefore(i, j));
  }

  void Reached(int32_t f, double d, int32_t seed_number) {
    distance_[f] = d;
    owner_[f] = seed_number;
    const int32_t node = leaves_ + (f - begin_) / kBlock;
    if (!marked_[node]) {
      marked_[node] = 1;
      dirty_.push_back(node);
    }
  }

  void Grow(int32_t seed, int32_t seed_number) {
    Reached(seed, 0, seed_number);
    heap_.clear();
    heap_.Push(0, seed);
    while (!heap_.empty()) {
      const auto [d, f] = heap_.Pop();
      if (d > distance_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t g = layout_.neighbour[f][k];
        if (g < begin_ || g >= end_) continue;  // no arc, or another region
        const double nd = d + layout_.geo[f][k];
        if (nd < distance_[g]) {
          Reached(g, nd, seed_number);
          heap_.Push(nd, g);
        }
      }
    }
    // Rescan the reached blocks, then recompute the tree level by level
    // (every leaf is at the same depth).
    for (int32_t node : dirty_) {
      const int32_t first = begin_ + (node - leaves_) * kBlock;
      const int32_t last = std::min(end_, first + kBlock);
      int32_t best = -1;
      for (int32_t i = first; i < last; ++i) {
        if (Better(i, best)) best = i;
      }
      tree_[node] = best;
      marked_[node] = 0;
    }
    while (!dirty_.empty()) {
      parents_.clear();
      for (int32_t node : dirty_) {
        const int32_t parent = node / 2;
        if (parent == 0 || marked_[parent]) continue;
        marked_[parent] = 1;
        parents_.push_back(parent);
      }
      for (int32_t node : parents_) {
        marked_[node] = 0;
        tree_[node] = Better(tree_[2 * node], tree_[2 * node + 1]) ? tree_[2 * node]
                                                                   : tree_[2 * node + 1];
      }
      dirty_.swap(parents_);
    }
  }

  const Layout& layout_;
  const int32_t begin_, end_;
  std::vector<double>& distance_;
  std::vector<int32_t>& owner_;
  int32_t leaves_ = 1;
  std::vector<int32_t> tree_;     // heap-ordered nodes: best face below, or -1
  std::vector<uint8_t> marked_;   // node is in dirty_ / parents_
  std::vector<int32_t> dirty_, parents_;
  MinHeap heap_;
  std::vector<Pick> picks_;
};

struct Seeding {
  std::vector<int32_t> seeds;  // internal faces, in superfacet order
  // Per internal face: the seed whose geodesic cell holds it, or -1 (the
  // cell of a pick that was not kept).
  std::vector<int32_t> cell;
};

// PlaceSeeds is the farthest-point sampling of the header, region by region
// in parallel: the regions' distances are independent and each region picks
// in strictly decreasing key order, so the global sequence is the merge of
// the regions' sequences by key, and the kept picks are the best keys. The
// first round gives each region its area share of the picks. Later rounds
// share out a shortfall, or, once there are enough picks, let every region
// whose next pick beats the last kept key pick on up to it (after which no
// region's next pick beats the new last kept key).
absl::StatusOr<Seeding> PlaceSeeds(const Layout& layout, int64_t target,
                                   const RunContext& context) {
  RunContext cancel_only;
  cancel_only.cancel = context.cancel;
  const int32_t num_regions = layout.num_regions();
  const int32_t num_faces = static_cast<int32_t>(layout.input_face.size());
  const int64_t wanted = target - num_regions;  // picks beyond the first seeds
  std::vector<double> distance(num_faces);
  std::vector<int32_t> owner(num_faces);
  std::vector<std::unique_ptr<RegionSampler>> samplers(num_regions);
  std::vector<double> region_area(num_regions, 0.0);
  for (int32_t r = 0; r < num_regions; ++r) {
    for (int32_t i = layout.region_begin[r]; i < layout.region_begin[r + 1]; ++i) {
      region_area[r] += layout.area[i];
    }
  }
  // quota[r]: picks region r may make in the next round.
  std::vector<int64_t> quota(num_regions, 0);
  auto share_out = [&](int64_t picks, const std::function<bool(int32_t)>& eligible) {
    double eligible_area = 0;
    for (int32_t r = 0; r < num_regions; ++r) eligible_area += eligible(r) ? region_area[r] : 0;
    for (int32_t r = 0; r < num_regions; ++r) {
      quota[r] = !eligible(r)        ? 0
                 : eligible_area > 0 ? static_cast<int64_t>(
                                           std::ceil(picks * (region_area[r] / eligible_area)))
                                     : picks;
    }
  };
  if (wanted > 0) share_out(wanted, [](int32_t) { return true; });
  PickKey bound{-1, 0};  // comes after every pick (picks have distance > 0)
  for (int round = 0;; ++round) {
    auto run_region = [&](int32_t r) {
      if (!samplers[r]) samplers[r] = std::make_unique<RegionSampler>(layout, r, distance, owner);
      if (quota[r] > 0) samplers[r]->PickWhile(bound, quota[r], cancel_only);
    };
    if (absl::Status s = ForEachRegion(layout, cancel_only, run_region); !s.ok()) return s;
    if (absl::Status s = context.Check(Stage::kSuperfacets); !s.ok()) return s;
    std::vector<PickKey> keys;
    for (const auto& sampler : samplers) {
      for (const RegionSampler::Pick& pick : sampler->picks()) keys.push_back(pick.key);
    }
    const int64_t picked = static_cast<int64_t>(keys.size());
    context.Report(Stage::kSuperfacets,
                   wanted > 0 ? 0.2 * std::min(1.0, static_cast<double>(picked) / wanted) : 0.2,
                   absl::StrCat("seeding round ", round, ": ", num_regions + picked, "/", target));
    if (picked >= wanted) {
      if (wanted == 0) break;
      std::nth_element(keys.begin(), keys.begin() + (wanted - 1), keys.end(), Before);
      bound = keys[wanted - 1];
      for (int32_t r = 0; r < num_regions; ++r) {
        const int32_t next = samplers[r]->Next();
        quota[r] = next >= 0 && Before(samplers[r]->KeyOf(next), bound)
                       ? std::numeric_limits<int64_t>::max()
                       : 0;
      }
    } else {
      share_out(wanted - picked, [&](int32_t r) { return samplers[r]->Next() >= 0; });
    }
    if (std::all_of(quota.begin(), quota.end(), [](int64_t q) { return q == 0; })) break;
  }

  // The kept picks, merged: the `wanted` best keys (all, when fewer).
  struct Kept {
    PickKey key;
    int32_t region, number;  // number: 1-based pick number in its region
  };
  std::vector<Kept> kept;
  for (int32_t r = 0; r < num_regions; ++r) {
    const auto& picks = samplers[r]->picks();
    for (size_t k = 0; k < picks.size(); ++k) {
      kept.push_back({picks[k].key, r, static_cast<int32_t>(k + 1)});
    }
  }
  std::sort(kept.begin(), kept.end(),
            [](const Kept& a, const Kept& b) { return Before(a.key, b.key); });
  if (static_cast<int64_t>(kept.size()) > wanted) kept.resize(wanted);

  // Superfacet ids: the regions' first seeds in region order (the order of
  // their lowest faces), then the kept picks in pick order.
  Seeding out;
  std::vector<std::vector<int32_t>> seed_id(num_regions);  // by seed number
  for (int32_t r = 0; r < num_regions; ++r) {
    seed_id[r].assign(samplers[r]->picks().size() + 1, -1);
    seed_id[r][0] = r;
    out.seeds.push_back(layout.region_begin[r]);
  }
  for (const Kept& k : kept) {
    seed_id[k.region][k.number] = static_cast<int32_t>(out.seeds.size());
    out.seeds.push_back(samplers[k.region]->picks()[k.number - 1].face);
  }
  out.cell.resize(num_faces);
  auto cell_region = [&](int32_t r) {
    for (int32_t i = layout.region_begin[r]; i < layout.region_begin[r + 1]; ++i) {
      out.cell[i] = seed_id[r][owner[i]];
    }
  };
  if (absl::Status s = ForEachRegion(layout, cancel_only, cell_region); !s.ok()) return s;
  return out;
}

// Lloyd's reassignment step is a multi-source Dijkstra from the centres
// with the eq. 4 weights, where on a tie a face keeps the centre whose wave
// reached it first (the heap pops (distance, input face) in order). With
// exact, positive arc weights that outcome depends only on the distances:
// every face other than a centre takes the superfacet of its predecessor,
// the neighbour j with distance[j] + w == distance[f] that comes first in
// (distance, input face) order. Lloyd computes it in steps that keep the
// waves local and mostly parallel:
//  1. Each centre's Dijkstra restricted to its current cell (which holds
//     it), in parallel: an upper bound on every distance. A centre that did
//     not move keeps its distances from the last step, which are exactly
//     that (each face's shortest path ran inside its superfacet).
//  2. A global Dijkstra from the faces next to the regrown cells where a
//     neighbour offers a shorter path; usually a thin band.
//  3. Predecessors of the faces whose distances (or neighbours') changed,
//     in parallel, then superfacets along the predecessor forest.
// The centre step sums each changed superfacet's area-weighted centroids in
// input face order, so that it does not depend on the layout either.
class Lloyd {
 public:
  // `cell` (internal order) and `centre` are the seeds' cells and faces;
  // every centre lies in its own cell.
  Lloyd(const Layout& layout, const RunContext& context, std::vector<int32_t> cell,
        std::vector<int32_t> centre)
      : layout_(layout),
        num_faces_(static_cast<int32_t>(layout.input_face.size())),
        cell_(std::move(cell)),
        centre_(std::move(centre)) {
    cancel_only_.cancel = context.cancel;
    distance_.assign(num_faces_, kInfinity);
    predecessor_.assign(num_faces_, -1);
    touched_.assign(num_faces_, 0);
    BucketCells();
    regrow_.resize(centre_.size());
    for (size_t s = 0; s < centre_.size(); ++s) regrow_[s] = static_cast<int32_t>(s);
  }

  int32_t count() const { return static_cast<int32_t>(centre_.size()); }
  // The superfacets of the last Update (the seeds' cells before the first).
  const std::vector<int32_t>& cell() const { return cell_; }

  // Reassign sets assignment (internal order) to the nearest centre's
  // superfacet, or -1 for faces no centre reaches.
  absl::Status Reassign(std::vector<int32_t>& assignment) {
    if (absl::Status s = GrowInCells(); !s.ok()) return s;
    if (absl::Status s = SettleDistances(); !s.ok()) return s;
    if (absl::Status s = UpdatePredecessors(); !s.ok()) return s;
    assignment.assign(num_faces_, -1);
    for (int32_t s = 0; s < count(); ++s) assignment[centre_[s]] = s;
    for (int32_t i = 0; i < num_faces_; ++i) {
      if (assignment[i] >= 0 || distance_[i] == kInfinity) continue;
      chain_.clear();
      int32_t j = i;
      while (j >= 0 && assignment[j] < 0) {
        chain_.push_back(j);
        j = predecessor_[j];
      }
      if (j < 0) continue;  // not reached: every finite distance has a predecessor
      for (int32_t f : chain_) assignment[f] = assignment[j];
    }
    regrow_.clear();
    return absl::OkStatus();
  }

  // AddSuperfacet makes face i (which no centre reached) the centre of a new
  // superfacet and returns its id.
  int32_t AddSuperfacet(int32_t i) {
    regrow_.push_back(count());
    centre_.push_back(i);
    return count() - 1;
  }

  // Update makes `assignment` the cells and moves the centre of every
  // superfacet flagged in `changed` (the others keep their faces, so their
  // means) to its face nearest to the area-weighted mean of its centroids
  // (ties: the lower input face).
  absl::Status Update(const std::vector<int32_t>& assignment, const std::vector<uint8_t>& changed) {
    cell_ = assignment;
    BucketCells();
    std::vector<int32_t> moving;
    for (int32_t s = 0; s < count(); ++s) {
      if (changed[s]) moving.push_back(s);
    }
    std::vector<int32_t> old_centre(moving.size());
    for (size_t k = 0; k < moving.size(); ++k) old_centre[k] = centre_[moving[k]];
    const double diameter2 = layout_.diameter * layout_.diameter;
    auto move_range = [&](int64_t begin, int64_t end) {
      for (int64_t k = begin; k < end; ++k) {
        const int32_t s = moving[k];
        const int32_t* first = bucket_.data() + bucket_begin_[s];
        const int32_t* last = bucket_.data() + bucket_begin_[s + 1];
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        double weight_sum = 0;
        for (const int32_t* i = first; i != last; ++i) {
          mean += layout_.area[*i] * layout_.centroid[*i];
          weight_sum += layout_.area[*i];
        }
        double best = kInfinity;
        for (const int32_t* i = first; i != last; ++i) {
          const Eigen::Vector3d m = weight_sum > 0 ? Eigen::Vector3d(mean / weight_sum)
                                                   : layout_.centroid[centre_[s]];
          const double d2 = Quantize((layout_.centroid[*i] - m).squaredNorm() / diameter2);
          if (d2 < best) {
            best = d2;
            centre_[s] = *i;
          }
        }
      }
    };
    if (absl::Status s = ParallelFor(static_cast<int64_t>(moving.size()), cancel_only_,
                                     Stage::kSuperfacets, move_range, 1);
        !s.ok()) {
      return s;
    }
    for (size_t k = 0; k < moving.size(); ++k) {
      if (centre_[moving[k]] != old_centre[k]) regrow_.push_back(moving[k]);
    }
    return absl::OkStatus();
  }

 private:
  // BucketCells groups the faces by cell, each group in input face order.
  void BucketCells() {
    bucket_begin_.assign(count() + 1, 0);
    for (int32_t s : cell_) {
      if (s >= 0) ++bucket_begin_[s + 1];
    }
    for (int32_t s = 0; s < count(); ++s) bucket_begin_[s + 1] += bucket_begin_[s];
    fill_.assign(bucket_begin_.begin(), bucket_begin_.end() - 1);
    bucket_.resize(bucket_begin_.back());
    for (int32_t f = 0; f < num_faces_; ++f) {
      const int32_t i = layout_.internal[f];
      if (cell_[i] >= 0) bucket_[fill_[cell_[i]]++] = i;
    }
  }

  void Touch(int32_t i) {
    if (!touched_[i]) {
      touched_[i] = 1;
      touched_list_.push_back(i);
    }
  }

  // GrowInCells: step 1 for the superfacets in regrow_.
  absl::Status GrowInCells() {
    auto grow_range = [&](int64_t begin, int64_t end) {
      MinHeap heap;
      for (int64_t k = begin; k < end; ++k) {
        if (Cancelled(cancel_only_)) return;
        const int32_t s = regrow_[k];
        for (int32_t b = bucket_begin_[s]; b < bucket_begin_[s + 1]; ++b) {
          distance_[bucket_[b]] = kInfinity;
        }
        distance_[centre_[s]] = 0;
        heap.Push(0, centre_[s]);
        while (!heap.empty()) {
          const auto [d, f] = heap.Pop();
          if (d > distance_[f]) continue;
          for (int k = 0; k < 3; ++k) {
            const int32_t g = layout_.neighbour[f][k];
            if (g < 0 || cell_[g] != s) continue;
            const double nd = d + layout_.weight[f][k];
            if (nd < distance_[g]) {
              distance_[g] = nd;
              heap.Push(nd, g);
            }
          }
        }
      }
    };
    return ParallelFor(static_cast<int64_t>(regrow_.size()), cancel_only_, Stage::kSuperfacets,
                       grow_range, 1);
  }

  // Lowers distance_[i] to d and queues it.
  void Lower(int32_t i, double d) {
    distance_[i] = d;
    heap_.Push(d, i);
    Touch(i);
  }

  // SettleDistances: step 2. Arcs between cells that were not regrown
  // already satisfy distance[g] <= distance[f] + w (the last step ended at
  // the shortest distances), so only the regrown cells' arcs can be
  // violated; every label is a real path's length, so the Dijkstra from the
  // violated arcs ends at the shortest distances.
  absl::Status SettleDistances() {
    heap_.clear();
    for (int32_t s : regrow_) {
      for (int32_t b = bucket_begin_[s]; b < bucket_begin_[s + 1]; ++b) {
        const int32_t i = bucket_[b];
        Touch(i);
        for (int k = 0; k < 3; ++k) {
          const int32_t j = layout_.neighbour[i][k];
          if (j < 0) continue;
          const double w = layout_.weight[i][k];
          if (distance_[i] + w < distance_[j]) Lower(j, distance_[i] + w);
          if (distance_[j] + w < distance_[i]) Lower(i, distance_[j] + w);
        }
      }
    }
    int64_t steps = 0;
    while (!heap_.empty()) {
      if (++steps % 65536 == 0 && Cancelled(cancel_only_)) break;
      const auto [d, f] = heap_.Pop();
      if (d > distance_[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t g = layout_.neighbour[f][k];
        if (g >= 0 && d + layout_.weight[f][k] < distance_[g]) Lower(g, d + layout_.weight[f][k]);
      }
    }
    return cancel_only_.Check(Stage::kSuperfacets);
  }

  // (distance, input face) order: the order in which the reference
  // Dijkstra's heap pops faces.
  bool PopsBefore(int32_t i, int32_t j) const {
    return distance_[i] < distance_[j] ||
           (distance_[i] == distance_[j] && layout_.InputBefore(i, j));
  }

  // UpdatePredecessors: step 3 for the faces whose distance or whose
  // neighbour's distance changed. The predecessor is the neighbour that
  // set the face's distance first; as weights are positive it is strictly
  // nearer, so the predecessors form a forest rooted at the centres.
  absl::Status UpdatePredecessors() {
    const size_t num_touched = touched_list_.size();
    for (size_t t = 0; t < num_touched; ++t) {
      for (int32_t j : layout_.neighbour[touched_list_[t]]) {
        if (j >= 0) Touch(j);
      }
    }
    auto predecessor_range = [&](int64_t begin, int64_t end) {
      for (int64_t t = begin; t < end; ++t) {
        const int32_t i = touched_list_[t];
        int32_t best = -1;
        for (int k = 0; k < 3; ++k) {
          const int32_t j = layout_.neighbour[i][k];
          if (j < 0 || distance_[j] + layout_.weight[i][k] != distance_[i] ||
              !(distance_[j] < distance_[i])) {
            continue;
          }
          if (best < 0 || PopsBefore(j, best)) best = j;
        }
        predecessor_[i] = best;
        touched_[i] = 0;
      }
    };
    absl::Status status = ParallelFor(static_cast<int64_t>(touched_list_.size()), cancel_only_,
                                      Stage::kSuperfacets, predecessor_range, 1);
    touched_list_.clear();
    return status;
  }

  const Layout& layout_;
  const int32_t num_faces_;
  RunContext cancel_only_;
  std::vector<int32_t> cell_, centre_;
  std::vector<int32_t> bucket_begin_, bucket_, fill_;  // faces by cell
  std::vector<int32_t> regrow_;  // superfacets whose distances are out of date
  std::vector<double> distance_;
  std::vector<int32_t> predecessor_, chain_;
  std::vector<uint8_t> touched_;  // in touched_list_
  std::vector<int32_t> touched_list_;
  MinHeap heap_;
};

}  // namespace

absl::Status ValidateSuperfacetOptions(const SuperfacetOptions& o) {
  if (!(o.lambda >= 1) || !std::isfinite(o.lambda)) {
    return absl::InvalidArgumentError(absl::StrCat("superfacets.lambda must be >= 1, got ", o.lambda));
  }
  if (!(o.alpha >= 0) || !std::isfinite(o.alpha)) {
    return absl::InvalidArgumentError(absl::StrCat("superfacets.alpha must be >= 0, got ", o.alpha));
  }
  if (!(o.eps_same >= 0) || !(o.eps_different >= 0) || !std::isfinite(o.eps_same) ||
      !std::isfinite(o.eps_different)) {
    return absl::InvalidArgumentError("superfacets.eps_same and eps_different must be >= 0");
  }
  if (o.max_iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("superfacets.max_iterations must be >= 0, got ", o.max_iterations));
  }
  if (!(o.converged_fraction >= 0 && o.converged_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "superfacets.converged_fraction must be in [0, 1), got ", o.converged_fraction));
  }
  return absl::OkStatus();
}

absl::StatusOr<Superfacets> BuildSuperfacets(const Mesh& mesh, const FaceGraph& graph,
                                             const std::vector<InitialClass>& face_class,
                                             const SuperfacetOptions& options,
                                             const RunContext& context) {
  if (absl::Status status = ValidateSuperfacetOptions(options); !status.ok()) return status;
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  Superfacets out;
  if (num_faces == 0) return out;
  RunContext cancel_only;
  cancel_only.cancel = context.cancel;

  absl::StatusOr<Layout> layout_or = BuildLayout(mesh, graph, face_class, options, cancel_only);
  if (!layout_or.ok()) return layout_or.status();
  const Layout& layout = *layout_or;
  const int64_t target = std::max<int64_t>(
      layout.num_regions(), std::llround(static_cast<double>(num_faces) / options.lambda));
  absl::StatusOr<Seeding> seeding = PlaceSeeds(layout, target, context);
  if (!seeding.ok()) return seeding.status();
  out.count = static_cast<int32_t>(seeding->seeds.size());
  context.Report(Stage::kSuperfacets, 0.2, absl::StrCat(out.count, " seeds"));

  // Lloyd iterations, in internal face order.
  Lloyd lloyd(layout, context, std::move(seeding->cell), std::move(seeding->seeds));
  std::vector<int32_t> assignment;
  for (int iteration = 0; iteration <= options.max_iterations; ++iteration) {
    if (absl::Status status = context.Check(Stage::kSuperfacets); !status.ok()) return status;
    if (absl::Status status = lloyd.Reassign(assignment); !status.ok()) return status;
    const std::vector<int32_t>& previous = lloyd.cell();
    // Faces no centre reaches (cut off by non-manifold edges from every
    // seed) keep their previous superfacet, or become their own, in input
    // face order.
    const bool first = iteration == 0;
    if (std::find(assignment.begin(), assignment.end(), -1) != assignment.end()) {
      for (int32_t f = 0; f < num_faces; ++f) {
        const int32_t i = layout.internal[f];
        if (assignment[i] >= 0) continue;
        assignment[i] = !first && previous[i] >= 0 ? previous[i] : lloyd.AddSuperfacet(i);
      }
    }
    out.count = lloyd.count();
    // Superfacets that gained or lost faces; before the first iteration
    // every centre is a seed, not a mean.
    std::vector<uint8_t> changed_superfacet(out.count, first);
    int64_t changed = 0;
    for (int32_t i = 0; i < num_faces; ++i) {
      if (!first && assignment[i] == previous[i]) continue;
      ++changed;
      changed_superfacet[assignment[i]] = 1;
      if (previous[i] >= 0) changed_superfacet[previous[i]] = 1;
    }
    out.iterations = iteration;
    context.Report(Stage::kSuperfacets,
                   0.2 + 0.8 * (iteration + 1) / (options.max_iterations + 2.0),
                   absl::StrCat("iteration ", iteration, ": ", changed, " faces moved"));
    if (iteration > 0 && changed <= options.converged_fraction * num_faces) {
      out.converged = true;
      break;
    }
    if (iteration == options.max_iterations) break;
    if (absl::Status status = lloyd.Update(assignment, changed_superfacet); !status.ok()) {
      return status;
    }
  }
  out.face_superfacet.resize(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) out.face_superfacet[f] = assignment[layout.internal[f]];
  return out;
}

}  // namespace blendseg
