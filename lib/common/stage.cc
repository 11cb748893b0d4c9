#include "common/stage.h"

namespace blendseg {

std::string_view StageName(Stage stage) {
  switch (stage) {
    case Stage::kDecode: return "decode";
    case Stage::kRepair: return "repair";
    case Stage::kCurvature: return "curvature";
    case Stage::kInitialLabelling: return "initial_labelling";
    case Stage::kSuperfacets: return "superfacets";
    case Stage::kSuperfacetLabelling: return "superfacet_labelling";
    case Stage::kPatches: return "patches";
    case Stage::kFitting: return "fitting";
    case Stage::kBlendFitting: return "blend_fitting";
    case Stage::kEdit: return "edit";
    case Stage::kEncode: return "encode";
  }
  return "unknown";
}

StageTimer::StageTimer(const RunContext& context, Stage stage, std::vector<StageTiming>* timings)
    : context_(context), stage_(stage), timings_(timings), start_(std::chrono::steady_clock::now()) {
  context_.Report(stage_, 0.0);
}

double StageTimer::ElapsedMs() const {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
}

void StageTimer::Finish(std::string_view message) {
  if (finished_) return;
  finished_ = true;
  if (timings_ != nullptr) timings_->push_back({stage_, ElapsedMs()});
  context_.Report(stage_, 1.0, message);
}

}  // namespace blendseg
