// test_meshes.h: fixtures of the client integration tests: two sharp boxes
// far apart, face shuffling, a reader of the per-face int properties of a
// binary PLY, and a runner that labels faces by their geometry alone.
#ifndef BLENDSEG_TESTS_CLIENT_TEST_MESHES_H_
#define BLENDSEG_TESTS_CLIENT_TEST_MESHES_H_

#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "mesh/mesh.h"
#include "pipeline/segment.h"
#include "shapes/shapes.h"

namespace blendseg::testing {

// TwoBoxes: a 40 x 30 x 20 box centred at x = -100 (faces first) and a
// 20 x 20 x 20 box at x = +100, sharp edges, grid spacing `edge_length`.
// `first_box_faces` receives the face count of the first box.
inline Mesh TwoBoxes(double edge_length, size_t* first_box_faces) {
  RoundedBoxSpec a;
  a.size = Eigen::Vector3d(40, 30, 20);
  a.radius = 0;
  a.edge_length = edge_length;
  RoundedBoxSpec b = a;
  b.size = Eigen::Vector3d(20, 20, 20);
  const Mesh ma = MakeRoundedBox(a).mesh;
  const Mesh mb = MakeRoundedBox(b).mesh;
  Mesh out;
  for (const Eigen::Vector3d& p : ma.positions) out.positions.push_back(p - Eigen::Vector3d(100, 0, 0));
  for (const Eigen::Vector3d& p : mb.positions) out.positions.push_back(p + Eigen::Vector3d(100, 0, 0));
  out.faces = ma.faces;
  const int32_t offset = static_cast<int32_t>(ma.positions.size());
  for (const Triangle& t : mb.faces) out.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  *first_box_faces = ma.faces.size();
  return out;
}

// ShuffleFaces returns `mesh` with its faces in a seeded random order
// (Fisher-Yates with mt19937, so the same on every platform); perm[i] is the
// original index of shuffled face i.
inline Mesh ShuffleFaces(const Mesh& mesh, uint32_t seed, std::vector<size_t>* perm) {
  perm->resize(mesh.num_faces());
  for (size_t i = 0; i < perm->size(); ++i) (*perm)[i] = i;
  std::mt19937 rng(seed);
  for (size_t i = perm->size(); i > 1; --i) {
    const size_t j = rng() % i;
    std::swap((*perm)[i - 1], (*perm)[j]);
  }
  Mesh out;
  out.positions = mesh.positions;
  out.faces.reserve(mesh.num_faces());
  for (const size_t f : *perm) out.faces.push_back(mesh.faces[f]);
  return out;
}

// GeometricLabel is a face's label from its geometry only: which box (by
// the sign of the centroid's x) and which of the six axis directions its
// normal points to. 0..11.
inline int32_t GeometricLabel(const Mesh& mesh, int32_t f) {
  const Eigen::Vector3d n = FaceNormal(mesh, f);
  int axis = 0;
  n.cwiseAbs().maxCoeff(&axis);
  const int dir = 2 * axis + (n[axis] > 0 ? 1 : 0);
  return (FaceCentroid(mesh, f).x() > 0 ? 6 : 0) + dir;
}

// GeometricRunner is a SegmentRunner that labels every face with
// GeometricLabel (12 plane patches), independent of face order.
inline absl::StatusOr<SegmentResult> GeometricRunner(const Mesh& mesh, const SegmentOptions&,
                                                     const SegmentOutputs&, const MeshLimits&,
                                                     const RunContext& context) {
  SegmentResult r;
  r.face_patch.resize(mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    r.face_patch[f] = GeometricLabel(mesh, static_cast<int32_t>(f));
  }
  for (int32_t id = 0; id < 12; ++id) {
    Patch p;
    p.id = id;
    p.patch_class = PatchClass::kPlane;
    PlaneParams plane;
    plane.normal = Eigen::Vector3d::Zero();
    plane.normal[(id % 6) / 2] = (id % 2) ? 1 : -1;
    p.params = plane;
    r.patches.push_back(p);
  }
  for (const int32_t id : r.face_patch) ++r.patches[static_cast<size_t>(id)].face_count;
  r.statistics.input_faces = static_cast<int64_t>(mesh.num_faces());
  r.statistics.input_vertices = static_cast<int64_t>(mesh.num_vertices());
  r.statistics.working_faces = static_cast<int64_t>(mesh.num_faces());
  context.Report(Stage::kPatches, 0);
  context.Report(Stage::kPatches, 1);
  r.timings.push_back(StageTiming{Stage::kPatches, 0.5});
  return r;
}

// PlyFaceInts reads the int face properties of a binary_little_endian PLY
// whose vertices are float x,y,z (plus optional uchar/int/float properties)
// and whose faces are `list uchar int vertex_indices` followed by uchar or
// int properties, as WritePlyFile writes it. Returns property -> values.
inline absl::StatusOr<std::map<std::string, std::vector<int32_t>>> PlyFaceInts(
    const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::string line;
  size_t vertex_count = 0, face_count = 0;
  std::string element;
  size_t vertex_bytes = 0;
  std::vector<std::pair<std::string, std::string>> face_props;  // (type, name)
  bool list_seen = false;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line == "end_header") break;
    const std::vector<std::string> w = absl::StrSplit(line, ' ', absl::SkipEmpty());
    if (w.empty()) continue;
    if (w[0] == "format" && w.size() > 1 && w[1] != "binary_little_endian") {
      return absl::InvalidArgumentError("not binary_little_endian");
    }
    if (w[0] == "element" && w.size() == 3) {
      element = w[1];
      (element == "vertex" ? vertex_count : face_count) = std::stoull(w[2]);
    }
    if (w[0] == "property") {
      if (element == "vertex") {
        vertex_bytes += (w[1] == "uchar" || w[1] == "uint8") ? 1 : 4;
      } else if (element == "face") {
        if (w[1] == "list") {
          if (w[2] != "uchar" || w[3] != "int") return absl::InvalidArgumentError("list type");
          list_seen = true;
        } else {
          if (!list_seen) return absl::InvalidArgumentError("property before vertex_indices");
          face_props.emplace_back(w[1], w.back());
        }
      }
    }
  }
  in.seekg(static_cast<std::streamoff>(vertex_count * vertex_bytes), std::ios::cur);
  std::map<std::string, std::vector<int32_t>> out;
  for (size_t f = 0; f < face_count; ++f) {
    unsigned char n = 0;
    in.read(reinterpret_cast<char*>(&n), 1);
    in.seekg(4 * n, std::ios::cur);
    for (const auto& [type, name] : face_props) {
      if (type == "uchar" || type == "uint8") {
        unsigned char v = 0;
        in.read(reinterpret_cast<char*>(&v), 1);
        out[name].push_back(v);
      } else {
        int32_t v = 0;
        in.read(reinterpret_cast<char*>(&v), 4);
        out[name].push_back(v);
      }
    }
  }
  if (!in) return absl::InvalidArgumentError(absl::StrCat(path, " is truncated"));
  return out;
}

// SameUpToRenaming is true when a[i] == rename(b[i]) for one bijection
// `rename` of the ids.
inline bool SameUpToRenaming(const std::vector<int64_t>& a, const std::vector<int64_t>& b,
                             std::string* why) {
  if (a.size() != b.size()) {
    *why = "different lengths";
    return false;
  }
  std::map<int64_t, int64_t> ab, ba;
  for (size_t i = 0; i < a.size(); ++i) {
    const auto [it1, new1] = ab.emplace(a[i], b[i]);
    const auto [it2, new2] = ba.emplace(b[i], a[i]);
    if (it1->second != b[i] || it2->second != a[i]) {
      *why = absl::StrCat("face ", i, ": ", a[i], " vs ", b[i], " breaks the renaming");
      return false;
    }
  }
  return true;
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_CLIENT_TEST_MESHES_H_
