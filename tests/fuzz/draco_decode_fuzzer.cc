// draco_decode_fuzzer: arbitrary bytes through DecodeDraco, the first thing a
// Segment request with mesh.draco reaches on the worker.
//
// Invariants: a decoded mesh has only in-range corners (the codec checks
// them), and a decoded mesh that validates re-encodes losslessly in order and
// decodes again to the same faces and vertex count, unless a coordinate is
// beyond float range (a DT_FLOAT64 stream can hold one; EncodeDraco stores
// float32 and must refuse it with INVALID_ARGUMENT).
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>

#include "fuzz/fuzz_check.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"

namespace {

using blendseg::fuzz::StatusText;

bool CornersInRange(const blendseg::Mesh& mesh) {
  for (const blendseg::Triangle& t : mesh.faces) {
    for (int32_t v : t) {
      if (v < 0 || static_cast<size_t>(v) >= mesh.positions.size()) return false;
    }
  }
  return true;
}

bool FitsFloat(const blendseg::Mesh& mesh) {
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  for (const Eigen::Vector3d& p : mesh.positions) {
    if (p.cwiseAbs().maxCoeff() > kFloatMax) return false;
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<blendseg::Mesh> mesh = blendseg::DecodeDraco(bytes);
  if (!mesh.ok()) return 0;
  BLENDSEG_FUZZ_CHECK(CornersInRange(*mesh), "decoded corner out of range");
  // Non-finite coordinates decode (ValidateMesh refuses them later) but do
  // not encode; the round trip is for meshes the service would accept.
  if (!blendseg::ValidateMesh(*mesh).ok()) return 0;

  blendseg::DracoEncodeOptions lossless;
  lossless.position_quantization_bits = 0;
  lossless.preserve_order = true;
  absl::StatusOr<std::string> encoded = blendseg::EncodeDraco(*mesh, lossless);
  if (!FitsFloat(*mesh)) {
    BLENDSEG_FUZZ_CHECK(encoded.status().code() == absl::StatusCode::kInvalidArgument,
                        StatusText("encoding coordinates beyond float range", encoded.status()));
    return 0;
  }
  BLENDSEG_FUZZ_CHECK(encoded.ok(), StatusText("re-encoding a decoded mesh", encoded.status()));
  absl::StatusOr<blendseg::Mesh> again = blendseg::DecodeDraco(*encoded);
  BLENDSEG_FUZZ_CHECK(again.ok(), StatusText("decoding a re-encoded mesh", again.status()));
  BLENDSEG_FUZZ_CHECK(again->faces == mesh->faces, "sequential round trip changed the faces");
  BLENDSEG_FUZZ_CHECK(again->positions.size() == mesh->positions.size(),
                      "sequential round trip changed the vertex count");
  return 0;
}
