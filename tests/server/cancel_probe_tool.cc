// cancel_probe_tool: how long blendseg::RunSegmentation keeps its thread
// after its deadline, for a mesh and a set of options. For each deadline it
// runs the pipeline (as a server worker would, in-process) with a token whose
// deadline passes that many milliseconds after the start, and prints where
// the deadline passed (the stage reported last), when the run returned and
// the overshoot (return - deadline). `auto` first measures the stages, then
// places one deadline in the middle of each; `stage:` cancels the run
// DELAY_MS after the stage NAME (as StageName spells it) started. Not a test: stage_cancel_test and
// option_cancel_test check the bound over loopback; this finds the loops
// that miss it.
//
// Usage: cancel_probe_tool MESH_FILE (DEADLINE_MS[,DEADLINE_MS...] | auto[:CAP_MS] |
//                                     stage:NAME:DELAY_MS[,DELAY_MS...])
//                          [NAME=VALUE ...]  (SegmentOptions paths, as
//                          `blendseg segment --option`)
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_split.h"
#include "common/cancel.h"
#include "common/stage.h"
#include "mesh/mesh_io.h"
#include "option_path.h"
#include "pipeline/segment.h"
#include "server/convert.h"

int main(int argc, char** argv) {
  using Clock = std::chrono::steady_clock;
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MESH_FILE DEADLINE_MS[,...] [NAME=VALUE ...]\n", argv[0]);
    return 2;
  }
  absl::StatusOr<blendseg::Mesh> mesh = blendseg::ReadMeshFile(argv[1]);
  if (!mesh.ok()) {
    std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
    return 1;
  }
  blendseg::v1::SegmentOptions proto;
  for (int i = 3; i < argc; ++i) {
    if (absl::Status s = blendseg::client::SetOptionByPath(&proto, argv[i]); !s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 2;
    }
  }
  absl::StatusOr<blendseg::SegmentOptions> options = blendseg::server::OptionsFromProto(proto);
  if (!options.ok()) {
    std::fprintf(stderr, "%s\n", options.status().ToString().c_str());
    return 2;
  }
  using Ms = std::chrono::duration<double, std::milli>;
  // One run with its deadline `deadline_ms` after the start; returns the
  // stages' first and last progress times (ms from the start).
  struct Span {
    std::string stage;
    double begin = 0, end = 0;
  };
  auto run = [&](double deadline_ms, bool print) {
    blendseg::CancelToken token;
    const Clock::time_point start = Clock::now();
    const Clock::time_point deadline =
        start + std::chrono::duration_cast<Clock::duration>(Ms(deadline_ms));
    token.SetDeadline(deadline);
    std::string last_before_deadline = "-";
    std::vector<Span> spans;
    blendseg::RunContext context;
    context.cancel = &token;
    context.progress = [&](blendseg::Stage stage, double fraction, std::string_view) {
      const Clock::time_point now = Clock::now();
      const std::string name(blendseg::StageName(stage));
      const double at = Ms(now - start).count();
      if (spans.empty() || spans.back().stage != name) spans.push_back({name, at, at});
      spans.back().end = at;
      if (now < deadline) {
        last_before_deadline = name + "@" + std::to_string(fraction).substr(0, 4);
      }
    };
    absl::StatusOr<blendseg::SegmentResult> result = blendseg::RunSegmentation(
        *mesh, *options, blendseg::SegmentOutputs{}, blendseg::MeshLimits{}, context);
    const Clock::time_point end = Clock::now();
    if (print) {
      std::printf("deadline %8.0f ms  in %-28s  returned %9.1f ms  overshoot %8.1f ms  %s\n",
                  deadline_ms, last_before_deadline.c_str(), Ms(end - start).count(),
                  Ms(end - deadline).count(),
                  result.ok() ? "OK" : result.status().ToString().substr(0, 70).c_str());
      std::fflush(stdout);
    }
    return spans;
  };
  if (std::string(argv[2]).rfind("stage:", 0) == 0) {
    // stage:NAME:DELAY_MS[,DELAY_MS...]: cancel DELAY_MS after NAME's first
    // progress event (from another thread, as the server's OnCancel does).
    const std::vector<std::string> parts = absl::StrSplit(argv[2], ':');
    if (parts.size() != 3) return 2;
    for (const std::string& text : std::vector<std::string>(absl::StrSplit(parts[2], ','))) {
      const double delay_ms = std::atof(text.c_str());
      blendseg::CancelToken token;
      std::thread canceller;
      Clock::time_point cancel_at = Clock::time_point::max();
      std::string where = "-";
      blendseg::RunContext context;
      context.cancel = &token;
      context.progress = [&](blendseg::Stage stage, double fraction, std::string_view) {
        if (Clock::now() < cancel_at && cancel_at != Clock::time_point::max()) {
          where = std::string(blendseg::StageName(stage)) + "@" + std::to_string(fraction).substr(0, 4);
        }
        if (canceller.joinable() || blendseg::StageName(stage) != parts[1]) return;
        cancel_at = Clock::now() + std::chrono::duration_cast<Clock::duration>(Ms(delay_ms));
        where = std::string(blendseg::StageName(stage)) + "@" + std::to_string(fraction).substr(0, 4);
        canceller = std::thread([&token, at = cancel_at] {
          std::this_thread::sleep_until(at);
          token.Cancel();
        });
      };
      const Clock::time_point start = Clock::now();
      absl::StatusOr<blendseg::SegmentResult> result = blendseg::RunSegmentation(
          *mesh, *options, blendseg::SegmentOutputs{}, blendseg::MeshLimits{}, context);
      const Clock::time_point end = Clock::now();
      if (canceller.joinable()) canceller.join();
      std::printf("cancel %s+%.0f ms  in %-28s  returned %9.1f ms  overshoot %8.1f ms  %s\n",
                  parts[1].c_str(), delay_ms, where.c_str(), Ms(end - start).count(),
                  cancel_at == Clock::time_point::max() ? 0.0 : Ms(end - cancel_at).count(),
                  result.ok() ? "OK" : result.status().ToString().substr(0, 70).c_str());
      std::fflush(stdout);
    }
    return 0;
  }
  if (std::string(argv[2]).rfind("auto", 0) == 0) {
    // auto[:CAP_MS]: one run (cut at CAP_MS, default 60 s) measures every
    // stage; then one run per stage of 20 ms or more with its deadline in
    // the stage's middle.
    const double cap = argv[2][4] == ':' ? std::atof(argv[2] + 5) : 60000;
    const std::vector<Span> spans = run(cap, true);
    for (const Span& span : spans) {
      std::printf("  stage %-22s %9.1f .. %9.1f ms\n", span.stage.c_str(), span.begin, span.end);
    }
    for (const Span& span : spans) {
      if (span.end - span.begin >= 20) run((span.begin + span.end) / 2, true);
    }
    return 0;
  }
  for (const std::string& text : std::vector<std::string>(absl::StrSplit(argv[2], ','))) {
    run(std::atof(text.c_str()), true);
  }
  return 0;
}
