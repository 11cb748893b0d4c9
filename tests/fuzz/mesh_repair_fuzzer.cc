// mesh_repair_fuzzer: ValidateMesh and RepairMesh on a decoded mesh.
//
// Two input encodings, picked by the first bytes:
//  - a PLY file ("ply..."), decoded with ReadMeshFromBuffer: the seeds are
//    crops of real meshes, so the fuzzer starts from realistic topology;
//  - anything else is a compact mesh: byte 0 = repair option bits, byte 1 =
//    vertex count - 1, then 3 signed bytes per vertex (coordinates on a small
//    integer grid, so that duplicate vertices, zero-area and duplicate faces
//    and non-manifold edges are common), then 3 bytes per face (vertex
//    indices modulo the vertex count).
//
// Invariants (repair.h): RepairMesh fails exactly when ValidateMesh does or no
// face is left; the working mesh validates, references every vertex, and
// input_face / working_face are inverse maps; with the corresponding options
// the result has no welded-away duplicate position, no face with a repeated
// corner and no two faces on the same three vertices; actions come in
// RepairKind order, once each, with at most 16 examples.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <set>
#include <string_view>
#include <vector>

#include "fuzz/fuzz_check.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"
#include "mesh/repair.h"

namespace {

// Small enough that one input runs in milliseconds.
constexpr uint64_t kMaxFaces = 1 << 16;

struct Input {
  blendseg::Mesh mesh;
  blendseg::RepairOptions options;
};

bool DecodeInput(std::string_view bytes, Input* input) {
  if (bytes.substr(0, 3) == "ply") {
    absl::StatusOr<blendseg::Mesh> mesh =
        blendseg::ReadMeshFromBuffer(bytes, blendseg::MeshFormat::kPly);
    if (!mesh.ok()) return false;
    input->mesh = *std::move(mesh);
    return true;
  }
  if (bytes.size() < 2) return false;
  const uint8_t bits = static_cast<uint8_t>(bytes[0]);
  input->options.weld_duplicate_vertices = bits & 1;
  input->options.drop_zero_area_faces = bits & 2;
  input->options.drop_duplicate_faces = bits & 4;
  input->options.orient_faces = bits & 8;
  const size_t num_vertices = static_cast<uint8_t>(bytes[1]) + size_t{1};
  bytes.remove_prefix(2);
  for (size_t v = 0; v < num_vertices && bytes.size() >= 3; ++v, bytes.remove_prefix(3)) {
    input->mesh.positions.emplace_back(static_cast<int8_t>(bytes[0]), static_cast<int8_t>(bytes[1]),
                                       static_cast<int8_t>(bytes[2]));
  }
  if (input->mesh.positions.empty()) return false;
  const size_t nv = input->mesh.positions.size();
  for (; bytes.size() >= 3; bytes.remove_prefix(3)) {
    input->mesh.faces.push_back({static_cast<int32_t>(static_cast<uint8_t>(bytes[0]) % nv),
                                 static_cast<int32_t>(static_cast<uint8_t>(bytes[1]) % nv),
                                 static_cast<int32_t>(static_cast<uint8_t>(bytes[2]) % nv)});
  }
  return true;
}

// The weld's key: the bit pattern with -0.0 folded into +0.0.
std::array<uint64_t, 3> PositionKey(const Eigen::Vector3d& p) {
  std::array<uint64_t, 3> key;
  for (int a = 0; a < 3; ++a) {
    const double x = p[a] == 0.0 ? 0.0 : p[a];
    std::memcpy(&key[a], &x, sizeof(x));
  }
  return key;
}

void CheckRepaired(const blendseg::Mesh& input, const blendseg::RepairOptions& options,
                   const blendseg::MeshLimits& limits, const blendseg::RepairedMesh& repaired) {
  const blendseg::Mesh& mesh = repaired.mesh;
  BLENDSEG_FUZZ_CHECK(!mesh.faces.empty(), "repair succeeded with no face left");
  BLENDSEG_FUZZ_CHECK(mesh.faces.size() <= input.faces.size(), "repair added faces");
  BLENDSEG_FUZZ_CHECK(mesh.positions.size() <= input.positions.size(), "repair added vertices");
  BLENDSEG_FUZZ_CHECK(blendseg::ValidateMesh(mesh, limits).ok(), "working mesh does not validate");

  BLENDSEG_FUZZ_CHECK(repaired.input_face.size() == mesh.faces.size(), "input_face size");
  BLENDSEG_FUZZ_CHECK(repaired.working_face.size() == input.faces.size(), "working_face size");
  for (size_t f = 0; f < repaired.input_face.size(); ++f) {
    const int32_t in = repaired.input_face[f];
    BLENDSEG_FUZZ_CHECK(in >= 0 && static_cast<size_t>(in) < input.faces.size(),
                        "input_face out of range");
    BLENDSEG_FUZZ_CHECK(repaired.working_face[in] == static_cast<int32_t>(f),
                        "working_face is not the inverse of input_face");
  }
  const size_t kept = static_cast<size_t>(std::count_if(
      repaired.working_face.begin(), repaired.working_face.end(), [](int32_t w) { return w >= 0; }));
  BLENDSEG_FUZZ_CHECK(kept == mesh.faces.size(), "working_face keeps a face input_face lacks");

  std::vector<uint8_t> referenced(mesh.positions.size(), 0);
  std::set<std::array<int32_t, 3>> corner_sets;
  for (const blendseg::Triangle& t : mesh.faces) {
    for (int32_t v : t) referenced[v] = 1;
    if (options.drop_zero_area_faces) {
      BLENDSEG_FUZZ_CHECK(t[0] != t[1] && t[1] != t[2] && t[0] != t[2],
                          "a face with a repeated corner survived");
    }
    if (options.drop_duplicate_faces) {
      std::array<int32_t, 3> sorted = t;
      std::sort(sorted.begin(), sorted.end());
      BLENDSEG_FUZZ_CHECK(corner_sets.insert(sorted).second, "a duplicate face survived");
    }
  }
  BLENDSEG_FUZZ_CHECK(std::all_of(referenced.begin(), referenced.end(), [](uint8_t r) { return r; }),
                      "working mesh has an unreferenced vertex");
  if (options.weld_duplicate_vertices) {
    std::set<std::array<uint64_t, 3>> keys;
    for (const Eigen::Vector3d& p : mesh.positions) {
      BLENDSEG_FUZZ_CHECK(keys.insert(PositionKey(p)).second, "two working vertices share a position");
    }
  }

  int previous_kind = 0;
  for (const blendseg::RepairAction& action : repaired.actions) {
    const int kind = static_cast<int>(action.kind);
    BLENDSEG_FUZZ_CHECK(kind > previous_kind, "actions not in RepairKind order or repeated");
    previous_kind = kind;
    BLENDSEG_FUZZ_CHECK(action.examples.size() <= 16, "more than 16 examples");
    BLENDSEG_FUZZ_CHECK(action.count >= action.examples.size(), "fewer elements than examples");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Input input;
  if (!DecodeInput(std::string_view(reinterpret_cast<const char*>(data), size), &input)) return 0;
  blendseg::MeshLimits limits;
  limits.max_faces = kMaxFaces;

  const absl::Status valid = blendseg::ValidateMesh(input.mesh, limits);
  absl::StatusOr<blendseg::RepairedMesh> repaired =
      blendseg::RepairMesh(input.mesh, input.options, limits);
  if (!valid.ok()) {
    BLENDSEG_FUZZ_CHECK(repaired.status() == valid, "RepairMesh disagrees with ValidateMesh");
    return 0;
  }
  if (!repaired.ok()) {
    BLENDSEG_FUZZ_CHECK(absl::IsInvalidArgument(repaired.status()),
                        "a valid mesh failed repair with a code other than INVALID_ARGUMENT");
    return 0;
  }
  CheckRepaired(input.mesh, input.options, limits, *repaired);
  return 0;
}
