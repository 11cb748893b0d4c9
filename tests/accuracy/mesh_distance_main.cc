// mesh_distance_main.cc: the command-line tool over mesh_distance.h.
//
//   blendseg-mesh-distance A B [--json] [--spacing-frac S] [--cgal [--cgal-error-frac E]]
//                          [--kept INPUT [--far D] [--zone ZONE --far D]...]
//
// Prints the symmetric Hausdorff distance and the symmetric mean distance of
// meshes A and B, absolute and as a fraction of A's bounding-box diagonal,
// from exact point-to-surface distances at the lattice points of every face
// (spacing S times the median edge length; the Hausdorff distance is within
// [h, h + bound], see mesh_distance.h). --cgal adds CGAL's bounded-error
// Hausdorff distance (error E times the diagonal) as a cross-check; slow on
// nearly coincident meshes.
//
// --kept INPUT (A is then the edited mesh, INPUT the mesh before the edit):
// counts the INPUT vertices whose position appears bit-identically in A,
// and, among the INPUT vertices farther than D from every edit zone, how many
// are missing from A (must be 0: vertices away from the edit are kept). Each
// `--zone ZONE --far D` pair names a zone mesh (e.g. the ground-truth blend
// faces) and its distance. A `--far D` with no zone before it uses the faces
// of A that touch a vertex INPUT lacks (the surface the edit created).
//
// Meshes are read with lib/mesh (PLY, OBJ, OFF, STL, DRC). Exit status: 0
// distances computed (the caller judges them), 1 a runtime error (unreadable
// mesh, no face of positive area, CGAL failure or disagreement), 2 a usage
// error.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "accuracy/mesh_distance.h"
#include "mesh/mesh.h"
#include "mesh/mesh_io.h"

namespace {

using blendseg::accuracy::DistanceOptions;
using blendseg::accuracy::DistanceReport;
using blendseg::accuracy::KeptReport;
using blendseg::accuracy::KeptZone;
using blendseg::accuracy::OneSidedDistance;

int Usage(const std::string& message) {
  if (!message.empty()) std::cerr << "error: " << message << "\n";
  const DistanceOptions d;
  std::cerr
      << "usage: blendseg-mesh-distance A B [--json] [--spacing-frac S] [--cgal [--cgal-error-frac "
         "E]]\n"
         "                              [--kept INPUT [--far D] [--zone ZONE --far D]...]\n"
         "  --json              one JSON object on stdout instead of text\n"
         "  --spacing-frac S    sample lattice spacing as a fraction of the median edge length"
         " (default "
      << d.spacing_edge_frac
      << ")\n"
         "  --cgal              also CGAL's bounded-error Hausdorff distance (slow)\n"
         "  --cgal-error-frac E its error bound as a fraction of A's bbox diagonal (default "
      << d.cgal_error_frac
      << ")\n"
         "  --kept INPUT        count INPUT vertices kept bit-identically in A\n"
         "  --zone ZONE         an edit zone mesh; the --far D after it is its distance\n"
         "  --far D             zone distance (mesh units); without a --zone before it,\n"
         "                      the zone is A's faces touching a vertex INPUT lacks\n";
  return 2;
}

bool ParsePositive(const std::string& s, double* out) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (errno != 0 || end == s.c_str() || *end != '\0' || !std::isfinite(v) || !(v > 0)) return false;
  *out = v;
  return true;
}

std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string OneSidedJson(const OneSidedDistance& s, double diag) {
  std::ostringstream o;
  o << "{\"area\": " << Num(s.area) << ", \"samples\": " << s.samples
    << ", \"spacing\": " << Num(s.spacing) << ", \"covering_radius\": " << Num(s.covering_radius)
    << ", \"mean\": " << Num(s.mean) << ", \"mean_rel\": " << Num(s.mean / diag)
    << ", \"mean_coarse\": " << Num(s.mean_coarse) << ", \"max\": " << Num(s.max)
    << ", \"max_rel\": " << Num(s.max / diag) << "}";
  return o.str();
}

struct ZoneArg {
  std::string path;  // empty: the new-vertex zone
  double far = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> positional;
  bool json = false;
  DistanceOptions options;
  std::optional<std::string> kept_path;
  std::vector<ZoneArg> zone_args;
  std::optional<std::string> pending_zone;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::optional<std::string> {
      if (i + 1 < argc) return std::string(argv[++i]);
      return std::nullopt;
    };
    if (arg == "--json") {
      json = true;
    } else if (arg == "--cgal") {
      options.cgal_hausdorff = true;
    } else if (arg == "--spacing-frac" || arg == "--cgal-error-frac") {
      const std::optional<std::string> v = value();
      double* out = arg == "--spacing-frac" ? &options.spacing_edge_frac : &options.cgal_error_frac;
      if (!v || !ParsePositive(*v, out)) return Usage(arg + " needs a number > 0");
    } else if (arg == "--kept") {
      kept_path = value();
      if (!kept_path) return Usage("--kept needs the INPUT mesh");
    } else if (arg == "--zone") {
      if (pending_zone) return Usage("--zone " + *pending_zone + " has no --far D");
      pending_zone = value();
      if (!pending_zone) return Usage("--zone needs a mesh");
    } else if (arg == "--far") {
      const std::optional<std::string> v = value();
      ZoneArg z;
      if (!v || !ParsePositive(*v, &z.far)) return Usage("--far needs a distance > 0");
      if (pending_zone) z.path = *pending_zone;
      pending_zone.reset();
      zone_args.push_back(z);
    } else if (arg == "-h" || arg == "--help") {
      Usage("");
      return 0;
    } else if (!arg.empty() && arg[0] == '-') {
      return Usage("unknown flag " + arg);
    } else {
      positional.push_back(arg);
    }
  }
  if (positional.size() != 2) return Usage("need the meshes A and B");
  if (pending_zone) return Usage("--zone " + *pending_zone + " has no --far D");
  if (!zone_args.empty() && !kept_path) return Usage("--zone and --far need --kept INPUT");

  auto read = [](const std::string& path) -> std::optional<blendseg::Mesh> {
    absl::StatusOr<blendseg::Mesh> m = blendseg::ReadMeshFile(path);
    if (!m.ok()) {
      std::cerr << "error: " << path << ": " << m.status().ToString() << "\n";
      return std::nullopt;
    }
    return *std::move(m);
  };
  const std::optional<blendseg::Mesh> a = read(positional[0]);
  const std::optional<blendseg::Mesh> b = read(positional[1]);
  if (!a || !b) return 1;

  absl::StatusOr<DistanceReport> report = blendseg::accuracy::ComputeMeshDistance(*a, *b, options);
  if (!report.ok()) {
    std::cerr << "error: " << report.status().ToString() << "\n";
    return 1;
  }
  const DistanceReport& r = *report;
  const double diag = r.bbox_diag > 0 ? r.bbox_diag : 1.0;

  std::optional<KeptReport> kept;
  if (kept_path) {
    const std::optional<blendseg::Mesh> input = read(*kept_path);
    if (!input) return 1;
    std::vector<KeptZone> zones;
    for (const ZoneArg& z : zone_args) {
      KeptZone zone;
      zone.far = z.far;
      if (z.path.empty()) {
        zone.zone = blendseg::accuracy::NewVertexZone(*input, *a);
      } else {
        std::optional<blendseg::Mesh> m = read(z.path);
        if (!m) return 1;
        zone.zone = *std::move(m);
      }
      zones.push_back(std::move(zone));
    }
    kept = blendseg::accuracy::CheckKeptVertices(*input, *a, zones);
  }

  if (json) {
    std::ostringstream o;
    o << "{\"a\": " << Quote(positional[0]) << ", \"b\": " << Quote(positional[1])
      << ",\n \"a_faces\": " << a->num_faces() << ", \"b_faces\": " << b->num_faces()
      << ", \"bbox_diag\": " << Num(r.bbox_diag) << ",\n \"hausdorff\": " << Num(r.hausdorff)
      << ", \"hausdorff_rel\": " << Num(r.hausdorff / diag)
      << ", \"hausdorff_bound\": " << Num(r.hausdorff_bound)
      << ", \"hausdorff_bound_rel\": " << Num(r.hausdorff_bound / diag)
      << ",\n \"mean\": " << Num(r.mean) << ", \"mean_rel\": " << Num(r.mean / diag)
      << ",\n \"a_to_b\": " << OneSidedJson(r.a_to_b, diag)
      << ",\n \"b_to_a\": " << OneSidedJson(r.b_to_a, diag) << ",\n \"degenerate_faces\": ["
      << r.degenerate_faces_a << ", " << r.degenerate_faces_b
      << "], \"timings_ms\": {\"sampling\": " << Num(r.sampling_ms);
    if (options.cgal_hausdorff) o << ", \"cgal\": " << Num(r.cgal_ms);
    o << "}";
    if (options.cgal_hausdorff)
      o << ",\n \"cgal\": {\"hausdorff\": " << Num(r.cgal_hausdorff)
        << ", \"hausdorff_rel\": " << Num(r.cgal_hausdorff / diag)
        << ", \"error_bound\": " << Num(r.cgal_error) << "}";
    if (kept) {
      o << ",\n \"kept\": {\"input\": " << Quote(*kept_path)
        << ", \"input_vertices\": " << kept->input_vertices << ", \"kept\": " << kept->kept
        << ", \"far\": " << kept->far << ", \"far_kept\": " << kept->far_kept
        << ", \"far_missing\": " << kept->far_missing << ", \"zones\": [";
      for (size_t i = 0; i < zone_args.size(); ++i)
        o << (i ? ", " : "") << "{\"zone\": "
          << (zone_args[i].path.empty() ? std::string("null") : Quote(zone_args[i].path))
          << ", \"far\": " << Num(zone_args[i].far) << "}";
      o << "], \"far_missing_examples\": [";
      for (size_t i = 0; i < kept->far_missing_examples.size(); ++i) {
        const Eigen::Vector3d& p = kept->far_missing_examples[i];
        o << (i ? ", " : "") << "[" << Num(p.x()) << ", " << Num(p.y()) << ", " << Num(p.z())
          << "]";
      }
      o << "]}";
    }
    o << "}\n";
    std::cout << o.str();
    return 0;
  }

  std::printf("A %s: %zu faces; B %s: %zu faces; bbox diagonal of A %.6g\n", positional[0].c_str(),
              a->num_faces(), positional[1].c_str(), b->num_faces(), r.bbox_diag);
  std::printf("hausdorff  %.6g (%.5f %% of diag), true value in [h, h + %.3g]\n", r.hausdorff,
              100.0 * r.hausdorff / diag, r.hausdorff_bound);
  std::printf("mean       %.6g (%.5f %% of diag)\n", r.mean, 100.0 * r.mean / diag);
  if (options.cgal_hausdorff)
    std::printf("CGAL bounded-error hausdorff %.6g, true value in [h, h + %.3g], %.0f ms\n",
                r.cgal_hausdorff, r.cgal_error, r.cgal_ms);
  auto print_side = [](const char* name, const OneSidedDistance& s) {
    std::printf("  %s mean %.6g (vertices only %.6g), max %.6g (%lld samples, spacing %.3g)\n",
                name, s.mean, s.mean_coarse, s.max, static_cast<long long>(s.samples), s.spacing);
  };
  print_side("A->B", r.a_to_b);
  print_side("B->A", r.b_to_a);
  std::printf("time: sampling %.0f ms\n", r.sampling_ms);
  if (kept) {
    std::printf(
        "kept: %lld of %lld INPUT vertices bit-identical in A; %lld far from the edit "
        "zones, %lld of them kept, %lld missing\n",
        static_cast<long long>(kept->kept), static_cast<long long>(kept->input_vertices),
        static_cast<long long>(kept->far), static_cast<long long>(kept->far_kept),
        static_cast<long long>(kept->far_missing));
  }
  return 0;
}
