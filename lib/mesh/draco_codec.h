// draco_codec.h: Draco encoding and decoding of triangle meshes.
//
// Face order: the encoder builds the draco::Mesh directly (no
// TriangleSoupMeshBuilder, which renumbers) and, with preserve_order, uses
// Draco's sequential encoding, which keeps the face order, the corner order
// and the vertex order, so face i of the decoded mesh is face i of the input.
// Edgebreaker (preserve_order = false) compresses better but reorders faces
// and vertices.
#ifndef BLENDSEG_MESH_DRACO_CODEC_H_
#define BLENDSEG_MESH_DRACO_CODEC_H_

#include <string>
#include <string_view>

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"

namespace blendseg {

struct DracoEncodeOptions {
  // Bits per coordinate of position quantisation; 0 = lossless (float32
  // positions, no quantisation). Range 0 or 1..30. Default 16.
  int position_quantization_bits = 16;
  // Keep face and vertex order (sequential encoding). Default true.
  bool preserve_order = true;
  // Draco compression speed/ratio trade-off 0 (fastest) .. 10 (best), used by
  // edgebreaker only. Default 7.
  int compression_level = 7;
};

// EncodeDraco encodes `mesh`. INVALID_ARGUMENT for a mesh without faces, an
// out-of-range index or out-of-range options; INTERNAL if Draco fails.
absl::StatusOr<std::string> EncodeDraco(const Mesh& mesh, const DracoEncodeOptions& options = {});

// DracoCounts are the face and point (vertex) counts a Draco mesh stream
// declares in its connectivity header.
struct DracoCounts {
  uint64_t faces = 0;
  uint64_t points = 0;
};

// ReadDracoCounts reads the declared counts without decoding anything, by
// the bitstream specification (version 2.2; the header, optional metadata,
// then the sequential or edgebreaker connectivity header). Errors
// (INVALID_ARGUMENT): those of DecodeDraco for empty input, bytes that are
// not Draco, a point cloud, another bitstream version, an unknown encoding
// method, a truncated header or metadata.
absl::StatusOr<DracoCounts> ReadDracoCounts(std::string_view bytes);

// CheckDracoCounts is INVALID_ARGUMENT when `counts` has more faces than
// limits.max_faces or more points than limits.max_vertices ("mesh has
// 2000000000 faces, more than the limit of 5000000 (as its Draco header
// declares; not decoded)", the words of ValidateMesh for a decoded mesh).
absl::Status CheckDracoCounts(const DracoCounts& counts, const MeshLimits& limits);

// DecodeDraco decodes Draco bytes into a mesh. Errors (INVALID_ARGUMENT, with
// a message that says which): ReadDracoCounts's, a stream that declares more
// faces or points than `limits` allow (checked before decoding: Draco sizes
// its tables from the declared counts), a mesh without a position attribute
// or with one that is not 3-component or not of an integer or
// floating-point type (Draco's bool type is refused), a truncated/corrupt
// stream. Corner indices are checked against the vertex count. The
// one-argument form allows 50 million faces and 150 million points.
absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes, const MeshLimits& limits);
absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_DRACO_CODEC_H_
