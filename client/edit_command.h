// edit_command.h: `blendseg edit` as a library function, so that the CLI and
// the integration tests run exactly the same code.
#ifndef BLENDSEG_CLIENT_EDIT_COMMAND_H_
#define BLENDSEG_CLIENT_EDIT_COMMAND_H_

#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"
#include "json_writer.h"
#include "mesh/mesh.h"
#include "segment_command.h"

namespace blendseg::client {

// EditCommandOptions are the parameters of one `blendseg edit` run.
struct EditCommandOptions {
  std::string input;    // mesh file
  std::string out_dir;  // created if missing
  ConnectionOptions connection;
  // The operation, patch_ids, options and edit_options to send; the mesh is
  // set from `input`.
  v1::EditRequest request;
  // Position quantisation for Draco; 0 = lossless (the default here, so that
  // the vertices outside the edit zone keep the file's coordinates).
  int quantization_bits = 0;
};

// EditCommandResult is what a successful run produced.
struct EditCommandResult {
  EditReply reply;
  Mesh edited_mesh;                  // decoded from reply.draco
  uint64_t input_faces = 0;          // of options.input
  uint64_t input_vertices = 0;
  std::string edited_mesh_path;      // out_dir/edited.ply
  // The edited mesh's segmentation files (result.json, segmentation.ply,
  // trajectories.ply), with reply = reply.segmentation and the edited
  // mesh's face and vertex counts.
  SegmentCommandResult segmentation;
};

// RunEditCommand reads and encodes options.input, sends one Edit request
// with options.connection's deadline and retries, decodes the edited mesh
// and checks it against the summary and the segmentation, then writes into
// out_dir: edited.ply (binary PLY of the edited mesh, in the server's face
// order), result.json (the edited mesh's segmentation in the schema
// `segment` writes, "input" = edited.ply, plus an "edit" object: source
// file and mesh, operation, patch ids, edited blends, statistics and the
// server's stage timings in run order), segmentation.ply and
// trajectories.ply of the edited mesh. Nothing is written when the call
// fails. `on_progress` (may be null) receives every progress event.
// Errors: those of ReadAndEncode; the server's status as is (e.g.
// INVALID_ARGUMENT naming the field, NOT_FOUND for an unknown patch id,
// FAILED_PRECONDITION for an impossible edit, DEADLINE_EXCEEDED,
// UNAVAILABLE); INTERNAL when the edited mesh does not decode or does not
// match the summary or its segmentation; file errors as RunSegmentCommand.
absl::StatusOr<EditCommandResult> RunEditCommand(const EditCommandOptions& options,
                                                 const ProgressHandler& on_progress = nullptr);

// OperationName is the API name of the request's operation ("set_radius",
// "scale_radius", "radius_profile", "sharpen", "add_blends"; "none" when
// unset).
std::string OperationName(const v1::EditRequest& request);

// WriteEditOperation writes {"type": <OperationName>, <its parameters>}
// (radius, scale, profile samples, sharp_angle) as the next JSON value.
void WriteEditOperation(JsonWriter& w, const v1::EditRequest& request);

// PrintEditSummary writes the human summary of a run to `out`: the
// operation, every edited blend (old -> new radius, supports), the zone
// statistics, then the edited mesh's segmentation as PrintSegmentSummary
// and the path of edited.ply.
void PrintEditSummary(std::ostream& out, const EditCommandResult& result);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_EDIT_COMMAND_H_
