// result_json.h: writes a Segment result as result.json, exactly as
// /work/shared/docs/result-schema.md specifies (the evaluator's input).
#ifndef BLENDSEG_CLIENT_RESULT_JSON_H_
#define BLENDSEG_CLIENT_RESULT_JSON_H_

#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "json_writer.h"

namespace blendseg::client {

// ResultJsonContext is what result.json needs besides the server's reply.
struct ResultJsonContext {
  // The input file as given on the command line (written as "input").
  std::string input_path;
  // Faces and vertices of the input mesh as the client read it
  // ("mesh": {"faces", "vertices"}). faces must equal reply.face_patch.size().
  uint64_t faces = 0;
  uint64_t vertices = 0;
  // timings_ms.total: wall time of the request as the client saw it, ms.
  double total_ms = 0;
  // Client-side phases, written as the extra key "client_timings_ms" (kept
  // out of timings_ms, whose other keys are server stages), in this order.
  std::vector<std::pair<std::string, double>> client_timings_ms;
  // Writes further members of the top-level object after the standard ones
  // (each a Key() and its value), e.g. `blendseg edit`'s "edit"; may be
  // empty.
  std::function<void(JsonWriter&)> extra_members;
};

// WriteResultJson writes the document to `out`:
//   {"input", "mesh": {"faces", "vertices"}, "face_patch": [...],
//    "patches": [{"id", "class", "params" | "blend", "area", "faces",
//                 "rms_error", "max_error"}],
//    "timings_ms": {"total", <stage>: ms, ...},
//    "client_timings_ms", "repairs": [...], "statistics": {...},
//    and "face_initial_class" / "face_k1" / "face_k2" when the reply has them,
//    then whatever context.extra_members writes}
// face_patch is in the reply's face order, which is the input file's face
// order when the mesh was sent with order-preserving (sequential) Draco.
// Stage keys are the lower_snake stage names ("initial_labelling"); class
// names are "plane" ... "freeform". NaN/Inf values are written as null.
// Errors: INVALID_ARGUMENT when context.faces != reply.face_patch.size() (or
// a requested per-face array has another length); INTERNAL when the stream
// fails.
absl::Status WriteResultJson(std::ostream& out, const SegmentReply& reply,
                             const ResultJsonContext& context);

// WriteResultJsonFile writes to `path` through a temporary file in the same
// directory that is renamed into place, so a reader never sees half a file.
// Errors as WriteResultJson, plus PERMISSION_DENIED / NOT_FOUND / INTERNAL
// (with the path) when the file cannot be created or renamed.
absl::Status WriteResultJsonFile(const std::string& path, const SegmentReply& reply,
                                 const ResultJsonContext& context);

// StageKey is the lower_snake name of a stage ("curvature",
// "initial_labelling"), derived from the proto enum name without "STAGE_";
// "stage_<n>" for a number the proto does not know.
std::string StageKey(v1::Stage stage);

// PatchClassKey is the result.json class name ("plane", ..., "blend",
// "freeform"); "unspecified" for PATCH_CLASS_UNSPECIFIED, "class_<n>" for an
// unknown number.
std::string PatchClassKey(v1::PatchClass patch_class);

// RepairKindKey is the lower_snake repair name ("welded_vertices").
std::string RepairKindKey(v1::RepairKind kind);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_RESULT_JSON_H_
