// pipeline_fuzzer: the whole segmentation pipeline (RunSegmentation) and,
// when it finds blends, EditBlends, on small meshes with random options.
//
// Input layout (every byte optional: a short input means defaults):
//   byte 0      mesh kind: rounded box, icosphere, cylinder tube, grid plane,
//               or a compact mesh (int8 grid coordinates + uint8 indices, as
//               mesh_repair_fuzzer), each at most ~300 faces;
//   bytes 1-4   the shape's parameters;
//   byte 5      scale exponent: coordinates times 10^(b - 128) / 4, i.e.
//               1e-32 .. 1e32 (huge and tiny coordinates);
//   then        one selector byte per blendseg.v1.SegmentOptions field (in
//               descriptor order, so a new field is fuzzed too): unset,
//               NaN, +inf, -inf, 0, -1, 1e300, 1e-300, an int 0..255, the
//               default times 0..8, or 8 raw bytes as a double;
//   then        an edit operation, radius byte and remesh-iteration byte;
//   the rest    the compact mesh's bytes (kind 4).
// Options go through OptionsFromProto, as the service does; what it refuses
// is not run.
//
// Invariants: the pipeline returns OK, INVALID_ARGUMENT or, past the 2 s
// deadline on its CancelToken, DEADLINE_EXCEEDED (never INTERNAL, UNKNOWN or
// a crash); an OK result has one patch id per input face, ids in range and
// patches[i].id == i; EditBlends returns OK or one of its documented codes;
// an input that runs for more than 5 s wall-clock (the token not honoured)
// aborts: a stall is a finding.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <mutex>
#include <optional>
#include <string_view>
#include <thread>
#include <vector>

#include "blendseg/v1/blendseg.pb.h"
#include "common/cancel.h"
#include "common/stage.h"
#include "editing/edit_blends.h"
#include "fuzz/fuzz_check.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "pipeline/segment.h"
#include "server/convert.h"
#include "shapes/shapes.h"
#include "testing/option_fields.h"

namespace {

using blendseg::Mesh;
using Clock = std::chrono::steady_clock;

constexpr auto kDeadline = std::chrono::seconds(2);
constexpr auto kStall = std::chrono::seconds(5);
constexpr size_t kMaxFaces = 400;

class Bytes {
 public:
  explicit Bytes(std::string_view data) : data_(data) {}
  uint8_t Next(uint8_t fallback = 0) {
    if (data_.empty()) return fallback;
    const uint8_t b = static_cast<uint8_t>(data_[0]);
    data_.remove_prefix(1);
    return b;
  }
  double NextDouble() {
    double d = 0;
    if (data_.size() < sizeof(d)) return 0;
    std::memcpy(&d, data_.data(), sizeof(d));
    data_.remove_prefix(sizeof(d));
    return d;
  }
  std::string_view rest() const { return data_; }

 private:
  std::string_view data_;
};

Mesh CompactMesh(Bytes& in) {
  Mesh mesh;
  const size_t nv = in.Next() % 64 + 1;
  for (size_t v = 0; v < nv; ++v) {
    const auto c = [&] { return static_cast<double>(static_cast<int8_t>(in.Next())); };
    const double x = c(), y = c(), z = c();
    mesh.positions.emplace_back(x, y, z);
  }
  while (in.rest().size() >= 3 && mesh.faces.size() < kMaxFaces) {
    const auto i = [&] { return static_cast<int32_t>(in.Next() % nv); };
    const int32_t a = i(), b = i(), c = i();
    mesh.faces.push_back({a, b, c});
  }
  return mesh;
}

Mesh ShapeMesh(uint8_t kind, Bytes& in) {
  const uint8_t p1 = in.Next(128), p2 = in.Next(128), p3 = in.Next(128), p4 = in.Next(128);
  switch (kind % 5) {
    case 0: {
      blendseg::RoundedBoxSpec spec;
      spec.size = Eigen::Vector3d(10 + p1 % 30, 10 + p2 % 30, 10 + p3 % 30);
      spec.radius = (p4 % 40) / 10.0;  // 0 .. 3.9 < size / 2
      // Coarse enough for ~230 faces (a triangle of edge e covers ~0.43 e^2).
      const double area = 2 * (spec.size.x() * spec.size.y() + spec.size.y() * spec.size.z() +
                               spec.size.x() * spec.size.z());
      spec.edge_length = std::max(std::sqrt(area / 100), spec.radius / 2 + 0.5);
      return MakeRoundedBox(spec).mesh;
    }
    case 1: return blendseg::MakeIcosphere(1 + p1 % 20, p2 % 2);  // 20 or 80 faces
    case 2: return blendseg::MakeCylinderTube(1 + p1 % 20, 1 + p2 % 40, 3 + p3 % 20, 1 + p4 % 5);
    case 3: return blendseg::MakeGridPlane(1 + p1 % 50, 1 + p2 % 12);
    default: return {};  // the compact mesh, from the end of the input
  }
}

// OptionValue is the next field's value; nullopt = leave it unset.
std::optional<double> OptionValue(Bytes& in, double default_value) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  switch (in.Next() % 16) {
    case 6: return std::numeric_limits<double>::quiet_NaN();
    case 7: return kInf;
    case 8: return -kInf;
    case 9: return 0.0;
    case 10: return -1.0;
    case 11: return 1e300;
    case 12: return 1e-300;
    case 13: return in.Next();
    case 14: return default_value * (in.Next() / 32.0);
    case 15: return in.NextDouble();
    default: return std::nullopt;  // 10 of 16: most fields keep their default
  }
}

// Watchdog aborts the process when an input runs longer than kStall.
class Watchdog {
 public:
  Watchdog() : thread_([this] { Watch(); }) {}
  ~Watchdog() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

 private:
  void Watch() {
    std::unique_lock<std::mutex> lock(mu_);
    if (!cv_.wait_for(lock, kStall, [this] { return done_; })) {
      std::fprintf(stderr, "pipeline_fuzzer: an input ran for more than %lld s; the cancel "
                           "token's %lld s deadline was not honoured (a stall)\n",
                   static_cast<long long>(kStall.count()),
                   static_cast<long long>(kDeadline.count()));
      std::abort();
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

void CheckResult(const Mesh& mesh, const blendseg::SegmentResult& result) {
  BLENDSEG_FUZZ_CHECK(result.face_patch.size() == mesh.faces.size(),
                      "face_patch does not have one entry per input face");
  for (int32_t id : result.face_patch) {
    BLENDSEG_FUZZ_CHECK(id >= 0 && static_cast<size_t>(id) < result.patches.size(),
                        "a face's patch id is out of range");
  }
  for (size_t i = 0; i < result.patches.size(); ++i) {
    BLENDSEG_FUZZ_CHECK(result.patches[i].id == static_cast<int32_t>(i), "patches[i].id != i");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Bytes in(std::string_view(reinterpret_cast<const char*>(data), size));
  const uint8_t kind = in.Next();
  Mesh mesh = ShapeMesh(kind, in);
  const int scale_exponent = static_cast<int>(in.Next(128)) - 128;
  const double scale = std::pow(10.0, scale_exponent / 4.0);

  // Options through the API, with each field's default from OptionsToProto.
  const blendseg::v1::SegmentOptions defaults =
      blendseg::server::OptionsToProto(blendseg::SegmentOptions{});
  blendseg::v1::SegmentOptions proto;
  for (const blendseg::testing::OptionField& field :
       blendseg::testing::OptionFieldsOf(blendseg::v1::SegmentOptions::descriptor())) {
    const std::optional<double> value =
        OptionValue(in, blendseg::testing::OptionFieldValue(defaults, field));
    if (!value.has_value()) continue;
    blendseg::testing::SetOptionField(&proto, field, *value);
  }
  const uint8_t operation = in.Next(1);
  const uint8_t radius_byte = in.Next(16);
  const uint8_t iterations = in.Next(3);
  if (kind % 5 == 4) mesh = CompactMesh(in);
  if (mesh.faces.empty() || mesh.faces.size() > kMaxFaces) return 0;
  for (Eigen::Vector3d& p : mesh.positions) p *= scale;

  absl::StatusOr<blendseg::SegmentOptions> options = blendseg::server::OptionsFromProto(proto);
  if (!options.ok()) return 0;

  blendseg::CancelToken token;
  token.SetDeadline(Clock::now() + kDeadline);
  blendseg::RunContext context;
  context.cancel = &token;
  Watchdog watchdog;
  blendseg::MeshLimits limits;
  limits.max_faces = kMaxFaces;
  absl::StatusOr<blendseg::SegmentResult> result =
      blendseg::RunSegmentation(mesh, *options, blendseg::SegmentOutputs{}, limits, context);
  const absl::StatusCode code = result.status().code();
  BLENDSEG_FUZZ_CHECK(code == absl::StatusCode::kOk || code == absl::StatusCode::kInvalidArgument ||
                          code == absl::StatusCode::kDeadlineExceeded,
                      blendseg::fuzz::StatusText("RunSegmentation", result.status()));
  if (!result.ok()) return 0;
  CheckResult(mesh, *result);

  const bool has_blend = std::any_of(result->patches.begin(), result->patches.end(),
                                     [](const blendseg::Patch& p) {
                                       return p.patch_class == blendseg::PatchClass::kBlend;
                                     });
  if (!has_blend && operation % 5 != 4) return 0;
  blendseg::EditSpec spec;
  spec.operation = static_cast<blendseg::EditOperation>(operation % 5 + 1);
  spec.radius = scale * (radius_byte + 1) / 16.0;
  spec.scale = (radius_byte + 1) / 64.0;
  spec.profile = {{0.0, spec.radius}, {1.0, 2 * spec.radius}};
  if (spec.operation == blendseg::EditOperation::kAddBlends) spec.profile.clear();
  if (!blendseg::ValidateEditSpec(spec).ok()) return 0;
  blendseg::EditOptions edit_options;
  edit_options.remesh_iterations = iterations % 4;
  absl::StatusOr<blendseg::EditResult> edit = blendseg::EditBlends(
      mesh, result->face_patch, result->patches, spec, edit_options, context);
  const absl::StatusCode edit_code = edit.status().code();
  BLENDSEG_FUZZ_CHECK(
      edit_code == absl::StatusCode::kOk || edit_code == absl::StatusCode::kInvalidArgument ||
          edit_code == absl::StatusCode::kNotFound ||
          edit_code == absl::StatusCode::kFailedPrecondition ||
          edit_code == absl::StatusCode::kDeadlineExceeded,
      blendseg::fuzz::StatusText("EditBlends", edit.status()));
  return 0;
}
