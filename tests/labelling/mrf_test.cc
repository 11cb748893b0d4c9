// Alpha-expansion Potts solver against brute force on small problems.
#include "labelling/mrf.h"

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

}  // namespace
}  // namespace blendseg
