// segment_request_fuzzer: bytes parsed as a blendseg.v1.SegmentRequest, then
// the conversions the service makes before it queues the pipeline:
// CheckMeshRequest, OptionsFromProto, ContentFromProto / OutputsFor and, as
// the worker does, MeshFromProto. The pipeline itself is not run (too slow
// for fuzzing).
//
// Invariants (convert.h): a request CheckMeshRequest refuses is refused by
// MeshFromProto too; a mesh MeshFromProto returns validates, and a RawMesh
// keeps its counts; accepted options survive OptionsToProto/OptionsFromProto.
#include <cstddef>
#include <cstdint>
#include <string>

#include "blendseg/v1/blendseg.pb.h"
#include "fuzz/fuzz_check.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "server/convert.h"

namespace {

// Small enough that one input runs in milliseconds.
constexpr uint64_t kMaxFaces = 1 << 16;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  blendseg::v1::SegmentRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  blendseg::MeshLimits limits;
  limits.max_faces = kMaxFaces;

  const absl::Status checked = blendseg::server::CheckMeshRequest(request.mesh(), limits);
  absl::StatusOr<blendseg::Mesh> mesh = blendseg::server::MeshFromProto(request.mesh(), limits);
  if (!checked.ok()) {
    BLENDSEG_FUZZ_CHECK(!mesh.ok(), "MeshFromProto accepted a mesh CheckMeshRequest refused");
  }
  if (mesh.ok()) {
    BLENDSEG_FUZZ_CHECK(blendseg::ValidateMesh(*mesh, limits).ok(),
                        "MeshFromProto returned a mesh that does not validate");
    if (request.mesh().has_raw()) {
      const blendseg::v1::RawMesh& raw = request.mesh().raw();
      BLENDSEG_FUZZ_CHECK(mesh->positions.size() * 3 == static_cast<size_t>(raw.positions_size()),
                          "vertex count differs from the RawMesh");
      BLENDSEG_FUZZ_CHECK(mesh->faces.size() * 3 == static_cast<size_t>(raw.indices_size()),
                          "face count differs from the RawMesh");
    }
  }

  absl::StatusOr<blendseg::SegmentOptions> options =
      blendseg::server::OptionsFromProto(request.options());
  if (options.ok()) {
    const blendseg::v1::SegmentOptions full = blendseg::server::OptionsToProto(*options);
    absl::StatusOr<blendseg::SegmentOptions> again = blendseg::server::OptionsFromProto(full);
    BLENDSEG_FUZZ_CHECK(again.ok(), "OptionsFromProto refused what OptionsToProto wrote");
    BLENDSEG_FUZZ_CHECK(
        blendseg::server::OptionsToProto(*again).SerializeAsString() == full.SerializeAsString(),
        "options changed in an OptionsToProto/OptionsFromProto round trip");
  }
  const blendseg::server::ResultContent content =
      blendseg::server::ContentFromProto(request.content());
  (void)blendseg::server::OutputsFor(content);
  return 0;
}
