#include "edit_command.h"

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "json_writer.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh_io.h"
#include "result_json.h"

namespace blendseg::client {
namespace {

void WriteProfile(JsonWriter& w,
                  const google::protobuf::RepeatedPtrField<v1::RadiusSample>& samples) {
  w.BeginArray();
  for (const v1::RadiusSample& sample : samples) {
    w.BeginArray();
    w.Double(sample.t());
    w.Double(sample.radius());
    w.EndArray();
  }
  w.EndArray();
}

}  // namespace

void WriteEditOperation(JsonWriter& w, const v1::EditRequest& request) {
  w.BeginObject();
  w.Key("type");
  w.String(OperationName(request));
  switch (request.operation_case()) {
    case v1::EditRequest::kSetRadius:
      w.Key("radius");
      w.Double(request.set_radius().radius());
      break;
    case v1::EditRequest::kScaleRadius:
      w.Key("scale");
      w.Double(request.scale_radius().scale());
      break;
    case v1::EditRequest::kRadiusProfile:
      w.Key("profile");
      WriteProfile(w, request.radius_profile().samples());
      break;
    case v1::EditRequest::kAddBlends: {
      const v1::AddBlends& add = request.add_blends();
      if (add.profile_size() > 0) {
        w.Key("profile");
        WriteProfile(w, add.profile());
      } else {
        w.Key("radius");
        w.Double(add.radius());
      }
      if (add.has_sharp_angle()) {
        w.Key("sharp_angle");
        w.Double(add.sharp_angle());
      }
      break;
    }
    case v1::EditRequest::kSharpen:
    case v1::EditRequest::OPERATION_NOT_SET:
      break;
  }
  w.EndObject();
}

namespace {

// WriteEditObject writes result.json's "edit" member.
void WriteEditObject(JsonWriter& w, const EditCommandOptions& options,
                     const EditCommandResult& result) {
  const v1::EditSummary& summary = result.reply.summary;
  w.Key("edit");
  w.BeginObject(/*multiline=*/true);
  w.Key("source");
  w.String(options.input);
  w.Key("source_mesh");
  w.BeginObject();
  w.Key("faces");
  w.Uint(result.input_faces);
  w.Key("vertices");
  w.Uint(result.input_vertices);
  w.EndObject();
  w.Key("edited_mesh");
  w.String(result.edited_mesh_path);
  w.Key("operation");
  WriteEditOperation(w, options.request);
  w.Key("patch_ids");
  w.BeginArray();
  for (const uint32_t id : options.request.patch_ids()) w.Uint(id);
  w.EndArray();

  w.Key("blends");
  w.BeginArray(/*multiline=*/true);
  for (const v1::EditedBlend& blend : summary.blends()) {
    w.BeginObject();
    w.Key("patch_id");
    if (blend.has_patch_id()) {
      w.Uint(blend.patch_id());
    } else {
      w.Null();  // created by add_blends
    }
    w.Key("old_radius");
    w.Double(blend.old_radius());
    w.Key("new_radius");
    w.Double(blend.new_radius());
    w.Key("supports");
    w.BeginArray();
    for (const uint32_t id : blend.supports()) w.Uint(id);
    w.EndArray();
    w.Key("trajectory");
    w.BeginArray();
    for (const v1::Vec3& p : blend.trajectory()) w.Vec3(p.x(), p.y(), p.z());
    w.EndArray();
    w.EndObject();
  }
  w.EndArray();

  const v1::EditStatistics& s = summary.statistics();
  w.Key("statistics");
  w.BeginObject();
  w.Key("zone_faces_in");
  w.Uint(s.zone_faces_in());
  w.Key("zone_faces_out");
  w.Uint(s.zone_faces_out());
  w.Key("kept_vertices");
  w.Uint(s.kept_vertices());
  w.Key("min_angle_input");
  w.Double(s.min_angle_input());
  w.Key("min_angle_zone");
  w.Double(s.min_angle_zone());
  w.Key("steps_ms");
  w.BeginObject();
  w.Key("trajectories");
  w.Double(s.trajectories_ms());
  w.Key("zone");
  w.Double(s.zone_ms());
  w.Key("move");
  w.Double(s.move_ms());
  w.Key("remesh");
  w.Double(s.remesh_ms());
  w.Key("check");
  w.Double(s.check_ms());
  w.EndObject();
  w.EndObject();

  // An array, not an object: the stages of the two segmentations repeat.
  w.Key("server_timings_ms");
  w.BeginArray();
  for (const v1::StageTiming& t : summary.timings()) {
    w.BeginObject();
    w.Key("stage");
    w.String(StageKey(t.stage()));
    w.Key("ms");
    w.Double(t.ms());
    w.EndObject();
  }
  w.EndArray();
  w.EndObject();
}

}  // namespace

std::string OperationName(const v1::EditRequest& request) {
  switch (request.operation_case()) {
    case v1::EditRequest::kSetRadius: return "set_radius";
    case v1::EditRequest::kScaleRadius: return "scale_radius";
    case v1::EditRequest::kRadiusProfile: return "radius_profile";
    case v1::EditRequest::kSharpen: return "sharpen";
    case v1::EditRequest::kAddBlends: return "add_blends";
    case v1::EditRequest::OPERATION_NOT_SET: break;
  }
  return "none";
}

absl::StatusOr<EditCommandResult> RunEditCommand(const EditCommandOptions& options,
                                                 const ProgressHandler& on_progress) {
  if (options.out_dir.empty()) return absl::InvalidArgumentError("no output directory given");
  absl::StatusOr<EncodedInput> input = ReadAndEncode(options.input, options.quantization_bits);
  if (!input.ok()) return input.status();
  // Fail before the (possibly long) request if the output cannot be written.
  if (absl::Status s = EnsureOutputDir(options.out_dir); !s.ok()) return s;

  v1::EditRequest request = options.request;
  request.mutable_mesh()->set_draco(std::move(input->draco));

  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options.connection);
  if (!client.ok()) return client.status();

  const auto request_start = std::chrono::steady_clock::now();
  absl::StatusOr<EditReply> reply = (*client)->Edit(request, on_progress);
  const double request_ms = MillisecondsSince(request_start);
  if (!reply.ok()) return reply.status();

  EditCommandResult result;
  result.input_faces = input->mesh.num_faces();
  result.input_vertices = input->mesh.num_vertices();
  const auto decode_start = std::chrono::steady_clock::now();
  absl::StatusOr<Mesh> edited = DecodeDraco(reply->draco);
  if (!edited.ok()) {
    return absl::InternalError(absl::StrCat(
        "the edited mesh the server returned does not decode: ", edited.status().message()));
  }
  const double decode_ms = MillisecondsSince(decode_start);
  const v1::EditSummary& summary = reply->summary;
  if (edited->num_faces() != summary.face_count() ||
      edited->num_vertices() != summary.vertex_count() ||
      reply->segmentation.face_patch.size() != edited->num_faces()) {
    return absl::InternalError(absl::StrCat(
        "the edited mesh has ", edited->num_faces(), " faces and ", edited->num_vertices(),
        " vertices, the summary says ", summary.face_count(), " and ", summary.vertex_count(),
        ", the segmentation has ", reply->segmentation.face_patch.size(), " face labels"));
  }
  result.edited_mesh = *std::move(edited);
  result.reply = *std::move(reply);

  const auto write_start = std::chrono::steady_clock::now();
  result.edited_mesh_path = (std::filesystem::path(options.out_dir) / "edited.ply").string();
  if (absl::Status s = WritePlyFile(result.edited_mesh_path, result.edited_mesh); !s.ok()) {
    return WithPath(s, result.edited_mesh_path);
  }

  SegmentCommandResult& segmentation = result.segmentation;
  segmentation.input_faces = result.edited_mesh.num_faces();
  segmentation.input_vertices = result.edited_mesh.num_vertices();
  segmentation.total_ms = input->encode_ms + request_ms + decode_ms;
  ResultJsonContext context;
  // The segmentation's face ids are the edited mesh's.
  context.input_path = result.edited_mesh_path;
  context.faces = segmentation.input_faces;
  context.vertices = segmentation.input_vertices;
  context.total_ms = segmentation.total_ms;
  context.client_timings_ms = {{"read", input->read_ms},
                               {"encode", input->encode_ms},
                               {"request", request_ms},
                               {"decode", decode_ms}};
  context.extra_members = [&options, &result](JsonWriter& w) {
    WriteEditObject(w, options, result);
  };
  if (absl::Status s = WriteSegmentationFiles(options.out_dir, result.edited_mesh,
                                              result.reply.segmentation, context, &segmentation);
      !s.ok()) {
    return s;
  }
  segmentation.client_timings_ms = context.client_timings_ms;
  segmentation.client_timings_ms.emplace_back("write", MillisecondsSince(write_start));
  segmentation.reply = result.reply.segmentation;
  return result;
}

void PrintEditSummary(std::ostream& out, const EditCommandResult& result) {
  const v1::EditSummary& summary = result.reply.summary;
  out << "input    " << result.input_faces << " faces, " << result.input_vertices
      << " vertices\n";
  char buf[160];
  out << "edited   " << summary.blends_size() << (summary.blends_size() == 1 ? " blend" : " blends")
      << ":\n";
  for (const v1::EditedBlend& blend : summary.blends()) {
    const std::string id =
        blend.has_patch_id() ? absl::StrCat("patch ", blend.patch_id()) : std::string("new");
    std::string supports;
    for (const uint32_t s : blend.supports()) {
      absl::StrAppend(&supports, supports.empty() ? "" : ", ", s);
    }
    std::snprintf(buf, sizeof(buf), "  %-10s r %.6g -> %.6g  (supports %s)\n", id.c_str(),
                  blend.old_radius(), blend.new_radius(), supports.c_str());
    out << buf;
  }
  const v1::EditStatistics& s = summary.statistics();
  constexpr double kDegrees = 180.0 / 3.14159265358979323846;
  std::snprintf(buf, sizeof(buf),
                "zone     %llu faces -> %llu faces, %llu input vertices kept, smallest angle "
                "%.1f deg (input %.1f deg)\n",
                static_cast<unsigned long long>(s.zone_faces_in()),
                static_cast<unsigned long long>(s.zone_faces_out()),
                static_cast<unsigned long long>(s.kept_vertices()),
                s.min_angle_zone() * kDegrees, s.min_angle_input() * kDegrees);
  out << buf;
  out << "edited mesh segmentation:\n";
  PrintSegmentSummary(out, result.segmentation);
  out << "         " << result.edited_mesh_path << '\n';
}

}  // namespace blendseg::client
