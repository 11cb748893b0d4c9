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

#include "absl/status/statusor.h"
#include "mesh/mesh.h"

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

// DecodeDraco decodes Draco bytes into a mesh. Errors (INVALID_ARGUMENT, with
// a message that says which): empty input, bytes that are not Draco ("not a
// Draco file"), a Draco point cloud ("a point cloud, not a mesh"), a mesh
// without a position attribute or with one that is not 3-component or not of
// an integer or floating-point type (Draco's bool type is refused), a
// truncated/corrupt stream, a bitstream version other than 2.2 (what Draco
// 1.4 and newer write), a stream that declares more than 50 million faces
// (checked before decoding: Draco sizes its tables from the declared counts).
// Corner indices are checked against the vertex count.
absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_DRACO_CODEC_H_
