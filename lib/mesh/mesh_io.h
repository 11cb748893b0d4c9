// mesh_io.h: reading and writing triangle meshes as PLY, OBJ, OFF, STL and
// Draco (.drc).
//
// Every reader keeps the file's own face order and vertex order: face i of the
// returned mesh is the i-th face of the file. Readers do not weld, repair or
// triangulate: STL gives a triangle soup (3 vertices per face), and a polygon
// with more than three corners is an INVALID_ARGUMENT error that names the
// face ("face 17 has 4 corners; only triangles are supported"). Readers check
// every read: a truncated or malformed file is an INVALID_ARGUMENT error that
// says what was expected where, never a silent partial mesh.
//
// Formats:
//  - PLY: ascii, binary_little_endian and binary_big_endian; vertex x/y/z of
//    any numeric type, other vertex properties skipped; face vertex_indices
//    (or vertex_index) list of any integer type, other face properties
//    skipped; unknown elements skipped.
//  - OBJ: `v` and `f` lines (`f a/b/c ...` and negative indices accepted);
//    other lines ignored.
//  - OFF: ascii `OFF` header (also `COFF`/`NOFF` variants with extra columns),
//    comments with '#'.
//  - STL: binary and ascii.
//  - DRC: Draco mesh (see draco_codec.h).
#ifndef BLENDSEG_MESH_MESH_IO_H_
#define BLENDSEG_MESH_MESH_IO_H_

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "mesh/mesh.h"

namespace blendseg {

enum class MeshFormat { kPly, kObj, kOff, kStl, kDraco };

// MeshFormatFromPath picks the format by the lowercased file extension
// (.ply .obj .off .stl .drc); UNIMPLEMENTED for any other extension.
absl::StatusOr<MeshFormat> MeshFormatFromPath(std::string_view path);

// ReadMeshFromBuffer parses `bytes` as `format`.
absl::StatusOr<Mesh> ReadMeshFromBuffer(std::string_view bytes, MeshFormat format);

// ReadMeshFile reads the file (NOT_FOUND if it cannot be opened) and parses
// it by its extension.
absl::StatusOr<Mesh> ReadMeshFile(const std::string& path);

// Per-face extra data a PLY file can carry.
struct PlyFaceProperties {
  // One RGB colour per face (written as uchar red/green/blue); empty = none.
  std::vector<std::array<uint8_t, 3>> colors;
  // Named int properties, each with one value per face (e.g. "patch").
  std::vector<std::pair<std::string, std::vector<int32_t>>> int_properties;
};

// PlyEdges are line segments written as a PLY `edge` element (vertex1,
// vertex2 indices into `points`), e.g. for ball-centre trajectories. The
// points are written as the PLY vertices; there are no faces.
struct PlyPolylines {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<int32_t, 2>> edges;
  // Optional int property per edge (e.g. the patch the trajectory belongs to).
  std::vector<std::pair<std::string, std::vector<int32_t>>> int_edge_properties;
};

// WritePly writes binary_little_endian PLY with float x,y,z, `list uchar int
// vertex_indices` and the given face properties (each must have #F values,
// else INVALID_ARGUMENT).
absl::StatusOr<std::string> WritePlyToBuffer(const Mesh& mesh,
                                             const PlyFaceProperties& properties = {});
absl::Status WritePlyFile(const std::string& path, const Mesh& mesh,
                          const PlyFaceProperties& properties = {});
absl::Status WritePolylinesPlyFile(const std::string& path, const PlyPolylines& polylines);

// WriteMeshToBuffer writes the mesh in `format` (PLY binary, OBJ, OFF, STL
// binary, Draco sequential with lossless positions).
absl::StatusOr<std::string> WriteMeshToBuffer(const Mesh& mesh, MeshFormat format);

// WriteMeshFile writes by the path's extension.
absl::Status WriteMeshFile(const std::string& path, const Mesh& mesh);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_MESH_IO_H_
