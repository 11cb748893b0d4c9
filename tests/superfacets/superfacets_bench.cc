// superfacets_bench: times stage 2 alone on a mesh file. The earlier stages
// run as RunSegmentation runs them (repair, face graph, curvature, initial
// labelling) with default options, untimed; then BuildSuperfacets runs
// --repeat times and each run prints its seeding and Lloyd times (split at
// the stage's "seeds" progress message) in wall-clock and in CPU time of all
// threads, superfacet count, iterations and a hash of the face labels, so
// that two builds can be compared run for run.
//
//   superfacets_bench MESH.ply [--repeat N] [--threads T]
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>

#include <time.h>

#include <tbb/global_control.h>

#include "curvature/curvature.h"
#include "labelling/initial_labelling.h"
#include "mesh/face_graph.h"
#include "mesh/mesh_io.h"
#include "mesh/repair.h"
#include "patches/components.h"
#include "superfacets/superfacets.h"

namespace blendseg {
namespace {

using Clock = std::chrono::steady_clock;

double MsBetween(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// CPU time of the whole process (all threads), in ms.
double ProcessCpuMs() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

// FNV-1a over the labels: equal hashes across builds mean equal superfacets.
uint64_t HashLabels(const std::vector<int32_t>& labels) {
  uint64_t h = 1469598103934665603ULL;
  for (int32_t v : labels) {
    for (int i = 0; i < 4; ++i) {
      h ^= (static_cast<uint32_t>(v) >> (8 * i)) & 0xff;
      h *= 1099511628211ULL;
    }
  }
  return h;
}

int Run(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s MESH [--repeat N] [--threads T]\n", argv[0]);
    return 2;
  }
  const std::string path = argv[1];
  int repeat = 3;
  int threads = 0;
  for (int i = 2; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--repeat") == 0) {
      repeat = std::atoi(argv[i + 1]);
    } else if (std::strcmp(argv[i], "--threads") == 0) {
      threads = std::atoi(argv[i + 1]);
    } else {
      std::fprintf(stderr, "unknown flag %s\n", argv[i]);
      return 2;
    }
  }
  std::unique_ptr<tbb::global_control> thread_limit;
  if (threads > 0) {
    thread_limit = std::make_unique<tbb::global_control>(
        tbb::global_control::max_allowed_parallelism, threads);
  }

  absl::StatusOr<Mesh> input = ReadMeshFile(path);
  if (!input.ok()) {
    std::fprintf(stderr, "%s\n", input.status().ToString().c_str());
    return 1;
  }
  absl::StatusOr<RepairedMesh> repaired = RepairMesh(*input);
  if (!repaired.ok()) {
    std::fprintf(stderr, "%s\n", repaired.status().ToString().c_str());
    return 1;
  }
  const Mesh& mesh = repaired->mesh;
  const FaceGraph graph = BuildFaceGraph(mesh);
  const RunContext quiet;
  absl::StatusOr<FaceCurvature> curvature =
      ComputeFaceCurvature(mesh, graph, CurvatureOptions{}, quiet);
  if (!curvature.ok()) return 1;
  absl::StatusOr<InitialLabelling> initial =
      RunInitialLabelling(mesh, graph, *curvature, InitialLabellingOptions{}, quiet);
  if (!initial.ok()) return 1;
  std::vector<int32_t> classes;
  for (InitialClass c : initial->face_class) classes.push_back(static_cast<int32_t>(c));
  const Components regions = LabelComponents(graph, classes);
  std::printf("%s: %zu faces, %d stage-1 regions, %d threads\n", path.c_str(), mesh.faces.size(),
              regions.count, threads);

  for (int run = 0; run < repeat; ++run) {
    Clock::time_point seeded{};
    double seeded_cpu = 0;
    RunContext context;
    context.progress = [&](Stage, double, std::string_view message) {
      constexpr std::string_view kSuffix = " seeds";
      if (message.size() >= kSuffix.size() &&
          message.substr(message.size() - kSuffix.size()) == kSuffix) {
        seeded = Clock::now();
        seeded_cpu = ProcessCpuMs();
      }
    };
    const double start_cpu = ProcessCpuMs();
    const Clock::time_point start = Clock::now();
    absl::StatusOr<Superfacets> sf =
        BuildSuperfacets(mesh, graph, initial->face_class, SuperfacetOptions{}, context);
    const Clock::time_point stop = Clock::now();
    const double stop_cpu = ProcessCpuMs();
    if (!sf.ok()) {
      std::fprintf(stderr, "%s\n", sf.status().ToString().c_str());
      return 1;
    }
    const double total = MsBetween(start, stop);
    const double seeding = seeded == Clock::time_point{} ? -1 : MsBetween(start, seeded);
    std::printf(
        "run %d: total %.1f ms, seeding %.1f ms, lloyd %.1f ms (cpu %.1f / %.1f / %.1f ms), "
        "%d superfacets, %d iterations%s, hash %016llx\n",
        run, total, seeding, seeding < 0 ? -1 : total - seeding, stop_cpu - start_cpu,
        seeded_cpu - start_cpu, stop_cpu - seeded_cpu, sf->count, sf->iterations,
        sf->converged ? " (converged)" : "",
        static_cast<unsigned long long>(HashLabels(sf->face_superfacet)));
  }
  return 0;
}

}  // namespace
}  // namespace blendseg

int main(int argc, char** argv) { return blendseg::Run(argc, argv); }
