// segment_command.h: `blendseg segment` as a library function, so that the
// CLI and the integration tests run exactly the same code.
#ifndef BLENDSEG_CLIENT_SEGMENT_COMMAND_H_
#define BLENDSEG_CLIENT_SEGMENT_COMMAND_H_

#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "mesh/mesh.h"
#include "result_json.h"

namespace blendseg::client {

// EncodedInput is an input mesh file read and Draco-encoded for a request.
struct EncodedInput {
  Mesh mesh;           // as read, in the file's face order
  std::string draco;   // sequential (order-preserving) Draco bytes of `mesh`
  double read_ms = 0;  // reading + parsing the file
  double encode_ms = 0;
};

// ReadAndEncode reads `path` with ReadMeshFile (PLY, OBJ, OFF, STL, DRC, by
// extension) and encodes it with EncodeDraco using sequential encoding
// (preserve_order = true), which keeps face i of the file as face i of what
// the server decodes, and `quantization_bits` bits of position quantisation
// (0 = lossless float positions; 1..30). With quantisation, vertices no face
// uses are not sent, and a mesh with far outliers (mesh/part_scale.h) is
// sent lossless: the grid spans every position sent.
// Errors: NOT_FOUND when the file cannot be opened, UNIMPLEMENTED for an
// unknown extension, INVALID_ARGUMENT for a malformed file, a mesh without
// faces or quantization_bits out of range (all with the path in the
// message).
absl::StatusOr<EncodedInput> ReadAndEncode(const std::string& path, int quantization_bits);

// SegmentCommandOptions are the parameters of one `blendseg segment` run.
struct SegmentCommandOptions {
  std::string input;    // mesh file
  std::string out_dir;  // created if missing
  ConnectionOptions connection;
  v1::SegmentOptions options;  // sent as is; unset fields = server defaults
  int quantization_bits = 20;  // position quantisation for Draco; 0 = lossless
  // Extra per-face arrays to request and write into result.json.
  bool face_initial_class = false;
  bool face_curvature = false;
};

// SegmentCommandResult is what a successful run produced.
struct SegmentCommandResult {
  SegmentReply reply;
  uint64_t input_faces = 0;
  uint64_t input_vertices = 0;
  std::string result_json_path;   // out_dir/result.json
  std::string segmentation_path;  // out_dir/segmentation.ply
  std::string trajectories_path;  // out_dir/trajectories.ply (blend ball-centre paths)
  double total_ms = 0;            // encode + request, as written to timings_ms.total
  std::vector<std::pair<std::string, double>> client_timings_ms;  // read, encode, request, write
};

// RunSegmentCommand reads and encodes options.input, sends one Segment
// request with options.connection's deadline, checks that the result has one
// label per input face, and writes out_dir/result.json (result-schema.md;
// face_patch in the input file's face order) and out_dir/segmentation.ply
// (the input mesh coloured by patch, with int face properties patch and
// class). `on_progress` (may be null) receives every progress event.
// Errors: those of ReadAndEncode; the server's status as is (code and
// message, e.g. INVALID_ARGUMENT, RESOURCE_EXHAUSTED, DEADLINE_EXCEEDED,
// UNAVAILABLE); INTERNAL when the result's face count differs from the input
// (the face order could not be kept); PERMISSION_DENIED / INTERNAL when
// out_dir or a file in it cannot be written.
absl::StatusOr<SegmentCommandResult> RunSegmentCommand(const SegmentCommandOptions& options,
                                                       const ProgressHandler& on_progress = nullptr);

// PrintSegmentSummary writes the human summary of a run to `out`: faces and
// vertices, patches per class, per-stage server times, total time and the
// output paths.
void PrintSegmentSummary(std::ostream& out, const SegmentCommandResult& result);

// WriteSegmentationFiles writes the files of a segmentation of `mesh` (its
// faces in `reply`'s face order) into out_dir: result.json (with `context`),
// segmentation.ply and trajectories.ply, and sets result's paths to them.
// Errors: those of WriteResultJsonFile, WriteSegmentationPly (with the path)
// and WriteTrajectoriesPly.
absl::Status WriteSegmentationFiles(const std::string& out_dir, const Mesh& mesh,
                                    const SegmentReply& reply, const ResultJsonContext& context,
                                    SegmentCommandResult* result);

// EnsureOutputDir creates `dir` and its parents when missing.
// PERMISSION_DENIED / INTERNAL when it cannot, FAILED_PRECONDITION when the
// path exists and is not a directory.
absl::Status EnsureOutputDir(const std::string& dir);

// WithPath prefixes a status message with the file it is about, unless the
// message already names it.
absl::Status WithPath(const absl::Status& status, const std::string& path);

// MillisecondsSince is the wall time since `start`, in ms.
double MillisecondsSince(std::chrono::steady_clock::time_point start);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_SEGMENT_COMMAND_H_
