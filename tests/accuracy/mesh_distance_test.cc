// Tests of the distance measure behind blendseg-mesh-distance on meshes whose
// distances are known in closed form.
#include "accuracy/mesh_distance.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/mesh_io.h"
#include "shapes/shapes.h"
#include "testing/status_matchers.h"

namespace blendseg::accuracy {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

Mesh Scaled(Mesh m, double s) {
  for (Eigen::Vector3d& p : m.positions) p *= s;
  return m;
}

// A flat grid (z = 0) and a copy whose centre vertex is lifted by `height`.
struct Bump {
  Mesh flat;
  Mesh bumped;
  int32_t apex = -1;
};

Bump MakeBump(double height) {
  Bump b;
  b.flat = MakeGridPlane(10.0, 20);
  b.bumped = b.flat;
  double best = 1e300;
  for (size_t v = 0; v < b.flat.num_vertices(); ++v) {
    const double r = b.flat.positions[v].head<2>().norm();
    if (r < best) {
      best = r;
      b.apex = static_cast<int32_t>(v);
    }
  }
  b.bumped.positions[b.apex].z() = height;
  return b;
}

TEST(MeshDistanceTest, IdenticalMeshesAreAtDistanceZero) {
  const Mesh sphere = MakeIcosphere(1.0, 4);
  const absl::StatusOr<DistanceReport> r = ComputeMeshDistance(sphere, sphere);
  ASSERT_THAT(r, IsOk());
  EXPECT_LE(r->hausdorff, 1e-12);
  EXPECT_LE(r->mean, 1e-12);
  // Every vertex once, plus the lattice points inside the faces.
  EXPECT_GT(r->a_to_b.samples, static_cast<int64_t>(sphere.num_vertices()));
  EXPECT_GT(r->hausdorff_bound, 0.0);
}

// Two icospheres of radius 1 and 1.01 from the same subdivision are scaled
// copies: each outer vertex is 0.01 from its inner twin (the closest point of
// the inner mesh), and every other point is closer to the other surface, so
// the symmetric Hausdorff distance is exactly 0.01. Both meshes lie between
// the spheres of radius h and 1 (times 1.01), h the smallest distance of a
// face plane from the centre, so every distance is at least 1.01 h - 1.
TEST(MeshDistanceTest, ConcentricSpheresAreTheirRadiusGapApart) {
  const Mesh inner = MakeIcosphere(1.0, 5);
  const Mesh outer = MakeIcosphere(1.01, 5);
  double h = 1;
  for (size_t f = 0; f < inner.num_faces(); ++f)
    h = std::min(
        h, std::abs(
               FaceNormal(inner, static_cast<int32_t>(f)).dot(inner.positions[inner.faces[f][0]])));
  const double lower = 1.01 * h - 1;
  ASSERT_GT(lower, 0.0095);
  const absl::StatusOr<DistanceReport> r = ComputeMeshDistance(inner, outer);
  ASSERT_THAT(r, IsOk());
  // True value 0.01 in [h, h + bound]; the vertices are samples, so the
  // outer mesh's vertex-to-twin distance is found exactly.
  EXPECT_LE(r->hausdorff, 0.01 + 1e-12);
  EXPECT_GE(r->hausdorff + r->hausdorff_bound, 0.01 - 1e-12);
  EXPECT_NEAR(r->hausdorff, 0.01, 1e-12);
  EXPECT_LT(r->hausdorff_bound, 0.05);  // spacing half the edge (~0.04) over sqrt 3
  for (const OneSidedDistance* s : {&r->a_to_b, &r->b_to_a}) {
    EXPECT_GE(s->mean, lower);
    EXPECT_LE(s->mean, 0.01 + 1e-12);
    EXPECT_GE(s->max, lower);
    EXPECT_LE(s->max, 0.01 + 1e-12);
  }
  EXPECT_NEAR(r->mean, 0.01, 0.01 - lower);
  EXPECT_NEAR(r->bbox_diag, 2 * std::sqrt(3.0), 0.1);
}

TEST(MeshDistanceTest, CgalBoundedErrorHausdorffAgreesWithTheSampledOne) {
  DistanceOptions options;
  options.cgal_hausdorff = true;
  const absl::StatusOr<DistanceReport> r =
      ComputeMeshDistance(MakeIcosphere(1.0, 3), MakeIcosphere(1.01, 3), options);
  ASSERT_THAT(r, IsOk());
  EXPECT_NEAR(r->cgal_error, options.cgal_error_frac * r->bbox_diag, 1e-15);
  EXPECT_LE(r->cgal_hausdorff, 0.01 + 1e-12);
  EXPECT_GE(r->cgal_hausdorff + r->cgal_error, 0.01 - 1e-12);
  EXPECT_NEAR(r->cgal_hausdorff, r->hausdorff, r->cgal_error);
}

TEST(MeshDistanceTest, RelativeDistancesDoNotDependOnScale) {
  const Mesh inner = MakeIcosphere(1.0, 3);
  const Mesh outer = MakeIcosphere(1.01, 3);
  const absl::StatusOr<DistanceReport> base = ComputeMeshDistance(inner, outer);
  ASSERT_THAT(base, IsOk());
  for (double s : {1e-3, 1e3}) {
    SCOPED_TRACE(s);
    const absl::StatusOr<DistanceReport> r =
        ComputeMeshDistance(Scaled(inner, s), Scaled(outer, s));
    ASSERT_THAT(r, IsOk());
    EXPECT_NEAR(r->hausdorff / r->bbox_diag, base->hausdorff / base->bbox_diag, 1e-9);
    EXPECT_NEAR(r->hausdorff_bound / r->bbox_diag, base->hausdorff_bound / base->bbox_diag, 1e-9);
    EXPECT_NEAR(r->mean / r->bbox_diag, base->mean / base->bbox_diag, 1e-9);
    EXPECT_EQ(r->a_to_b.samples, base->a_to_b.samples);
  }
}

// One vertex lifted by h out of a flat grid: the farthest point is the apex,
// h above the plane, and on the lifted faces (one corner at h, two at 0) the
// distance to the plane is linear with mean h / 3, which the midpoint rule
// integrates exactly.
TEST(MeshDistanceTest, LiftedVertexGivesItsHeightAndTheExactMean) {
  const double h = 0.5;
  const Bump b = MakeBump(h);
  const absl::StatusOr<DistanceReport> r = ComputeMeshDistance(b.bumped, b.flat);
  ASSERT_THAT(r, IsOk());
  EXPECT_NEAR(r->hausdorff, h, 1e-12);  // the apex is a sample
  double area = 0;
  double integral = 0;
  for (size_t f = 0; f < b.bumped.num_faces(); ++f) {
    const double a = FaceArea(b.bumped, static_cast<int32_t>(f));
    area += a;
    const Triangle& t = b.bumped.faces[f];
    if (t[0] == b.apex || t[1] == b.apex || t[2] == b.apex) integral += a * h / 3;
  }
  EXPECT_NEAR(r->a_to_b.mean, integral / area, 1e-12);
  EXPECT_NEAR(r->a_to_b.mean_coarse, integral / area, 1e-12);  // linear: vertices suffice
  // The flat grid is nowhere farther from the bumped one than from the apex
  // down, and only the six lifted faces are apart at all.
  EXPECT_GT(r->b_to_a.mean, 0.0);
  EXPECT_LT(r->b_to_a.mean, r->a_to_b.mean);
}

TEST(MeshDistanceTest, MeshWithoutAreaIsInvalidArgument) {
  Mesh flat;
  flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.faces = {{0, 1, 2}};
  EXPECT_THAT(ComputeMeshDistance(flat, MakeIcosphere(1.0, 1)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("positive area")));
  DistanceOptions bad;
  bad.spacing_edge_frac = 0;
  EXPECT_THAT(ComputeMeshDistance(MakeIcosphere(1.0, 1), MakeIcosphere(1.0, 1), bad),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("must be > 0")));
}

TEST(MeshDistanceTest, KeptCountsBitIdenticalVerticesOnly) {
  const Bump b = MakeBump(0.5);
  const int64_t nv = static_cast<int64_t>(b.flat.num_vertices());
  // The zone the edit created: the six faces around the moved apex.
  const std::vector<KeptZone> own = {{NewVertexZone(b.flat, b.bumped), 1.0}};
  EXPECT_EQ(own[0].zone.num_faces(), 6u);
  KeptReport k = CheckKeptVertices(b.flat, b.bumped, own);
  EXPECT_EQ(k.input_vertices, nv);
  EXPECT_EQ(k.kept, nv - 1);
  EXPECT_EQ(k.far_missing, 0);
  EXPECT_EQ(k.far + 0, k.far_kept);
  EXPECT_LT(k.far, nv - 1);  // the apex's neighbours are within 1 of the zone

  // A zone elsewhere: the moved vertex is far from it, and missing.
  Mesh elsewhere;
  elsewhere.positions = {{100, 0, 0}, {101, 0, 0}, {100, 1, 0}};
  elsewhere.faces = {{0, 1, 2}};
  k = CheckKeptVertices(b.flat, b.bumped, {{elsewhere, 1.0}});
  EXPECT_EQ(k.far, nv);
  EXPECT_EQ(k.far_missing, 1);
  ASSERT_EQ(k.far_missing_examples.size(), 1u);
  EXPECT_EQ(k.far_missing_examples[0], b.flat.positions[b.apex]);

  // -0.0 is not bit-identical to 0.0, and a 1-ulp move is not kept either.
  Mesh signs = b.flat;
  signs.positions[0].z() = -0.0;
  signs.positions[1].x() = std::nextafter(signs.positions[1].x(), 1e9);
  k = CheckKeptVertices(b.flat, signs, {});
  EXPECT_EQ(k.kept, nv - 2);
  EXPECT_EQ(k.far_missing, 2);
}

// The ground truth's rounded block with r = 12 against the same part built
// analytically with its own tessellation: what a perfect edit r 6 -> 12 gives.
// It must be well inside the edit test's limits (0.3 % / 0.03 % of the
// diagonal), and the r = 6 part well outside.
TEST(MeshDistanceGtTest, AnalyticRoundedBoxIsWithinTheEditLimitsOfItsGroundTruth) {
  const std::string gt = std::string(BLENDSEG_SHARED_DIR) + "/data/gt/rounded_block_r2x.ply";
  const std::string gt_r6 = std::string(BLENDSEG_SHARED_DIR) + "/data/gt/rounded_block.ply";
  if (!std::filesystem::exists(gt) || !std::filesystem::exists(gt_r6))
    GTEST_SKIP() << "no ground truth at " << gt << " (needs ../shared)";
  const absl::StatusOr<Mesh> target = ReadMeshFile(gt);
  const absl::StatusOr<Mesh> r6 = ReadMeshFile(gt_r6);
  ASSERT_THAT(target, IsOk());
  ASSERT_THAT(r6, IsOk());
  RoundedBoxSpec spec;  // 100 x 60 x 40 at the origin, like the GT part
  spec.radius = 12.0;
  spec.edge_length = 1.1;
  const Mesh box = MakeRoundedBox(spec).mesh;

  const absl::StatusOr<DistanceReport> r = ComputeMeshDistance(box, *target);
  ASSERT_THAT(r, IsOk());
  const double hausdorff = r->hausdorff / r->bbox_diag;
  const double mean = r->mean / r->bbox_diag;
  RecordProperty("hausdorff_rel", std::to_string(hausdorff));
  RecordProperty("mean_rel", std::to_string(mean));
  EXPECT_LT(hausdorff, 0.5 * 0.003);
  EXPECT_LT(mean, 0.5 * 0.0003);
  // The quadrature has converged far below the limit: a finer lattice moves
  // the mean by little.
  DistanceOptions fine;
  fine.spacing_edge_frac = 0.25;
  const absl::StatusOr<DistanceReport> r_fine = ComputeMeshDistance(box, *target, fine);
  ASSERT_THAT(r_fine, IsOk());
  EXPECT_EQ(r_fine->hausdorff, r->hausdorff);
  EXPECT_NEAR(r_fine->mean, r->mean, 0.01 * 0.0003 * r->bbox_diag);

  const absl::StatusOr<DistanceReport> wrong = ComputeMeshDistance(box, *r6);
  ASSERT_THAT(wrong, IsOk());
  EXPECT_GT(wrong->hausdorff / wrong->bbox_diag, 0.003);
  EXPECT_GT(wrong->mean / wrong->bbox_diag, 0.0003);
}

// The command-line tool end to end: two PLY files, --json, exit statuses.
class MeshDistanceToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("mesh_distance_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Runs the tool; returns the exit status, stdout in *out.
  int Run(const std::string& args, std::string* out) {
    const std::string path = (dir_ / "stdout.txt").string();
    const std::string cmd = std::string(BLENDSEG_MESH_DISTANCE_BIN) + " " + args + " > " + path +
                            " 2> " + (dir_ / "stderr.txt").string();
    const int rc = std::system(cmd.c_str());
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    *out = ss.str();
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }

  static double JsonNumber(const std::string& json, const std::string& key) {
    std::smatch m;
    if (!std::regex_search(json, m, std::regex("\"" + key + "\": ([-0-9.eE+]+)"))) return NAN;
    return std::stod(m[1]);
  }

  std::filesystem::path dir_;
};

TEST_F(MeshDistanceToolTest, JsonReportsTheSphereGapAndTheKeptCounts) {
  const std::string inner = (dir_ / "inner.ply").string();
  const std::string outer = (dir_ / "outer.ply").string();
  ASSERT_THAT(WritePlyFile(inner, MakeIcosphere(1.0, 4)), IsOk());
  ASSERT_THAT(WritePlyFile(outer, MakeIcosphere(1.01, 4)), IsOk());
  std::string out;
  ASSERT_EQ(Run(inner + " " + outer + " --json --kept " + inner + " --far 0.5", &out), 0) << out;
  // PLY stores float32: the gap is 0.01 up to float rounding.
  EXPECT_NEAR(JsonNumber(out, "hausdorff"), 0.01, 1e-4) << out;
  EXPECT_NEAR(JsonNumber(out, "hausdorff_rel"),
              JsonNumber(out, "hausdorff") / JsonNumber(out, "bbox_diag"), 1e-9);
  EXPECT_NEAR(JsonNumber(out, "mean"), 0.01, 1e-4);
  const double nv = static_cast<double>(MakeIcosphere(1.0, 4).num_vertices());
  EXPECT_EQ(JsonNumber(out, "kept"), nv);  // A is INPUT itself
  EXPECT_EQ(JsonNumber(out, "far_missing"), 0.0);
}

TEST_F(MeshDistanceToolTest, BadArgumentsExitWithUsageAndUnreadableMeshWithOne) {
  std::string out;
  EXPECT_EQ(Run("only_one.ply", &out), 2);
  EXPECT_EQ(Run("a.ply b.ply --far", &out), 2);
  EXPECT_EQ(Run("a.ply b.ply --zone z.ply", &out), 2);  // a zone needs --far
  EXPECT_EQ(Run("a.ply b.ply --far 1", &out), 2);       // --far needs --kept
  EXPECT_EQ(Run((dir_ / "missing.ply").string() + " " + (dir_ / "missing2.ply").string(), &out), 1);
}

}  // namespace
}  // namespace blendseg::accuracy
