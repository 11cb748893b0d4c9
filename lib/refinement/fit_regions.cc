#include "refinement/fit_regions.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <queue>
#include <string>
#include <tuple>
#include <utility>

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "common/parallel.h"
#include "common/union_find.h"
#include "common/status_macros.h"
#include "mesh/noise.h"
#include "mesh/part_scale.h"
#include "patches/components.h"

namespace blendseg {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr int32_t kUnassigned = -1;

// Model complexity: a simpler primitive that fits wins over a richer one.
int Level(PrimitiveType type) {
  switch (type) {
    case PrimitiveType::kPlane: return 0;
    case PrimitiveType::kSphere:
    case PrimitiveType::kCylinder: return 1;
    case PrimitiveType::kCone: return 2;
    case PrimitiveType::kTorus: return 3;
  }
  return 3;
}

constexpr PrimitiveType kAllTypes[] = {PrimitiveType::kPlane, PrimitiveType::kSphere,
                                       PrimitiveType::kCylinder, PrimitiveType::kCone,
                                       PrimitiveType::kTorus};
constexpr PrimitiveType kCheapTypes[] = {PrimitiveType::kPlane, PrimitiveType::kSphere,
                                         PrimitiveType::kCylinder};
constexpr int kMinFacesToFit = 3;
// Noise per mean edge length below which a mesh counts as clean.
constexpr double kCleanNoisePerEdge = 0.02;
// SplitBySeeds: seeds per piece, faces per seed disc, the share of the
// piece's area a grown region must cover, and regions taken per piece. A
// region of a curved primitive may be smaller when its normals turn by
// kSeededMinTurn (and it is kSeededMinDiscs discs large): see
// LargestSeededRegion.
constexpr int kSeeds = 24;
constexpr size_t kSeedDiscFaces = 16;
constexpr double kSeededMinAreaFraction = 0.2;
constexpr double kSeededMinTurn = 30.0 * M_PI / 180.0;
constexpr size_t kSeededMinDiscs = 4;
constexpr int kMaxSeededRegions = 32;
// MergeFreeFormMosaics: bits of curved primitives that make a free-form
// surface.
constexpr int32_t kMinMosaicBits = 3;
// Face lists at least this long are tested against a primitive in parallel.
constexpr size_t kParallelFaces = 2048;
// Samples of at least this many points are fitted to several types in
// parallel.
constexpr size_t kParallelFitPoints = 2048;
// Noise tilts a face's normal by a 2D Gaussian angle of rms tau, which
// exceeds c tau with probability exp(-c^2): the normal test allows 2.63 tau
// (0.1 %), a sharp arc needs 3 times the rms tilt difference of its faces
// (1e-4).
constexpr double kTiltQuantile = 2.63;
constexpr double kSharpTiltQuantile = 3.0;
// Largest piece AbsorbSmallRegions treats as a noise island.
constexpr int32_t kMaxIslandFaces = 20;
// Largest region DissolveRedundantRegions tests (its cost is linear in it).
constexpr size_t kMaxDissolveFaces = 20000;

// Returns from the enclosing Refiner method when the job was cancelled.
#define BLENDSEG_CHECK_CANCEL()                                                 \
  do {                                                                          \
    if (absl::Status s = context_.Check(Stage::kPatches); !s.ok()) return s;    \
  } while (false)

class Refiner {
 public:
  Refiner(const Mesh& mesh, const FaceGraph& graph, const std::vector<InitialClass>& face_class,
          const FitRegionOptions& options, const RunContext& context)
      : mesh_(mesh),
        graph_(graph),
        face_class_(face_class),
        options_(options),
        context_(context),
        num_faces_(static_cast<int32_t>(mesh.faces.size())),
        normal_(num_faces_),
        centroid_(num_faces_),
        area_(num_faces_),
        face_seen_(mesh.faces.size(), -1) {
    cancel_only_.cancel = context.cancel;
    // A fit of a union of up to kMaxUnionFaces faces is long enough to need
    // its own checks; a cancelled fit fails, and the caller's next check
    // returns the status.
    fit_options_.cancel = context.cancel;
  }

  absl::StatusOr<FitRegions> Run(const std::vector<int32_t>& initial) {
    BLENDSEG_RETURN_IF_ERROR(ParallelFor(
        num_faces_, cancel_only_, Stage::kPatches,
        [&](int64_t begin, int64_t end) {
          for (int64_t f = begin; f < end; ++f) {
            normal_[f] = FaceNormal(mesh_, static_cast<int32_t>(f));
            centroid_[f] = FaceCentroid(mesh_, static_cast<int32_t>(f));
            area_[f] = FaceArea(mesh_, static_cast<int32_t>(f));
          }
        },
        1));
    diameter_ = std::max(PartDiameter(mesh_), 1e-300);
    mean_edge_ = ComputeEdgeLengthStats(mesh_).mean;
    BLENDSEG_ASSIGN_OR_RETURN(noise_, EstimateNoiseSigma(mesh_, graph_, context_, Stage::kPatches));
    // The noise level sets the distance tolerance.
    const Components pieces = LabelComponents(graph_, initial);
    std::vector<std::vector<int32_t>> initial_faces(pieces.count);
    for (int32_t f = 0; f < num_faces_; ++f) {
      initial_faces[pieces.face_component[f]].push_back(f);
    }
    SetNoise(noise_);

    // Fit every superfacet, in parallel: the cheap types first; cones and
    // tori (slow) only on superfacets that could be one surface (no sharp
    // edge inside, one stage-1 class). The others straddle two surfaces and
    // are sorted out on the leftovers.
    std::vector<std::optional<PrimitiveFit>> initial_fit(pieces.count);
    std::vector<int64_t> piece_faces(pieces.count);
    for (int32_t r = 0; r < pieces.count; ++r) piece_faces[r] = initial_faces[r].size();
    // Progress is reported here, after the loop.
    BLENDSEG_RETURN_IF_ERROR(ForEachWeighted(piece_faces, [&](int32_t r) {
      const std::vector<int32_t>& faces = initial_faces[r];
      if (static_cast<int32_t>(faces.size()) < kMinFacesToFit) return;
      std::optional<PrimitiveFit> fit = ChooseFit(faces, FitTypes(faces, kCheapTypes));
      if (!fit && IsSmoothAndOneClass(faces)) {
        fit = FitAndChoose(faces, /*min_level=*/2, /*max_level=*/3);
      }
      initial_fit[r] = std::move(fit);
    }));
    context_.Report(Stage::kPatches, 0.3, "superfacets fitted");
    face_region_.assign(num_faces_, kUnassigned);
    for (int32_t r = 0; r < pieces.count; ++r) {
      if (initial_fit[r]) AddRegion(std::move(initial_faces[r]), std::move(initial_fit[r]));
    }
    BLENDSEG_CHECK_CANCEL();
    MergeCompatibleNeighbours();
    BLENDSEG_CHECK_CANCEL();

    int round = 0;
    for (; round < options_.max_rounds; ++round) {
      context_.Report(Stage::kPatches, 0.4 + 0.5 * round / options_.max_rounds,
                      absl::StrCat("refinement round ", round + 1));
      StripUnfitFaces();
      Grow();
      ExchangeBoundaryFaces();
      BLENDSEG_CHECK_CANCEL();
      const int added = FitLeftovers(/*final_round=*/round + 1 == options_.max_rounds);
      BLENDSEG_CHECK_CANCEL();
      if (added == 0) break;
      Grow();
      MergeCompatibleNeighbours();
      BLENDSEG_CHECK_CANCEL();
    }
    // No fitted region keeps a face its primitive does not fit; whatever
    // is left after a last growth becomes its own (fitted or free-form)
    // region.
    StripUnfitFaces();
    Grow();
    BLENDSEG_CHECK_CANCEL();
    FitLeftovers(/*final_round=*/true);
    BLENDSEG_CHECK_CANCEL();
    // On a noisy mesh the few-face bits go first, so that the pieces of a
    // surface they separated meet; then regions its neighbours explain.
    if (!clean_) {
      AbsorbSmallRegions();
      BLENDSEG_CHECK_CANCEL();
    }
    DissolveRedundantRegions();
    BLENDSEG_CHECK_CANCEL();
    MergeCompatibleNeighbours();
    BLENDSEG_CHECK_CANCEL();
    MergeFreeFormMosaics();
    AbsorbSmallRegions();
    BLENDSEG_CHECK_CANCEL();
    return Finish(round + 1);
  }

 private:
  // Sets the noise level and what follows from it: the distance tolerance,
  // clean_, and the per-face normal and dihedral allowances.
  void SetNoise(double sigma) {
    noise_ = sigma;
    tolerance_ = std::max(options_.noise_factor * noise_, options_.tolerance_floor * diameter_);
    // Noise under 2 % of the edge length turns face normals by about a
    // degree: their sharp edges are the part's (raw CAD tessellations sit at
    // 0-5e-4 of their edge, from chords; the noisy GT meshes at 0.06).
    clean_ = noise_ <= kCleanNoisePerEdge * mean_edge_;
    // Noise tilts each face's normal: by noise_tilt_[f] rms (see
    // NoiseTilt). The normal test allows the option's angle plus that tilt,
    // and at least kTiltQuantile tilts (rejecting ~0.1 % of the faces of a
    // surface for noise alone); a dihedral angle is sharp only beyond
    // kSharpTiltQuantile combined tilts of its two faces.
    cos_normal_tolerance_.resize(num_faces_);
    noise_tilt_.resize(num_faces_);
    for (int32_t f = 0; f < num_faces_; ++f) {
      noise_tilt_[f] = NoiseTilt(f);
      const double angle = std::max(options_.normal_tolerance + noise_tilt_[f],
                                    kTiltQuantile * noise_tilt_[f]);
      cos_normal_tolerance_[f] = angle < 0.5 * M_PI ? std::cos(angle) : 0.0;
    }
  }

  // Polled inside the long loops below (cheap: an atomic load); a loop that
  // sees it stops early and Run() returns the cancellation status at its
  // next check.
  bool Cancelled() const {
    return context_.cancel != nullptr && context_.cancel->IsCancelled();
  }

  // Per-thread scratch of Sample / VertexDistances: a slot per mesh vertex
  // (-1 between calls) and the vertices touched. Never held across a
  // parallel loop: a thread waiting on one may run another task meanwhile.
  struct Scratch {
    std::vector<int32_t> vertex_slot;
    std::vector<int32_t> touched;
  };

  struct Region {
    std::vector<int32_t> faces;  // may hold stale entries; face_region_ rules
    std::optional<PrimitiveFit> fit;
    bool alive = true;
    bool stale = false;  // faces holds entries that left the region
    // Changes with the face set (see Assign); the fit only changes with it
    // (merges refit right after Absorb). So (id, version) names a face set
    // and its primitive.
    int64_t version = 0;
  };

  // Puts face f into region r (or kUnassigned). Every change of a region's
  // face set but AddRegion's goes through here.
  void Assign(int32_t f, int32_t r) {
    if (face_region_[f] >= 0) ++regions_[face_region_[f]].version;
    if (r >= 0) ++regions_[r].version;
    face_region_[f] = r;
  }

  double RegionArea(const std::vector<int32_t>& faces) const {
    double a = 0;
    for (int32_t f : faces) a += area_[f];
    return a;
  }

  // The distinct vertices of `faces`, with normals averaged over those faces
  // only (so that a vertex on an edge gets the normal of this side).
  // SampleFaceVertices, step for step (the same sample, bit for bit), with
  // the cached face normals and areas: sampling runs for every fit, on up to
  // the whole mesh.
  FitSample Sample(const std::vector<int32_t>& faces) const {
    Scratch& scratch = LocalScratch();
    std::vector<int32_t>& slot_of = scratch.vertex_slot;
    std::vector<int32_t>& touched = scratch.touched;
    touched.clear();
    FitSample sample;
    // About one vertex per two faces on a surface; a strip has more.
    sample.points.reserve(faces.size() / 2 + 16);
    sample.normals.reserve(faces.size() / 2 + 16);
    sample.weights.reserve(faces.size() / 2 + 16);
    for (int32_t f : faces) {
      const Vec3& normal = normal_[f];
      const double area = area_[f];
      for (int32_t v : mesh_.faces[f]) {
        if (slot_of[v] < 0) {
          slot_of[v] = static_cast<int32_t>(sample.points.size());
          touched.push_back(v);
          sample.points.push_back(mesh_.positions[v]);
          sample.normals.push_back(Vec3::Zero());
          sample.weights.push_back(0);
        }
        const int32_t slot = slot_of[v];
        sample.normals[slot] += area * normal;
        sample.weights[slot] += area / 3;
      }
    }
    for (int32_t v : touched) slot_of[v] = -1;
    for (Vec3& n : sample.normals) {
      const double len = n.norm();
      n = len > 0 ? Vec3(n / len) : Vec3::UnitZ();
    }
    return sample;
  }

  // The fits of `types` that succeed, in that order. The fits are
  // independent: on a large sample they run in parallel.
  std::vector<PrimitiveFit> FitEach(const FitSample& sample,
                                    const std::vector<PrimitiveType>& types) const {
    std::vector<absl::StatusOr<PrimitiveFit>> results(types.size(),
                                                      absl::UnknownError("not fitted"));
    auto fit_one = [&](size_t i) { results[i] = FitPrimitive(sample, types[i], fit_options_); };
    if (types.size() > 1 && sample.points.size() >= kParallelFitPoints) {
      tbb::parallel_for(size_t{0}, types.size(), WithCallersAccount(fit_one));
    } else {
      for (size_t i = 0; i < types.size(); ++i) fit_one(i);
    }
    std::vector<PrimitiveFit> fits;
    for (absl::StatusOr<PrimitiveFit>& fit : results) {
      if (fit.ok()) fits.push_back(*std::move(fit));
    }
    return fits;
  }

  template <typename Types>
  std::vector<PrimitiveFit> FitTypes(const std::vector<int32_t>& faces, const Types& types) const {
    if (static_cast<int32_t>(faces.size()) < kMinFacesToFit) return {};
    return FitEach(Sample(faces), std::vector<PrimitiveType>(std::begin(types), std::end(types)));
  }

  std::vector<double> VertexDistances(const std::vector<int32_t>& faces,
                                      const PrimitiveFit& fit) const {
    std::vector<int32_t>& vertex_slot_ = LocalScratch().vertex_slot;
    std::vector<int32_t>& touched_ = LocalScratch().touched;
    std::vector<double> distances;
    touched_.clear();
    for (int32_t f : faces) {
      for (int32_t v : mesh_.faces[f]) {
        if (vertex_slot_[v] >= 0) continue;
        vertex_slot_[v] = 0;
        touched_.push_back(v);
        distances.push_back(PrimitiveDistance(fit, mesh_.positions[v]));
      }
    }
    for (int32_t v : touched_) vertex_slot_[v] = -1;
    return distances;
  }

  // The largest vertex distance of face f from a primitive.
  double VertexDistance(int32_t f, const PrimitiveFit& fit) const {
    double worst = 0;
    for (int32_t v : mesh_.faces[f]) {
      worst = std::max(worst, PrimitiveDistance(fit, mesh_.positions[v]));
    }
    return worst;
  }

  // Residual of face f against a primitive, in tolerances: the largest
  // vertex distance / tolerance; infinite when the face's normal disagrees
  // with the surface's.
  double Residual(int32_t f, const PrimitiveFit& fit) const {
    const Vec3 surface_normal = PrimitiveNormal(fit, centroid_[f]);
    const double cosine = std::abs(surface_normal.dot(normal_[f]));
    if (cosine < cos_normal_tolerance_[f]) return kInfinity;
    return VertexDistance(f, fit) / tolerance_;
  }
  bool Fits(int32_t f, const PrimitiveFit& fit) const { return Residual(f, fit) <= 1.0; }

  // Whether face f lies on a curved primitive as a flat chord of it: its
  // corners within the tolerance, its normal within the normal allowance
  // plus the turn of the surface normal from its centroid to its corners.
  // A coarse tessellation's face spans a fillet's turn by 20 degrees or
  // more, so the plain normal test refuses it (dome_block at 3000 faces,
  // exact: a 5-face piece between dome and fillet, whose faces are on the
  // fillet's torus to 1e-5 mm, made the dome a "blend"). Only used for the
  // few faces of a region that its neighbours may explain: in the growth
  // it let faces of the neighbouring surfaces in (variable_fillet at 3000
  // faces: type_acc 0.997 -> 0.552).
  bool FitsAsChord(int32_t f, const PrimitiveFit& fit) const {
    if (fit.type == PrimitiveType::kPlane || VertexDistance(f, fit) > tolerance_) return false;
    const Vec3 surface_normal = PrimitiveNormal(fit, centroid_[f]);
    double spread = 0;
    for (int32_t v : mesh_.faces[f]) {
      const double c = std::abs(PrimitiveNormal(fit, mesh_.positions[v]).dot(surface_normal));
      spread = std::max(spread, std::acos(std::min(1.0, c)));
    }
    const double allowed = std::acos(std::min(1.0, cos_normal_tolerance_[f])) + spread;
    return allowed >= 0.5 * M_PI ||
           std::abs(surface_normal.dot(normal_[f])) >= std::cos(allowed);
  }

  // fits[i - begin] = Fits(faces[i], fit) for i in [begin, end), in
  // parallel. Callers add up areas in list order themselves, so that sums do
  // not depend on the threads. False when cancelled.
  bool TestFaces(const std::vector<int32_t>& faces, size_t begin, size_t end,
                 const PrimitiveFit& fit, std::vector<uint8_t>* fits) const {
    fits->resize(end - begin);
    return ParallelFor(
               static_cast<int64_t>(end - begin), cancel_only_, Stage::kPatches,
               [&](int64_t b, int64_t e) {
                 for (int64_t i = b; i < e; ++i) (*fits)[i] = Fits(faces[begin + i], fit);
               },
               1)
        .ok();
  }

  double InlierAreaFraction(const std::vector<int32_t>& faces, const PrimitiveFit& fit) const {
    double in = 0, total = 0;
    if (faces.size() < kParallelFaces) {
      for (int32_t f : faces) {
        total += area_[f];
        if (Fits(f, fit)) in += area_[f];
      }
    } else {
      std::vector<uint8_t> fits;
      if (!TestFaces(faces, 0, faces.size(), fit, &fits)) return 0;
      for (size_t i = 0; i < faces.size(); ++i) {
        total += area_[faces[i]];
        if (fits[i]) in += area_[faces[i]];
      }
    }
    return total > 0 ? in / total : 0;
  }

  // Whether faces covering at least inlier_fraction of the area fit `fit`;
  // stops at the first face that makes that impossible (most merge
  // candidates fail within a few faces). Past the first kParallelFaces
  // faces, blocks of as many are tested in parallel.
  bool MostlyFits(const std::vector<int32_t>& faces, const PrimitiveFit& fit) const {
    double total = 0;
    for (int32_t f : faces) total += area_[f];
    const double budget = (1 - options_.inlier_fraction) * total;
    double misfit = 0;
    const size_t serial_end = std::min(faces.size(), kParallelFaces);
    for (size_t i = 0; i < serial_end; ++i) {
      if (Fits(faces[i], fit)) continue;
      misfit += area_[faces[i]];
      if (misfit > budget) return false;
    }
    std::vector<uint8_t> fits;
    for (size_t begin = serial_end; begin < faces.size(); begin += kParallelFaces) {
      const size_t end = std::min(faces.size(), begin + kParallelFaces);
      if (!TestFaces(faces, begin, end, fit, &fits)) return false;
      for (size_t i = begin; i < end; ++i) {
        if (fits[i - begin]) continue;
        misfit += area_[faces[i]];
        if (misfit > budget) return false;
      }
    }
    return total > 0;
  }

  // The simplest fit that the faces accept; among fits of one level, the
  // one with most inlier area (then least rms).
  std::optional<PrimitiveFit> ChooseFit(const std::vector<int32_t>& faces,
                                        const std::vector<PrimitiveFit>& fits) const {
    std::optional<PrimitiveFit> best;
    double best_fraction = 0;
    for (int level = 0; level <= 3 && !best; ++level) {
      for (const PrimitiveFit& fit : fits) {
        if (Level(fit.type) != level) continue;
        const double fraction = InlierAreaFraction(faces, fit);
        if (fraction < options_.inlier_fraction) continue;
        if (!best || fraction > best_fraction + 1e-12 ||
            (std::abs(fraction - best_fraction) <= 1e-12 && fit.rms < best->rms)) {
          best = fit;
          best_fraction = fraction;
        }
      }
    }
    return best;
  }

  // Fits the types of levels min_level..max_level, a level at a time, and
  // returns the first accepted fit: richer (and slower) types are only
  // tried when the simpler ones fail.
  // With `also`, only fits for which also(fit) holds are chosen.
  std::optional<PrimitiveFit> FitAndChoose(
      const std::vector<int32_t>& faces, int min_level, int max_level,
      const std::function<bool(const PrimitiveFit&)>& also = nullptr) const {
    if (static_cast<int32_t>(faces.size()) < kMinFacesToFit) return std::nullopt;
    const FitSample sample = Sample(faces);
    for (int level = min_level; level <= max_level; ++level) {
      // A cancelled job's fits are discarded; the caller's next check
      // returns the status.
      if (Cancelled()) return std::nullopt;
      std::vector<PrimitiveType> types;
      for (PrimitiveType type : kAllTypes) {
        if (Level(type) == level) types.push_back(type);
      }
      std::vector<PrimitiveFit> fits = FitEach(sample, types);
      if (also) fits.erase(std::remove_if(fits.begin(), fits.end(),
                                          [&](const PrimitiveFit& fit) { return !also(fit); }),
                           fits.end());
      if (std::optional<PrimitiveFit> chosen = ChooseFit(faces, fits)) return chosen;
    }
    return std::nullopt;
  }

  // Runs task(i) for i in [0, weights.size()), in parallel, deterministic
  // whatever the thread count as long as task(i) only writes slot i.
  // ParallelFor splits an index range with a grain of 256, too coarse for a
  // few hundred regions of very different sizes; so it runs over the total
  // weight (faces), and each task is done by the range holding its start.
  absl::Status ForEachWeighted(const std::vector<int64_t>& weights,
                               const std::function<void(int32_t)>& task) const {
    std::vector<int64_t> start(weights.size() + 1, 0);
    for (size_t i = 0; i < weights.size(); ++i) {
      start[i + 1] = start[i] + std::max<int64_t>(weights[i], 1);
    }
    return ParallelFor(
        start.back(), cancel_only_, Stage::kPatches,
        [&](int64_t begin, int64_t end) {
          size_t i = std::lower_bound(start.begin(), start.end() - 1, begin) - start.begin();
          for (; i < weights.size() && start[i] < end; ++i) {
            if (Cancelled()) return;  // ParallelFor returns the status
            task(static_cast<int32_t>(i));
          }
        },
        1);
  }

  int32_t AddRegion(std::vector<int32_t> faces, std::optional<PrimitiveFit> fit) {
    const int32_t id = static_cast<int32_t>(regions_.size());
    // The faces are unassigned, and a new id names a new face set.
    for (int32_t f : faces) face_region_[f] = id;
    regions_.push_back(Region{std::move(faces), std::move(fit), true, false});
    return id;
  }

  // Current faces of region r. Faces only leave a region in
  // StripUnfitFaces and ExchangeBoundaryFaces, which mark it stale; only
  // then is the list compacted (stale and repeated entries dropped).
  std::vector<int32_t>& FacesOf(int32_t r) {
    Region& region = regions_[r];
    if (!region.stale) return region.faces;
    std::vector<int32_t>& faces = region.faces;
    size_t kept = 0;
    for (int32_t f : faces) {
      if (face_region_[f] != r || face_seen_[f] == r) continue;
      face_seen_[f] = r;
      faces[kept++] = f;
    }
    faces.resize(kept);
    for (int32_t f : faces) face_seen_[f] = -1;
    region.stale = false;
    return faces;
  }

  // Shared boundary length between adjacent regions (a < b), sorted by
  // decreasing length, then ids (deterministic).
  std::vector<std::tuple<double, int32_t, int32_t>> Adjacency() const {
    absl::flat_hash_map<int64_t, double> length;
    const int64_t n = static_cast<int64_t>(regions_.size());
    for (const FaceGraph::Arc& arc : graph_.arcs) {
      const int32_t a = face_region_[arc.f], b = face_region_[arc.g];
      if (a == b || a < 0 || b < 0) continue;
      length[std::min(a, b) * n + std::max(a, b)] +=
          (mesh_.positions[arc.v1] - mesh_.positions[arc.v0]).norm();
    }
    std::vector<std::tuple<double, int32_t, int32_t>> out;
    out.reserve(length.size());
    for (const auto& [key, len] : length) {
      out.emplace_back(len, static_cast<int32_t>(key / n), static_cast<int32_t>(key % n));
    }
    std::sort(out.begin(), out.end(), [](const auto& x, const auto& y) {
      if (std::get<0>(x) != std::get<0>(y)) return std::get<0>(x) > std::get<0>(y);
      return std::make_pair(std::get<1>(x), std::get<2>(x)) <
             std::make_pair(std::get<1>(y), std::get<2>(y));
    });
    return out;
  }

  void Absorb(int32_t into, int32_t from) {
    for (int32_t f : regions_[from].faces) {
      if (face_region_[f] == from) {
        Assign(f, into);
        regions_[into].faces.push_back(f);
      }
    }
    regions_[from].faces.clear();
    regions_[from].alive = false;
  }

  // Merges adjacent fitted regions while one primitive fits both: first the
  // cheap test (the smaller region's faces fit the larger one's primitive),
  // then, for regions of moderate size, a fit of the union.
  void MergeCompatibleNeighbours() {
    constexpr size_t kMaxUnionFaces = 20000;
    for (int pass = 0; pass < 8; ++pass) {
      bool merged_any = false;
      // Regions merged in this pass are followed through `merged_into`, so
      // a chain of pieces of one surface merges in one pass.
      UnionFind merged_into(static_cast<int32_t>(regions_.size()));
      std::vector<size_t> faces_at_fit(regions_.size(), 0);
      for (size_t r = 0; r < regions_.size(); ++r) faces_at_fit[r] = regions_[r].faces.size();
      for (const auto& [length, first, second] : Adjacency()) {
        // Every pair: one may fit a union of up to kMaxUnionFaces faces.
        if (Cancelled()) return;
        const int32_t a = merged_into.Find(first), b = merged_into.Find(second);
        if (a == b) continue;
        Region& ra = regions_[a];
        Region& rb = regions_[b];
        if (!ra.fit || !rb.fit) continue;
        std::vector<int32_t>& fa = FacesOf(a);
        std::vector<int32_t>& fb = FacesOf(b);
        const bool a_larger = fa.size() >= fb.size();
        const int32_t large = a_larger ? a : b, small = a_larger ? b : a;
        bool merge = false;
        std::optional<PrimitiveFit> union_fit;
        if (MostlyFits(FacesOf(small), *regions_[large].fit)) {
          merge = true;
        } else if (ra.fit->type == rb.fit->type && FacesOf(large).size() <= kMaxUnionFaces &&
                   MostlyFits(FacesOf(large), *regions_[small].fit)) {
          // The smaller piece's primitive may be the better-determined one
          // (a fit on a short stretch of a narrow strip can drift).
          union_fit = regions_[small].fit;
          merge = true;
        } else if (fa.size() + fb.size() <= kMaxUnionFaces) {
          // The union may need the richer of the two types, or (fragments
          // of one curved surface, each taken for a plane) one level more
          // when both are small. On a noisy mesh only planes get the extra
          // level: a cone or a torus holds a plane or a corner sphere with
          // the ends of its fillets within the noise (the roundbox with
          // noise at 0.002 of its diagonal had a cone at each corner;
          // blend_iou 0.31 -> 0.42).
          int max_level = std::max(Level(ra.fit->type), Level(rb.fit->type));
          if (fa.size() + fb.size() <= 2000 && (clean_ || max_level == 0)) {
            max_level = std::min(3, max_level + 1);
          }
          auto [test, untested] =
              union_tests_.try_emplace(UnionKey{a, ra.version, b, rb.version, max_level});
          if (untested && SmoothJoin(a, b)) {
            std::vector<int32_t> both = fa;
            both.insert(both.end(), fb.begin(), fb.end());
            std::sort(both.begin(), both.end());
            // Each side must fit the union's primitive on its own, or a
            // large region would swallow a small one of another shape.
            // Where one side is a few faces of a clean mesh and the other
            // is well sampled, the simplest type that holds both: a
            // simpler one may hold the union but not the few faces (a
            // chamfer's cone band, one triangle across, fits the sphere
            // through its rims but for the faces with a vertex inside the
            // band, which fit bits of cylinders).
            // Otherwise only the simplest type that holds the union is
            // tried: two real surfaces fit some richer type together (the
            // few-face fillets and corners of a coarse part: rounded_block
            // at 800 faces went from 0.89 to 0.78 type accuracy), and on a
            // noisy mesh richer types fit the noise.
            auto both_sides = [&](const PrimitiveFit& fit) {
              return MostlyFits(fa, fit) && MostlyFits(fb, fit);
            };
            if (clean_ && std::min(fa.size(), fb.size()) < static_cast<size_t>(kMaxIslandFaces) &&
                std::max(fa.size(), fb.size()) >= kSeedDiscFaces * 2) {
              test->second = FitAndChoose(both, 0, max_level, both_sides);
            } else if (std::optional<PrimitiveFit> both_fit = FitAndChoose(both, 0, max_level);
                       both_fit && both_sides(*both_fit)) {
              test->second = std::move(both_fit);
            }
          }
          union_fit = test->second;
          merge = union_fit.has_value();
        }
        if (!merge) continue;
        const int32_t keep = std::min(a, b), gone = std::max(a, b);
        const std::optional<PrimitiveFit> fit = union_fit ? union_fit : regions_[large].fit;
        const size_t fitted_faces = union_fit ? fa.size() + fb.size() : faces_at_fit[large];
        Absorb(keep, gone);
        merged_into.Union(keep, gone);
        regions_[keep].fit = fit;
        faces_at_fit[keep] = fitted_faces;
        // Refit once a region has doubled since its primitive was fitted.
        if (regions_[keep].faces.size() > 2 * fitted_faces) {
          const PrimitiveType one[] = {fit->type};
          std::vector<PrimitiveFit> refit = FitTypes(FacesOf(keep), one);
          if (!refit.empty() && InlierAreaFraction(regions_[keep].faces, refit[0]) >=
                                    InlierAreaFraction(regions_[keep].faces, *fit)) {
            regions_[keep].fit = refit[0];
          }
          faces_at_fit[keep] = regions_[keep].faces.size();
        }
        merged_any = true;
      }
      if (!merged_any) break;
    }
  }

  // Whether `faces` (ascending) has no sharp arc inside and at least 90 % of
  // its area in one stage-1 class.
  bool IsSmoothAndOneClass(const std::vector<int32_t>& faces) const {
    double class_area[4] = {0, 0, 0, 0}, total = 0;
    for (int32_t f : faces) {
      class_area[static_cast<int>(face_class_[f])] += area_[f];
      total += area_[f];
      for (int k = 0; k < 3; ++k) {
        const int32_t arc = graph_.face_arcs[f][k];
        if (arc < 0) continue;
        const int32_t g = graph_.Neighbour(f, k);
        if (g < f || !std::binary_search(faces.begin(), faces.end(), g)) continue;
        if (std::abs(SignedDihedralAngle(mesh_, graph_, arc)) >= SharpAngle(f, g)) return false;
      }
    }
    const double top = std::max({class_area[1], class_area[2], class_area[3]});
    return total > 0 && top >= 0.9 * total;
  }

  // Whether regions a and b meet without a sharp edge (mean dihedral angle
  // along their shared boundary below sharp_angle, or below twice what the
  // noise alone gives on a noisy mesh): only then can one primitive hold
  // both, so only then is a union fit worth its cost.
  bool SmoothJoin(int32_t a, int32_t b) const {
    double angle = 0, noise = 0, length = 0;
    for (int32_t f : regions_[a].faces) {
      if (face_region_[f] != a) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t arc = graph_.face_arcs[f][k];
        const int32_t g = graph_.Neighbour(f, k);
        if (arc < 0 || face_region_[g] != b) continue;
        const FaceGraph::Arc& e = graph_.arcs[arc];
        const double l = (mesh_.positions[e.v1] - mesh_.positions[e.v0]).norm();
        angle += l * std::abs(SignedDihedralAngle(mesh_, graph_, arc));
        // The mean |dihedral| of two faces tilted at random: 0.886 x the
        // rms of the tilt difference.
        noise += l * 0.886 * std::hypot(noise_tilt_[f], noise_tilt_[g]);
        length += l;
      }
    }
    return length > 0 && angle < std::max(options_.sharp_angle * length, 2.0 * noise);
  }

  // The rms angle by which noise of sigma noise_ along the normal tilts
  // face f's normal: the tilt is sum_i d_i grad(lambda_i) for vertex
  // offsets d_i, so its rms is noise_ x sqrt(sum_i 1 / h_i^2) over the
  // face's heights h_i = 2 area / (opposite edge): 2 noise_ / edge on an
  // equilateral face, far more on a sliver. Infinite on a degenerate face.
  double NoiseTilt(int32_t f) const {
    if (!(noise_ > 0)) return 0;
    const auto& t = mesh_.faces[f];
    double sum_sq = 0;
    for (int k = 0; k < 3; ++k) {
      sum_sq += (mesh_.positions[t[(k + 1) % 3]] - mesh_.positions[t[k]]).squaredNorm();
    }
    const double twice_area = 2 * area_[f];
    if (!(twice_area > 0)) return kInfinity;
    return noise_ * std::sqrt(sum_sq) / twice_area;
  }

  // The dihedral angle beyond which the arc between faces f and g is sharp.
  double SharpAngle(int32_t f, int32_t g) const {
    return std::max(options_.sharp_angle,
                    kSharpTiltQuantile * std::hypot(noise_tilt_[f], noise_tilt_[g]));
  }

  // Faces a fitted region's primitive does not fit become unassigned.
  void StripUnfitFaces() {
    // The fit test is independent per face: run it in parallel, apply after.
    std::vector<uint8_t> strip(num_faces_, 0);
    auto test_range = [&](int64_t begin, int64_t end) {
      for (int64_t f = begin; f < end; ++f) {
        const int32_t r = face_region_[f];
        if (r < 0) continue;
        strip[f] = !regions_[r].fit || !Fits(static_cast<int32_t>(f), *regions_[r].fit);
      }
    };
    if (!ParallelFor(num_faces_, cancel_only_, Stage::kPatches, test_range, 1).ok()) return;
    for (int32_t f = 0; f < num_faces_; ++f) {
      if (!strip[f]) continue;
      const int32_t r = face_region_[f];
      Assign(f, kUnassigned);  // unfitted regions are re-split later
      regions_[r].stale = true;
    }
    for (Region& region : regions_) {
      if (!region.fit) {
        region.alive = false;
        region.faces.clear();
      }
    }
  }

  // Best-fit-first growth of the fitted regions into unassigned faces.
  void Grow() {
    using Entry = std::tuple<double, int32_t, int32_t>;  // residual, face, region
    constexpr Entry kNone{kInfinity, -1, -1};
    // The queue's first entries: every unassigned face, with its residual
    // against each fitted region it borders (once per shared edge), found in
    // parallel. Entries pop in (residual, face, region) order whatever the
    // order they were pushed in.
    std::vector<int32_t> open;
    for (int32_t f = 0; f < num_faces_; ++f) {
      if (face_region_[f] == kUnassigned) open.push_back(f);
    }
    std::vector<Entry> entries(3 * open.size(), kNone);
    auto seed_range = [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        const int32_t g = open[i];
        for (int k = 0; k < 3; ++k) {
          const int32_t f = graph_.Neighbour(g, k);
          if (f < 0) continue;
          const int32_t r = face_region_[f];
          if (r < 0 || !regions_[r].fit) continue;
          const double residual = Residual(g, *regions_[r].fit);
          if (residual <= 1.0) entries[3 * i + k] = Entry(residual, g, r);
        }
      }
    };
    if (!ParallelFor(static_cast<int64_t>(open.size()), cancel_only_, Stage::kPatches, seed_range,
                     1)
             .ok()) {
      return;
    }
    entries.erase(std::remove(entries.begin(), entries.end(), kNone), entries.end());
    std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue(
        std::greater<Entry>(), std::move(entries));
    auto offer = [&](int32_t f) {
      for (int k = 0; k < 3; ++k) {
        const int32_t g = graph_.Neighbour(f, k);
        if (g < 0 || face_region_[g] != kUnassigned) continue;
        const int32_t r = face_region_[f];
        const double residual = Residual(g, *regions_[r].fit);
        if (residual <= 1.0) queue.emplace(residual, g, r);
      }
    };
    int64_t popped = 0;
    while (!queue.empty()) {
      if (++popped % 4096 == 0 && Cancelled()) return;
      const auto [residual, f, r] = queue.top();
      queue.pop();
      if (face_region_[f] != kUnassigned) continue;
      Assign(f, r);
      regions_[r].faces.push_back(f);
      offer(f);
    }
  }

  // A face on the boundary of two fitted regions moves to the one it fits
  // clearly better. Two passes; a face moves at most once per pass.
  void ExchangeBoundaryFaces() {
    // The moves of a pass are decided on the regions as they were before it:
    // in parallel, applied after.
    std::vector<int32_t> target(num_faces_);
    auto decide_range = [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        const int32_t f = static_cast<int32_t>(i);
        target[f] = -1;
        const int32_t r = face_region_[f];
        if (r < 0 || !regions_[r].fit) continue;
        double own = -1;
        int32_t best = r;
        double best_residual = kInfinity;
        for (int k = 0; k < 3; ++k) {
          const int32_t g = graph_.Neighbour(f, k);
          if (g < 0) continue;
          const int32_t s = face_region_[g];
          if (s < 0 || s == r || !regions_[s].fit) continue;
          if (own < 0) own = Residual(f, *regions_[r].fit);
          const double other = Residual(f, *regions_[s].fit);
          if (other < best_residual) {
            best_residual = other;
            best = s;
          }
        }
        if (best != r && best_residual <= 1.0 && best_residual < 0.5 * own) target[f] = best;
      }
    };
    for (int pass = 0; pass < 2; ++pass) {
      if (!ParallelFor(num_faces_, cancel_only_, Stage::kPatches, decide_range, 1).ok()) return;
      std::vector<std::pair<int32_t, int32_t>> moves;
      for (int32_t f = 0; f < num_faces_; ++f) {
        if (target[f] >= 0) moves.emplace_back(f, target[f]);
      }
      if (moves.empty()) break;
      for (const auto& [f, s] : moves) {
        regions_[face_region_[f]].stale = true;
        Assign(f, s);
        regions_[s].faces.push_back(f);
      }
    }
  }

  // Splits an unfitted piece at sharp edges, then at stage-1 class changes,
  // then by primitives grown from seeds (SplitBySeeds), and fits the parts;
  // returns the pieces, each with its fit or none.
  void SplitAndFit(std::vector<int32_t> faces, int depth,
                   std::vector<std::pair<std::vector<int32_t>, std::optional<PrimitiveFit>>>* out) {
    std::optional<PrimitiveFit> fit;
    if (!Cancelled()) fit = FitAndChoose(faces, 0, 3);
    if (fit || depth > 2 || faces.size() < 2 || Cancelled()) {
      out->emplace_back(std::move(faces), std::move(fit));
      return;
    }
    if (depth == 2) {
      SplitBySeeds(std::move(faces), out);
      return;
    }
    // Label the piece's faces, then split along the chosen criterion.
    std::vector<int32_t> parts = SplitPiece(faces, depth);
    int32_t num_parts = 0;
    for (int32_t p : parts) num_parts = std::max(num_parts, p + 1);
    if (num_parts <= 1) {
      SplitAndFit(std::move(faces), depth + 1, out);
      return;
    }
    std::vector<std::vector<int32_t>> split(num_parts);
    for (size_t i = 0; i < faces.size(); ++i) split[parts[i]].push_back(faces[i]);
    for (std::vector<int32_t>& part : split) {
      // A part of one or two faces cut out by sharp edges is a whole face
      // of the part when it is flat: a raw CAD tessellation meshes a
      // rectangle with two triangles, a chamfer's corner with one. It is
      // too small for FitAndChoose (kMinFacesToFit), so it is tried as a
      // plane on its own. Only on a clean mesh: noise makes sharp edges of
      // its own, and its one-face planes would be kept as real small faces
      // (the noisy GT meshes got 28 -> 48 and 91 -> 103 patches).
      if (depth == 0 && clean_ && static_cast<int32_t>(part.size()) < kMinFacesToFit &&
          !Cancelled()) {
        std::optional<PrimitiveFit> plane =
            ChooseFit(part, FitEach(Sample(part), {PrimitiveType::kPlane}));
        out->emplace_back(std::move(part), std::move(plane));
        continue;
      }
      SplitAndFit(std::move(part), depth + 1, out);
    }
  }

  // The last split, for a piece whose surfaces meet smoothly and share a
  // stage-1 class: a boss's cylinder between its two fillets, when no
  // superfacet held the cylinder alone, is one piece with them and fits
  // nothing. Discs around seeds spread over the piece are fitted, each fit
  // grows over the piece's faces it fits, and the largest grown region is
  // taken when it covers kSeededMinAreaFraction of the piece or is a
  // curved surface whose normals turn (TurnsEnough); the rest is split
  // again. A variable-radius fillet fits a primitive only on small discs, so
  // it stays whole.
  void SplitBySeeds(std::vector<int32_t> faces,
                    std::vector<std::pair<std::vector<int32_t>, std::optional<PrimitiveFit>>>* out) {
    std::vector<std::vector<int32_t>> pending = {std::move(faces)};
    bool first = true;  // SplitAndFit has fitted the whole piece already
    for (int taken = 0; !pending.empty();) {
      std::vector<int32_t> piece = std::move(pending.back());
      pending.pop_back();
      std::optional<PrimitiveFit> fit;
      if (!first && !Cancelled()) fit = FitAndChoose(piece, 0, 3);
      first = false;
      std::optional<std::pair<std::vector<int32_t>, PrimitiveFit>> grown;
      if (!fit && taken < kMaxSeededRegions && !Cancelled()) grown = LargestSeededRegion(piece);
      if (!grown) {
        out->emplace_back(std::move(piece), std::move(fit));
        continue;
      }
      ++taken;
      // The rest of the piece, by connected parts.
      std::sort(grown->first.begin(), grown->first.end());
      std::vector<int32_t> rest;
      std::set_difference(piece.begin(), piece.end(), grown->first.begin(), grown->first.end(),
                          std::back_inserter(rest));
      const std::vector<int32_t> parts = SplitPiece(rest, /*depth=*/2);
      const int32_t num_parts =
          parts.empty() ? 0 : *std::max_element(parts.begin(), parts.end()) + 1;
      std::vector<std::vector<int32_t>> split(num_parts);
      for (size_t i = 0; i < rest.size(); ++i) split[parts[i]].push_back(rest[i]);
      for (std::vector<int32_t>& part : split) pending.push_back(std::move(part));
      out->emplace_back(std::move(grown->first), std::move(grown->second));
    }
  }

  // Whether a grown region of a curved primitive is a whole surface, not a
  // bit of a free-form one: normals that turn by kSeededMinTurn across it. A
  // primitive fitted to a bit of a free-form surface stays within the
  // tolerance only where the surface's normal barely turns (the bits of a
  // wavy annulus turned by 3-6 degrees); a fillet turns by its arc, 90
  // degrees on a box. Area shares cannot tell them apart on a network of
  // fillets and corners: each fillet of a box's is under a tenth of it.
  bool TurnsEnough(const std::vector<int32_t>& region, const PrimitiveFit& fit) const {
    if (fit.type == PrimitiveType::kPlane || region.size() < kSeededMinDiscs * kSeedDiscFaces) {
      return false;
    }
    return NormalTurn(region, fit) >= kSeededMinTurn;
  }

  // The angle the primitive's normals span over `faces`: twice the largest
  // angle of the surface normal at a face centroid from their area-weighted
  // mean (pi for normals all round). The primitive's normals, not the
  // faces': on a noisy mesh the faces' scatter by tens of degrees.
  double NormalTurn(const std::vector<int32_t>& faces, const PrimitiveFit& fit) const {
    std::vector<Vec3> normals(faces.size());
    Vec3 mean = Vec3::Zero();
    for (size_t i = 0; i < faces.size(); ++i) {
      normals[i] = PrimitiveNormal(fit, centroid_[faces[i]]);
      mean += area_[faces[i]] * normals[i];
    }
    if (!(mean.norm() > 0)) return M_PI;
    mean.normalize();
    double min_cosine = 1;
    for (const Vec3& n : normals) min_cosine = std::min(min_cosine, mean.dot(n));
    return 2 * std::acos(std::clamp(min_cosine, -1.0, 1.0));
  }

  // A free-form surface (a wavy annulus, a styled face) is covered, on a
  // fine mesh, by many small bits that each fit a curved primitive within
  // the tolerance and merge with none of their neighbours. Such a bit's
  // normals barely turn (under kSeededMinTurn; the bits of a wavy annulus
  // turned 3-8 degrees, while every curved surface of the ground-truth parts
  // turns by more) and its neighbours are bits like it. Clusters of at
  // least kMinMosaicBits of them, joined without sharp edges, become one
  // free-form region, with the unfitted regions they meet smoothly.
  void MergeFreeFormMosaics() {
    const int32_t n = static_cast<int32_t>(regions_.size());
    std::vector<uint8_t> bit(n, 0), unfitted(n, 0);
    for (int32_t r = 0; r < n; ++r) {
      if (!regions_[r].alive) continue;
      const std::vector<int32_t>& faces = FacesOf(r);
      if (faces.empty()) continue;
      if (!regions_[r].fit) {
        unfitted[r] = 1;
      } else if (regions_[r].fit->type != PrimitiveType::kPlane &&
                 NormalTurn(faces, *regions_[r].fit) < kSeededMinTurn) {
        bit[r] = 1;
      }
    }
    UnionFind clusters(n);
    for (const auto& [length, a, b] : Adjacency()) {
      if ((bit[a] || bit[b]) && (bit[a] || unfitted[a]) && (bit[b] || unfitted[b]) &&
          SmoothJoin(a, b)) {
        clusters.Union(a, b);
      }
    }
    std::vector<int32_t> bits(n, 0), largest(n, -1);
    for (int32_t r = 0; r < n; ++r) {
      if (!bit[r] && !unfitted[r]) continue;
      const int32_t root = clusters.Find(r);
      bits[root] += bit[r];
      if (largest[root] < 0 || FacesOf(r).size() > FacesOf(largest[root]).size()) {
        largest[root] = r;
      }
    }
    for (int32_t r = 0; r < n; ++r) {
      if (!bit[r] && !unfitted[r]) continue;
      const int32_t root = clusters.Find(r);
      if (bits[root] < kMinMosaicBits) continue;
      const int32_t into = largest[root];
      regions_[into].fit.reset();
      if (r != into) Absorb(into, r);
    }
  }

  // The largest region of `piece` (ascending) that one primitive, fitted on
  // a disc of kSeedDiscFaces faces around one of kSeeds seeds (farthest
  // points), fits when grown from the disc; none when it covers less than
  // kSeededMinAreaFraction of the piece's area and is not a curved surface
  // that TurnsEnough.
  std::optional<std::pair<std::vector<int32_t>, PrimitiveFit>> LargestSeededRegion(
      const std::vector<int32_t>& piece) const {
    if (piece.size() < 2 * kSeedDiscFaces) return std::nullopt;
    absl::flat_hash_map<int32_t, int32_t> index;
    double piece_area = 0;
    Vec3 centre = Vec3::Zero();
    for (size_t i = 0; i < piece.size(); ++i) {
      index[piece[i]] = static_cast<int32_t>(i);
      piece_area += area_[piece[i]];
      centre += area_[piece[i]] * centroid_[piece[i]];
    }
    if (!(piece_area > 0)) return std::nullopt;
    centre /= piece_area;
    // Seeds: the face nearest the centre, then farthest points.
    std::vector<double> nearest(piece.size(), kInfinity);
    size_t next = 0;
    for (size_t i = 0; i < piece.size(); ++i) {
      if ((centroid_[piece[i]] - centre).squaredNorm() <
          (centroid_[piece[next]] - centre).squaredNorm()) {
        next = i;
      }
    }
    std::optional<std::pair<std::vector<int32_t>, PrimitiveFit>> best;
    const double min_area = kSeededMinAreaFraction * piece_area;
    double best_area = 0;
    std::vector<int32_t> visited(piece.size(), -1);  // seed that reached face i
    for (int seed = 0; seed < kSeeds && !Cancelled(); ++seed) {
      for (size_t i = 0; i < piece.size(); ++i) {
        nearest[i] = std::min(nearest[i], (centroid_[piece[i]] - centroid_[piece[next]]).squaredNorm());
      }
      // The disc: breadth-first from the seed inside the piece.
      std::vector<int32_t> disc = {piece[next]};
      visited[next] = 2 * seed;
      for (size_t head = 0; head < disc.size() && disc.size() < kSeedDiscFaces; ++head) {
        for (int k = 0; k < 3 && disc.size() < kSeedDiscFaces; ++k) {
          auto it = index.find(graph_.Neighbour(disc[head], k));
          if (it == index.end() || visited[it->second] == 2 * seed) continue;
          visited[it->second] = 2 * seed;
          disc.push_back(it->first);
        }
      }
      // The next seed: the face farthest from the seeds so far.
      next = static_cast<size_t>(std::max_element(nearest.begin(), nearest.end()) - nearest.begin());
      std::sort(disc.begin(), disc.end());
      const std::optional<PrimitiveFit> fit = FitAndChoose(disc, 0, 3);
      if (!fit) continue;
      // Grow over the faces the fit fits, from the disc's; refit on what
      // grew and grow again while it gains (a fit from a small disc drifts
      // off the surface within a few disc widths).
      std::vector<int32_t> region;
      double area = 0;
      PrimitiveFit current = *fit;
      for (int refit = 0; refit < 10; ++refit) {
        std::vector<int32_t> grown_faces;
        const int32_t mark = 2 * seed + 1 + 2 * kSeeds * (refit + 1);
        for (int32_t f : refit == 0 ? disc : region) {
          if (visited[index.at(f)] != mark && Fits(f, current)) {
            grown_faces.push_back(f);
            visited[index.at(f)] = mark;
          }
        }
        double grown_area = 0;
        for (size_t head = 0; head < grown_faces.size(); ++head) {
          grown_area += area_[grown_faces[head]];
          for (int k = 0; k < 3; ++k) {
            auto it = index.find(graph_.Neighbour(grown_faces[head], k));
            if (it == index.end() || visited[it->second] == mark) continue;
            if (!Fits(it->first, current)) continue;
            visited[it->second] = mark;
            grown_faces.push_back(it->first);
          }
        }
        if (grown_area <= area) break;
        region = std::move(grown_faces);
        area = grown_area;
        std::vector<int32_t> sorted = region;
        std::sort(sorted.begin(), sorted.end());
        std::optional<PrimitiveFit> better = FitAndChoose(sorted, 0, 3);
        if (!better) break;
        current = *better;
      }
      if (region.size() >= piece.size()) continue;
      const bool large = area > min_area;
      if (area > best_area && (large || TurnsEnough(region, current))) {
        best_area = area;
        best.emplace(std::move(region), current);
      }
    }
    return best;
  }

  // Connected parts of `faces` (ascending) separated by sharp arcs
  // (depth 0), by stage-1 class changes (depth 1), or by nothing (depth 2:
  // plain connectivity). Returns a part index per face, parts numbered by
  // lowest face.
  std::vector<int32_t> SplitPiece(const std::vector<int32_t>& faces, int depth) {
    absl::flat_hash_map<int32_t, int32_t> index;
    for (size_t i = 0; i < faces.size(); ++i) index[faces[i]] = static_cast<int32_t>(i);
    UnionFind sets(static_cast<int32_t>(faces.size()));
    for (size_t i = 0; i < faces.size(); ++i) {
      const int32_t f = faces[i];
      for (int k = 0; k < 3; ++k) {
        const int32_t a = graph_.face_arcs[f][k];
        if (a < 0) continue;
        const int32_t g = graph_.Neighbour(f, k);
        auto it = index.find(g);
        if (it == index.end()) continue;
        const bool joined =
            depth == 0   ? std::abs(SignedDihedralAngle(mesh_, graph_, a)) < SharpAngle(f, g)
            : depth == 1 ? face_class_[f] == face_class_[g]
                         : true;
        if (joined) sets.Union(static_cast<int32_t>(i), it->second);
      }
    }
    std::vector<int32_t> part(faces.size());
    absl::flat_hash_map<int32_t, int32_t> part_of_root;
    for (size_t i = 0; i < faces.size(); ++i) {
      const int32_t root = sets.Find(static_cast<int32_t>(i));
      auto [it, inserted] = part_of_root.emplace(root, static_cast<int32_t>(part_of_root.size()));
      part[i] = it->second;
    }
    return part;
  }

  // Connected components of unassigned faces become new regions: fitted
  // ones (returned count) grow in the next round; on the final round the
  // unfitted ones stay as free-form regions, before that they wait.
  int FitLeftovers(bool final_round) {
    // The components, numbered by lowest face (as LabelComponents numbers
    // them), each ascending; found by a search of the unassigned faces only.
    std::vector<int32_t> component(num_faces_, -1);
    std::vector<int32_t> stack;
    int32_t count = 0;
    for (int32_t seed = 0; seed < num_faces_; ++seed) {
      if (face_region_[seed] != kUnassigned || component[seed] >= 0) continue;
      component[seed] = count;
      stack.push_back(seed);
      while (!stack.empty()) {
        const int32_t f = stack.back();
        stack.pop_back();
        for (int k = 0; k < 3; ++k) {
          const int32_t g = graph_.Neighbour(f, k);
          if (g < 0 || face_region_[g] != kUnassigned || component[g] >= 0) continue;
          component[g] = count;
          stack.push_back(g);
        }
      }
      ++count;
    }
    std::vector<std::vector<int32_t>> leftovers(count);
    for (int32_t f = 0; f < num_faces_; ++f) {
      if (component[f] >= 0) leftovers[component[f]].push_back(f);
    }
    int added = 0;
    for (std::vector<int32_t>& faces : leftovers) {
      if (Cancelled()) return added;
      std::vector<std::pair<std::vector<int32_t>, std::optional<PrimitiveFit>>> pieces;
      SplitAndFit(std::move(faces), 0, &pieces);
      for (auto& [piece, fit] : pieces) {
        if (fit) {
          AddRegion(std::move(piece), std::move(fit));
          ++added;
        } else if (final_round) {
          AddRegion(std::move(piece), std::nullopt);
        }
      }
    }
    return added;
  }

  // A region whose faces the primitives of its larger neighbours already
  // fit is no surface of its own: on a noisy mesh, a cylinder of a larger
  // radius that fitted the tangent zone between a plane and its fillet, or
  // a large sphere grown over a bump of a plane. Regions are visited from
  // the smallest; one is dissolved when faces covering inlier_fraction of
  // its area each fit the primitive of some larger adjacent region; its
  // faces then go to those neighbours. A CAD face is never within the
  // tolerance of its neighbours' surfaces but along a sliver.
  void DissolveRedundantRegions() {
    std::vector<std::vector<int32_t>> neighbours(regions_.size());
    for (const auto& [length, a, b] : Adjacency()) {
      neighbours[a].push_back(b);
      neighbours[b].push_back(a);
    }
    std::vector<int32_t> order;
    for (size_t r = 0; r < regions_.size(); ++r) {
      if (regions_[r].alive && !FacesOf(static_cast<int32_t>(r)).empty()) {
        order.push_back(static_cast<int32_t>(r));
      }
    }
    std::sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
      const size_t nx = regions_[x].faces.size(), ny = regions_[y].faces.size();
      return nx != ny ? nx < ny : x < y;
    });
    for (int32_t r : order) {
      if (Cancelled()) return;
      const std::vector<int32_t>& faces = FacesOf(r);
      if (faces.empty() || faces.size() > kMaxDissolveFaces) continue;
      std::vector<int32_t> larger;
      for (int32_t s : neighbours[r]) {
        if (regions_[s].alive && regions_[s].fit && FacesOf(s).size() > faces.size()) {
          larger.push_back(s);
        }
      }
      if (larger.empty()) continue;
      std::sort(larger.begin(), larger.end());
      larger.erase(std::unique(larger.begin(), larger.end()), larger.end());
      double total = 0, explained = 0;
      const bool few = faces.size() < static_cast<size_t>(kMaxIslandFaces);
      for (int32_t f : faces) {
        total += area_[f];
        for (int32_t s : larger) {
          if (Fits(f, *regions_[s].fit) || (few && FitsAsChord(f, *regions_[s].fit))) {
            explained += area_[f];
            break;
          }
        }
      }
      if (!(total > 0) || explained < options_.inlier_fraction * total) continue;
      // The faces go to the neighbours best-fit-first, growing from the
      // region's boundary, so that each neighbour's share stays connected
      // to it (a face-by-face choice scattered bits across the tangent
      // zone). Faces that fit no neighbour come last, ranked by distance.
      const std::vector<int32_t> moving = faces;
      for (int32_t f : moving) Assign(f, kUnassigned);
      auto rank = [&](int32_t f, int32_t s) {
        const double residual = Residual(f, *regions_[s].fit);
        return residual <= 1.0 ? residual : 1.0 + VertexDistance(f, *regions_[s].fit) / tolerance_;
      };
      using Entry = std::tuple<double, int32_t, int32_t>;  // rank, face, region
      std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
      for (int32_t f : moving) {
        for (int k = 0; k < 3; ++k) {
          const int32_t g = graph_.Neighbour(f, k);
          if (g < 0) continue;
          const int32_t s = face_region_[g];
          if (s >= 0 && std::binary_search(larger.begin(), larger.end(), s)) {
            queue.emplace(rank(f, s), f, s);
          }
        }
      }
      while (!queue.empty()) {
        const auto [unused, f, s] = queue.top();
        queue.pop();
        if (face_region_[f] != kUnassigned) continue;
        Assign(f, s);
        regions_[s].faces.push_back(f);
        for (int k = 0; k < 3; ++k) {
          const int32_t g = graph_.Neighbour(f, k);
          if (g >= 0 && face_region_[g] == kUnassigned) queue.emplace(rank(g, s), g, s);
        }
      }
      // A face cut off from every larger neighbour (none in a connected
      // region) would stay here.
      for (int32_t f : moving) {
        if (face_region_[f] == kUnassigned) Assign(f, r);
      }
      std::vector<int32_t>& left = FacesOf(r);
      left.erase(std::remove_if(left.begin(), left.end(),
                                [&](int32_t f) { return face_region_[f] != r; }),
                 left.end());
      if (!left.empty()) continue;
      regions_[r].alive = false;
      // Its neighbours now meet each other.
      for (int32_t s : larger) {
        for (int32_t t : neighbours[r]) {
          if (t != s) neighbours[s].push_back(t);
        }
      }
    }
  }

  // Regions of fewer than min_region_faces faces join the neighbour they
  // share most boundary with; so do fitted ones of under kMaxIslandFaces
  // on a noisy mesh (any few faces fit a plane within the noise: the dense
  // noisy roundbox kept hundreds of such bits between the pieces of its
  // fillets, which then never met to merge).
  void AbsorbSmallRegions() {
    for (int pass = 0; pass < 3; ++pass) {
      bool changed = false;
      std::vector<int32_t> best(regions_.size(), -1);
      std::vector<double> best_length(regions_.size(), 0);
      std::vector<int32_t> neighbours(regions_.size(), 0);
      for (const auto& [length, a, b] : Adjacency()) {
        for (const auto& [x, y] : {std::make_pair(a, b), std::make_pair(b, a)}) {
          ++neighbours[x];
          if (length > best_length[x]) {
            best_length[x] = length;
            best[x] = y;
          }
        }
      }
      for (size_t r = 0; r < regions_.size(); ++r) {
        if (!regions_[r].alive) continue;
        const int32_t n = static_cast<int32_t>(FacesOf(static_cast<int32_t>(r)).size());
        if (n == 0) {
          regions_[r].alive = false;
          continue;
        }
        if (best[r] < 0 || !regions_[best[r]].alive) continue;
        // Small fitted pieces are real (a planar face of a coarse CAD
        // tessellation may be two triangles); small unfitted ones are not.
        // Except islands: a small piece inside one other region, joined to
        // it without a sharp edge, is where noise pushed a few faces past
        // the tolerance (no CAD face sits inside another tangentially).
        const bool island = n < kMaxIslandFaces && neighbours[r] == 1 &&
                            SmoothJoin(static_cast<int32_t>(r), best[r]);
        const bool noise_bit = !clean_ && n < kMaxIslandFaces;
        if (regions_[r].fit && !island && !noise_bit) continue;
        if (!regions_[r].fit && n >= options_.min_region_faces && !island) continue;
        Absorb(best[r], static_cast<int32_t>(r));
        changed = true;
      }
      if (!changed) break;
    }
  }

  absl::StatusOr<FitRegions> Finish(int rounds) {
    FitRegions out;
    out.noise = noise_;
    out.tolerance = tolerance_;
    out.rounds = rounds;
    // Every face must have a region by now; guard anyway.
    for (int32_t f = 0; f < num_faces_; ++f) {
      if (face_region_[f] == kUnassigned) {
        return absl::InternalError(absl::StrCat("refinement left face ", f, " unassigned"));
      }
    }
    // Renumber by lowest face (pose- and order-independent), split regions
    // that fell apart into their connected pieces, and refit each.
    const Components pieces = LabelComponents(graph_, face_region_);
    out.face_region = pieces.face_component;
    out.regions.resize(pieces.count);
    std::vector<int32_t> source(pieces.count, -1);
    for (int32_t f = 0; f < num_faces_; ++f) {
      const int32_t p = pieces.face_component[f];
      out.regions[p].faces.push_back(f);
      source[p] = face_region_[f];
    }
    // Each region is refitted on its own: in parallel.
    std::vector<int64_t> region_faces(pieces.count);
    for (int32_t p = 0; p < pieces.count; ++p) region_faces[p] = out.regions[p].faces.size();
    BLENDSEG_RETURN_IF_ERROR(ForEachWeighted(region_faces, [&](int32_t p) {
      FittedRegion& region = out.regions[p];
      region.area = RegionArea(region.faces);
      double class_area[4] = {0, 0, 0, 0};
      for (int32_t f : region.faces) class_area[static_cast<int>(face_class_[f])] += area_[f];
      int best = 1;
      for (int c = 2; c <= 3; ++c) {
        if (class_area[c] > class_area[best]) best = c;
      }
      region.majority = static_cast<InitialClass>(best);
      const std::optional<PrimitiveFit>& fit = regions_[source[p]].fit;
      if (!fit) return;
      // One sample for the refit and the torus alternative.
      const FitSample sample = static_cast<int32_t>(region.faces.size()) >= kMinFacesToFit
                                   ? Sample(region.faces)
                                   : FitSample();
      std::vector<PrimitiveFit> refit = FitEach(sample, {fit->type});
      region.fit = !refit.empty() && InlierAreaFraction(region.faces, refit[0]) >=
                                         InlierAreaFraction(region.faces, *fit)
                       ? refit[0]
                       : *fit;
      // What is left of a region may be flat: the two triangles of a raw
      // tessellation's planar face, cut off from the curved surface its
      // superfacet was fitted with (a cylinder of radius 2000 that, next
      // to two fillets, then passed for a blend). On a clean mesh the
      // simplest type that fits is taken, as everywhere else; on a noisy
      // one a plane fits any small curved piece within the noise.
      if (clean_ && region.fit->type != PrimitiveType::kPlane) {
        const FitSample small_sample = sample.points.empty() ? Sample(region.faces) : FitSample();
        if (std::optional<PrimitiveFit> plane = ChooseFit(
                region.faces,
                FitEach(sample.points.empty() ? small_sample : sample, {PrimitiveType::kPlane}))) {
          region.fit = *plane;
        }
      }
      // A narrow torus strip is within tolerance of a sphere (small tube
      // radius) or a cylinder (large ring radius), and the simpler type won
      // above. Where the torus is clearly better (a third of the rms, and
      // the simpler fit's rms well above the noise), the data says torus.
      if ((region.fit->type == PrimitiveType::kSphere ||
           region.fit->type == PrimitiveType::kCylinder) &&
          region.fit->rms > 0.1 * tolerance_) {
        std::vector<PrimitiveFit> alternative = FitEach(sample, {PrimitiveType::kTorus});
        if (!alternative.empty() && alternative[0].rms < region.fit->rms / 3 &&
            InlierAreaFraction(region.faces, alternative[0]) >=
                InlierAreaFraction(region.faces, *region.fit)) {
          region.fit = alternative[0];
        }
      }
      // rms / max over this region's vertices.
      const std::vector<double> d = VertexDistances(region.faces, *region.fit);
      double sum2 = 0, worst = 0;
      for (double x : d) {
        sum2 += x * x;
        worst = std::max(worst, x);
      }
      region.fit->rms = d.empty() ? 0 : std::sqrt(sum2 / d.size());
      region.fit->max = worst;
    }));
    return out;
  }

#undef BLENDSEG_CHECK_CANCEL

  const Mesh& mesh_;
  const FaceGraph& graph_;
  const std::vector<InitialClass>& face_class_;
  const FitRegionOptions& options_;
  const RunContext& context_;
  RunContext cancel_only_;  // for ParallelFor: cancellation, no progress
  FitOptions fit_options_;  // the defaults, with the job's cancel token
  const int32_t num_faces_;
  std::vector<Vec3> normal_, centroid_;
  std::vector<double> area_;
  // Scratch per thread (the initial fits run in parallel).
  Scratch& LocalScratch() const {
    Scratch& scratch = scratch_.local();
    if (scratch.vertex_slot.empty()) scratch.vertex_slot.assign(mesh_.positions.size(), -1);
    return scratch;
  }
  mutable tbb::enumerable_thread_specific<Scratch> scratch_;
  std::vector<int32_t> face_seen_;  // FacesOf scratch, -1 between calls
  // Outcomes of MergeCompatibleNeighbours' union test: a pair that fails it
  // is tested again in the next pass and the next call while neither side
  // changes. Key: the two regions' ids and versions, in the order tested, and
  // the highest level fitted; value: the union's primitive when they merge.
  using UnionKey = std::tuple<int32_t, int64_t, int32_t, int64_t, int>;
  absl::flat_hash_map<UnionKey, std::optional<PrimitiveFit>> union_tests_;
  double diameter_ = 1, mean_edge_ = 1;
  double noise_ = 0, tolerance_ = 0;
  std::vector<double> noise_tilt_;             // NoiseTilt per face
  std::vector<double> cos_normal_tolerance_;   // per face
  bool clean_ = true;  // noise too small to make sharp edges (kCleanNoisePerEdge)
  std::vector<int32_t> face_region_;
  std::vector<Region> regions_;
};

}  // namespace

absl::Status ValidateFitRegionOptions(const FitRegionOptions& o) {
  auto bad = [](const char* name, double v, const char* rule) {
    return absl::InvalidArgumentError(absl::StrCat("refinement.", name, " must be ", rule,
                                                   ", got ", v));
  };
  if (!(o.noise_factor > 0) || !std::isfinite(o.noise_factor)) {
    return bad("noise_factor", o.noise_factor, "> 0");
  }
  if (!(o.tolerance_floor > 0) || !std::isfinite(o.tolerance_floor)) {
    return bad("tolerance_floor", o.tolerance_floor, "> 0");
  }
  if (!(o.normal_tolerance > 0) || !(o.normal_tolerance < 1.5708)) {
    return bad("normal_tolerance", o.normal_tolerance, "in (0, pi/2)");
  }
  if (!(o.inlier_fraction > 0) || !(o.inlier_fraction <= 1)) {
    return bad("inlier_fraction", o.inlier_fraction, "in (0, 1]");
  }
  if (o.min_region_faces < 1) return bad("min_region_faces", o.min_region_faces, ">= 1");
  if (!(o.sharp_angle > 0) || !(o.sharp_angle < 3.1416)) {
    return bad("sharp_angle", o.sharp_angle, "in (0, pi)");
  }
  if (o.max_rounds < 1 || o.max_rounds > 20) return bad("max_rounds", o.max_rounds, "in 1..20");
  return absl::OkStatus();
}

absl::StatusOr<FitRegions> RefineRegionsByFitting(const Mesh& mesh, const FaceGraph& graph,
                                                  const std::vector<int32_t>& initial_face_region,
                                                  const std::vector<InitialClass>& face_class,
                                                  const FitRegionOptions& options,
                                                  const RunContext& context) {
  if (absl::Status status = ValidateFitRegionOptions(options); !status.ok()) return status;
  if (initial_face_region.size() != mesh.faces.size() || face_class.size() != mesh.faces.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "refinement needs one region id and one stage-1 class per face (", mesh.faces.size(),
        "), got ", initial_face_region.size(), " and ", face_class.size()));
  }
  Refiner refiner(mesh, graph, face_class, options, context);
  return refiner.Run(initial_face_region);
}

}  // namespace blendseg
