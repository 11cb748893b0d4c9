// mrf_bench: the stage-1 Potts problem of real meshes solved by whole-graph
// alpha expansion and by block moves of bounded size, side by side.
//
//   mrf_bench [--caps=0,30000] [--repeat=N] [--box=EDGE_LENGTH] mesh.ply...
//
// Per mesh and cap (max_nodes_per_cut): energy and its relative difference
// to the first cap's (by default 0, the whole-graph expansion); the fraction
// of labels that differ from the first cap's, with the confusion matrix when
// some do (rows: the first cap's labels, columns: this cap's); rounds and
// cuts; the longest single max-flow (wall clock and the thread's CPU time)
// and the solver's total time, each the best of --repeat runs (default 3).
// Also the mesh's superfacet count: the stage-3 problem's size. --box adds
// the 50 x 40 x 30 rounded box (radius 6) of tests/server/stage_cancel_test.cc
// at that edge length (0.35: 138K faces).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "curvature/curvature.h"
#include "labelling/initial_labelling.h"
#include "labelling/mrf.h"
#include "mesh/face_graph.h"
#include "mesh/mesh_io.h"
#include "mesh/repair.h"
#include "shapes/shapes.h"
#include "superfacets/superfacets.h"

namespace blendseg {
namespace {

struct Run {
  PottsSolution solution;
  double seconds = 0;
};

// Best of `repeat` runs: noise from other processes only adds time, and the
// cuts are the same in every run.
Run Solve(const PottsProblem& problem, int32_t cap, int repeat) {
  PottsSolverOptions options;
  options.max_nodes_per_cut = cap;
  Run best;
  for (int r = 0; r < repeat; ++r) {
    const auto start = std::chrono::steady_clock::now();
    auto solution = SolvePotts(problem, options);
    const std::chrono::duration<double> elapsed = std::chrono::steady_clock::now() - start;
    if (!solution.ok()) {
      std::fprintf(stderr, "SolvePotts: %s\n", solution.status().ToString().c_str());
      std::exit(1);
    }
    if (r == 0) {
      best.solution = *solution;
      best.seconds = elapsed.count();
    }
    best.seconds = std::min(best.seconds, elapsed.count());
    best.solution.longest_cut_seconds =
        std::min(best.solution.longest_cut_seconds, solution->longest_cut_seconds);
    best.solution.longest_cut_cpu_seconds =
        std::min(best.solution.longest_cut_cpu_seconds, solution->longest_cut_cpu_seconds);
  }
  return best;
}

void Bench(const std::string& name, const Mesh& input, const std::vector<int32_t>& caps,
           int repeat) {
  auto repaired = RepairMesh(input);
  if (!repaired.ok()) {
    std::fprintf(stderr, "%s: %s\n", name.c_str(), repaired.status().ToString().c_str());
    std::exit(1);
  }
  const Mesh& mesh = repaired->mesh;
  const FaceGraph graph = BuildFaceGraph(mesh);
  auto curvature = ComputeFaceCurvature(mesh, graph, CurvatureOptions{}, RunContext{});
  if (!curvature.ok()) std::exit(1);
  const InitialLabellingProblem initial =
      BuildInitialLabellingProblem(mesh, graph, *curvature, InitialLabellingOptions{});
  // The stage-3 problem has one node per superfacet.
  auto labelling = RunInitialLabelling(mesh, graph, *curvature, InitialLabellingOptions{},
                                       RunContext{});
  if (!labelling.ok()) std::exit(1);
  auto superfacets =
      BuildSuperfacets(mesh, graph, labelling->face_class, SuperfacetOptions{}, RunContext{});
  if (!superfacets.ok()) std::exit(1);
  std::printf("%s: %d faces, %zu edges, %d superfacets\n", name.c_str(),
              initial.problem.num_nodes, initial.problem.edges.size(), superfacets->count);
  std::printf("  %8s %14s %10s %9s %6s %6s %10s %10s %9s\n", "cap", "energy", "rel.diff",
              "differ", "rounds", "cuts", "longest_ms", "(cpu)", "total_ms");
  Run reference;
  for (size_t c = 0; c < caps.size(); ++c) {
    const Run run = Solve(initial.problem, caps[c], repeat);
    if (c == 0) reference = run;
    int64_t differ = 0;
    for (size_t i = 0; i < run.solution.labels.size(); ++i) {
      differ += run.solution.labels[i] != reference.solution.labels[i];
    }
    std::printf("  %8d %14.6f %10.2e %9.2e %6d %6lld %10.2f %10.2f %9.1f\n", caps[c],
                run.solution.energy,
                (run.solution.energy - reference.solution.energy) / reference.solution.energy,
                static_cast<double>(differ) / run.solution.labels.size(),
                run.solution.expansion_rounds, static_cast<long long>(run.solution.cuts),
                1e3 * run.solution.longest_cut_seconds, 1e3 * run.solution.longest_cut_cpu_seconds,
                1e3 * run.seconds);
    if (differ > 0) {  // which labels moved: rows cap 0, columns this cap
      const int32_t num_labels = initial.problem.num_labels;
      std::vector<int64_t> confusion(static_cast<size_t>(num_labels) * num_labels, 0);
      for (size_t i = 0; i < run.solution.labels.size(); ++i) {
        ++confusion[reference.solution.labels[i] * num_labels + run.solution.labels[i]];
      }
      for (int32_t l = 0; l < num_labels; ++l) {
        std::printf("  %10s", l == 0 ? "labels:" : "");
        for (int32_t m = 0; m < num_labels; ++m) {
          std::printf(" %9lld", static_cast<long long>(confusion[l * num_labels + m]));
        }
        std::printf("\n");
      }
    }
  }
}

}  // namespace
}  // namespace blendseg

int main(int argc, char** argv) {
  std::vector<int32_t> caps = {0, blendseg::PottsSolverOptions{}.max_nodes_per_cut};
  int repeat = 3;
  double box_edge = 0;
  std::vector<std::string> paths;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg.rfind("--caps=", 0) == 0) {
      caps.clear();  // a cap of 0 is the whole graph
      for (const auto& part : absl::StrSplit(arg.substr(7), ',')) {
        int32_t cap = 0;
        if (!absl::SimpleAtoi(part, &cap) || cap < 0) return 2;
        caps.push_back(cap);
      }
    } else if (arg.rfind("--repeat=", 0) == 0) {
      if (!absl::SimpleAtoi(arg.substr(9), &repeat) || repeat < 1) return 2;
    } else if (arg.rfind("--box=", 0) == 0) {
      if (!absl::SimpleAtod(arg.substr(6), &box_edge) || box_edge <= 0) return 2;
    } else if (arg.rfind("--", 0) == 0) {
      std::fprintf(stderr, "unknown flag %s\n", arg.c_str());
      return 2;
    } else {
      paths.push_back(arg);
    }
  }
  if (paths.empty() && box_edge == 0) {
    std::fprintf(stderr,
                 "usage: mrf_bench [--caps=0,30000] [--repeat=N] [--box=EDGE_LENGTH] mesh.ply...\n");
    return 2;
  }
  if (box_edge > 0) {
    blendseg::RoundedBoxSpec spec;
    spec.size = Eigen::Vector3d(50, 40, 30);
    spec.radius = 6;
    spec.edge_length = box_edge;
    blendseg::Bench("rounded box, edge " + std::to_string(box_edge),
                    blendseg::MakeRoundedBox(spec).mesh, caps, repeat);
  }
  for (const std::string& path : paths) {
    auto mesh = blendseg::ReadMeshFile(path);
    if (!mesh.ok()) {
      std::fprintf(stderr, "%s: %s\n", path.c_str(), mesh.status().ToString().c_str());
      return 1;
    }
    blendseg::Bench(path.substr(path.find_last_of('/') + 1), *mesh, caps, repeat);
  }
  return 0;
}
