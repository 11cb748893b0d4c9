#include "segment_command.h"

#include <cstdio>
#include <filesystem>
#include <map>

#include "absl/strings/str_cat.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh_io.h"
#include "mesh/part_scale.h"
#include "segmentation_ply.h"
#include "trajectories_ply.h"

namespace blendseg::client {

absl::Status WithPath(const absl::Status& status, const std::string& path) {
  if (status.ok() || status.message().find(path) != absl::string_view::npos) return status;
  return absl::Status(status.code(), absl::StrCat(path, ": ", status.message()));
}

absl::Status EnsureOutputDir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    const std::string message = absl::StrCat("cannot create output directory ", dir, ": ",
                                             ec.message());
    if (ec == std::errc::permission_denied || ec == std::errc::read_only_file_system) {
      return absl::PermissionDeniedError(message);
    }
    return absl::InternalError(message);
  }
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat("output path ", dir, " exists and is not a directory"));
  }
  return absl::OkStatus();
}

absl::Status WriteSegmentationFiles(const std::string& out_dir, const Mesh& mesh,
                                    const SegmentReply& reply, const ResultJsonContext& context,
                                    SegmentCommandResult* result) {
  const std::filesystem::path dir(out_dir);
  result->result_json_path = (dir / "result.json").string();
  result->segmentation_path = (dir / "segmentation.ply").string();
  result->trajectories_path = (dir / "trajectories.ply").string();
  if (absl::Status s = WriteResultJsonFile(result->result_json_path, reply, context); !s.ok()) {
    return s;
  }
  if (absl::Status s = WriteSegmentationPly(result->segmentation_path, mesh, reply.face_patch,
                                            reply.patches);
      !s.ok()) {
    return WithPath(s, result->segmentation_path);
  }
  return WriteTrajectoriesPly(result->trajectories_path, reply.patches);
}

namespace {

// ForQuantisation is what Draco is given when positions are quantised: its
// grid spans every position it sees, so a vertex no face uses, or a far
// outlier (mesh/part_scale.h), would leave the part a handful of grid steps
// (one unused vertex at 1e20 made every face zero area). Unreferenced
// vertices are left out (faces keep their order and corners), and a mesh
// with far outliers is sent lossless (*bits = 0).
Mesh ForQuantisation(const Mesh& mesh, int* bits) {
  std::vector<int32_t> new_index(mesh.positions.size(), -1);
  for (const Triangle& t : mesh.faces) {
    for (int32_t v : t) new_index[v] = 0;
  }
  const std::vector<bool> part = PartVertices(mesh);
  Mesh out;
  for (size_t v = 0; v < new_index.size(); ++v) {
    if (new_index[v] < 0) continue;
    if (!part[v]) *bits = 0;
    new_index[v] = static_cast<int32_t>(out.positions.size());
    out.positions.push_back(mesh.positions[v]);
  }
  out.faces.reserve(mesh.faces.size());
  for (const Triangle& t : mesh.faces) {
    out.faces.push_back({new_index[t[0]], new_index[t[1]], new_index[t[2]]});
  }
  return out;
}

}  // namespace

double MillisecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

absl::StatusOr<EncodedInput> ReadAndEncode(const std::string& path, int quantization_bits) {
  if (quantization_bits < 0 || quantization_bits > 30) {
    return absl::InvalidArgumentError(absl::StrCat(
        "quantization bits must be 0 (lossless) or 1..30, got ", quantization_bits));
  }
  EncodedInput input;
  auto start = std::chrono::steady_clock::now();
  absl::StatusOr<Mesh> mesh = ReadMeshFile(path);
  if (!mesh.ok()) return WithPath(mesh.status(), path);
  input.mesh = *std::move(mesh);
  input.read_ms = MillisecondsSince(start);
  if (input.mesh.num_faces() == 0) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": mesh has no faces"));
  }

  start = std::chrono::steady_clock::now();
  DracoEncodeOptions encode_options;
  encode_options.preserve_order = true;  // sequential: face i stays face i
  encode_options.position_quantization_bits = quantization_bits;
  absl::StatusOr<std::string> draco =
      quantization_bits == 0
          ? EncodeDraco(input.mesh, encode_options)
          : EncodeDraco(ForQuantisation(input.mesh, &encode_options.position_quantization_bits),
                        encode_options);
  if (!draco.ok()) return WithPath(draco.status(), path);
  input.draco = *std::move(draco);
  input.encode_ms = MillisecondsSince(start);
  return input;
}

absl::StatusOr<SegmentCommandResult> RunSegmentCommand(const SegmentCommandOptions& options,
                                                       const ProgressHandler& on_progress) {
  if (options.out_dir.empty()) return absl::InvalidArgumentError("no output directory given");
  absl::StatusOr<EncodedInput> input = ReadAndEncode(options.input, options.quantization_bits);
  if (!input.ok()) return input.status();
  // Fail before the (possibly long) request if the output cannot be written.
  if (absl::Status s = EnsureOutputDir(options.out_dir); !s.ok()) return s;

  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(std::move(input->draco));
  *request.mutable_options() = options.options;
  request.mutable_content()->set_face_patch(true);
  request.mutable_content()->set_patches(true);
  request.mutable_content()->set_face_initial_class(options.face_initial_class);
  request.mutable_content()->set_face_curvature(options.face_curvature);

  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options.connection);
  if (!client.ok()) return client.status();

  const auto request_start = std::chrono::steady_clock::now();
  absl::StatusOr<SegmentReply> reply = (*client)->Segment(request, on_progress);
  const double request_ms = MillisecondsSince(request_start);
  if (!reply.ok()) return reply.status();

  const uint64_t faces = input->mesh.num_faces();
  if (reply->face_patch.size() != faces) {
    return absl::InternalError(absl::StrCat(
        "the server returned ", reply->face_patch.size(), " face labels for the ", faces,
        " faces of ", options.input, "; the face order cannot be mapped back"));
  }

  SegmentCommandResult result;
  result.input_faces = faces;
  result.input_vertices = input->mesh.num_vertices();
  result.total_ms = input->encode_ms + request_ms;

  const auto write_start = std::chrono::steady_clock::now();
  ResultJsonContext context;
  context.input_path = options.input;
  context.faces = faces;
  context.vertices = result.input_vertices;
  context.total_ms = result.total_ms;
  context.client_timings_ms = {
      {"read", input->read_ms}, {"encode", input->encode_ms}, {"request", request_ms}};
  if (absl::Status s = WriteSegmentationFiles(options.out_dir, input->mesh, *reply, context,
                                              &result);
      !s.ok()) {
    return s;
  }
  result.client_timings_ms = context.client_timings_ms;
  result.client_timings_ms.emplace_back("write", MillisecondsSince(write_start));
  result.reply = *std::move(reply);
  return result;
}

void PrintSegmentSummary(std::ostream& out, const SegmentCommandResult& result) {
  const SegmentReply& reply = result.reply;
  out << "mesh     " << result.input_faces << " faces, " << result.input_vertices
      << " vertices\n";

  std::map<int, int> per_class;
  for (const v1::Patch& p : reply.patches) ++per_class[static_cast<int>(p.patch_class())];
  out << "patches  " << reply.patches.size();
  const char* sep = ": ";
  for (const auto& [cls, count] : per_class) {
    out << sep << count << ' ' << PatchClassKey(static_cast<v1::PatchClass>(cls));
    sep = ", ";
  }
  out << '\n';
  if (reply.summary.repairs_size() > 0) {
    out << "repairs ";
    for (const v1::MeshRepair& r : reply.summary.repairs()) {
      out << ' ' << RepairKindKey(r.kind()) << '=' << r.count();
    }
    out << '\n';
  }

  char buf[128];
  out << "server stages (ms):\n";
  double server_sum = 0;
  for (const v1::StageTiming& t : reply.summary.timings()) {
    std::snprintf(buf, sizeof(buf), "  %-22s %10.1f\n", StageKey(t.stage()).c_str(), t.ms());
    out << buf;
    server_sum += t.ms();
  }
  std::snprintf(buf, sizeof(buf), "  %-22s %10.1f\n", "(sum)", server_sum);
  out << buf;
  std::snprintf(buf, sizeof(buf), "total    %.1f ms (client wall time: encode + request)\n",
                result.total_ms);
  out << buf;
  out << "wrote    " << result.result_json_path << '\n'
      << "         " << result.segmentation_path << '\n'
      << "         " << result.trajectories_path << '\n';
}

}  // namespace blendseg::client
