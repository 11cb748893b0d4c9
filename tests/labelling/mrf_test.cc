// Alpha-expansion Potts solver against brute force on small problems, and
// its block-bounded moves against the whole-graph ones.
#include "labelling/mrf.h"

#include <chrono>
#include <limits>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

PottsProblem RandomProblem(int nodes, int labels, std::mt19937* rng) {
  std::uniform_real_distribution<double> cost(0.0, 1.0);
  PottsProblem p;
  p.num_nodes = nodes;
  p.num_labels = labels;
  for (int i = 0; i < nodes * labels; ++i) p.unary.push_back(cost(*rng));
  // A 2 x (nodes/2) grid plus a few random chords.
  const int width = nodes / 2;
  for (int i = 0; i < nodes; ++i) {
    if ((i + 1) % width != 0 && i + 1 < nodes) p.edges.push_back({i, i + 1});
    if (i + width < nodes) p.edges.push_back({i, i + width});
  }
  p.edges.push_back({0, nodes - 1});
  for (size_t e = 0; e < p.edges.size(); ++e) p.edge_weights.push_back(0.6 * cost(*rng));
  return p;
}

// A width x height 4-connected grid with random unary costs and edge weights
// up to `smoothing`.
PottsProblem GridProblem(int width, int height, int labels, double smoothing, std::mt19937* rng) {
  std::uniform_real_distribution<double> cost(0.0, 1.0);
  PottsProblem p;
  p.num_nodes = width * height;
  p.num_labels = labels;
  for (int i = 0; i < p.num_nodes * labels; ++i) p.unary.push_back(cost(*rng));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int i = y * width + x;
      if (x + 1 < width) p.edges.push_back({i, i + 1});
      if (y + 1 < height) p.edges.push_back({i, i + width});
    }
  }
  for (size_t e = 0; e < p.edges.size(); ++e) p.edge_weights.push_back(smoothing * cost(*rng));
  return p;
}

// RegionProblem: a grid cut into regions (vertical bands of random widths
// and a disc) that each have a true label, as a mesh has surfaces. Each
// node's costs prefer the true label with noise, so that about a third of
// the nodes prefer another label alone; edges are strong inside a region and
// weak across region borders.
PottsProblem RegionProblem(int width, int height, int labels, std::mt19937* rng) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::vector<int> region(width * height);
  std::vector<int> band_of_column(width);
  for (int x = 0, band = 0; x < width; ++band) {
    const int band_width = 3 + static_cast<int>(uniform(*rng) * 10);
    for (int k = 0; k < band_width && x < width; ++k) band_of_column[x++] = band;
  }
  const double cx = width * uniform(*rng), cy = height * uniform(*rng);
  const double radius = 0.25 * std::min(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const bool in_disc = (x - cx) * (x - cx) + (y - cy) * (y - cy) < radius * radius;
      region[y * width + x] = in_disc ? -1 : band_of_column[x];
    }
  }
  std::vector<int> region_label(width + 1);
  for (int& l : region_label) l = static_cast<int>(uniform(*rng) * labels);
  PottsProblem p;
  p.num_nodes = width * height;
  p.num_labels = labels;
  for (int i = 0; i < p.num_nodes; ++i) {
    const int truth = region_label[region[i] + 1];
    for (int l = 0; l < labels; ++l) {
      p.unary.push_back((l == truth ? 0.3 : 0.6) + 0.4 * (uniform(*rng) - 0.5));
    }
  }
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int i = y * width + x;
      for (int j : {x + 1 < width ? i + 1 : -1, y + 1 < height ? i + width : -1}) {
        if (j < 0) continue;
        p.edges.push_back({i, j});
        p.edge_weights.push_back(region[i] == region[j] ? 0.4 + 0.4 * uniform(*rng)
                                                        : 0.1 * uniform(*rng));
      }
    }
  }
  return p;
}

std::vector<int32_t> UnaryMinimum(const PottsProblem& p) {
  std::vector<int32_t> labels(p.num_nodes, 0);
  for (int32_t i = 0; i < p.num_nodes; ++i) {
    for (int32_t l = 1; l < p.num_labels; ++l) {
      if (p.unary[i * p.num_labels + l] < p.unary[i * p.num_labels + labels[i]]) labels[i] = l;
    }
  }
  return labels;
}

PottsSolverOptions CutBound(int32_t max_nodes_per_cut) {
  PottsSolverOptions options;
  options.max_nodes_per_cut = max_nodes_per_cut;
  return options;
}

double BruteForceMinimum(const PottsProblem& p) {
  std::vector<int32_t> labels(p.num_nodes, 0);
  double best = std::numeric_limits<double>::max();
  while (true) {
    best = std::min(best, PottsEnergy(p, labels));
    int i = 0;
    while (i < p.num_nodes && ++labels[i] == p.num_labels) labels[i++] = 0;
    if (i == p.num_nodes) break;
  }
  return best;
}

TEST(MrfTest, TwoLabelProblemsReachTheExactOptimum) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = RandomProblem(12, 2, &rng);
    auto solution = SolvePotts(p);
    ASSERT_THAT(solution, IsOk());
    EXPECT_NEAR(PottsEnergy(p, solution->labels), BruteForceMinimum(p), 1e-7);
  }
}

TEST(MrfTest, ThreeLabelProblemsStayWithinTheExpansionBound) {
  std::mt19937 rng(11);
  int exact = 0;
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = RandomProblem(10, 3, &rng);
    auto solution = SolvePotts(p);
    ASSERT_THAT(solution, IsOk());
    const double optimum = BruteForceMinimum(p);
    const double energy = PottsEnergy(p, solution->labels);
    EXPECT_LE(energy, 2 * optimum + 1e-7);
    EXPECT_NEAR(energy, solution->energy, 1e-6);
    exact += energy <= optimum + 1e-7;
  }
  // Alpha expansion is exact on almost all small random problems.
  EXPECT_GE(exact, 17);
}

TEST(MrfTest, StrongSmoothingFillsAnIsolatedOutlier) {
  // A chain of 9 nodes that all prefer label 1 except the middle one, which
  // prefers 2 mildly; strong edges make the optimum all-1 (energy 0.3).
  PottsProblem p;
  p.num_nodes = 9;
  p.num_labels = 3;
  for (int i = 0; i < 9; ++i) {
    if (i == 4) {
      p.unary.insert(p.unary.end(), {1.0, 0.3, 0.0});
    } else {
      p.unary.insert(p.unary.end(), {1.0, 0.0, 1.0});
    }
    if (i + 1 < 9) {
      p.edges.push_back({i, i + 1});
      p.edge_weights.push_back(1.0);
    }
  }
  auto solution = SolvePotts(p);
  ASSERT_THAT(solution, IsOk());
  EXPECT_THAT(solution->labels, ::testing::Each(1));
  EXPECT_NEAR(solution->energy, 0.3, 1e-9);
}

TEST(MrfTest, MalformedProblemsAreInvalidArguments) {
  PottsProblem p;
  p.num_nodes = 2;
  p.num_labels = 2;
  p.unary = {0, 1, 1};
  EXPECT_THAT(SolvePotts(p), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("unary")));
  p.unary = {0, 1, 1, -1};
  EXPECT_THAT(SolvePotts(p), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("negative")));
  p.unary = {0, 1, 1, 0};
  p.edges = {{0, 2}};
  p.edge_weights = {1};
  EXPECT_THAT(SolvePotts(p), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("edge 0")));
}

TEST(MrfTest, CancelledTokenStopsTheSolver) {
  std::mt19937 rng(3);
  const PottsProblem p = RandomProblem(10, 3, &rng);
  CancelToken token;
  token.Cancel();
  EXPECT_THAT(SolvePotts(p, 10, &token),
              StatusIs(absl::StatusCode::kCancelled, HasSubstr("alpha expansion")));
}

TEST(MrfTest, BlockMovesReachTheTwoLabelOptimumOnSmallProblems) {
  // Blocks of 6 nodes on 12-node problems: each move is made in pieces, so
  // the result is only a local optimum (random costs are harder than those
  // of meshes; 17 of these 20 are exact).
  std::mt19937 rng(5);
  int exact = 0;
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = RandomProblem(12, 2, &rng);
    auto solution = SolvePotts(p, CutBound(6));
    ASSERT_THAT(solution, IsOk());
    const double optimum = BruteForceMinimum(p);
    EXPECT_GE(solution->energy, optimum - 1e-7);
    EXPECT_NEAR(solution->energy, PottsEnergy(p, solution->labels), 1e-6);
    exact += solution->energy <= optimum + 1e-7;
  }
  EXPECT_GE(exact, 15);
}

TEST(MrfTest, BlockMovesMatchTheWholeGraphTwoLabelOptimumOnGrids) {
  // 1600 nodes in blocks of at most 150, on problems shaped like a mesh
  // labelling. With two labels the whole-graph expansion is the exact
  // optimum, so block moves can only tie or lose.
  std::mt19937 rng(17);
  int exact = 0;
  for (int trial = 0; trial < 10; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = RegionProblem(40, 40, 2, &rng);
    auto whole = SolvePotts(p, CutBound(0));
    auto blocks = SolvePotts(p, CutBound(150));
    ASSERT_THAT(whole, IsOk());
    ASSERT_THAT(blocks, IsOk());
    EXPECT_LE(whole->cuts, 3);  // the second move is the optimum; then all are settled
    EXPECT_GE(blocks->cuts, 2 * 11);  // at least 11 blocks, 2 labels
    EXPECT_GE(blocks->energy, whole->energy - 1e-7);
    EXPECT_LE(blocks->energy, whole->energy * (1 + 1e-3));
    exact += blocks->energy <= whole->energy + 1e-7;
  }
  EXPECT_EQ(exact, 10);
}

TEST(MrfTest, BlockSolutionsCannotBeImprovedByRelabellingOneNode) {
  // Relabelling one node is an expansion move inside its block, so a
  // converged block solution must be optimal against it; this fails if the
  // terms of the edges that leave a block are wrong.
  std::mt19937 rng(19);
  for (int trial = 0; trial < 6; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = trial % 2 == 0 ? GridProblem(30, 20, 3 + trial % 3, 0.6, &rng)
                                          : RegionProblem(30, 20, 3 + trial % 3, &rng);
    for (int32_t cap : {5, 40}) {
      SCOPED_TRACE(cap);
      auto solution = SolvePotts(p, CutBound(cap));
      ASSERT_THAT(solution, IsOk());
      ASSERT_LT(solution->expansion_rounds, 10);  // converged
      std::vector<int32_t> labels = solution->labels;
      const double energy = PottsEnergy(p, labels);
      for (int32_t i = 0; i < p.num_nodes; ++i) {
        const int32_t own = labels[i];
        for (int32_t l = 0; l < p.num_labels; ++l) {
          labels[i] = l;
          EXPECT_GE(PottsEnergy(p, labels), energy - 1e-7) << "node " << i << " label " << l;
        }
        labels[i] = own;
      }
    }
  }
}

TEST(MrfTest, BlockMovesStayCloseToTheWholeGraphWithMoreLabels) {
  std::mt19937 rng(47);
  for (int trial = 0; trial < 6; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = RegionProblem(60, 40, 3 + trial % 4, &rng);
    auto whole = SolvePotts(p, CutBound(0));
    auto blocks = SolvePotts(p, CutBound(300));
    ASSERT_THAT(whole, IsOk());
    ASSERT_THAT(blocks, IsOk());
    EXPECT_NEAR(blocks->energy, whole->energy, 1e-3 * whole->energy);
  }
}

TEST(MrfTest, SecondPartitionFlipsARegionAcrossABlockBoundary) {
  // A chain of 25 nodes that prefer label 1 strongly, but for nodes 6..13,
  // which prefer 0 by 0.1 each. Relabelling 6..13 to 1 as a whole saves
  // 2 * 0.5 - 8 * 0.1 = 0.2; relabelling a part of it costs more than it
  // saves. With blocks of 10 the first partition ([0, 9], [10, 19],
  // [20, 24]) cuts 6..13 in two; the second ([15, 24], [5, 14], [0, 4])
  // holds it in one block.
  PottsProblem p;
  p.num_nodes = 25;
  p.num_labels = 2;
  for (int i = 0; i < 25; ++i) {
    if (i >= 6 && i <= 13) {
      p.unary.insert(p.unary.end(), {0.0, 0.1});
    } else {
      p.unary.insert(p.unary.end(), {1.0, 0.0});
    }
    if (i + 1 < 25) {
      p.edges.push_back({i, i + 1});
      p.edge_weights.push_back(0.5);
    }
  }
  for (int32_t cap : {0, 10}) {
    SCOPED_TRACE(cap);
    auto solution = SolvePotts(p, CutBound(cap));
    ASSERT_THAT(solution, IsOk());
    EXPECT_THAT(solution->labels, ::testing::Each(1));
    EXPECT_NEAR(solution->energy, 0.8, 1e-7);  // costs are rounded to 2^-30
  }
}

TEST(MrfTest, BlockMovesNeverRaiseTheEnergyOfTheUnaryMinimum) {
  std::mt19937 rng(23);
  for (int trial = 0; trial < 10; ++trial) {
    SCOPED_TRACE(trial);
    const PottsProblem p = GridProblem(30, 20, 2 + trial % 4, 0.6, &rng);
    const double start = PottsEnergy(p, UnaryMinimum(p));
    for (int32_t cap : {1, 7, 64}) {
      SCOPED_TRACE(cap);
      auto solution = SolvePotts(p, CutBound(cap));
      ASSERT_THAT(solution, IsOk());
      ASSERT_EQ(solution->labels.size(), 600u);
      EXPECT_LT(solution->energy, start);
      EXPECT_NEAR(solution->energy, PottsEnergy(p, solution->labels), 1e-6);
    }
  }
}

TEST(MrfTest, ProblemsWithinTheCapAreSolvedOnTheWholeGraph) {
  std::mt19937 rng(29);
  const PottsProblem p = GridProblem(25, 20, 3, 0.6, &rng);
  auto whole = SolvePotts(p, CutBound(0));
  auto capped = SolvePotts(p, CutBound(500));
  ASSERT_THAT(whole, IsOk());
  ASSERT_THAT(capped, IsOk());
  EXPECT_EQ(capped->labels, whole->labels);
  EXPECT_EQ(capped->cuts, whole->cuts);
  EXPECT_EQ(capped->expansion_rounds, whole->expansion_rounds);
}

TEST(MrfTest, BlockMovesAreDeterministic) {
  std::mt19937 rng(31);
  const PottsProblem p = GridProblem(60, 50, 4, 0.7, &rng);
  auto first = SolvePotts(p, CutBound(200));
  ASSERT_THAT(first, IsOk());
  for (int repeat = 0; repeat < 3; ++repeat) {
    auto again = SolvePotts(p, CutBound(200));
    ASSERT_THAT(again, IsOk());
    EXPECT_EQ(again->labels, first->labels);
    EXPECT_EQ(again->energy, first->energy);
    EXPECT_EQ(again->cuts, first->cuts);
  }
}

TEST(MrfTest, DisconnectedNodesAndZeroWeightsAreCovered) {
  // Isolated nodes, zero-weight edges and components smaller than a block.
  PottsProblem p;
  p.num_nodes = 40;
  p.num_labels = 3;
  std::mt19937 rng(37);
  std::uniform_real_distribution<double> cost(0.0, 1.0);
  for (int i = 0; i < 40 * 3; ++i) p.unary.push_back(cost(rng));
  for (int i = 0; i + 1 < 30; ++i) {
    if (i % 10 == 9) continue;  // components 0..9, 10..19, 20..29; 30..39 isolated
    p.edges.push_back({i, i + 1});
    p.edge_weights.push_back(i % 4 == 0 ? 0.0 : 0.8);
  }
  auto whole = SolvePotts(p, CutBound(0));
  auto blocks = SolvePotts(p, CutBound(6));
  ASSERT_THAT(whole, IsOk());
  ASSERT_THAT(blocks, IsOk());
  // Chains with 3 labels: both reach the optimum of each small component.
  EXPECT_NEAR(blocks->energy, whole->energy, 1e-9);
  for (int i = 30; i < 40; ++i) EXPECT_EQ(blocks->labels[i], UnaryMinimum(p)[i]);
}

TEST(MrfTest, NegativeOptionsAreInvalidArguments) {
  std::mt19937 rng(41);
  const PottsProblem p = RandomProblem(10, 3, &rng);
  EXPECT_THAT(SolvePotts(p, CutBound(-1)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("max_nodes_per_cut")));
  PottsSolverOptions options;
  options.max_rounds = -1;
  EXPECT_THAT(SolvePotts(p, options),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("max_rounds")));
}

TEST(MrfTest, DeadlineStopsTheSolverBetweenBlockCuts) {
  // One pass over 2 labels on 160K nodes in blocks of 1000: two moves of 160
  // cuts each, the second the longer (about 70% of the time). A deadline
  // half-way through the moves must end the solve within about a cut; a
  // solver that checked only between moves would run on to the end.
  std::mt19937 rng(43);
  const PottsProblem p = GridProblem(400, 400, 2, 0.8, &rng);
  PottsSolverOptions options = CutBound(1000);
  using Clock = std::chrono::steady_clock;
  auto timed_solve = [&](int max_rounds) {
    options.max_rounds = max_rounds;
    const auto start = Clock::now();
    auto solution = SolvePotts(p, options);
    EXPECT_THAT(solution, IsOk());
    if (solution.ok()) {
      EXPECT_EQ(solution->cuts, max_rounds == 0 ? 0 : 2 * 160);
    }
    return Clock::now() - start;
  };
  // Timed three times each: the deadline comes from the fastest runs (so
  // that a solve slowed by a loaded machine cannot finish before it: it
  // would have to run twice as fast as its fastest timing), the allowed
  // lateness from the slowest.
  Clock::duration set_up = Clock::duration::max(), moves = Clock::duration::max();
  Clock::duration slowest_moves = Clock::duration::zero();
  for (int i = 0; i < 3; ++i) {
    const Clock::duration this_set_up = timed_solve(0);  // checks, rounding, blocks
    const Clock::duration this_moves = timed_solve(1) - this_set_up;
    set_up = std::min(set_up, this_set_up);
    moves = std::min(moves, this_moves);
    slowest_moves = std::max(slowest_moves, this_moves);
  }

  CancelToken token;
  const auto deadline = Clock::now() + set_up + moves / 2;
  token.SetDeadline(deadline);
  EXPECT_THAT(SolvePotts(p, options, &token),
              StatusIs(absl::StatusCode::kDeadlineExceeded, HasSubstr("alpha expansion")));
  EXPECT_LT(Clock::now() - deadline, slowest_moves / 8);
}

}  // namespace
}  // namespace blendseg
