// edit_cancel_sweep_tool: how long the edit stage keeps running after its
// deadline, wherever the deadline falls. Segments the input once, runs
// EditBlends once without a deadline (its duration and progress steps), then
// again with a deadline every --step-ms through that duration, and prints for
// each the step the edit was in when the deadline passed and how long it took
// EditBlends to return after it (the worker-free latency at the library
// level, without the server's trips).
//   blendseg-edit-cancel-sweep IN.ply (--scale S | --radius R | --sharpen)
//                              [--step-ms 5] [--repeat 1]
// With --repeat N every deadline is tried N times and the largest latency
// kept. Exit status 1 when an edit fails other than by its deadline.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "common/cancel.h"
#include "common/stage.h"
#include "editing/edit_blends.h"
#include "mesh/mesh_io.h"
#include "pipeline/segment.h"

namespace {

using Clock = std::chrono::steady_clock;

double MsBetween(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

// The progress messages of one run, with their times from the start.
struct ProgressLog {
  Clock::time_point start;
  std::vector<std::pair<double, std::string>> steps;

  blendseg::ProgressCallback Callback() {
    return [this](blendseg::Stage, double, std::string_view message) {
      steps.push_back({MsBetween(start, Clock::now()), std::string(message)});
    };
  }
  // The message of the last step that started before `ms`.
  std::string StepAt(double ms) const {
    std::string step = "(start)";
    for (const auto& [at, message] : steps) {
      if (at > ms) break;
      if (!message.empty()) step = message;
    }
    return step;
  }
};

}  // namespace

int main(int argc, char** argv) {
  using namespace blendseg;
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: %s IN (--scale S|--radius R|--sharpen) [--step-ms MS] [--repeat N]\n",
                 argv[0]);
    return 2;
  }
  EditSpec spec;
  double step_ms = 5;
  int repeat = 1;
  for (int i = 2; i < argc; ++i) {
    const std::string arg = argv[i];
    const char* value = i + 1 < argc ? argv[i + 1] : "";
    if (arg == "--scale") {
      spec.operation = EditOperation::kScaleRadius;
      spec.scale = std::atof(value);
      ++i;
    } else if (arg == "--radius") {
      spec.operation = EditOperation::kSetRadius;
      spec.radius = std::atof(value);
      ++i;
    } else if (arg == "--sharpen") {
      spec.operation = EditOperation::kSharpen;
    } else if (arg == "--step-ms") {
      step_ms = std::atof(value);
      ++i;
    } else if (arg == "--repeat") {
      repeat = std::max(1, std::atoi(value));
      ++i;
    } else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  if (!(step_ms > 0)) {
    std::fprintf(stderr, "--step-ms must be > 0\n");
    return 2;
  }
  absl::StatusOr<Mesh> mesh = ReadMeshFile(argv[1]);
  if (!mesh.ok()) {
    std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
    return 1;
  }
  absl::StatusOr<SegmentResult> segmentation =
      RunSegmentation(*mesh, SegmentOptions{}, SegmentOutputs{}, MeshLimits{}, {});
  if (!segmentation.ok()) {
    std::fprintf(stderr, "segmentation: %s\n", segmentation.status().ToString().c_str());
    return 1;
  }
  auto edit = [&](const RunContext& context) {
    return EditBlends(*mesh, segmentation->face_patch, segmentation->patches, spec, EditOptions{},
                      context);
  };

  ProgressLog full;
  full.start = Clock::now();
  absl::StatusOr<EditResult> reference = edit(RunContext{nullptr, full.Callback()});
  const double total_ms = MsBetween(full.start, Clock::now());
  if (!reference.ok()) {
    std::fprintf(stderr, "edit: %s\n", reference.status().ToString().c_str());
    return 1;
  }
  std::printf("edit without deadline: %.1f ms; steps:", total_ms);
  for (const auto& [at, message] : full.steps) std::printf(" %.0f %s;", at, message.c_str());
  std::printf("\n%10s  %-40s %10s\n", "deadline", "step (as reported before it)", "late ms");

  std::map<std::string, double> worst_per_step;
  double worst = 0;
  std::string worst_where;
  for (double deadline_ms = step_ms; deadline_ms < total_ms; deadline_ms += step_ms) {
    double late_ms = 0;
    std::string step;
    for (int r = 0; r < repeat; ++r) {
      CancelToken token;
      ProgressLog log;
      log.start = Clock::now();
      const Clock::time_point deadline =
          log.start + std::chrono::duration_cast<Clock::duration>(
                          std::chrono::duration<double, std::milli>(deadline_ms));
      token.SetDeadline(deadline);
      absl::StatusOr<EditResult> result = edit(RunContext{&token, log.Callback()});
      const Clock::time_point returned = Clock::now();
      if (result.ok()) continue;  // finished before its deadline
      if (!absl::IsDeadlineExceeded(result.status())) {
        std::fprintf(stderr, "edit with deadline %.1f ms: %s\n", deadline_ms,
                     result.status().ToString().c_str());
        return 1;
      }
      const double late = std::max(0.0, MsBetween(deadline, returned));
      if (late >= late_ms) {
        late_ms = late;
        step = log.StepAt(deadline_ms);
      }
    }
    if (step.empty()) continue;
    std::printf("%10.1f  %-40s %10.1f\n", deadline_ms, step.c_str(), late_ms);
    worst_per_step[step] = std::max(worst_per_step[step], late_ms);
    if (late_ms > worst) {
      worst = late_ms;
      worst_where = step;
    }
  }
  std::printf("largest latency per step:\n");
  for (const auto& [step, ms] : worst_per_step) std::printf("  %-40s %8.1f ms\n", step.c_str(), ms);
  std::printf("largest latency: %.1f ms (in %s)\n", worst, worst_where.c_str());
  return 0;
}
