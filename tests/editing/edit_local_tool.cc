// edit_local_tool: runs the editing pipeline in-process (no server), for
// developing and inspecting edits.
//   blendseg-edit-local IN.ply OUT.ply (--radius R | --scale S | --sharpen |
//                       --add-blends R | --profile a:b) [--patches 1,2]
// Prints the edited blends, statistics and per-stage times.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "mesh/mesh_io.h"
#include "pipeline/edit.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>

namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using SM = CGAL::Surface_mesh<K::Point_3>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, CGAL::AABB_face_graph_triangle_primitive<SM>>>;
SM ToSm(const blendseg::Mesh& m) {
  SM sm;
  std::vector<SM::Vertex_index> v;
  for (const auto& p : m.positions) v.push_back(sm.add_vertex(K::Point_3(p.x(), p.y(), p.z())));
  for (const auto& f : m.faces) sm.add_face(v[f[0]], v[f[1]], v[f[2]]);
  return sm;
}
// Max and mean distance of a's vertices and face centroids to b.
void OneSided(const blendseg::Mesh& a, const blendseg::Mesh& b, const char* what, double diag) {
  SM sb = ToSm(b);
  Tree tree(faces(sb).first, faces(sb).second, sb);
  double mx = 0, sum = 0;
  size_t n = 0;
  Eigen::Vector3d where = Eigen::Vector3d::Zero();
  auto probe = [&](const Eigen::Vector3d& p) {
    const double d = std::sqrt(tree.squared_distance(K::Point_3(p.x(), p.y(), p.z())));
    if (d > mx) where = p;
    mx = std::max(mx, d);
    sum += d;
    ++n;
  };
  for (const auto& p : a.positions) probe(p);
  for (size_t f = 0; f < a.faces.size(); ++f) probe(blendseg::FaceCentroid(a, f));
  std::printf("%s: max %.5f (%.4f %%) at (%.3f %.3f %.3f)  mean %.6f (%.5f %%)\n", what, mx,
              100 * mx / diag, where.x(), where.y(), where.z(), sum / n, 100 * sum / n / diag);
}
}  // namespace

int main(int argc, char** argv) {
  using namespace blendseg;
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s IN OUT (--radius R|--scale S|--sharpen|--add-blends R|--profile a:b) [--patches ids]\n", argv[0]);
    return 2;
  }
  EditSpec spec;
  for (int i = 3; i < argc; ++i) {
    const std::string arg = argv[i];
    const char* value = i + 1 < argc ? argv[i + 1] : "";
    if (arg == "--radius") {
      spec.operation = EditOperation::kSetRadius;
      spec.radius = std::atof(value);
      ++i;
    } else if (arg == "--scale") {
      spec.operation = EditOperation::kScaleRadius;
      spec.scale = std::atof(value);
      ++i;
    } else if (arg == "--sharpen") {
      spec.operation = EditOperation::kSharpen;
    } else if (arg == "--add-blends") {
      spec.operation = EditOperation::kAddBlends;
      spec.radius = std::atof(value);
      ++i;
    } else if (arg == "--profile") {
      spec.operation = EditOperation::kRadiusProfile;
      std::vector<std::string> ab = absl::StrSplit(value, ':');
      spec.profile = {{0, std::atof(ab[0].c_str())}, {1, std::atof(ab.at(1).c_str())}};
      ++i;
    } else if (arg == "--patches") {
      for (const std::string& id : std::vector<std::string>(absl::StrSplit(value, ','))) {
        spec.patch_ids.push_back(std::atoi(id.c_str()));
      }
      ++i;
    } else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  absl::StatusOr<Mesh> mesh = ReadMeshFile(argv[1]);
  if (!mesh.ok()) {
    std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
    return 1;
  }
  EditOptions options;
  if (const char* it = std::getenv("REMESH_ITERATIONS")) options.remesh_iterations = std::atoi(it);
  if (std::getenv("NO_CHECK")) options.check_self_intersections = false;
  absl::StatusOr<EditRunResult> run =
      RunEdit(*mesh, SegmentOptions{}, SegmentOutputs{}, spec, options, MeshLimits{}, {});
  if (!run.ok()) {
    std::fprintf(stderr, "%s\n", run.status().ToString().c_str());
    return 1;
  }
  for (const EditedBlend& b : run->edit.blends) {
    std::printf("blend %d: r %.4f -> %.4f, supports %d %d, %zu nodes\n", b.patch_id, b.old_radius,
                b.new_radius, b.supports[0], b.supports[1], b.trajectory.size());
    if (std::getenv("NODES")) {
      for (const Eigen::Vector3d& c : b.trajectory) std::printf("  node %.5f %.5f %.5f\n", c.x(), c.y(), c.z());
    }
  }
  const EditStatistics& s = run->edit.statistics;
  std::printf("zone faces %lld -> %lld, kept vertices %lld / %zu, min angle input %.2f zone %.2f deg\n",
              static_cast<long long>(s.zone_faces_in), static_cast<long long>(s.zone_faces_out),
              static_cast<long long>(s.kept_vertices), mesh->positions.size(),
              s.min_angle_input * 180 / M_PI, s.min_angle_zone * 180 / M_PI);
  std::printf("edit steps ms: trajectories %.1f zone %.1f move %.1f remesh %.1f check %.1f\n",
              s.trajectories_ms, s.zone_ms, s.move_ms, s.remesh_ms, s.check_ms);
  {
    // Where the zone's smallest angle is (zone faces come last).
    const Mesh& m = run->edit.mesh;
    double worst = 1e9;
    size_t worst_face = 0;
    for (size_t f = m.faces.size() - s.zone_faces_out; f < m.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d p = m.positions[m.faces[f][k]];
        const Eigen::Vector3d a = (m.positions[m.faces[f][(k + 1) % 3]] - p).normalized();
        const Eigen::Vector3d b = (m.positions[m.faces[f][(k + 2) % 3]] - p).normalized();
        const double angle = std::acos(std::clamp(a.dot(b), -1.0, 1.0));
        if (angle < worst) worst = angle, worst_face = f;
      }
    }
    const Eigen::Vector3d c = blendseg::FaceCentroid(m, worst_face);
    std::printf("smallest zone angle %.2f deg at face %zu (%.3f %.3f %.3f)\n", worst * 180 / M_PI,
                worst_face, c.x(), c.y(), c.z());
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& p = m.positions[m.faces[worst_face][k]];
      std::printf("  corner %d: vertex %d (%.4f %.4f %.4f)\n", k, m.faces[worst_face][k], p.x(), p.y(), p.z());
    }
  }
  std::printf("planar end faces rebuilt %lld\n", static_cast<long long>(s.planar_faces_rebuilt));
  for (const StageTiming& t : run->timings) {
    std::printf("  %-22s %8.1f ms\n", std::string(StageName(t.stage)).c_str(), t.ms);
  }
  int blends = 0;
  for (const Patch& p : run->edited_segmentation.patches) {
    if (p.patch_class != PatchClass::kBlend) continue;
    const auto& b = std::get<BlendParams>(p.params);
    std::printf("  edited mesh blend %d: %lld faces r=%.4f\n", p.id,
                static_cast<long long>(p.face_count), b.radius);
    ++blends;
  }
  std::printf("edited mesh: %zu faces, %d blends\n", run->edit.mesh.faces.size(), blends);
  if (const char* gt = std::getenv("COMPARE")) {
    absl::StatusOr<Mesh> ref = ReadMeshFile(gt);
    if (ref.ok()) {
      const double diag = ComputeBoundingBox(*ref).Diagonal();
      OneSided(run->edit.mesh, *ref, "edited->gt", diag);
      OneSided(*ref, run->edit.mesh, "gt->edited", diag);
    }
  }
  if (std::getenv("FIND_SI")) {
    SM sm = ToSm(run->edit.mesh);
    std::vector<std::pair<SM::Face_index, SM::Face_index>> pairs;
    CGAL::Polygon_mesh_processing::self_intersections(sm, std::back_inserter(pairs));
    std::printf("%zu intersecting pairs\n", pairs.size());
    for (size_t i = 0; i < pairs.size() && i < 8; ++i) {
      for (auto f : {pairs[i].first, pairs[i].second}) {
        const Eigen::Vector3d c = blendseg::FaceCentroid(run->edit.mesh, f.idx());
        std::printf("  face %u (%.3f %.3f %.3f)", unsigned(f.idx()), c.x(), c.y(), c.z());
      }
      std::printf("\n");
    }
  }
  absl::Status written = WritePlyFile(argv[2], run->edit.mesh);
  if (!written.ok()) {
    std::fprintf(stderr, "%s\n", written.ToString().c_str());
    return 1;
  }
  return 0;
}
