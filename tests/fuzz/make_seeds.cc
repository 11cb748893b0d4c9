// make_seeds: builds the fuzz seed corpora from real meshes.
//
//   fuzz_make_seeds OUT_DIR MAX_FACES mesh.ply...
//
// Each mesh is cropped to its first MAX_FACES faces (and the vertices those
// use, in input order), then written for every target into
// OUT_DIR/<target>/<mesh stem>[.<variant>]: PLY binary and ascii, OBJ, OFF,
// STL binary and ascii, Draco (lossless sequential, quantised sequential,
// edgebreaker), the compact encoding of mesh_repair_fuzzer and SegmentRequest
// messages with a raw and a Draco mesh. A built-in tetrahedron is always
// written, so the corpora are never empty.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "blendseg/v1/blendseg.pb.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"
#include "pipeline/segment.h"
#include "server/convert.h"

namespace {

namespace fs = std::filesystem;
using blendseg::Mesh;

Mesh Crop(const Mesh& mesh, size_t max_faces) {
  const size_t nf = std::min(max_faces, mesh.faces.size());
  std::vector<int32_t> remap(mesh.positions.size(), -1);
  for (size_t f = 0; f < nf; ++f) {
    for (int32_t v : mesh.faces[f]) remap[v] = 0;
  }
  Mesh out;
  for (size_t v = 0; v < remap.size(); ++v) {
    if (remap[v] == 0) {
      remap[v] = static_cast<int32_t>(out.positions.size());
      out.positions.push_back(mesh.positions[v]);
    }
  }
  for (size_t f = 0; f < nf; ++f) {
    const blendseg::Triangle& t = mesh.faces[f];
    out.faces.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
  }
  return out;
}

Mesh Tetrahedron() {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  mesh.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  return mesh;
}

std::string AsciiPly(const Mesh& mesh) {
  std::string out = absl::StrCat("ply\nformat ascii 1.0\ncomment fuzz seed\nelement vertex ",
                                 mesh.positions.size(),
                                 "\nproperty double x\nproperty double y\nproperty double z\n"
                                 "element face ", mesh.faces.size(),
                                 "\nproperty list uchar int vertex_indices\nend_header\n");
  for (const Eigen::Vector3d& p : mesh.positions) {
    absl::StrAppendFormat(&out, "%.17g %.17g %.17g\n", p.x(), p.y(), p.z());
  }
  for (const blendseg::Triangle& t : mesh.faces) {
    absl::StrAppend(&out, "3 ", t[0], " ", t[1], " ", t[2], "\n");
  }
  return out;
}

std::string AsciiStl(const Mesh& mesh) {
  std::string out = "solid seed\n";
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3d n = blendseg::FaceNormal(mesh, static_cast<int32_t>(f));
    absl::StrAppendFormat(&out, "facet normal %g %g %g\n outer loop\n", n.x(), n.y(), n.z());
    for (int32_t v : mesh.faces[f]) {
      const Eigen::Vector3d& p = mesh.positions[v];
      absl::StrAppendFormat(&out, "  vertex %.9g %.9g %.9g\n", p.x(), p.y(), p.z());
    }
    out += " endloop\nendfacet\n";
  }
  out += "endsolid seed\n";
  return out;
}

// The compact encoding of mesh_repair_fuzzer.cc: option bits, vertex count
// - 1, int8 coordinates on a grid over the bounding box, uint8 indices. Only
// faces on the first 256 vertices fit; the grid welds close vertices.
std::string CompactRepairInput(const Mesh& mesh) {
  const size_t nv = std::min<size_t>(mesh.positions.size(), 256);
  const blendseg::BoundingBox box = blendseg::ComputeBoundingBox(mesh);
  const double extent = std::max((box.max - box.min).maxCoeff(), 1e-300);
  std::string out;
  out.push_back(static_cast<char>(0x0f));  // every repair on
  out.push_back(static_cast<char>(nv - 1));
  for (size_t v = 0; v < nv; ++v) {
    for (int a = 0; a < 3; ++a) {
      const double unit = (mesh.positions[v][a] - box.min[a]) / extent;  // 0..1
      out.push_back(static_cast<char>(static_cast<int8_t>(std::lround(unit * 200.0 - 100.0))));
    }
  }
  for (const blendseg::Triangle& t : mesh.faces) {
    if (std::max({t[0], t[1], t[2]}) >= static_cast<int32_t>(nv)) continue;
    for (int32_t v : t) out.push_back(static_cast<char>(static_cast<uint8_t>(v)));
  }
  return out;
}

blendseg::v1::SegmentRequest RawRequest(const Mesh& mesh) {
  blendseg::v1::SegmentRequest request;
  blendseg::v1::RawMesh* raw = request.mutable_mesh()->mutable_raw();
  for (const Eigen::Vector3d& p : mesh.positions) {
    for (int a = 0; a < 3; ++a) raw->add_positions(static_cast<float>(p[a]));
  }
  for (const blendseg::Triangle& t : mesh.faces) {
    for (int32_t v : t) raw->add_indices(static_cast<uint32_t>(v));
  }
  return request;
}

class SeedWriter {
 public:
  explicit SeedWriter(fs::path root) : root_(std::move(root)) {}

  void Write(const std::string& target, const std::string& name, const std::string& bytes) {
    const fs::path dir = root_ / target;
    fs::create_directories(dir);
    std::ofstream out(dir / name, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) {
      std::fprintf(stderr, "cannot write %s\n", (dir / name).c_str());
      std::exit(1);
    }
  }

  template <typename T>
  void WriteOrDie(const std::string& target, const std::string& name,
                  const absl::StatusOr<T>& bytes) {
    if (!bytes.ok()) {
      std::fprintf(stderr, "%s/%s: %s\n", target.c_str(), name.c_str(),
                   std::string(bytes.status().message()).c_str());
      std::exit(1);
    }
    Write(target, name, *bytes);
  }

 private:
  fs::path root_;
};

void WriteSeeds(SeedWriter& writer, const std::string& stem, const Mesh& mesh) {
  using blendseg::MeshFormat;
  using blendseg::WriteMeshToBuffer;
  writer.WriteOrDie("read_ply", stem + ".bin.ply", WriteMeshToBuffer(mesh, MeshFormat::kPly));
  writer.Write("read_ply", stem + ".ascii.ply", AsciiPly(mesh));
  writer.WriteOrDie("read_obj", stem + ".obj", WriteMeshToBuffer(mesh, MeshFormat::kObj));
  writer.WriteOrDie("read_off", stem + ".off", WriteMeshToBuffer(mesh, MeshFormat::kOff));
  const absl::StatusOr<std::string> stl = WriteMeshToBuffer(mesh, MeshFormat::kStl);
  writer.WriteOrDie("read_stl", stem + ".bin.stl", stl);
  writer.Write("read_stl", stem + ".ascii.stl", AsciiStl(mesh));

  writer.WriteOrDie("draco_decode", stem + ".lossless.drc",
                    WriteMeshToBuffer(mesh, MeshFormat::kDraco));
  writer.WriteOrDie("draco_decode", stem + ".q16.drc", blendseg::EncodeDraco(mesh));
  blendseg::DracoEncodeOptions edgebreaker;
  edgebreaker.preserve_order = false;
  writer.WriteOrDie("draco_decode", stem + ".edgebreaker.drc",
                    blendseg::EncodeDraco(mesh, edgebreaker));

  writer.WriteOrDie("mesh_repair", stem + ".ply", WriteMeshToBuffer(mesh, MeshFormat::kPly));
  // The STL soup: every vertex repeated, so the weld has work to do.
  const absl::StatusOr<Mesh> soup = blendseg::ReadMeshFromBuffer(*stl, MeshFormat::kStl);
  if (soup.ok()) {
    writer.WriteOrDie("mesh_repair", stem + ".soup.ply", WriteMeshToBuffer(*soup, MeshFormat::kPly));
  }
  writer.Write("mesh_repair", stem + ".compact", CompactRepairInput(mesh));

  blendseg::v1::SegmentRequest raw = RawRequest(mesh);
  writer.Write("segment_request", stem + ".raw.pb", raw.SerializeAsString());
  *raw.mutable_options() = blendseg::server::OptionsToProto(blendseg::SegmentOptions{});
  raw.mutable_content()->set_face_patch(true);
  raw.mutable_content()->set_patches(false);
  raw.mutable_content()->set_face_initial_class(true);
  raw.mutable_content()->set_face_curvature(true);
  writer.Write("segment_request", stem + ".raw_options.pb", raw.SerializeAsString());
  const absl::StatusOr<std::string> draco = blendseg::EncodeDraco(mesh);
  if (draco.ok()) {
    blendseg::v1::SegmentRequest request;
    request.mutable_mesh()->set_draco(*draco);
    writer.Write("segment_request", stem + ".draco.pb", request.SerializeAsString());
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s OUT_DIR MAX_FACES [mesh.ply...]\n", argv[0]);
    return 2;
  }
  SeedWriter writer{fs::path(argv[1])};
  const long max_faces = std::strtol(argv[2], nullptr, 10);
  if (max_faces <= 0) {
    std::fprintf(stderr, "MAX_FACES must be a positive integer, got '%s'\n", argv[2]);
    return 2;
  }
  WriteSeeds(writer, "tetrahedron", Tetrahedron());
  for (int i = 3; i < argc; ++i) {
    const absl::StatusOr<Mesh> mesh = blendseg::ReadMeshFile(argv[i]);
    if (!mesh.ok()) {
      std::fprintf(stderr, "%s: %s\n", argv[i], std::string(mesh.status().message()).c_str());
      return 1;
    }
    WriteSeeds(writer, fs::path(argv[i]).stem().string(), Crop(*mesh, static_cast<size_t>(max_faces)));
  }
  return 0;
}
