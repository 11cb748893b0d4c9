// draco_codec.cc: Draco encoding and decoding of triangle meshes.
//
// The encoder builds the draco::Mesh itself: one point per mesh vertex, a
// float32 POSITION attribute with identity point-to-value mapping, and the
// faces in input order, so that sequential encoding keeps both orders
// (TriangleSoupMeshBuilder would deduplicate and renumber the points).
#include "mesh/draco_codec.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <new>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "draco/attributes/geometry_attribute.h"
#include "draco/attributes/point_attribute.h"
#include "draco/compression/config/compression_shared.h"
#include "draco/compression/decode.h"
#include "draco/compression/encode.h"
#include "draco/core/decoder_buffer.h"
#include "draco/core/draco_types.h"
#include "draco/core/encoder_buffer.h"
#include "draco/mesh/mesh.h"

namespace blendseg {
namespace {

absl::Status CheckEncodable(const Mesh& mesh, const DracoEncodeOptions& options) {
  if (mesh.faces.empty()) {
    return absl::InvalidArgumentError("Draco encode: the mesh has no faces");
  }
  if (options.position_quantization_bits < 0 || options.position_quantization_bits > 30) {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco encode: position_quantization_bits is ",
                     options.position_quantization_bits, "; expected 0 (lossless) or 1..30"));
  }
  if (options.compression_level < 0 || options.compression_level > 10) {
    return absl::InvalidArgumentError(absl::StrCat("Draco encode: compression_level is ",
                                                   options.compression_level,
                                                   "; expected 0..10"));
  }
  const int64_t num_vertices = static_cast<int64_t>(mesh.positions.size());
  if (num_vertices > std::numeric_limits<int32_t>::max()) {
    return absl::InvalidArgumentError("Draco encode: more than 2^31-1 vertices");
  }
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int64_t v = mesh.faces[f][k];
      if (v < 0 || v >= num_vertices) {
        return absl::InvalidArgumentError(
            absl::StrCat("Draco encode: face ", f, " corner ", k, " refers to vertex ", v,
                         " but the mesh has ", num_vertices, " vertices"));
      }
    }
  }
  // Positions are stored as float32 (and quantised from float32), so each
  // coordinate must be finite in float.
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    for (int a = 0; a < 3; ++a) {
      const double x = mesh.positions[v][a];
      if (!std::isfinite(x) || std::fabs(x) > kFloatMax) {
        return absl::InvalidArgumentError(absl::StrCat(
            "Draco encode: vertex ", v, " has a coordinate (", x, ") that is not a finite float"));
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> Encode(const Mesh& mesh, const DracoEncodeOptions& options) {
  const uint32_t num_vertices = static_cast<uint32_t>(mesh.positions.size());
  draco::Mesh dmesh;
  dmesh.set_num_points(num_vertices);
  draco::GeometryAttribute position;
  position.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
                sizeof(float) * 3, 0);
  const int att_id = dmesh.AddAttribute(position, /*identity_mapping=*/true, num_vertices);
  draco::PointAttribute* attribute = dmesh.attribute(att_id);
  if (attribute == nullptr) {
    return absl::InternalError("Draco encode: could not add the position attribute");
  }
  for (uint32_t v = 0; v < num_vertices; ++v) {
    const float xyz[3] = {static_cast<float>(mesh.positions[v].x()),
                          static_cast<float>(mesh.positions[v].y()),
                          static_cast<float>(mesh.positions[v].z())};
    attribute->SetAttributeValue(draco::AttributeValueIndex(v), xyz);
  }
  dmesh.SetNumFaces(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Triangle& t = mesh.faces[f];
    dmesh.SetFace(draco::FaceIndex(static_cast<uint32_t>(f)),
                  {draco::PointIndex(static_cast<uint32_t>(t[0])),
                   draco::PointIndex(static_cast<uint32_t>(t[1])),
                   draco::PointIndex(static_cast<uint32_t>(t[2]))});
  }

  draco::Encoder encoder;
  encoder.SetEncodingMethod(options.preserve_order ? draco::MESH_SEQUENTIAL_ENCODING
                                                   : draco::MESH_EDGEBREAKER_ENCODING);
  // Draco's speed is the inverse of the compression level.
  const int speed = 10 - options.compression_level;
  encoder.SetSpeedOptions(speed, speed);
  if (options.position_quantization_bits > 0) {
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION,
                                     options.position_quantization_bits);
  }
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dmesh, &buffer);
  if (!status.ok()) {
    return absl::InternalError(
        absl::StrCat("Draco encode failed: ", status.error_msg_string()));
  }
  return std::string(buffer.data(), buffer.size());
}


// Draco's decoder sizes its tables from the counts a stream declares, before
// it reads the data they describe: an 82-byte stream claiming a billion faces
// makes it allocate and fill about 10 GB (found by tests/fuzz). So the counts
// are read here first, by the bitstream specification (version 2.2, what
// every Draco encoder since 1.4 writes; older versions, whose layouts differ,
// are refused), and a mesh beyond the caller's limits (kMaxDracoFaces by
// default) is refused before decoding.
constexpr uint64_t kMaxDracoFaces = 50'000'000;
constexpr int kMaxMetadataDepth = 32;

class HeaderReader {
 public:
  explicit HeaderReader(std::string_view bytes) : bytes_(bytes) {}
  bool Byte(uint8_t* out) {
    if (pos_ >= bytes_.size()) return false;
    *out = static_cast<uint8_t>(bytes_[pos_++]);
    return true;
  }
  bool Skip(size_t n) {
    if (bytes_.size() - pos_ < n) return false;
    pos_ += n;
    return true;
  }
  // Draco's varUI32/varUI64: 7 bits per byte, low first.
  bool Varint(uint64_t* out) {
    *out = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      uint8_t b = 0;
      if (!Byte(&b)) return false;
      *out |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) return true;
    }
    return false;
  }

 private:
  std::string_view bytes_;
  size_t pos_ = 0;
};

// Skips one metadata block: entries (name, value) and nested sub-metadata.
bool SkipMetadata(HeaderReader* r, int depth) {
  if (depth > kMaxMetadataDepth) return false;
  uint64_t entries = 0;
  if (!r->Varint(&entries)) return false;
  for (uint64_t i = 0; i < entries; ++i) {
    uint8_t size = 0;
    if (!r->Byte(&size) || !r->Skip(size)) return false;  // name
    if (!r->Byte(&size) || !r->Skip(size)) return false;  // value
  }
  uint64_t children = 0;
  if (!r->Varint(&children)) return false;
  for (uint64_t i = 0; i < children; ++i) {
    uint8_t size = 0;
    if (!r->Byte(&size) || !r->Skip(size)) return false;
    if (!SkipMetadata(r, depth + 1)) return false;
  }
  return true;
}

absl::StatusOr<DracoCounts> ReadDeclaredCounts(std::string_view bytes) {
  HeaderReader r(bytes);
  if (!r.Skip(5)) return absl::InvalidArgumentError("not a Draco file (too short)");
  uint8_t major = 0, minor = 0, encoder_type = 0, method = 0, flags_lo = 0, flags_hi = 0;
  if (!r.Byte(&major) || !r.Byte(&minor) || !r.Byte(&encoder_type) || !r.Byte(&method) ||
      !r.Byte(&flags_lo) || !r.Byte(&flags_hi)) {
    return absl::InvalidArgumentError("Draco: truncated header");
  }
  if (major != draco::kDracoMeshBitstreamVersionMajor ||
      minor != draco::kDracoMeshBitstreamVersionMinor) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Draco bitstream version ", int{major}, ".", int{minor}, " is not accepted (",
        int{draco::kDracoMeshBitstreamVersionMajor}, ".",
        int{draco::kDracoMeshBitstreamVersionMinor}, " is: re-encode with Draco 1.4 or newer)"));
  }
  const uint16_t flags = static_cast<uint16_t>(flags_lo | (flags_hi << 8));
  if (flags & METADATA_FLAG_MASK) {
    uint64_t attribute_metadata = 0;
    if (!r.Varint(&attribute_metadata)) return absl::InvalidArgumentError("Draco: truncated metadata");
    for (uint64_t i = 0; i < attribute_metadata; ++i) {
      uint64_t attribute_id = 0;
      if (!r.Varint(&attribute_id) || !SkipMetadata(&r, 0)) {
        return absl::InvalidArgumentError("Draco: truncated or too deeply nested metadata");
      }
    }
    if (!SkipMetadata(&r, 0)) {
      return absl::InvalidArgumentError("Draco: truncated or too deeply nested metadata");
    }
  }
  if (encoder_type != draco::TRIANGULAR_MESH) {  // checked by the caller
    return absl::InvalidArgumentError("Draco input is not a triangular mesh");
  }
  uint64_t faces = 0, vertices = 0;
  if (method == draco::MESH_SEQUENTIAL_ENCODING) {
    if (!r.Varint(&faces) || !r.Varint(&vertices)) {
      return absl::InvalidArgumentError("Draco: truncated connectivity header");
    }
  } else if (method == draco::MESH_EDGEBREAKER_ENCODING) {
    uint8_t traversal = 0;
    if (!r.Byte(&traversal) || !r.Varint(&vertices) || !r.Varint(&faces)) {
      return absl::InvalidArgumentError("Draco: truncated connectivity header");
    }
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco: unknown mesh encoding method ", int{method}));
  }
  return DracoCounts{faces, vertices};
}

// The geometry type, by Draco's own header parser, then the counts.
absl::StatusOr<DracoCounts> ReadCounts(std::string_view bytes) {
  if (bytes.empty()) return absl::InvalidArgumentError("Draco: the input is empty");
  draco::DecoderBuffer header_buffer;
  header_buffer.Init(bytes.data(), bytes.size());
  const draco::StatusOr<draco::EncodedGeometryType> type =
      draco::Decoder::GetEncodedGeometryType(&header_buffer);
  if (!type.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("not a Draco file (", type.status().error_msg_string(), ")"));
  }
  if (type.value() == draco::POINT_CLOUD) {
    return absl::InvalidArgumentError("Draco input is a point cloud, not a mesh");
  }
  if (type.value() != draco::TRIANGULAR_MESH) {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco: unknown encoded geometry type ", static_cast<int>(type.value())));
  }
  return ReadDeclaredCounts(bytes);
}

absl::StatusOr<Mesh> Decode(std::string_view bytes, const MeshLimits& limits) {
  absl::StatusOr<DracoCounts> counts = ReadCounts(bytes);
  if (!counts.ok()) return counts.status();
  if (absl::Status s = CheckDracoCounts(*counts, limits); !s.ok()) return s;

  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  draco::Decoder decoder;
  draco::StatusOr<std::unique_ptr<draco::Mesh>> decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("Draco: corrupt or truncated mesh stream (",
                                                   decoded.status().error_msg_string(), ")"));
  }
  const std::unique_ptr<draco::Mesh> dmesh = std::move(decoded).value();
  if (dmesh == nullptr) {
    return absl::InvalidArgumentError("Draco: the decoder returned no mesh");
  }

  const uint64_t num_points = dmesh->num_points();
  if (num_points > static_cast<uint64_t>(std::numeric_limits<int32_t>::max())) {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco: ", num_points, " points is more than this decoder supports"));
  }
  const draco::PointAttribute* attribute =
      dmesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (attribute == nullptr) {
    return absl::InvalidArgumentError("Draco: the mesh has no position attribute");
  }
  if (attribute->num_components() != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco: the position attribute has ",
                     static_cast<int>(attribute->num_components()), " components; 3 expected"));
  }
  // Draco reads a DT_BOOL value through a C++ bool, so a stored byte other
  // than 0/1 would be undefined behaviour (a 78-byte fuzz input), and boolean
  // coordinates mean nothing: only integer and floating-point types are read.
  const draco::DataType data_type = attribute->data_type();
  if (data_type < draco::DT_INT8 || data_type > draco::DT_FLOAT64) {
    const std::string name = data_type == draco::DT_BOOL
                                 ? std::string("bool")
                                 : absl::StrCat(static_cast<int>(data_type));
    return absl::InvalidArgumentError(absl::StrCat("Draco: the position attribute has data type ",
                                                   name, "; integer or floating-point expected"));
  }
  if (!attribute->is_mapping_identity() && attribute->indices_map_size() < num_points) {
    return absl::InvalidArgumentError(
        absl::StrCat("Draco: the position attribute maps ", attribute->indices_map_size(),
                     " of ", num_points, " points"));
  }

  Mesh mesh;
  mesh.positions.resize(num_points);
  for (uint32_t p = 0; p < num_points; ++p) {
    const draco::AttributeValueIndex value = attribute->mapped_index(draco::PointIndex(p));
    if (value.value() >= attribute->size()) {
      return absl::InvalidArgumentError(absl::StrCat("Draco: point ", p,
                                                     " has position value ", value.value(),
                                                     " of ", attribute->size()));
    }
    double xyz[3];
    if (!attribute->ConvertValue<double>(value, 3, xyz)) {
      return absl::InvalidArgumentError(
          absl::StrCat("Draco: cannot read the position of point ", p));
    }
    mesh.positions[p] = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
  }

  const uint64_t num_faces = dmesh->num_faces();
  mesh.faces.resize(num_faces);
  for (uint32_t f = 0; f < num_faces; ++f) {
    const draco::Mesh::Face& face = dmesh->face(draco::FaceIndex(f));
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = face[k].value();
      if (v >= num_points) {
        return absl::InvalidArgumentError(absl::StrCat("Draco: face ", f, " corner ", k,
                                                       " refers to point ", v, " but the mesh has ",
                                                       num_points, " points"));
      }
      mesh.faces[f][k] = static_cast<int32_t>(v);
    }
  }
  return mesh;
}

}  // namespace

absl::StatusOr<std::string> EncodeDraco(const Mesh& mesh, const DracoEncodeOptions& options) {
  const absl::Status valid = CheckEncodable(mesh, options);
  if (!valid.ok()) return valid;
  try {
    return Encode(mesh, options);
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat("Draco encode: out of memory for ", mesh.faces.size(), " faces"));
  }
}

absl::StatusOr<DracoCounts> ReadDracoCounts(std::string_view bytes) {
  return ReadCounts(bytes);
}

absl::Status CheckDracoCounts(const DracoCounts& counts, const MeshLimits& limits) {
  // The same words as ValidateMesh's for a decoded mesh.
  constexpr char kDeclared[] = " (as its Draco header declares; not decoded)";
  if (counts.faces > limits.max_faces) {
    return absl::InvalidArgumentError(absl::StrCat("mesh has ", counts.faces,
                                                   " faces, more than the limit of ",
                                                   limits.max_faces, kDeclared));
  }
  if (counts.points > limits.max_vertices) {
    return absl::InvalidArgumentError(absl::StrCat("mesh has ", counts.points,
                                                   " vertices, more than the limit of ",
                                                   limits.max_vertices, kDeclared));
  }
  return absl::OkStatus();
}

absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes, const MeshLimits& limits) {
  try {
    return Decode(bytes, limits);
  } catch (const std::bad_alloc&) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Draco: the ", bytes.size(), "-byte stream asks for more memory than is available"));
  }
}

absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes) {
  MeshLimits limits;
  limits.max_faces = kMaxDracoFaces;
  limits.max_vertices = 3 * kMaxDracoFaces;
  return DecodeDraco(bytes, limits);
}

}  // namespace blendseg
