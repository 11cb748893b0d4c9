// vsa_baseline.cc: a plane-only segmentation baseline for the accuracy test.
//
//   blendseg-vsa-baseline MESH OUT_DIR [--proxies N | --error E] [--iterations K]
//
// Segments MESH (any format lib/mesh reads: PLY, OBJ, OFF, STL, DRC) with
// CGAL's Variational Shape Approximation (Cohen-Steiner, Alliez, Desbrun 2004;
// L2,1 metric, hierarchical seeding) and writes OUT_DIR/result.json in the
// schema of ../shared/docs/result-schema.md, so the same evaluator scores it:
// every proxy is a `plane` patch whose normal is the L2,1 proxy normal (the
// area-weighted mean face normal) and whose point is the area-weighted
// centroid of its faces; `face_patch` is in the input file's face order.
//
// Proxy count rule. Default (neither flag): VSA's own error-driven mode,
// `--error 0.02`: hierarchical seeding doubles the proxy count (1, 2, 4, ...,
// each round relaxed 5 times) until the L2,1 error has dropped to 2 % of the
// one-proxy error; then 30 partition/fit iterations. It uses nothing from the
// ground truth. On the 21 ~40k-face GT meshes (6-34 B-rep faces each) it gives
// 8-128 proxies, ~46 on average: flat faces get one proxy each, curved faces
// (cylinders, blends, cones) are split into facets. Measured alternatives on
// the same meshes (mean seg_miou_area): --error 0.05 0.730, 0.02 0.749,
// 0.01 0.710, --proxies 32 0.765; incremental seeding is up to 80x slower.
// `--proxies N` asks for exactly N proxies (VSA's fixed-count mode).
//
// timings_ms: `read` (file to CGAL::Surface_mesh), `vsa` (the approximation),
// `total` (read + vsa + building the patch list; result.json writing is not
// counted), all wall time on one thread.
//
// Exit status: 0 on success, 1 on a runtime error (unreadable mesh, ...), 2 on
// a usage error.
#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_approximation/approximate_triangle_mesh.h>

#include "mesh/mesh.h"
#include "mesh/mesh_io.h"

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using FaceIndex = SurfaceMesh::Face_index;
using VertexIndex = SurfaceMesh::Vertex_index;
namespace VSA = CGAL::Surface_mesh_approximation;
using Clock = std::chrono::steady_clock;

constexpr double kDefaultErrorDrop = 0.02;
constexpr std::size_t kDefaultIterations = 30;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

int Usage(const std::string& message) {
  if (!message.empty()) std::cerr << "error: " << message << "\n";
  std::cerr << "usage: blendseg-vsa-baseline MESH OUT_DIR [--proxies N | --error E]"
               " [--iterations K]\n"
               "  --proxies N    exactly N plane proxies (N >= 1)\n"
               "  --error E      add proxies until the L2,1 error drops to E times the\n"
               "                 one-proxy error (0 < E < 1; default "
            << kDefaultErrorDrop
            << ")\n"
               "  --iterations K partition/fit iterations after seeding (default "
            << kDefaultIterations << ")\n";
  return 2;
}

bool ParseSize(const std::string& s, std::size_t* out) {
  if (s.empty() || s[0] == '-') return false;
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
  if (errno != 0 || end == s.c_str() || *end != '\0') return false;
  *out = static_cast<std::size_t>(v);
  return true;
}

bool ParseDouble(const std::string& s, double* out) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (errno != 0 || end == s.c_str() || *end != '\0' || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

// Json number: shortest round-trip form; non-finite values become null.
std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string Vec(const Eigen::Vector3d& v) {
  return "[" + Num(v.x()) + ", " + Num(v.y()) + ", " + Num(v.z()) + "]";
}

struct PatchSummary {
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  double area = 0;
  int64_t faces = 0;
  double rms_error = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  std::size_t proxies = 0;
  double error_drop = 0;
  std::size_t iterations = kDefaultIterations;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (arg == "--proxies") {
      const char* v = value();
      if (v == nullptr || !ParseSize(v, &proxies) || proxies == 0)
        return Usage("--proxies needs an integer >= 1");
    } else if (arg == "--error") {
      const char* v = value();
      if (v == nullptr || !ParseDouble(v, &error_drop) || !(error_drop > 0 && error_drop < 1))
        return Usage("--error needs a number in (0, 1)");
    } else if (arg == "--iterations") {
      const char* v = value();
      if (v == nullptr || !ParseSize(v, &iterations) || iterations == 0)
        return Usage("--iterations needs an integer >= 1");
    } else if (arg == "-h" || arg == "--help") {
      Usage("");
      return 0;
    } else if (!arg.empty() && arg[0] == '-') {
      return Usage("unknown flag " + arg);
    } else {
      positional.push_back(arg);
    }
  }
  if (positional.size() != 2) return Usage("need MESH and OUT_DIR");
  if (proxies > 0 && error_drop > 0) return Usage("--proxies and --error exclude each other");
  if (proxies == 0 && error_drop == 0) error_drop = kDefaultErrorDrop;
  const std::string& mesh_path = positional[0];
  const std::filesystem::path out_dir = positional[1];

  const Clock::time_point t_start = Clock::now();
  absl::StatusOr<blendseg::Mesh> input = blendseg::ReadMeshFile(mesh_path);
  if (!input.ok()) {
    std::cerr << "error: " << input.status().ToString() << "\n";
    return 1;
  }
  const blendseg::Mesh& mesh = *input;
  const std::size_t nf = mesh.num_faces();
  if (nf == 0) {
    std::cerr << "error: " << mesh_path << " has no faces\n";
    return 1;
  }

  // Build the Surface_mesh face by face, in input order. A face the halfedge
  // structure cannot take (non-manifold, duplicate, degenerate corners) is
  // left out of VSA and assigned afterwards to the proxy whose normal suits
  // it best (the L2,1 rule without the connectivity constraint).
  SurfaceMesh sm;
  sm.reserve(static_cast<SurfaceMesh::size_type>(mesh.num_vertices()),
             static_cast<SurfaceMesh::size_type>(3 * nf),
             static_cast<SurfaceMesh::size_type>(nf));
  std::vector<VertexIndex> vmap(mesh.num_vertices());
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    const Eigen::Vector3d& p = mesh.positions[v];
    vmap[v] = sm.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z()));
  }
  std::vector<int64_t> sm_face(nf, -1);  // input face -> Surface_mesh face index
  std::size_t rejected = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    const blendseg::Triangle& t = mesh.faces[f];
    FaceIndex fi;
    if (t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
      fi = sm.add_face(vmap[t[0]], vmap[t[1]], vmap[t[2]]);
    if (fi == SurfaceMesh::null_face()) {
      ++rejected;
    } else {
      sm_face[f] = static_cast<int64_t>(fi.idx());
    }
  }
  if (rejected == nf) {
    std::cerr << "error: no face of " << mesh_path << " forms a valid surface\n";
    return 1;
  }
  if (rejected > 0)
    std::cerr << "warning: " << rejected
              << " faces are not manifold-compatible; assigned to the best proxy afterwards\n";
  const double t_read = MsSince(t_start);

  const Clock::time_point t_vsa0 = Clock::now();
  auto proxy_of = sm.add_property_map<FaceIndex, std::size_t>("f:proxy_id", 0).first;
  std::vector<Kernel::Vector_3> proxy_normals;
  const std::size_t capped = std::min<std::size_t>(proxies, sm.number_of_faces());
  if (capped > 0) {
    VSA::approximate_triangle_mesh(
        sm, CGAL::parameters::seeding_method(VSA::HIERARCHICAL)
                .max_number_of_proxies(capped)
                .number_of_iterations(iterations)
                .face_proxy_map(proxy_of)
                .proxies(std::back_inserter(proxy_normals)));
  } else {
    VSA::approximate_triangle_mesh(
        sm, CGAL::parameters::seeding_method(VSA::HIERARCHICAL)
                .min_error_drop(error_drop)
                .number_of_iterations(iterations)
                .face_proxy_map(proxy_of)
                .proxies(std::back_inserter(proxy_normals)));
  }
  const double t_vsa = MsSince(t_vsa0);
  const std::size_t np = proxy_normals.size();
  if (np == 0) {
    std::cerr << "error: VSA returned no proxy\n";
    return 1;
  }

  // face_patch in input order, and per-patch area-weighted plane points.
  std::vector<PatchSummary> patches(np);
  std::vector<int64_t> face_patch(nf, 0);
  for (std::size_t k = 0; k < np; ++k) {
    const Kernel::Vector_3& n = proxy_normals[k];
    Eigen::Vector3d nv(n.x(), n.y(), n.z());
    const double len = nv.norm();
    patches[k].normal = len > 0 ? Eigen::Vector3d(nv / len) : Eigen::Vector3d(0, 0, 1);
  }
  for (std::size_t f = 0; f < nf; ++f) {
    const Eigen::Vector3d fn = blendseg::FaceNormal(mesh, static_cast<int32_t>(f));
    std::size_t k = 0;
    if (sm_face[f] >= 0) {
      k = proxy_of[FaceIndex(static_cast<SurfaceMesh::size_type>(sm_face[f]))];
    } else {
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < np; ++j) {
        const double d = (fn - patches[j].normal).squaredNorm();
        if (d < best) {
          best = d;
          k = j;
        }
      }
    }
    if (k >= np) k = np - 1;  // defensive: VSA ids are documented contiguous
    face_patch[f] = static_cast<int64_t>(k);
    const double a = blendseg::FaceArea(mesh, static_cast<int32_t>(f));
    patches[k].point += a * blendseg::FaceCentroid(mesh, static_cast<int32_t>(f));
    patches[k].area += a;
    patches[k].faces += 1;
  }
  for (std::size_t k = 0; k < np; ++k) {
    if (patches[k].area > 0) patches[k].point /= patches[k].area;
  }
  // rms_error: RMS distance of the corners of the patch's faces to its plane.
  std::vector<double> sq(np, 0.0);
  std::vector<int64_t> cnt(np, 0);
  for (std::size_t f = 0; f < nf; ++f) {
    const std::size_t k = static_cast<std::size_t>(face_patch[f]);
    for (int c = 0; c < 3; ++c) {
      const double d = patches[k].normal.dot(mesh.positions[mesh.faces[f][c]] - patches[k].point);
      sq[k] += d * d;
      cnt[k] += 1;
    }
  }
  for (std::size_t k = 0; k < np; ++k)
    patches[k].rms_error = cnt[k] > 0 ? std::sqrt(sq[k] / static_cast<double>(cnt[k])) : 0.0;
  const double t_total = MsSince(t_start);

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) {
    std::cerr << "error: cannot create " << out_dir << ": " << ec.message() << "\n";
    return 1;
  }
  const std::filesystem::path out_path = out_dir / "result.json";
  const std::filesystem::path tmp_path = out_dir / "result.json.tmp";
  {
    std::ofstream out(tmp_path, std::ios::binary | std::ios::trunc);
    if (!out) {
      std::cerr << "error: cannot write " << tmp_path << "\n";
      return 1;
    }
    out << "{\n\"mesh\": {\"faces\": " << nf << ", \"vertices\": " << mesh.num_vertices()
        << "},\n\"method\": {\"name\": \"cgal-vsa-l21\", \"proxies\": " << np;
    if (capped > 0) {
      out << ", \"rule\": \"fixed\", \"requested_proxies\": " << proxies;
    } else {
      out << ", \"rule\": \"error_drop\", \"min_error_drop\": " << Num(error_drop);
    }
    out << ", \"iterations\": " << iterations << ", \"rejected_faces\": " << rejected
        << "},\n\"face_patch\": [";
    for (std::size_t f = 0; f < nf; ++f) {
      if (f > 0) out << (f % 32 == 0 ? ",\n" : ",");
      out << face_patch[f];
    }
    out << "],\n\"patches\": [\n";
    for (std::size_t k = 0; k < np; ++k) {
      const PatchSummary& p = patches[k];
      out << (k > 0 ? ",\n" : "") << "{\"id\": " << k
          << ", \"class\": \"plane\", \"params\": {\"point\": " << Vec(p.point)
          << ", \"normal\": " << Vec(p.normal) << "}, \"area\": " << Num(p.area)
          << ", \"faces\": " << p.faces << ", \"rms_error\": " << Num(p.rms_error) << "}";
    }
    out << "\n],\n\"timings_ms\": {\"total\": " << Num(t_total) << ", \"read\": " << Num(t_read)
        << ", \"vsa\": " << Num(t_vsa) << "}\n}\n";
    out.flush();
    if (!out) {
      std::cerr << "error: write to " << tmp_path << " failed\n";
      return 1;
    }
  }
  std::filesystem::rename(tmp_path, out_path, ec);
  if (ec) {
    std::cerr << "error: cannot rename " << tmp_path << " to " << out_path << ": " << ec.message()
              << "\n";
    return 1;
  }
  std::cout << "vsa: " << nf << " faces, " << np << " proxies, " << Num(t_total) << " ms -> "
            << out_path.string() << "\n";
  return 0;
}
