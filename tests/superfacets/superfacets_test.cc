// Superfacets on the rounded box: count, connectivity, adherence to the
// plane/fillet boundaries, convergence and invariance; the same result as a
// direct implementation of the documented algorithm, for any thread count;
// cancellation.
#include "superfacets/superfacets.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <numeric>
#include <queue>
#include <random>
#include <set>
#include <string>
#include <utility>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include "common/cancel.h"
#include "mesh/part_scale.h"
#include "patches/components.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;

struct Fixture {
  LabelledMesh box;
  FaceGraph graph;
  std::vector<InitialClass> face_class;
};

Fixture MakeFixture(double scale = 1.0, bool rotate = false) {
  RoundedBoxSpec spec;
  spec.size = {100, 60, 40};
  spec.radius = 6;
  spec.edge_length = 1.5;
  Fixture fx;
  fx.box = MakeRoundedBox(spec);
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, -3, 2).normalized()).toRotationMatrix();
  for (Eigen::Vector3d& p : fx.box.mesh.positions) {
    p *= scale;
    if (rotate) p = rotation * p + scale * Eigen::Vector3d(3, 2, 1);
  }
  fx.graph = BuildFaceGraph(fx.box.mesh);
  // The true classes as the stage-1 labels: planes quadric, fillets blend,
  // corners irregular.
  for (int32_t patch : fx.box.face_patch) {
    fx.face_class.push_back(patch < 6 ? InitialClass::kQuadric
                                      : patch < 18 ? InitialClass::kBlend
                                                   : InitialClass::kIrregular);
  }
  return fx;
}

Superfacets Build(const Fixture& fx, const SuperfacetOptions& options = {}) {
  auto result = BuildSuperfacets(fx.box.mesh, fx.graph, fx.face_class, options, RunContext{});
  EXPECT_THAT(result, IsOk());
  return result.ok() ? *std::move(result) : Superfacets{};
}

TEST(SuperfacetsTest, MakesAboutFacesOverLambdaConnectedSuperfacets) {
  const Fixture fx = MakeFixture();
  const Superfacets sf = Build(fx);
  const double expected = fx.box.mesh.faces.size() / 100.0;
  EXPECT_NEAR(sf.count, expected, 0.05 * expected + 26);
  // Each superfacet is one edge-connected piece.
  const Components pieces = LabelComponents(fx.graph, sf.face_superfacet);
  EXPECT_EQ(pieces.count, sf.count);
}

// Area fraction of the superfacets that is of each one's majority class.
double MajorityFraction(const Fixture& fx, const Superfacets& sf) {
  std::vector<std::map<InitialClass, double>> area(sf.count);
  for (size_t f = 0; f < fx.face_class.size(); ++f) {
    area[sf.face_superfacet[f]][fx.face_class[f]] += FaceArea(fx.box.mesh, static_cast<int32_t>(f));
  }
  double majority = 0, total = 0;
  for (const auto& by_class : area) {
    double best = 0, sum = 0;
    for (const auto& [cls, a] : by_class) {
      best = std::max(best, a);
      sum += a;
    }
    majority += best;
    total += sum;
  }
  return majority / total;
}

TEST(SuperfacetsTest, BoundaryTermKeepsSuperfacetsInsideStageOneRegions) {
  const Fixture fx = MakeFixture();
  // The paper's eps1 (0.2 / 1.2 geo/d) only mildly discourages crossing a
  // stage-1 boundary: most of each superfacet is still of one class.
  const double paper = MajorityFraction(fx, Build(fx));
  EXPECT_GT(paper, 0.85);
  // Raising the cross-boundary factor makes superfacets follow the regions.
  SuperfacetOptions strict;
  strict.eps_different = 200;
  const double strict_fraction = MajorityFraction(fx, Build(fx, strict));
  EXPECT_GT(strict_fraction, 0.98);
  EXPECT_GT(strict_fraction, paper);
}

TEST(SuperfacetsTest, LloydIterationsConvergeWithinTheCap) {
  const Fixture fx = MakeFixture();
  SuperfacetOptions options;
  options.max_iterations = 50;
  const Superfacets sf = Build(fx, options);
  EXPECT_TRUE(sf.converged);
  EXPECT_LT(sf.iterations, 50);
}

TEST(SuperfacetsTest, SameSuperfacetsAfterScalingAndRigidMotion) {
  const Superfacets reference = Build(MakeFixture());
  for (double scale : {1e-3, 1e3}) {
    for (bool rotate : {false, true}) {
      SCOPED_TRACE(::testing::Message() << scale << " " << rotate);
      const Superfacets sf = Build(MakeFixture(scale, rotate));
      EXPECT_EQ(sf.face_superfacet, reference.face_superfacet);
    }
  }
}

TEST(SuperfacetsTest, BadOptionsAreInvalidArguments) {
  const Fixture fx = MakeFixture();
  SuperfacetOptions options;
  options.lambda = 0;
  EXPECT_THAT(BuildSuperfacets(fx.box.mesh, fx.graph, fx.face_class, options, RunContext{}),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("lambda")));
}

// DirectSuperfacets is the header's algorithm, written directly: seeding by
// a global lazy max-heap of (distance, -face) with a Dijkstra from every new
// seed, and every Lloyd iteration a multi-source Dijkstra over the whole
// mesh whose heap pops (distance, face) in order.
Superfacets DirectSuperfacets(const Mesh& mesh, const FaceGraph& graph,
                              const std::vector<InitialClass>& face_class,
                              const SuperfacetOptions& options) {
  auto quantize = [](double x) {
    constexpr double kQuantum = 1.0 / 4294967296.0;
    return std::round(x / kQuantum) * kQuantum;
  };
  constexpr double kInf = std::numeric_limits<double>::infinity();
  using Entry = std::pair<double, int32_t>;
  using MinHeap = std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>>;
  const int32_t num_faces = static_cast<int32_t>(mesh.faces.size());
  std::vector<Eigen::Vector3d> centroid(num_faces), normal(num_faces);
  std::vector<double> area(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) {
    centroid[f] = FaceCentroid(mesh, f);
    normal[f] = FaceNormal(mesh, f);
    area[f] = FaceArea(mesh, f);
  }
  const double diameter = PartDiameter(mesh);
  const double mean_edge = ComputeEdgeLengthStats(mesh).mean;
  std::vector<double> geo(graph.arcs.size()), weight(graph.arcs.size());
  for (size_t a = 0; a < graph.arcs.size(); ++a) {
    const int32_t f = graph.arcs[a].f, g = graph.arcs[a].g;
    const double length = (centroid[f] - centroid[g]).norm();
    const double ang = 1.0 - std::clamp(normal[f].dot(normal[g]), -1.0, 1.0);
    const double eps = (face_class[f] == face_class[g] ? options.eps_same : options.eps_different) *
                       length / diameter;
    weight[a] = quantize((length + options.alpha * ang * mean_edge) / diameter + eps);
    geo[a] = quantize(length / diameter);
  }

  std::vector<int32_t> labels(num_faces);
  for (int32_t f = 0; f < num_faces; ++f) labels[f] = static_cast<int32_t>(face_class[f]);
  const Components regions = LabelComponents(graph, labels);
  const int64_t target = std::max<int64_t>(
      regions.count, std::llround(static_cast<double>(num_faces) / options.lambda));
  std::vector<double> seed_distance(num_faces, kInf);
  std::vector<int32_t> seeds;
  std::priority_queue<Entry> farthest;
  MinHeap frontier;
  auto add_seed = [&](int32_t seed) {
    seeds.push_back(seed);
    seed_distance[seed] = 0;
    frontier.push({0.0, seed});
    while (!frontier.empty()) {
      const auto [d, f] = frontier.top();
      frontier.pop();
      if (d > seed_distance[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t a = graph.face_arcs[f][k];
        if (a < 0) continue;
        const int32_t g = graph.Neighbour(f, k);
        if (regions.face_component[g] != regions.face_component[f]) continue;
        if (d + geo[a] < seed_distance[g]) {
          seed_distance[g] = d + geo[a];
          frontier.push({seed_distance[g], g});
          farthest.push({seed_distance[g], -g});
        }
      }
    }
  };
  std::vector<bool> region_seeded(regions.count, false);
  for (int32_t f = 0; f < num_faces; ++f) {
    if (region_seeded[regions.face_component[f]]) continue;
    region_seeded[regions.face_component[f]] = true;
    add_seed(f);
  }
  while (static_cast<int64_t>(seeds.size()) < target && !farthest.empty()) {
    const auto [d, negative_face] = farthest.top();
    farthest.pop();
    if (d == seed_distance[-negative_face] && d > 0) add_seed(-negative_face);
  }

  Superfacets out;
  out.count = static_cast<int32_t>(seeds.size());
  std::vector<int32_t> centre = seeds;
  out.face_superfacet.assign(num_faces, -1);
  for (int iteration = 0; iteration <= options.max_iterations; ++iteration) {
    std::vector<double> distance(num_faces, kInf);
    std::vector<int32_t> assignment(num_faces, -1);
    for (int32_t s = 0; s < out.count; ++s) {
      distance[centre[s]] = 0;
      assignment[centre[s]] = s;
      frontier.push({0.0, centre[s]});
    }
    while (!frontier.empty()) {
      const auto [d, f] = frontier.top();
      frontier.pop();
      if (d > distance[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t a = graph.face_arcs[f][k];
        if (a < 0) continue;
        const int32_t g = graph.Neighbour(f, k);
        if (d + weight[a] < distance[g]) {
          distance[g] = d + weight[a];
          assignment[g] = assignment[f];
          frontier.push({distance[g], g});
        }
      }
    }
    int64_t changed = 0;
    for (int32_t f = 0; f < num_faces; ++f) changed += assignment[f] != out.face_superfacet[f];
    out.face_superfacet = assignment;
    out.iterations = iteration;
    if (iteration > 0 && changed <= options.converged_fraction * num_faces) {
      out.converged = true;
      break;
    }
    if (iteration == options.max_iterations) break;
    std::vector<Eigen::Vector3d> mean(out.count, Eigen::Vector3d::Zero());
    std::vector<double> weight_sum(out.count, 0.0);
    for (int32_t f = 0; f < num_faces; ++f) {
      mean[assignment[f]] += area[f] * centroid[f];
      weight_sum[assignment[f]] += area[f];
    }
    std::vector<double> best(out.count, kInf);
    for (int32_t f = 0; f < num_faces; ++f) {
      const int32_t s = assignment[f];
      const Eigen::Vector3d m = Eigen::Vector3d(mean[s] / weight_sum[s]);
      const double d2 = quantize((centroid[f] - m).squaredNorm() / (diameter * diameter));
      if (d2 < best[s]) {
        best[s] = d2;
        centre[s] = f;
      }
    }
  }
  return out;
}

// The box with its faces in a shuffled order (as meshes from files come)
// and a blotchy stage-1 labelling: classes by 8 mm cells, many regions of
// every size.
Fixture MakeBlotchyFixture() {
  Fixture fx = MakeFixture();
  Mesh& mesh = fx.box.mesh;
  std::vector<size_t> order(mesh.faces.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(7));
  std::vector<Triangle> faces(order.size());
  for (size_t f = 0; f < order.size(); ++f) faces[f] = mesh.faces[order[f]];
  mesh.faces = std::move(faces);
  fx.graph = BuildFaceGraph(mesh);
  fx.face_class.clear();
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3d c = FaceCentroid(mesh, static_cast<int32_t>(f)) / 8.0;
    const uint32_t cell = static_cast<uint32_t>(std::floor(c.x())) * 73856093u ^
                          static_cast<uint32_t>(std::floor(c.y())) * 19349663u ^
                          static_cast<uint32_t>(std::floor(c.z())) * 83492791u;
    fx.face_class.push_back(static_cast<InitialClass>(cell % 3));
  }
  return fx;
}

// A regular grid of one stage-1 class: equal path lengths everywhere, so the
// tie rules decide.
Fixture MakeGridFixture() {
  Fixture fx;
  fx.box.mesh = MakeGridPlane(100, 60);
  fx.graph = BuildFaceGraph(fx.box.mesh);
  fx.face_class.assign(fx.box.mesh.faces.size(), InitialClass::kQuadric);
  return fx;
}

int32_t RegionCount(const Fixture& fx) {
  std::vector<int32_t> labels;
  for (InitialClass c : fx.face_class) labels.push_back(static_cast<int32_t>(c));
  return LabelComponents(fx.graph, labels).count;
}

std::vector<SuperfacetOptions> VariedOptions() {
  std::vector<SuperfacetOptions> all(6);
  all[1].lambda = 20;
  all[2].alpha = 0;
  all[3].eps_different = 200;
  all[4].max_iterations = 0;
  all[5].max_iterations = 3;
  all[5].converged_fraction = 0;
  return all;
}

TEST(SuperfacetsTest, SameAsTheDirectAlgorithm) {
  for (const Fixture& fx : {MakeFixture(), MakeBlotchyFixture(), MakeGridFixture()}) {
    for (const SuperfacetOptions& options : VariedOptions()) {
      SCOPED_TRACE(::testing::Message() << "regions " << RegionCount(fx) << " lambda "
                                        << options.lambda << " alpha " << options.alpha
                                        << " eps_different " << options.eps_different
                                        << " max_iterations " << options.max_iterations);
      const Superfacets direct =
          DirectSuperfacets(fx.box.mesh, fx.graph, fx.face_class, options);
      const Superfacets sf = Build(fx, options);
      EXPECT_EQ(sf.count, direct.count);
      EXPECT_EQ(sf.iterations, direct.iterations);
      EXPECT_EQ(sf.converged, direct.converged);
      EXPECT_EQ(sf.face_superfacet, direct.face_superfacet);
    }
  }
}

TEST(SuperfacetsTest, SameSuperfacetsForAnyThreadCount) {
  const Fixture fx = MakeBlotchyFixture();
  ASSERT_GT(RegionCount(fx), 100);
  SuperfacetOptions options;
  options.lambda = 30;
  std::vector<int32_t> reference;
  for (int threads : {1, 2, 4, 3}) {
    SCOPED_TRACE(::testing::Message() << threads << " threads");
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    tbb::task_arena arena(threads);
    for (int run = 0; run < 2; ++run) {
      Superfacets sf;
      arena.execute([&] { sf = Build(fx, options); });
      if (reference.empty()) reference = sf.face_superfacet;
      EXPECT_EQ(sf.face_superfacet, reference);
    }
  }
}

TEST(SuperfacetsTest, EverySuperfacetIsConnectedForEveryOption) {
  const Fixture fx = MakeBlotchyFixture();
  std::vector<SuperfacetOptions> all = VariedOptions();
  // Path sums this long need a coarser rounding to stay exact.
  all.emplace_back().alpha = 1e12;
  for (const SuperfacetOptions& options : all) {
    const Superfacets sf = Build(fx, options);
    EXPECT_EQ(LabelComponents(fx.graph, sf.face_superfacet).count, sf.count)
        << "lambda " << options.lambda << " alpha " << options.alpha << " max_iterations "
        << options.max_iterations;
  }
}

TEST(SuperfacetsTest, EveryRegionGetsASeedAndLambdaOneGivesEveryFaceItsOwn) {
  const Fixture fx = MakeBlotchyFixture();
  SuperfacetOptions few;
  few.lambda = 1e9;
  few.max_iterations = 0;
  few.eps_different = 1e6;  // cells then never cross a region border
  const Superfacets one_per_region = Build(fx, few);
  EXPECT_EQ(one_per_region.count, RegionCount(fx));
  std::vector<int32_t> labels;
  for (InitialClass c : fx.face_class) labels.push_back(static_cast<int32_t>(c));
  EXPECT_EQ(one_per_region.face_superfacet, LabelComponents(fx.graph, labels).face_component);

  SuperfacetOptions all;
  all.lambda = 1;
  const Superfacets every_face = Build(fx, all);
  ASSERT_EQ(every_face.count, static_cast<int32_t>(fx.box.mesh.faces.size()));
  EXPECT_EQ(std::set<int32_t>(every_face.face_superfacet.begin(), every_face.face_superfacet.end())
                .size(),
            fx.box.mesh.faces.size());
}

// A progress callback that cancels the run at the first message containing
// `when`.
absl::Status RunCancelledAt(const Fixture& fx, const std::string& when) {
  CancelToken token;
  RunContext context;
  context.cancel = &token;
  context.progress = [&](Stage, double, std::string_view message) {
    if (std::string(message).find(when) != std::string::npos) token.Cancel();
  };
  return BuildSuperfacets(fx.box.mesh, fx.graph, fx.face_class, SuperfacetOptions{}, context)
      .status();
}

TEST(SuperfacetsTest, CancelledDuringSeedingOrIterations) {
  const Fixture fx = MakeFixture();
  EXPECT_THAT(RunCancelledAt(fx, "seeding"), StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  EXPECT_THAT(RunCancelledAt(fx, "iteration 1"),
              StatusIs(absl::StatusCode::kCancelled, ::testing::_));
  EXPECT_THAT(RunCancelledAt(fx, "never said"), IsOk());
}

}  // namespace
}  // namespace blendseg
