// stage.h: pipeline stages, progress reporting and the per-run context that
// every stage receives (progress callback + cancel token).
#ifndef BLENDSEG_COMMON_STAGE_H_
#define BLENDSEG_COMMON_STAGE_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "common/cancel.h"

namespace blendseg {

// Stage numbers match blendseg.v1.Stage so that conversion is a cast.
enum class Stage : int {
  kDecode = 1,
  kRepair = 2,
  kCurvature = 3,
  kInitialLabelling = 4,
  kSuperfacets = 5,
  kSuperfacetLabelling = 6,
  kPatches = 7,
  kFitting = 8,
  kBlendFitting = 9,
  kEdit = 10,
  kEncode = 11,
};

// StageName is the lower_snake name used in logs and result.json timings,
// e.g. "initial_labelling".
std::string_view StageName(Stage stage);

// ProgressCallback receives (stage, fraction 0..1, message). It is called on
// the worker thread that runs the job and must return quickly.
using ProgressCallback =
    std::function<void(Stage stage, double fraction, std::string_view message)>;

struct StageTiming {
  Stage stage;
  double ms = 0;
};

// RunContext is what a pipeline run is given besides its inputs. Both members
// may be null.
struct RunContext {
  const CancelToken* cancel = nullptr;
  ProgressCallback progress;
  // A stage that learns it is about to build a mesh of about `faces` faces
  // (the edit stage, once it knows its zone and target edge length) asks
  // for that memory first; an error (RESOURCE_EXHAUSTED) is the stage's to
  // return. Empty: nothing to ask (no budget).
  std::function<absl::Status(uint64_t faces)> reserve_faces;

  absl::Status ReserveFaces(uint64_t faces) const {
    return reserve_faces ? reserve_faces(faces) : absl::OkStatus();
  }

  void Report(Stage stage, double fraction, std::string_view message = {}) const {
    if (progress) progress(stage, fraction, message);
  }
  absl::Status Check(Stage stage) const { return CheckCancelled(cancel, StageName(stage)); }
};

// StageTimer times one stage: it reports progress 0 when constructed and
// progress 1 plus the elapsed time (appended to `timings`) on Finish().
class StageTimer {
 public:
  StageTimer(const RunContext& context, Stage stage, std::vector<StageTiming>* timings);
  // Finish reports fraction 1 with `message` and records the time. Calling it
  // twice records once.
  void Finish(std::string_view message = {});
  double ElapsedMs() const;

 private:
  const RunContext& context_;
  Stage stage_;
  std::vector<StageTiming>* timings_;
  std::chrono::steady_clock::time_point start_;
  bool finished_ = false;
};

}  // namespace blendseg

#endif  // BLENDSEG_COMMON_STAGE_H_
