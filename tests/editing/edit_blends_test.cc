// Tests of stage 6 (blend editing) on analytic parts: the edited mesh must
// lie on the exact surface of the part with the new radius, keep every
// vertex outside the edit zone bit for bit, stay closed and manifold, and
// impossible edits must fail with a status that names the problem.
#include "editing/edit_blends.h"

#include <cmath>
#include <map>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "editing/ball_sweep.h"
#include "editing/edit_validation.h"
#include "editing/new_trajectory.h"
#include "editing/support_surface.h"
#include "mesh/mesh_io.h"
#include "pipeline/edit.h"
#include "pipeline/segment.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

using ::testing::HasSubstr;

// Signed distance to a box of the given full size, centred at the origin,
// with all edges and corners rounded by `radius` (0 = sharp).
double RoundedBoxDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& size, double radius) {
  const Eigen::Vector3d q = p.cwiseAbs() - (0.5 * size - Eigen::Vector3d::Constant(radius));
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - radius;
}

// Each undirected edge is used by exactly two faces, once in each direction.
bool ClosedManifold(const Mesh& mesh) {
  std::map<std::pair<int32_t, int32_t>, int> directed;
  for (const Triangle& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) directed[{t[k], t[(k + 1) % 3]}]++;
  }
  for (const auto& [edge, count] : directed) {
    if (count != 1) return false;
    auto back = directed.find({edge.second, edge.first});
    if (back == directed.end() || back->second != 1) return false;
  }
  return true;
}

struct BoxEdit {
  LabelledMesh box;
  EditRunResult run;
};

absl::StatusOr<EditRunResult> EditBox(const Mesh& mesh, const EditSpec& spec) {
  return RunEdit(mesh, SegmentOptions{}, SegmentOutputs{}, spec, EditOptions{}, MeshLimits{}, {});
}

RoundedBoxSpec BoxSpec(double radius) {
  RoundedBoxSpec spec;
  spec.size = Eigen::Vector3d(60, 40, 30);
  spec.radius = radius;
  spec.edge_length = 1.0;
  return spec;
}

// Largest |distance| of vertices and face centroids to the exact part.
double MaxDeviation(const Mesh& mesh, const Eigen::Vector3d& size, double radius,
                    bool centroids) {
  double worst = 0;
  for (const Eigen::Vector3d& p : mesh.positions) {
    worst = std::max(worst, std::abs(RoundedBoxDistance(p, size, radius)));
  }
  if (centroids) {
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      worst = std::max(worst, std::abs(RoundedBoxDistance(FaceCentroid(mesh, f), size, radius)));
    }
  }
  return worst;
}

size_t KeptBitIdentical(const Mesh& input, const Mesh& edited) {
  std::set<std::array<double, 3>> out;
  for (const Eigen::Vector3d& p : edited.positions) out.insert({p.x(), p.y(), p.z()});
  size_t kept = 0;
  for (const Eigen::Vector3d& p : input.positions) kept += out.count({p.x(), p.y(), p.z()});
  return kept;
}

TEST(EditBlendsTest, ScaleTwoPutsEveryVertexOnTheBoxWithTheNewRadius) {
  const RoundedBoxSpec spec = BoxSpec(4.0);
  const LabelledMesh box = MakeRoundedBox(spec);
  EditSpec edit;
  edit.operation = EditOperation::kScaleRadius;
  edit.scale = 2.0;
  absl::StatusOr<EditRunResult> run = EditBox(box.mesh, edit);
  ASSERT_TRUE(run.ok()) << run.status();
  const Mesh& out = run->edit.mesh;
  // Vertices on the exact surface; centroids within the chordal error of
  // an edge of 1.5 across a radius of 8 (h^2 / 8r ~ 0.035).
  EXPECT_LT(MaxDeviation(out, spec.size, 8.0, false), 1e-6);
  EXPECT_LT(MaxDeviation(out, spec.size, 8.0, true), 0.06);
  EXPECT_TRUE(ClosedManifold(out));
  for (const EditedBlend& b : run->edit.blends) EXPECT_NEAR(b.new_radius, 8.0, 1e-6);
  EXPECT_EQ(run->edit.blends.size(), 12u);
  // The flat middle of each face is outside the zone and kept exactly.
  EXPECT_GT(run->edit.statistics.kept_vertices, 0);
  EXPECT_GE(KeptBitIdentical(box.mesh, out), static_cast<size_t>(run->edit.statistics.kept_vertices));
  // The edited part segments into 6 planes and 12 + 8 blends of radius 8.
  int blends = 0;
  for (const Patch& p : run->edited_segmentation.patches) {
    if (p.patch_class != PatchClass::kBlend) continue;
    ++blends;
    EXPECT_NEAR(std::get<BlendParams>(p.params).radius, 8.0, 0.16) << "patch " << p.id;
  }
  EXPECT_EQ(blends, 20);
}

TEST(EditBlendsTest, SharpenGivesTheSharpBox) {
  const RoundedBoxSpec spec = BoxSpec(4.0);
  const LabelledMesh box = MakeRoundedBox(spec);
  EditSpec edit;
  edit.operation = EditOperation::kSharpen;
  absl::StatusOr<EditRunResult> run = EditBox(box.mesh, edit);
  ASSERT_TRUE(run.ok()) << run.status();
  if (const char* dump = std::getenv("EDIT_TEST_DUMP")) {
    (void)WritePlyFile(std::string(dump) + "/sharp_in.ply", box.mesh);
    (void)WritePlyFile(std::string(dump) + "/sharp_out.ply", run->edit.mesh);
  }
  // Vertices on the box, and centroids too (flat faces: no chordal error)
  // but where a triangle spans a crease.
  EXPECT_LT(MaxDeviation(run->edit.mesh, spec.size, 0.0, false), 1e-6);
  EXPECT_LT(MaxDeviation(run->edit.mesh, spec.size, 0.0, true), 1e-6);
  EXPECT_TRUE(ClosedManifold(run->edit.mesh));
  for (const Patch& p : run->edited_segmentation.patches) {
    EXPECT_NE(p.patch_class, PatchClass::kBlend) << "patch " << p.id;
  }
}

// bracket_cad, a raw CAD tessellation of a bent sheet: each blend is one
// strip of slivers across, and the r = 3 outer and r = 8 inner fillets lie
// a wall apart. Its ends were taken for free (no face centroid near
// either end) and the sharpen labels took the inner edge's supports for
// points of the outer one, putting a crease of two parallel planes
// millions of units away: the remeshing grew to 24 GB. Now the edit is
// made, in milliseconds, within the box of the sharp part.
TEST(EditBlendsTest, SharpenOnARawCadBracketStaysOnThePart) {
  absl::StatusOr<Mesh> bracket =
      ReadMeshFile(std::string(BLENDSEG_SHARED_DIR) + "/data/gt/bracket_cad.ply");
  ASSERT_TRUE(bracket.ok()) << bracket.status();
  EditSpec edit;
  edit.operation = EditOperation::kSharpen;
  absl::StatusOr<EditRunResult> run = EditBox(*bracket, edit);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ(run->edit.blends.size(), 4u);
  // Every vertex in the box of the sharp ground truth (within 0.1 mm).
  absl::StatusOr<Mesh> sharp =
      ReadMeshFile(std::string(BLENDSEG_SHARED_DIR) + "/data/gt/bracket_cad_edit_sharp.ply");
  ASSERT_TRUE(sharp.ok()) << sharp.status();
  const BoundingBox box = ComputeBoundingBox(*sharp);
  for (const Eigen::Vector3d& p : run->edit.mesh.positions) {
    EXPECT_TRUE((p.array() >= box.min.array() - 0.1).all() &&
                (p.array() <= box.max.array() + 0.1).all())
        << p.transpose();
  }
  EXPECT_LT(run->edit.mesh.faces.size(), bracket->faces.size());
  EXPECT_TRUE(ClosedManifold(run->edit.mesh));
  for (const Patch& p : run->edited_segmentation.patches) {
    EXPECT_NE(p.patch_class, PatchClass::kBlend) << "patch " << p.id;
  }
}

TEST(EditBlendsTest, AddBlendsRoundsTheSharpBox) {
  const RoundedBoxSpec spec = BoxSpec(0.0);
  const LabelledMesh box = MakeRoundedBox(spec);
  EditSpec edit;
  edit.operation = EditOperation::kAddBlends;
  edit.radius = 4.0;
  absl::StatusOr<EditRunResult> run = EditBox(box.mesh, edit);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ(run->edit.blends.size(), 12u);
  EXPECT_LT(MaxDeviation(run->edit.mesh, spec.size, 4.0, false), 1e-6);
  EXPECT_TRUE(ClosedManifold(run->edit.mesh));
}

TEST(EditBlendsTest, UnknownPatchIsNotFound) {
  const LabelledMesh box = MakeRoundedBox(BoxSpec(4.0));
  EditSpec edit;
  edit.operation = EditOperation::kSetRadius;
  edit.radius = 5;
  edit.patch_ids = {999};
  absl::StatusOr<EditRunResult> run = EditBox(box.mesh, edit);
  ASSERT_EQ(run.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(run.status().message()), HasSubstr("patch 999 does not exist"));
}

TEST(EditBlendsTest, APlaneIsNotABlend) {
  const LabelledMesh box = MakeRoundedBox(BoxSpec(4.0));
  absl::StatusOr<SegmentResult> seg =
      RunSegmentation(box.mesh, SegmentOptions{}, SegmentOutputs{}, MeshLimits{}, {});
  ASSERT_TRUE(seg.ok());
  int32_t plane = -1;
  for (const Patch& p : seg->patches) {
    if (p.patch_class == PatchClass::kPlane) plane = p.id;
  }
  ASSERT_GE(plane, 0);
  EditSpec edit;
  edit.operation = EditOperation::kSetRadius;
  edit.radius = 5;
  edit.patch_ids = {plane};
  absl::StatusOr<EditResult> result =
      EditBlends(box.mesh, seg->face_patch, seg->patches, edit, EditOptions{}, {});
  ASSERT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(result.status().message()), HasSubstr("not a blend"));
}

TEST(EditBlendsTest, ARadiusLargerThanThePartFails) {
  const LabelledMesh box = MakeRoundedBox(BoxSpec(4.0));
  EditSpec edit;
  edit.operation = EditOperation::kSetRadius;
  edit.radius = 40;  // the box is 30 thick
  absl::StatusOr<EditRunResult> run = EditBox(box.mesh, edit);
  ASSERT_EQ(run.status().code(), absl::StatusCode::kFailedPrecondition) << run.status();
  EXPECT_THAT(std::string(run.status().message()), HasSubstr("too large"));
}

TEST(EditBlendsTest, BadSpecsNameTheField) {
  EditSpec spec;
  spec.operation = EditOperation::kSetRadius;
  spec.radius = -1;
  EXPECT_THAT(std::string(ValidateEditSpec(spec).message()),
              HasSubstr("set_radius.radius must be > 0, got -1"));
  spec.operation = EditOperation::kScaleRadius;
  spec.scale = std::nan("");
  EXPECT_THAT(std::string(ValidateEditSpec(spec).message()), HasSubstr("scale_radius.scale"));
  spec.operation = EditOperation::kRadiusProfile;
  spec.profile = {{0.5, 2}, {0.2, 3}};
  EXPECT_THAT(std::string(ValidateEditSpec(spec).message()), HasSubstr("radius_profile.samples[1].t"));
  spec.operation = EditOperation::kAddBlends;
  spec.radius = 2;
  spec.profile.clear();
  spec.sharp_angle = 4;
  EXPECT_THAT(std::string(ValidateEditSpec(spec).message()), HasSubstr("sharp_angle"));
}

// Eq. 12: the ball centre between two planes at 90 degrees.
TEST(NewTrajectoryTest, BallCentreTouchesBothPlanes) {
  SupportSurface a, b;
  a.fit.type = b.fit.type = PrimitiveType::kPlane;
  a.fit.params = PlaneParams{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1)};
  b.fit.params = PlaneParams{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 1, 0)};
  const Eigen::Vector3d c = SolveBallCentre({&a, &b}, {-3, -3}, Eigen::Vector3d(5, -1, -1));
  EXPECT_NEAR((c - Eigen::Vector3d(5, -3, -3)).norm(), 0, 1e-12);  // keeps x (min-norm)
  // Ends: on a third face (the centre lies on it) and at a corner (the ball
  // touches it too).
  SupportSurface end;
  end.fit.type = PrimitiveType::kPlane;
  end.fit.params = PlaneParams{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(-1, 0, 0)};
  TrajectoryProblem problem;
  problem.support[0] = &a;
  problem.support[1] = &b;
  problem.start = {Eigen::Vector3d(1, -1, -1), Eigen::Vector3d(20, -1, -1)};
  problem.ends[0] = {TrajectoryEnd::Kind::kOnFace, &end};
  problem.ends[1] = {TrajectoryEnd::Kind::kFree, nullptr};
  problem.radius = [](double t) { return 2 + 2 * t; };  // eq. 13: a linear profile
  problem.node_spacing = 1;
  const NewTrajectory traj = SolveTrajectory(problem);
  ASSERT_GE(traj.nodes.size(), 10u);
  EXPECT_NEAR(traj.nodes.front().x(), 0, 1e-9);
  EXPECT_NEAR(traj.radii.front(), 2, 1e-9);
  EXPECT_NEAR(traj.radii.back(), 4, 1e-9);
  EXPECT_LT(traj.max_residual, 1e-9);
  problem.ends[0] = {TrajectoryEnd::Kind::kCorner, &end};
  const NewTrajectory corner = SolveTrajectory(problem);
  EXPECT_NEAR((corner.nodes.front() - Eigen::Vector3d(2, -2, -2)).norm(), 0, 1e-9);
}

// The arc of a ball holds the points in its wedge on the arc's side of both
// supports; a concave ball's wedge points into the material and must not
// reach a face behind a thin wall.
TEST(BallSweepTest, WedgeEndsAtTheSupports) {
  SupportSurface floor, wall;
  floor.fit.type = wall.fit.type = PrimitiveType::kPlane;
  // An inner (concave) corner: material below z = 0 and behind y = 0; the
  // air, where a concave ball sits, is z > 0, y > 0.
  floor.fit.params = PlaneParams{Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1)};
  wall.fit.params = PlaneParams{Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 1, 0)};
  BallSweep sweep;
  sweep.support[0] = &floor;
  sweep.support[1] = &wall;
  sweep.convex = false;
  sweep.nodes = {Eigen::Vector3d(0, 4, 4), Eigen::Vector3d(10, 4, 4)};
  sweep.radii = {4, 4};
  sweep.margin = 0.5;
  // On the arc's old corner: in the wedge, projects to distance 4.
  const Eigen::Vector3d corner(5, 0.5, 0.5);
  SweepLocation at = LocateOnSweep(sweep, corner);
  EXPECT_EQ(at.piece, 2);
  EXPECT_NEAR((ProjectOntoSweep(sweep, at, corner) - Eigen::Vector3d(5, 4, 4)).norm(), 4, 1e-12);
  // Far beyond the contact on the floor: the floor.
  EXPECT_EQ(LocateOnSweep(sweep, Eigen::Vector3d(5, 9, 0)).piece, 0);
  // 10 below the floor (the other side of a 10 mm leg), inside the cone of
  // the wedge: not the arc.
  EXPECT_NE(LocateOnSweep(sweep, Eigen::Vector3d(5, 2, -10)).piece, 2);
}

// A ring trajectory of 48 nodes on a circle of radius 10: its chords cut
// 0.021 inside the circle. The trajectory point must follow the circle
// (points inside the ring, where a concave fillet lies, and outside it),
// not the chords, and the radius profile must follow the nodes' smoothly.
TEST(BallSweepTest, TrajectoryFollowsTheCurveBetweenNodes) {
  BallSweep ring;
  ring.closed = true;
  const int n = 48;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    ring.nodes.push_back(Eigen::Vector3d(10 * std::cos(a), 10 * std::sin(a), 3));
    ring.radii.push_back(2 + std::cos(a));
  }
  double worst_chord = 0, worst = 0, worst_radius = 0;
  for (int k = 0; k < 97; ++k) {
    const double a = 2 * M_PI * (k + 0.37) / 97;
    const Eigen::Vector3d dir(std::cos(a), std::sin(a), 0);
    for (double r : {4.0, 9.0, 12.0}) {
      const Eigen::Vector3d p = r * dir + Eigen::Vector3d(0, 0, 5);
      const double exact = std::hypot(r - 10, 2.0);  // to the circle at z = 3
      const TrajectoryPoint t = NearestOnTrajectory(ring, p);
      worst = std::max(worst, std::abs(t.distance - exact));
      worst_chord = std::max(worst_chord,
                             std::abs(NearestOnPolyline(ring.nodes, true, p).distance - exact));
      worst_radius = std::max(worst_radius, std::abs(t.radius - (2 + std::cos(a))));
    }
  }
  std::printf("distance error: chords %.2e, trajectory %.2e; radius error %.2e\n", worst_chord,
              worst, worst_radius);
  EXPECT_GT(worst_chord, 0.015);  // what the chords alone give
  EXPECT_LT(worst, 0.01 * worst_chord);
  EXPECT_LT(worst_radius, 1e-3);
}

}  // namespace
}  // namespace blendseg
