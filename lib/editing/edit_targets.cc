// edit_targets.cc: see edit_targets.h.
#include "editing/edit_targets.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "editing/ball_sweep.h"

namespace blendseg {
namespace {

const BlendParams* BlendOf(const Patch& patch) {
  if (patch.patch_class != PatchClass::kBlend) return nullptr;
  return std::get_if<BlendParams>(&patch.params);
}

bool IsCorner(const Patch& patch) {
  const BlendParams* blend = BlendOf(patch);
  return blend != nullptr && blend->trajectory.size() < 2;
}

// Radius of a fitted blend at arclength fraction t.
double FittedRadius(const BlendParams& blend, double t) {
  const std::vector<RadiusSample>& profile = blend.radius_profile;
  if (profile.empty()) return blend.radius;
  if (t <= profile.front().t) return profile.front().radius;
  for (size_t i = 1; i < profile.size(); ++i) {
    if (t <= profile[i].t) {
      const double span = profile[i].t - profile[i - 1].t;
      const double w = span > 0 ? (t - profile[i - 1].t) / span : 0;
      return (1 - w) * profile[i - 1].radius + w * profile[i].radius;
    }
  }
  return profile.back().radius;
}

// Convex when the blend's face normals point away from the ball centres.
bool BlendIsConvex(const Mesh& mesh, const std::vector<int32_t>& faces,
                   const std::vector<Eigen::Vector3d>& nodes, bool closed) {
  double vote = 0;
  for (int32_t f : faces) {
    const Eigen::Vector3d c = FaceCentroid(mesh, f);
    const PolylinePoint near = NearestOnPolyline(nodes, closed, c);
    vote += FaceArea(mesh, f) * FaceNormal(mesh, f).dot(c - near.point);
  }
  return vote >= 0;
}

class SceneBuilder {
 public:
  SceneBuilder(EditScene* scene, const EditSpec& spec) : s_(*scene), spec_(spec) {}

  absl::Status Build() {
    const Mesh& mesh = *s_.mesh;
    const std::vector<Patch>& patches = *s_.patches;
    s_.graph = BuildFaceGraph(mesh);
    s_.patch_faces.assign(patches.size(), {});
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const int32_t p = (*s_.face_patch)[f];
      if (p < 0 || p >= static_cast<int32_t>(patches.size())) {
        return absl::InvalidArgumentError(
            absl::StrCat("face ", f, " has patch id ", p, ", outside 0..", patches.size() - 1));
      }
      s_.patch_faces[p].push_back(static_cast<int32_t>(f));
    }
    for (const Patch& patch : patches) {
      std::optional<SupportSurface> surface =
          MakeSupportSurface(mesh, *s_.face_patch, s_.patch_faces[patch.id], patch);
      if (surface) s_.surfaces[patch.id] = std::make_unique<SupportSurface>(*surface);
    }
    s_.median_edge = ComputeEdgeLengthStats(mesh).median;
    s_.diagonal = ComputeBoundingBox(mesh).Diagonal();
    if (spec_.operation == EditOperation::kAddBlends) return BuildSharpEdges();
    return BuildBlends();
  }

 private:
  const SupportSurface* Surface(int32_t patch) const {
    auto it = s_.surfaces.find(patch);
    return it == s_.surfaces.end() ? nullptr : it->second.get();
  }

  // The primitive supports of a blend patch, largest shared boundary first.
  std::vector<int32_t> PrimitiveSupports(int32_t blend_id) const {
    const BlendParams& blend = *BlendOf((*s_.patches)[blend_id]);
    std::vector<int32_t> out;
    for (int32_t p : blend.supports) {
      if (Surface(p) != nullptr) out.push_back(p);
    }
    return out;
  }

  absl::Status BuildBlends() {
    const std::vector<Patch>& patches = *s_.patches;
    std::set<int32_t> chosen;
    if (spec_.patch_ids.empty()) {
      for (const Patch& patch : patches) {
        if (BlendOf(patch) != nullptr && !IsCorner(patch)) chosen.insert(patch.id);
      }
      if (chosen.empty()) {
        return absl::FailedPreconditionError("the mesh has no blend to edit");
      }
    } else {
      for (int32_t id : spec_.patch_ids) {
        if (id < 0 || id >= static_cast<int32_t>(patches.size())) {
          return absl::NotFoundError(absl::StrCat("patch ", id, " does not exist (the mesh has ",
                                                  patches.size(), " patches)"));
        }
        if (BlendOf(patches[id]) == nullptr) {
          return absl::FailedPreconditionError(
              absl::StrCat("patch ", id, " is a ",
                           std::string(PatchClassName(patches[id].patch_class)),
                           ", not a blend"));
        }
        if (IsCorner(patches[id])) {
          // A corner follows the blends that meet in it.
          for (int32_t b : BlendOf(patches[id])->supports) {
            if (BlendOf(patches[b]) != nullptr && !IsCorner(patches[b])) chosen.insert(b);
          }
        } else {
          chosen.insert(id);
        }
      }
    }
    // Corners touching a chosen blend come with it, and need all their blends.
    std::set<int32_t> corners;
    for (const Patch& patch : patches) {
      if (!IsCorner(patch)) continue;
      const BlendParams& corner = *BlendOf(patch);
      bool touches = false;
      for (int32_t b : corner.supports) touches = touches || chosen.count(b) > 0;
      if (!touches) continue;
      for (int32_t b : corner.supports) {
        if (BlendOf(patches[b]) != nullptr && !chosen.count(b)) {
          return absl::FailedPreconditionError(absl::StrCat(
              "blends meeting at corner patch ", patch.id, " must be edited together: add blend ",
              b, " to the patch ids"));
        }
      }
      corners.insert(patch.id);
    }
    s_.corner_patches.assign(corners.begin(), corners.end());
    for (int32_t id : chosen) {
      absl::Status status = AddBlendTarget(id);
      if (!status.ok()) return status;
    }
    return absl::OkStatus();
  }

  absl::Status AddBlendTarget(int32_t id) {
    const std::vector<Patch>& patches = *s_.patches;
    const BlendParams& blend = *BlendOf(patches[id]);
    if (blend.sections.size() > 1) {
      return absl::FailedPreconditionError(
          absl::StrCat("blend ", id, " is ", blend.sections.size(),
                       " sub-trajectories that turn sharply; editing needs one trajectory"));
    }
    const std::vector<int32_t> supports = PrimitiveSupports(id);
    if (supports.size() != 2) {
      return absl::FailedPreconditionError(
          absl::StrCat("blend ", id, " has ", supports.size(),
                       " supporting patches fitted by a primitive; editing needs two"));
    }
    EditTarget t;
    t.patch_id = id;
    t.support[0] = Surface(supports[0]);
    t.support[1] = Surface(supports[1]);
    t.closed = blend.trajectory_closed;
    t.old_nodes = blend.trajectory;
    t.faces = s_.patch_faces[id];
    const std::vector<double> frac = ArclengthFractions(t.old_nodes, t.closed);
    for (double f : frac) t.old_radii.push_back(FittedRadius(blend, f));
    t.old_fractions = frac;
    for (double r : t.old_radii) t.old_max_radius = std::max(t.old_max_radius, r);
    t.convex = BlendIsConvex(*s_.mesh, t.faces, t.old_nodes, t.closed);
    if (!t.closed) {
      absl::Status status = FindEnds(&t);
      if (!status.ok()) return status;
    }
    s_.targets.push_back(std::move(t));
    return absl::OkStatus();
  }

  // The support of a neighbouring blend that is not one of t's.
  const SupportSurface* ThirdSupport(const EditTarget& t, int32_t other_blend) const {
    for (int32_t p : PrimitiveSupports(other_blend)) {
      if (p != t.support[0]->patch_id && p != t.support[1]->patch_id) return Surface(p);
    }
    return nullptr;
  }

  // For each end of t's trajectory, the patch the blend runs into there.
  absl::Status FindEnds(EditTarget* t) {
    const Mesh& mesh = *s_.mesh;
    const std::vector<Patch>& patches = *s_.patches;
    const std::vector<int32_t>& face_patch = *s_.face_patch;
    const double length = [&] {
      double l = 0;
      for (size_t i = 1; i < t->old_nodes.size(); ++i) {
        l += (t->old_nodes[i] - t->old_nodes[i - 1]).norm();
      }
      return l;
    }();
    const double reach = std::max(0.25 * length, 0.0);
    std::map<int32_t, double> votes[2];
    std::vector<double> s(t->old_nodes.size(), 0.0);
    for (size_t i = 1; i < s.size(); ++i) {
      s[i] = s[i - 1] + (t->old_nodes[i] - t->old_nodes[i - 1]).norm();
    }
    for (int32_t f : t->faces) {
      for (int k = 0; k < 3; ++k) {
        const int32_t g = s_.graph.Neighbour(f, k);
        if (g < 0) continue;
        const int32_t p = face_patch[g];
        if (p == t->patch_id || p == t->support[0]->patch_id || p == t->support[1]->patch_id) {
          continue;
        }
        // The shared edge, not the face centroid: a blend tessellated as
        // one strip of slivers across has every centroid a third of the
        // way along, none near either end.
        const Eigen::Vector3d edge_mid =
            0.5 * (mesh.positions[mesh.faces[f][k]] + mesh.positions[mesh.faces[f][(k + 1) % 3]]);
        const PolylinePoint near = NearestOnPolyline(t->old_nodes, false, edge_mid);
        const double along = s[near.segment] + near.fraction * (s[near.segment + 1] - s[near.segment]);
        if (along <= reach) votes[0][p] += 1;
        if (length - along <= reach) votes[1][p] += 1;
      }
    }
    for (int e = 0; e < 2; ++e) {
      if (votes[e].empty()) continue;  // a free end (e.g. open mesh border)
      const int32_t p = std::max_element(votes[e].begin(), votes[e].end(), [](auto& a, auto& b) {
                          return a.second < b.second;
                        })->first;
      const Patch& patch = patches[p];
      TrajectoryEnd& end = t->ends[e];
      if (IsCorner(patch)) {
        // The third surface: a support of another blend of the corner.
        for (int32_t b : BlendOf(patch)->supports) {
          if (b == t->patch_id || BlendOf(patches[b]) == nullptr) continue;
          if (const SupportSurface* third = ThirdSupport(*t, b)) {
            end.kind = TrajectoryEnd::Kind::kCorner;
            end.third = third;
            end.corner_key = p;
            break;
          }
        }
        if (end.third == nullptr) {
          return absl::FailedPreconditionError(absl::StrCat(
              "blend ", t->patch_id, " ends at corner patch ", p,
              " whose third supporting surface is not fitted by a primitive"));
        }
      } else if (BlendOf(patch) != nullptr) {
        if (spec_.patch_ids.empty() || std::count(spec_.patch_ids.begin(), spec_.patch_ids.end(), p)) {
          const SupportSurface* third = ThirdSupport(*t, p);
          if (third == nullptr) {
            return absl::FailedPreconditionError(absl::StrCat(
                "blend ", t->patch_id, " runs into blend ", p, " with the same supports"));
          }
          end.kind = TrajectoryEnd::Kind::kCorner;
          end.third = third;
        } else {
          return absl::FailedPreconditionError(absl::StrCat(
              "blend ", t->patch_id, " runs into blend ", p,
              "; edit both together (add ", p, " to the patch ids)"));
        }
      } else if (const SupportSurface* face = Surface(p)) {
        end.kind = TrajectoryEnd::Kind::kOnFace;
        end.third = face;
        if (std::find(s_.end_faces.begin(), s_.end_faces.end(), p) == s_.end_faces.end()) {
          s_.end_faces.push_back(p);
        }
      } else {
        return absl::FailedPreconditionError(
            absl::StrCat("blend ", t->patch_id, " ends at patch ", p, ", a ",
                         std::string(PatchClassName(patch.patch_class)),
                         " that fits no primitive, so the new end cannot be built"));
      }
    }
    return absl::OkStatus();
  }

  // Add-blends: chains of sharp edges between two primitive patches.
  absl::Status BuildSharpEdges() {
    const Mesh& mesh = *s_.mesh;
    const std::vector<int32_t>& face_patch = *s_.face_patch;
    // Sharp arcs grouped by the (ordered) patch pair.
    std::map<std::pair<int32_t, int32_t>, std::vector<int32_t>> by_pair;
    double sharpest = 0;
    for (size_t a = 0; a < s_.graph.arcs.size(); ++a) {
      const FaceGraph::Arc& arc = s_.graph.arcs[a];
      const int32_t p = face_patch[arc.f], q = face_patch[arc.g];
      if (p == q) continue;
      const double angle = SignedDihedralAngle(mesh, s_.graph, static_cast<int32_t>(a));
      sharpest = std::max(sharpest, std::abs(angle));
      if (std::abs(angle) <= spec_.sharp_angle) continue;
      if (Surface(p) == nullptr || Surface(q) == nullptr) continue;
      by_pair[{std::min(p, q), std::max(p, q)}].push_back(static_cast<int32_t>(a));
    }
    if (by_pair.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "no sharp edge between two primitive patches is sharper than ", spec_.sharp_angle,
          " rad (the sharpest patch border turns by ", sharpest, " rad)"));
    }
    // Which patch pairs meet at each mesh vertex (to find corners).
    std::map<int32_t, std::set<int32_t>> vertex_patches;
    for (auto& [pair, arcs] : by_pair) {
      for (int32_t a : arcs) {
        for (int32_t v : {s_.graph.arcs[a].v0, s_.graph.arcs[a].v1}) {
          vertex_patches[v].insert(pair.first);
          vertex_patches[v].insert(pair.second);
        }
      }
    }
    for (auto& [pair, arcs] : by_pair) {
      // Chain the arcs' edges into polylines.
      std::map<int32_t, std::vector<int32_t>> next;
      for (int32_t a : arcs) {
        next[s_.graph.arcs[a].v0].push_back(s_.graph.arcs[a].v1);
        next[s_.graph.arcs[a].v1].push_back(s_.graph.arcs[a].v0);
      }
      std::set<int32_t> used;
      auto walk = [&](int32_t start) {
        std::vector<int32_t> chain = {start};
        used.insert(start);
        int32_t cur = start;
        while (true) {
          int32_t nxt = -1;
          for (int32_t w : next[cur]) {
            if (!used.count(w)) {
              nxt = w;
              break;
            }
          }
          if (nxt < 0) break;
          chain.push_back(nxt);
          used.insert(nxt);
          cur = nxt;
        }
        return chain;
      };
      std::vector<std::vector<int32_t>> chains;
      for (auto& [v, ns] : next) {
        if (ns.size() != 2 && !used.count(v)) chains.push_back(walk(v));
      }
      for (auto& [v, ns] : next) {
        if (!used.count(v)) chains.push_back(walk(v));  // loops
      }
      for (const std::vector<int32_t>& chain : chains) {
        if (chain.size() < 2) continue;
        EditTarget t;
        t.support[0] = Surface(pair.first);
        t.support[1] = Surface(pair.second);
        const bool loop = next[chain.back()].size() == 2 && next[chain.front()].size() == 2 &&
                          std::count(next[chain.back()].begin(), next[chain.back()].end(),
                                     chain.front());
        t.closed = loop;
        for (int32_t v : chain) t.old_nodes.push_back(mesh.positions[v]);
        t.old_radii.assign(t.old_nodes.size(), 0.0);
        t.old_fractions = ArclengthFractions(t.old_nodes, t.closed);
        // Convex where the faces turn away from their normals.
        double vote = 0;
        for (int32_t a : arcs) vote += SignedDihedralAngle(mesh, s_.graph, a);
        t.convex = vote >= 0;
        if (!t.closed) {
          for (int e = 0; e < 2; ++e) {
            const int32_t v = e == 0 ? chain.front() : chain.back();
            for (int32_t p : vertex_patches[v]) {
              if (p == pair.first || p == pair.second) continue;
              t.ends[e].kind = TrajectoryEnd::Kind::kCorner;
              t.ends[e].third = Surface(p);
              t.ends[e].corner_key = -2 - static_cast<int64_t>(v);
            }
          }
        }
        s_.targets.push_back(std::move(t));
      }
    }
    return absl::OkStatus();
  }

  EditScene& s_;
  const EditSpec& spec_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<EditScene>> BuildEditScene(const Mesh& mesh,
                                                          const std::vector<int32_t>& face_patch,
                                                          const std::vector<Patch>& patches,
                                                          const EditSpec& spec) {
  auto scene = std::make_unique<EditScene>();
  scene->mesh = &mesh;
  scene->face_patch = &face_patch;
  scene->patches = &patches;
  SceneBuilder builder(scene.get(), spec);
  absl::Status status = builder.Build();
  if (!status.ok()) return status;
  return scene;
}

}  // namespace blendseg
