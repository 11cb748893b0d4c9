#include "result_json.h"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "json_writer.h"

namespace blendseg::client {
namespace {

// EnumKey strips `prefix` from the proto enum value name and lowercases it.
std::string EnumKey(const google::protobuf::EnumDescriptor* descriptor, int number,
                    const std::string& prefix, const std::string& fallback_prefix) {
  const google::protobuf::EnumValueDescriptor* value = descriptor->FindValueByNumber(number);
  if (value == nullptr) return absl::StrCat(fallback_prefix, number);
  std::string name = value->name();
  if (absl::StartsWith(name, prefix)) name = name.substr(prefix.size());
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

void WriteVec3(JsonWriter& w, const v1::Vec3& v) { w.Vec3(v.x(), v.y(), v.z()); }

// "offset" for BLEND_FIT_START_OFFSET, etc.
std::string BlendStartName(v1::BlendFitStart start) {
  return EnumKey(v1::BlendFitStart_descriptor(), start, "BLEND_FIT_START_", "start_");
}

// [[t, r], ...] as result-schema.md gives radius_profile.
void WriteRadiusProfile(JsonWriter& w,
                        const google::protobuf::RepeatedPtrField<v1::RadiusSample>& profile) {
  w.BeginArray();
  for (const v1::RadiusSample& sample : profile) {
    w.BeginArray();
    w.Double(sample.t());
    w.Double(sample.radius());
    w.EndArray();
  }
  w.EndArray();
}

// {"points": [...], "closed": bool, "bspline": {...}}; bspline only when fitted.
void WriteTrajectory(JsonWriter& w, const v1::Trajectory& trajectory) {
  w.BeginObject();
  w.Key("points");
  w.BeginArray();
  for (const v1::Vec3& p : trajectory.points()) WriteVec3(w, p);
  w.EndArray();
  w.Key("closed");
  w.Bool(trajectory.closed());
  if (trajectory.has_bspline() && trajectory.bspline().control_points_size() > 0) {
    const v1::BSpline& s = trajectory.bspline();
    w.Key("bspline");
    w.BeginObject();
    w.Key("degree");
    w.Uint(s.degree());
    w.Key("knots");
    w.BeginArray();
    for (const double k : s.knots()) w.Double(k);
    w.EndArray();
    w.Key("control_points");
    w.BeginArray();
    for (const v1::Vec3& p : s.control_points()) WriteVec3(w, p);
    w.EndArray();
    w.EndObject();
  }
  w.EndObject();
}

void WriteParams(JsonWriter& w, const v1::Patch& patch) {
  switch (patch.params_case()) {
    case v1::Patch::kPlane:
      w.Key("params");
      w.BeginObject();
      w.Key("point");
      WriteVec3(w, patch.plane().point());
      w.Key("normal");
      WriteVec3(w, patch.plane().normal());
      w.EndObject();
      break;
    case v1::Patch::kCylinder:
      w.Key("params");
      w.BeginObject();
      w.Key("axis_point");
      WriteVec3(w, patch.cylinder().axis_point());
      w.Key("axis_dir");
      WriteVec3(w, patch.cylinder().axis_dir());
      w.Key("radius");
      w.Double(patch.cylinder().radius());
      w.EndObject();
      break;
    case v1::Patch::kCone:
      w.Key("params");
      w.BeginObject();
      w.Key("apex");
      WriteVec3(w, patch.cone().apex());
      w.Key("axis_dir");
      WriteVec3(w, patch.cone().axis_dir());
      w.Key("half_angle");
      w.Double(patch.cone().half_angle());
      w.EndObject();
      break;
    case v1::Patch::kSphere:
      w.Key("params");
      w.BeginObject();
      w.Key("center");
      WriteVec3(w, patch.sphere().center());
      w.Key("radius");
      w.Double(patch.sphere().radius());
      w.EndObject();
      break;
    case v1::Patch::kTorus:
      w.Key("params");
      w.BeginObject();
      w.Key("center");
      WriteVec3(w, patch.torus().center());
      w.Key("axis_dir");
      WriteVec3(w, patch.torus().axis_dir());
      w.Key("major_radius");
      w.Double(patch.torus().major_radius());
      w.Key("minor_radius");
      w.Double(patch.torus().minor_radius());
      w.EndObject();
      break;
    case v1::Patch::kBlend: {
      const v1::BlendParams& b = patch.blend();
      w.Key("blend");
      w.BeginObject();
      w.Key("radius");
      w.Double(b.radius());
      if (b.radius_profile_size() > 0) {
        w.Key("radius_profile");
        WriteRadiusProfile(w, b.radius_profile());
      }
      w.Key("trajectory");
      WriteTrajectory(w, b.trajectory());
      w.Key("supports");
      w.BeginArray();
      for (const uint32_t id : b.supports()) w.Uint(id);
      w.EndArray();
      if (b.sections_size() > 0) {
        w.Key("sections");
        w.BeginArray();
        for (const v1::BlendSection& section : b.sections()) {
          w.BeginObject();
          w.Key("radius");
          w.Double(section.radius());
          if (section.radius_profile_size() > 0) {
            w.Key("radius_profile");
            WriteRadiusProfile(w, section.radius_profile());
          }
          w.Key("trajectory");
          WriteTrajectory(w, section.trajectory());
          w.EndObject();
        }
        w.EndArray();
      }
      if (b.has_convergence()) {
        const v1::BlendConvergence& c = b.convergence();
        w.Key("convergence");
        w.BeginObject();
        w.Key("start");
        w.String(BlendStartName(c.start()));
        w.Key("iterations");
        w.Uint(c.iterations());
        w.Key("energy");
        w.Double(c.energy());
        w.Key("rms_residual");
        w.Double(c.rms_residual());
        w.Key("converged");
        w.Bool(c.converged());
        w.EndObject();
      }
      w.EndObject();
      break;
    }
    case v1::Patch::kFreeform:
      w.Key("params");
      w.BeginObject();
      w.EndObject();
      break;
    case v1::Patch::PARAMS_NOT_SET:
      break;
  }
}

void WritePatch(JsonWriter& w, const v1::Patch& patch) {
  w.BeginObject();
  w.Key("id");
  w.Uint(patch.id());
  w.Key("class");
  w.String(PatchClassKey(patch.patch_class()));
  WriteParams(w, patch);
  w.Key("area");
  w.Double(patch.area());
  w.Key("faces");
  w.Uint(patch.face_count());
  w.Key("rms_error");
  w.Double(patch.rms_error());
  w.Key("max_error");
  w.Double(patch.max_error());
  w.EndObject();
}

template <typename T>
void WriteNumberArray(JsonWriter& w, const std::vector<T>& values) {
  w.BeginArray();
  for (const T v : values) {
    if constexpr (std::is_floating_point_v<T>) {
      w.Double(static_cast<double>(v));
    } else {
      w.Uint(v);
    }
  }
  w.EndArray();
}

}  // namespace

std::string StageKey(v1::Stage stage) {
  return EnumKey(v1::Stage_descriptor(), static_cast<int>(stage), "STAGE_", "stage_");
}

std::string PatchClassKey(v1::PatchClass patch_class) {
  return EnumKey(v1::PatchClass_descriptor(), static_cast<int>(patch_class), "PATCH_CLASS_",
                 "class_");
}

std::string RepairKindKey(v1::RepairKind kind) {
  return EnumKey(v1::RepairKind_descriptor(), static_cast<int>(kind), "REPAIR_KIND_", "repair_");
}

absl::Status WriteResultJson(std::ostream& out, const SegmentReply& reply,
                             const ResultJsonContext& context) {
  const uint64_t faces = context.faces;
  if (reply.face_patch.size() != faces) {
    return absl::InvalidArgumentError(
        absl::StrCat("result has ", reply.face_patch.size(), " face labels but the input mesh has ",
                     faces, " faces"));
  }
  if (!reply.face_initial_class.empty() && reply.face_initial_class.size() != faces) {
    return absl::InvalidArgumentError(absl::StrCat("result has ", reply.face_initial_class.size(),
                                                   " initial classes for ", faces, " faces"));
  }
  if ((!reply.face_k1.empty() && reply.face_k1.size() != faces) ||
      (!reply.face_k2.empty() && reply.face_k2.size() != faces)) {
    return absl::InvalidArgumentError(absl::StrCat("result has ", reply.face_k1.size(), "/",
                                                   reply.face_k2.size(),
                                                   " principal curvatures for ", faces, " faces"));
  }

  JsonWriter w(out);
  w.BeginObject(/*multiline=*/true);

  w.Key("input");
  w.String(context.input_path);

  w.Key("mesh");
  w.BeginObject();
  w.Key("faces");
  w.Uint(faces);
  w.Key("vertices");
  w.Uint(context.vertices);
  w.EndObject();

  w.Key("face_patch");
  WriteNumberArray(w, reply.face_patch);

  w.Key("patches");
  w.BeginArray(/*multiline=*/true);
  for (const v1::Patch& patch : reply.patches) WritePatch(w, patch);
  w.EndArray();

  w.Key("timings_ms");
  w.BeginObject();
  w.Key("total");
  w.Double(context.total_ms);
  for (const v1::StageTiming& t : reply.summary.timings()) {
    w.Key(StageKey(t.stage()));
    w.Double(t.ms());
  }
  w.EndObject();

  w.Key("client_timings_ms");
  w.BeginObject();
  for (const auto& [name, ms] : context.client_timings_ms) {
    w.Key(name);
    w.Double(ms);
  }
  w.EndObject();

  w.Key("repairs");
  w.BeginArray(/*multiline=*/true);
  for (const v1::MeshRepair& r : reply.summary.repairs()) {
    w.BeginObject();
    w.Key("kind");
    w.String(RepairKindKey(r.kind()));
    w.Key("count");
    w.Uint(r.count());
    w.Key("detail");
    w.String(r.detail());
    w.Key("examples");
    w.BeginArray();
    for (const uint64_t e : r.examples()) w.Uint(e);
    w.EndArray();
    w.EndObject();
  }
  w.EndArray();

  const v1::SegmentStatistics& s = reply.summary.statistics();
  w.Key("statistics");
  w.BeginObject();
  w.Key("input_faces");
  w.Uint(s.input_faces());
  w.Key("input_vertices");
  w.Uint(s.input_vertices());
  w.Key("working_faces");
  w.Uint(s.working_faces());
  w.Key("patches");
  w.Uint(s.patches());
  w.Key("superfacets");
  w.Uint(s.superfacets());
  w.Key("superfacet_iterations");
  w.Uint(s.superfacet_iterations());
  w.Key("superfacets_converged");
  w.Bool(s.superfacets_converged());
  w.Key("instances");
  w.Uint(s.instances());
  w.Key("noise_sigma");
  w.Double(s.noise_sigma());
  w.Key("fit_tolerance");
  w.Double(s.fit_tolerance());
  w.EndObject();

  if (!reply.face_initial_class.empty()) {
    w.Key("face_initial_class");
    WriteNumberArray(w, reply.face_initial_class);
  }
  if (!reply.face_k1.empty()) {
    w.Key("face_k1");
    WriteNumberArray(w, reply.face_k1);
  }
  if (!reply.face_k2.empty()) {
    w.Key("face_k2");
    WriteNumberArray(w, reply.face_k2);
  }
  if (context.extra_members) context.extra_members(w);

  w.EndObject();
  if (!w.Finish()) {
    return absl::InternalError(w.misused() ? "result.json writer misuse (a bug in blendseg)"
                                           : "writing result.json failed (disk full?)");
  }
  return absl::OkStatus();
}

absl::Status WriteResultJsonFile(const std::string& path, const SegmentReply& reply,
                                 const ResultJsonContext& context) {
  const std::string tmp = path + ".tmp";
  {
    // A larger buffer: face_patch is millions of small writes. It is set
    // before open() and outlives the stream.
    std::vector<char> buffer(1 << 20);
    std::ofstream out;
    out.rdbuf()->pubsetbuf(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    out.open(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      const int err = errno;
      const std::string message = absl::StrCat("cannot create ", tmp, ": ", std::strerror(err));
      if (err == EACCES || err == EROFS) return absl::PermissionDeniedError(message);
      if (err == ENOENT) return absl::NotFoundError(message);
      return absl::InternalError(message);
    }
    absl::Status status = WriteResultJson(out, reply, context);
    out.close();
    if (status.ok() && !out) status = absl::InternalError(absl::StrCat("writing ", tmp, " failed"));
    if (!status.ok()) {
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);
      return status;
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path, ": ", ec.message()));
  }
  return absl::OkStatus();
}

}  // namespace blendseg::client
