// mesh_read_fuzzer: arbitrary bytes through ReadMeshFromBuffer for one format,
// chosen at compile time by BLENDSEG_FUZZ_FORMAT (kPly, kObj, kOff or kStl),
// so that each format gets its own corpus.
//
// Invariants: a mesh the reader accepts has only in-range corners (every
// reader checks them), and writing it in the same format and reading it back
// gives the same face count and, except for STL (a triangle soup on both
// sides), the same faces and vertex count.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz/fuzz_check.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"

#ifndef BLENDSEG_FUZZ_FORMAT
#error "define BLENDSEG_FUZZ_FORMAT to a blendseg::MeshFormat enumerator, e.g. kPly"
#endif

namespace {

constexpr blendseg::MeshFormat kFormat = blendseg::MeshFormat::BLENDSEG_FUZZ_FORMAT;

bool CornersInRange(const blendseg::Mesh& mesh) {
  for (const blendseg::Triangle& t : mesh.faces) {
    for (int32_t v : t) {
      if (v < 0 || static_cast<size_t>(v) >= mesh.positions.size()) return false;
    }
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<blendseg::Mesh> mesh = blendseg::ReadMeshFromBuffer(bytes, kFormat);
  if (!mesh.ok()) return 0;
  BLENDSEG_FUZZ_CHECK(CornersInRange(*mesh), "reader returned a corner out of range");

  absl::StatusOr<std::string> written = blendseg::WriteMeshToBuffer(*mesh, kFormat);
  BLENDSEG_FUZZ_CHECK(written.ok(), "writing a mesh the reader accepted failed");
  absl::StatusOr<blendseg::Mesh> again = blendseg::ReadMeshFromBuffer(*written, kFormat);
  BLENDSEG_FUZZ_CHECK(again.ok(), "reading back the writer's output failed");
  BLENDSEG_FUZZ_CHECK(again->faces.size() == mesh->faces.size(), "round trip changed the face count");
  if (kFormat != blendseg::MeshFormat::kStl) {
    BLENDSEG_FUZZ_CHECK(again->faces == mesh->faces, "round trip changed the faces");
    BLENDSEG_FUZZ_CHECK(again->positions.size() == mesh->positions.size(),
                        "round trip changed the vertex count");
  }
  return 0;
}
