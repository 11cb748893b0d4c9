// make_seeds: builds the fuzz seed corpora from real meshes.
//
//   fuzz_make_seeds OUT_DIR MAX_FACES mesh.ply...
//
// Each mesh is cropped to its first MAX_FACES faces (and the vertices those
// use, in input order), then written for every target into
// OUT_DIR/<target>/<mesh stem>[.<variant>]: PLY binary and ascii, OBJ, OFF,
// STL binary and ascii, Draco (lossless sequential, quantised sequential,
// edgebreaker), the compact encoding of mesh_repair_fuzzer, SegmentRequest
// messages with a raw and a Draco mesh and EditRequest messages (one per
// operation). A built-in tetrahedron is always written, so the corpora are
// never empty, and so are the mesh-independent pipeline_fuzzer inputs (each
// generated shape at scale 1, 1e-30 and 1e30, with every option unset, then
// every option NaN, +inf, 0 and huge in turn).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "blendseg/v1/blendseg.pb.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"
#include "pipeline/segment.h"
#include "server/convert.h"
#include "testing/option_fields.h"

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

// EditRequests for edit_request_fuzzer: every operation, ids, edit options.
std::vector<std::pair<std::string, blendseg::v1::EditRequest>> EditRequests(const Mesh& mesh) {
  std::vector<std::pair<std::string, blendseg::v1::EditRequest>> out;
  blendseg::v1::EditRequest base;
  *base.mutable_mesh() = RawRequest(mesh).mesh();
  auto add = [&](std::string name, auto&& set) {
    blendseg::v1::EditRequest request = base;
    set(request);
    out.emplace_back(std::move(name), std::move(request));
  };
  auto sample = [](google::protobuf::RepeatedPtrField<blendseg::v1::RadiusSample>* samples,
                   double t, double r) {
    blendseg::v1::RadiusSample* s = samples->Add();
    s->set_t(t);
    s->set_radius(r);
  };
  add("set_radius", [](auto& r) {
    r.mutable_set_radius()->set_radius(2);
    r.add_patch_ids(6);
    r.add_patch_ids(7);
  });
  add("scale_radius", [](auto& r) {
    r.mutable_scale_radius()->set_scale(0.5);
    r.mutable_edit_options()->set_edge_length_factor(2);
    r.mutable_edit_options()->set_remesh_iterations(1);
  });
  add("radius_profile", [&](auto& r) {
    sample(r.mutable_radius_profile()->mutable_samples(), 0, 1);
    sample(r.mutable_radius_profile()->mutable_samples(), 0.5, 2);
    sample(r.mutable_radius_profile()->mutable_samples(), 1, 1.5);
  });
  add("sharpen", [](auto& r) {
    r.mutable_sharpen();
    *r.mutable_options() = blendseg::server::OptionsToProto(blendseg::SegmentOptions{});
  });
  add("add_blends", [&](auto& r) {
    r.mutable_add_blends()->set_sharp_angle(0.6);
    sample(r.mutable_add_blends()->mutable_profile(), 0, 1);
    sample(r.mutable_add_blends()->mutable_profile(), 1, 2);
  });
  return out;
}

// pipeline_fuzzer inputs (layout in pipeline_fuzzer.cc): shape kind and
// parameters, scale byte, one selector byte per option field, the edit.
std::vector<std::pair<std::string, std::string>> PipelineInputs() {
  const int fields = static_cast<int>(
      blendseg::testing::OptionFieldsOf(blendseg::v1::SegmentOptions::descriptor()).size());
  std::vector<std::pair<std::string, std::string>> out;
  // The edit: operation (0 = set_radius, 4 = add_blends), radius byte
  // (radius (b + 1) / 16), 3 remeshing rounds.
  auto input = [&](uint8_t kind, std::string params, uint8_t scale, char selector,
                   char operation = 0, char radius = 16) {
    std::string bytes(1, static_cast<char>(kind));
    bytes += params;
    bytes += static_cast<char>(scale);
    bytes += std::string(static_cast<size_t>(fields), selector);
    bytes += operation;
    bytes += radius;
    bytes += '\x03';
    return bytes;
  };
  const std::vector<std::pair<std::string, std::string>> shapes = {
      {"rounded_box", std::string("\x0a\x08\x06\x1e", 4)},
      {"icosphere", std::string("\x04\x01\x00\x00", 4)},
      {"tube", std::string("\x04\x0a\x09\x02", 4)},
      {"grid", std::string("\x0a\x08\x00\x00", 4)}};
  for (size_t kind = 0; kind < shapes.size(); ++kind) {
    const auto& [name, params] = shapes[kind];
    out.emplace_back(name, input(static_cast<uint8_t>(kind), params, 128, 0));
    out.emplace_back(name + ".tiny", input(static_cast<uint8_t>(kind), params, 8, 0));
    out.emplace_back(name + ".huge", input(static_cast<uint8_t>(kind), params, 248, 0));
  }
  const std::string box = shapes[0].second;
  // Radius 0: a sharp box, whose twelve edges add_blends rounds.
  out.emplace_back("sharp_box.add_blends", input(0, std::string("\x0a\x08\x06\x00", 4), 128, 0, 4, 4));
  out.emplace_back("rounded_box.options_nan", input(0, box, 128, 6));
  out.emplace_back("rounded_box.options_inf", input(0, box, 128, 7));
  out.emplace_back("rounded_box.options_zero", input(0, box, 128, 9));
  out.emplace_back("rounded_box.options_huge", input(0, box, 128, 11));
  // Kind 4, the compact mesh: a tetrahedron on the int8 grid.
  std::string tetra = input(4, std::string(4, '\0'), 128, 0);
  tetra += std::string("\x03\x00\x00\x00\x40\x00\x00\x00\x40\x00\x00\x00\x40", 13);
  tetra += std::string("\x00\x02\x01\x00\x01\x03\x00\x03\x02\x01\x02\x03", 12);
  out.emplace_back("compact_tetrahedron", tetra);
  return out;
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
  for (const auto& [name, request] : EditRequests(mesh)) {
    writer.Write("edit_request", stem + "." + name + ".pb", request.SerializeAsString());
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
  for (const auto& [name, bytes] : PipelineInputs()) writer.Write("pipeline", name, bytes);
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
