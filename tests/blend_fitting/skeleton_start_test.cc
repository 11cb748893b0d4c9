// Skeleton start on analytic blend patches: a quarter-cylinder fillet (as a
// convex round and as a concave fillet, in a generic pose), a torus ring
// around a boss, a fillet swept along an L (sharp-turn split), degenerate
// patches (one face, two pieces, a fin on an edge, a bow tie), determinism,
// cancellation and bad input.
#include "blend_fitting/skeleton_start.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "common/cancel.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;
using Vec3 = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;

struct Pose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 Point(const Vec3& x) const { return rotation * x + translation; }
  Vec3 Dir(const Vec3& d) const { return rotation * d; }
  // Local coordinates of a world point.
  Vec3 Local(const Vec3& p) const { return rotation.transpose() * (p - translation); }
};

Pose GenericPose() {
  Pose pose;
  pose.rotation = Eigen::AngleAxisd(0.83, Vec3(1, -2, 3).normalized()).toRotationMatrix();
  pose.translation = Vec3(12.5, -7.25, 31.0);
  return pose;
}

std::vector<int32_t> AllFaces(const Mesh& mesh) {
  std::vector<int32_t> faces(mesh.num_faces());
  for (size_t i = 0; i < faces.size(); ++i) faces[i] = static_cast<int32_t>(i);
  return faces;
}

// Append adds `part` to `mesh` (its vertices renumbered) and returns the
// ids of the added faces.
std::vector<int32_t> Append(const Mesh& part, Mesh* mesh) {
  const int32_t base = static_cast<int32_t>(mesh->positions.size());
  std::vector<int32_t> ids;
  mesh->positions.insert(mesh->positions.end(), part.positions.begin(), part.positions.end());
  for (const Triangle& t : part.faces) {
    ids.push_back(static_cast<int32_t>(mesh->faces.size()));
    mesh->faces.push_back({t[0] + base, t[1] + base, t[2] + base});
  }
  return ids;
}

// CylinderStrip: the sector a in [0, angle] of the cylinder of radius r
// around the local z axis, z in [0, length], n_a x n_z quads split in two,
// moved by `pose`. Normals point away from the axis (a convex round) unless
// `towards_axis` (a concave fillet).
Mesh CylinderStrip(double r, double angle, int n_a, double length, int n_z, bool towards_axis,
                   const Pose& pose = {}) {
  Mesh mesh;
  for (int j = 0; j <= n_z; ++j) {
    for (int i = 0; i <= n_a; ++i) {
      const double a = angle * i / n_a;
      mesh.positions.push_back(
          pose.Point(Vec3(r * std::cos(a), r * std::sin(a), length * j / n_z)));
    }
  }
  for (int j = 0; j < n_z; ++j) {
    for (int i = 0; i < n_a; ++i) {
      const int32_t p = j * (n_a + 1) + i, q = p + 1, s = p + n_a + 1, t = s + 1;
      if (towards_axis) {
        mesh.faces.push_back({p, s, q});
        mesh.faces.push_back({q, s, t});
      } else {
        mesh.faces.push_back({p, q, t});
        mesh.faces.push_back({p, t, s});
      }
    }
  }
  return mesh;
}

// TorusRing: the tube band b in [b0, b1] of the torus with centre circle of
// radius big_r in z = 0 and tube radius r, all the way round. b in
// [pi, 1.5 pi] is the fillet between the plane z = -r and a boss of radius
// big_r - r.
Mesh TorusRing(double big_r, double r, double b0, double b1, int n_b, int n_turn) {
  Mesh mesh;
  for (int j = 0; j < n_turn; ++j) {
    const double a = 2 * kPi * j / n_turn;
    for (int i = 0; i <= n_b; ++i) {
      const double b = b0 + (b1 - b0) * i / n_b;
      const double rho = big_r + r * std::cos(b);
      mesh.positions.emplace_back(rho * std::cos(a), rho * std::sin(a), r * std::sin(b));
    }
  }
  for (int j = 0; j < n_turn; ++j) {
    const int jn = (j + 1) % n_turn;
    for (int i = 0; i < n_b; ++i) {
      const int32_t p = j * (n_b + 1) + i, q = p + 1, s = jn * (n_b + 1) + i, t = s + 1;
      mesh.faces.push_back({p, s, t});
      mesh.faces.push_back({p, t, q});
    }
  }
  return mesh;
}

// LFillet: a round of radius r (quarter circle, normals outwards) whose
// ball centre runs along the L (0,0,0) -> (leg,0,0) -> (leg,leg,0), mitred
// at the corner; n_s cells per leg, n_a across.
Mesh LFillet(double r, double leg, int n_s, int n_a) {
  std::vector<Vec3> path, side;  // centre and in-plane profile direction
  for (int i = 0; i <= n_s; ++i) {
    path.emplace_back(leg * i / n_s, 0, 0);
    side.emplace_back(0, -1, 0);
  }
  side.back() = Vec3(std::sqrt(0.5), -std::sqrt(0.5), 0) * std::sqrt(2.0);  // mitre
  for (int i = 1; i <= n_s; ++i) {
    path.emplace_back(leg, leg * i / n_s, 0);
    side.emplace_back(1, 0, 0);
  }
  Mesh mesh;
  for (size_t j = 0; j < path.size(); ++j) {
    for (int i = 0; i <= n_a; ++i) {
      const double a = 0.5 * kPi * i / n_a;
      mesh.positions.push_back(path[j] + r * (std::cos(a) * side[j] + std::sin(a) * Vec3::UnitZ()));
    }
  }
  for (size_t j = 0; j + 1 < path.size(); ++j) {
    for (int i = 0; i < n_a; ++i) {
      const int32_t p = static_cast<int32_t>(j) * (n_a + 1) + i, q = p + 1, s = p + n_a + 1,
                    t = s + 1;
      mesh.faces.push_back({p, s, t});
      mesh.faces.push_back({p, t, q});
    }
  }
  return mesh;
}

double DistanceToSegment(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 d = b - a;
  const double t = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
  return (p - (a + t * d)).norm();
}

BoundingBox PatchBox(const Mesh& mesh) {
  BoundingBox box = ComputeBoundingBox(mesh);
  return box;
}

bool InBox(const Vec3& p, const BoundingBox& box, double grow) {
  return (p.array() >= box.min.array() - grow).all() && (p.array() <= box.max.array() + grow).all();
}

// ---------------------------------------------------------------------------
// Quarter cylinder, r = 2, length 20.

struct AxisFigures {
  double span = 0;           // extent of the nodes along the axis
  double mean_distance = 0;  // node distance from the axis, middle 70 %
  double min_distance = std::numeric_limits<double>::infinity();
  double max_distance = 0;
};

AxisFigures MeasureAlongAxis(const SkeletonChain& chain, const Pose& pose, double length) {
  AxisFigures f;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo, sum = 0;
  int count = 0;
  for (const Vec3& world : chain.nodes) {
    const Vec3 p = pose.Local(world);
    lo = std::min(lo, p.z());
    hi = std::max(hi, p.z());
    if (p.z() < 0.15 * length || p.z() > 0.85 * length) continue;
    const double d = std::hypot(p.x(), p.y());
    f.min_distance = std::min(f.min_distance, d);
    f.max_distance = std::max(f.max_distance, d);
    sum += d;
    ++count;
  }
  f.span = hi - lo;
  f.mean_distance = count > 0 ? sum / count : 0;
  return f;
}

TEST(SkeletonStartTest, QuarterCylinderGivesOneChainAlongTheAxisOnTheBallSide) {
  const double r = 2, length = 20;
  const Pose pose = GenericPose();
  for (const bool fillet : {false, true}) {
    SCOPED_TRACE(fillet ? "concave fillet" : "convex round");
    const Mesh mesh = CylinderStrip(r, kPi / 2, 8, length, 80, fillet, pose);
    auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
    ASSERT_THAT(chains, IsOk());
    ASSERT_EQ(chains->size(), 1u);
    const SkeletonChain& chain = chains->front();
    EXPECT_FALSE(chain.closed);
    ASSERT_GE(chain.nodes.size(), 20u);
    const AxisFigures f = MeasureAlongAxis(chain, pose, length);
    EXPECT_GE(f.span, 0.8 * length);
    // Between the patch and the axis, inside the fillet's wedge: the shell
    // went to the ball's side for the round and for the fillet alike.
    const BoundingBox box = PatchBox(mesh);
    for (const Vec3& world : chain.nodes) {
      EXPECT_TRUE(InBox(world, box, r));
      const Vec3 p = pose.Local(world);
      EXPECT_LT(std::hypot(p.x(), p.y()), r);
      EXPECT_GT(p.x(), 0);
      EXPECT_GT(p.y(), 0);
    }
    // The figure that matters for the eq. 10 start: about 0.6 r off the
    // axis (see skeleton_start.h).
    EXPECT_GT(f.mean_distance, 0.4 * r);
    EXPECT_LT(f.mean_distance, 0.7 * r);
    EXPECT_LT(f.max_distance - f.min_distance, 0.05 * r);  // parallel to the axis
    RecordProperty(fillet ? "fillet_mean_distance_over_r" : "round_mean_distance_over_r",
                   std::to_string(f.mean_distance / r));
  }
}

// CGAL's edge-collapse length grows with the bounding box; on a strip 70
// widths long it would collapse the shell before it is centred and leave a
// chain over a part of it.
TEST(SkeletonStartTest, LongStripGivesAChainOverItsWholeLength) {
  const double r = 2, length = 200;
  const Mesh mesh = CylinderStrip(r, kPi / 2, 8, length, 800, false);
  auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 1u);
  const AxisFigures f = MeasureAlongAxis(chains->front(), {}, length);
  EXPECT_GE(f.span, 0.95 * length);
  EXPECT_GE(chains->front().nodes.size(), 200u);
  EXPECT_LT(f.max_distance, 0.7 * r);
}

TEST(SkeletonStartTest, ThickerShellStartsCloserToTheAxis) {
  const double r = 2, length = 20;
  const Mesh mesh = CylinderStrip(r, kPi / 2, 8, length, 80, false);
  double previous = std::numeric_limits<double>::infinity();
  for (const double fraction : {0.3, 0.6, 0.9}) {
    SkeletonStartOptions options;
    options.offset_fraction = fraction;
    auto chains = SkeletonStart(mesh, AllFaces(mesh), options, {});
    ASSERT_THAT(chains, IsOk());
    ASSERT_EQ(chains->size(), 1u) << fraction;
    const double distance = MeasureAlongAxis(chains->front(), {}, length).mean_distance;
    EXPECT_LT(distance, previous) << fraction;
    previous = distance;
  }
}

double DistanceToPolyline(const Vec3& p, const std::vector<Vec3>& polyline, bool closed) {
  if (polyline.size() == 1) return (p - polyline[0]).norm();
  double best = std::numeric_limits<double>::infinity();
  const size_t segments = closed ? polyline.size() : polyline.size() - 1;
  for (size_t i = 0; i < segments; ++i) {
    best = std::min(best, DistanceToSegment(p, polyline[i], polyline[(i + 1) % polyline.size()]));
  }
  return best;
}

// ExpectSameChains: same count, order and closedness, ends within
// `end_tolerance`, and every node farther than `end_tolerance` from the
// ends within `tolerance` of the other's polyline.
void ExpectSameChains(const std::vector<SkeletonChain>& a, const std::vector<SkeletonChain>& b,
                      double tolerance, double end_tolerance) {
  ASSERT_EQ(a.size(), b.size());
  auto near_end = [&](const Vec3& p, const SkeletonChain& c) {
    return (p - c.nodes.front()).norm() < end_tolerance ||
           (p - c.nodes.back()).norm() < end_tolerance;
  };
  for (size_t c = 0; c < a.size(); ++c) {
    SCOPED_TRACE(absl::StrCat("chain ", c));
    EXPECT_EQ(a[c].closed, b[c].closed);
    EXPECT_LE((a[c].nodes.front() - b[c].nodes.front()).norm(), end_tolerance);
    EXPECT_LE((a[c].nodes.back() - b[c].nodes.back()).norm(), end_tolerance);
    for (const Vec3& p : a[c].nodes) {
      if (!near_end(p, a[c])) {
        EXPECT_LE(DistanceToPolyline(p, b[c].nodes, b[c].closed), tolerance);
      }
    }
    for (const Vec3& p : b[c].nodes) {
      if (!near_end(p, b[c])) {
        EXPECT_LE(DistanceToPolyline(p, a[c].nodes, a[c].closed), tolerance);
      }
    }
  }
}

// Not bit-for-bit (CGAL orders edge collapses by address, see the header):
// runs on different heap states agree to about 1 % of r along the strip
// and to 20 % of r where the chain stops, with the same chains in the same
// order and direction.
TEST(SkeletonStartTest, RepeatedRunsAgree) {
  const double r = 2;
  const Mesh mesh = CylinderStrip(r, kPi / 2, 6, 20, 60, true, GenericPose());
  auto first = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(first, IsOk());
  // The start is the end near the first face, at z = 0.
  EXPECT_LT(GenericPose().Local(first->front().nodes.front()).z(), 5);
  std::vector<std::vector<double>> heap_noise;
  for (int run = 0; run < 6; ++run) {
    for (int k = 0; k < 50 * run; ++k) heap_noise.emplace_back(k % 9 + 1);
    auto again = SkeletonStart(mesh, AllFaces(mesh), {}, {});
    ASSERT_THAT(again, IsOk());
    ExpectSameChains(*first, *again, 0.03 * r, 0.25 * r);
  }
}

// ---------------------------------------------------------------------------
// Torus ring around a boss: R = 6, r = 1.5.

TEST(SkeletonStartTest, TorusRingGivesOneClosedChainAroundTheAxis) {
  const double big_r = 6, r = 1.5;
  const Mesh mesh = TorusRing(big_r, r, kPi, 1.5 * kPi, 6, 96);
  auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 1u);
  const SkeletonChain& chain = chains->front();
  EXPECT_TRUE(chain.closed);
  // Once round the z axis: the azimuth increments add up to 2 pi.
  double turned = 0, sum = 0;
  const BoundingBox box = PatchBox(mesh);
  for (size_t i = 0; i < chain.nodes.size(); ++i) {
    const Vec3& p = chain.nodes[i];
    const Vec3& q = chain.nodes[(i + 1) % chain.nodes.size()];
    turned += std::remainder(std::atan2(q.y(), q.x()) - std::atan2(p.y(), p.x()), 2 * kPi);
    const double d = std::hypot(std::hypot(p.x(), p.y()) - big_r, p.z());
    EXPECT_LT(d, r);
    sum += d;
    EXPECT_TRUE(InBox(p, box, r));
  }
  EXPECT_NEAR(std::abs(turned), 2 * kPi, 1e-6);
  const double mean = sum / static_cast<double>(chain.nodes.size());
  EXPECT_GT(mean, 0.3 * r);
  EXPECT_LT(mean, 0.75 * r);
  RecordProperty("torus_mean_distance_over_r", std::to_string(mean / r));
}

// ---------------------------------------------------------------------------
// Sharp turns.

TEST(SkeletonStartTest, LShapedFilletSplitsAtTheCorner) {
  const double r = 1.5, leg = 15;
  const Mesh mesh = LFillet(r, leg, 60, 6);
  auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 2u);
  const Vec3 corner(leg, 0, 0);
  // The two chains meet (share a node) near the corner, one along each leg.
  const SkeletonChain& a = (*chains)[0];
  const SkeletonChain& b = (*chains)[1];
  const bool meet = a.nodes.back() == b.nodes.front() || a.nodes.front() == b.nodes.back() ||
                    a.nodes.front() == b.nodes.front() || a.nodes.back() == b.nodes.back();
  EXPECT_TRUE(meet);
  for (const SkeletonChain& chain : *chains) {
    EXPECT_FALSE(chain.closed);
    double span = 0;
    for (const Vec3& p : chain.nodes) {
      span = std::max(span, (p - chain.nodes.front()).norm());
      EXPECT_LT(std::min(DistanceToSegment(p, Vec3::Zero(), corner),
                         DistanceToSegment(p, corner, Vec3(leg, leg, 0))),
                r);
    }
    EXPECT_GE(span, 0.7 * leg);
  }
  // A limit above the corner's 90 degrees keeps one chain.
  SkeletonStartOptions lenient;
  lenient.split_angle_deg = 120;
  auto one = SkeletonStart(mesh, AllFaces(mesh), lenient, {});
  ASSERT_THAT(one, IsOk());
  EXPECT_EQ(one->size(), 1u);
}

// ---------------------------------------------------------------------------
// Degenerate patches.

TEST(SkeletonStartTest, OneFaceGivesOneShortChainBehindTheFace) {
  Mesh mesh;
  mesh.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  mesh.faces = {{0, 1, 2}};
  auto chains = SkeletonStart(mesh, {0}, {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 1u);
  ASSERT_FALSE(chains->front().nodes.empty());
  for (const Vec3& p : chains->front().nodes) {
    EXPECT_TRUE(InBox(p, ComputeBoundingBox(mesh), 1.0));
    EXPECT_LT(p.z(), 0);  // a flat piece is offset behind its face (normal +z)
    EXPECT_LT((Vec3(p.x(), p.y(), 0) - Vec3(1.0 / 3, 1.0 / 3, 0)).norm(), 0.2);
  }
}

TEST(SkeletonStartTest, TwoPiecesGiveOneChainEachInFaceOrder) {
  Mesh mesh;
  Pose far;
  far.translation = Vec3(100, 0, 0);
  const std::vector<int32_t> first = Append(CylinderStrip(2, kPi / 2, 6, 20, 60, false), &mesh);
  const std::vector<int32_t> second =
      Append(CylinderStrip(2, kPi / 2, 6, 20, 60, false, far), &mesh);
  std::vector<int32_t> faces = second;  // order of the face list does not matter
  faces.insert(faces.end(), first.begin(), first.end());
  auto chains = SkeletonStart(mesh, faces, {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 2u);
  EXPECT_GE(MeasureAlongAxis((*chains)[0], {}, 20).span, 16);
  EXPECT_GE(MeasureAlongAxis((*chains)[1], far, 20).span, 16);
  for (const Vec3& p : (*chains)[0].nodes) EXPECT_LT(p.x(), 50);
  for (const Vec3& p : (*chains)[1].nodes) EXPECT_GT(p.x(), 50);
}

TEST(SkeletonStartTest, FinOnAnEdgeBecomesItsOwnPiece) {
  Mesh mesh = CylinderStrip(2, kPi / 2, 6, 20, 60, false);
  // A third face on the edge between vertices (i = 3, j = 30) and
  // (i = 3, j = 31), standing out radially.
  const int32_t a = 30 * 7 + 3, b = 31 * 7 + 3;
  const Vec3 out = mesh.positions[a] + 1.5 * Vec3(mesh.positions[a].x(), mesh.positions[a].y(), 0);
  mesh.positions.push_back(out);
  mesh.faces.push_back({a, b, static_cast<int32_t>(mesh.positions.size() - 1)});
  auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 2u);  // the strip's, then the fin's
  EXPECT_GE(MeasureAlongAxis((*chains)[0], {}, 20).span, 16);
  EXPECT_LT(MeasureAlongAxis((*chains)[1], {}, 20).span, 2);
}

TEST(SkeletonStartTest, BowTieVertexIsSplit) {
  // Two strips that share only the corner vertex at the origin.
  Mesh mesh;
  Pose turned;
  turned.rotation = Eigen::AngleAxisd(kPi, Vec3::UnitX()).toRotationMatrix();  // z -> -z
  Append(CylinderStrip(2, kPi / 2, 4, 20, 60, false), &mesh);
  const int32_t first_vertex = static_cast<int32_t>(mesh.positions.size());
  Append(CylinderStrip(2, kPi / 2, 4, 20, 60, true, turned), &mesh);
  // Weld the second strip's vertex 0 (the image of (2, 0, 0)) onto the
  // first's vertex 0, which is at the same place.
  ASSERT_LT((mesh.positions[first_vertex] - mesh.positions[0]).norm(), 1e-12);
  for (Triangle& t : mesh.faces) {
    for (int32_t& v : t) {
      if (v == first_vertex) v = 0;
    }
  }
  auto chains = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  ASSERT_THAT(chains, IsOk());
  ASSERT_EQ(chains->size(), 2u);
  for (const SkeletonChain& chain : *chains) {
    double lo = 1e9, hi = -1e9;
    for (const Vec3& p : chain.nodes) {
      lo = std::min(lo, p.z());
      hi = std::max(hi, p.z());
    }
    EXPECT_GE(hi - lo, 15);
  }
}

TEST(SkeletonStartTest, DuplicateAndZeroAreaFacesAreIgnored) {
  Mesh mesh = CylinderStrip(2, kPi / 2, 6, 20, 60, false);
  auto plain = SkeletonStart(mesh, AllFaces(mesh), {}, {});
  std::vector<int32_t> faces = AllFaces(mesh);
  faces.insert(faces.end(), {5, 5, 17});
  mesh.faces.push_back({3, 3, 4});
  faces.push_back(static_cast<int32_t>(mesh.faces.size() - 1));
  auto noisy = SkeletonStart(mesh, faces, {}, {});
  ASSERT_THAT(plain, IsOk());
  ASSERT_THAT(noisy, IsOk());
  ExpectSameChains(*plain, *noisy, 0.03 * 2, 0.25 * 2);
}

// ---------------------------------------------------------------------------
// Cancellation and errors.

TEST(SkeletonStartTest, CancelledAndExpiredContextsStop) {
  const Mesh mesh = CylinderStrip(2, kPi / 2, 6, 20, 60, false);
  CancelToken cancelled;
  cancelled.Cancel();
  RunContext context;
  context.cancel = &cancelled;
  EXPECT_THAT(SkeletonStart(mesh, AllFaces(mesh), {}, context),
              StatusIs(absl::StatusCode::kCancelled, HasSubstr("blend_fitting")));
  CancelToken expired;
  expired.SetDeadline(CancelToken::Clock::now());
  context.cancel = &expired;
  EXPECT_THAT(SkeletonStart(mesh, AllFaces(mesh), {}, context),
              StatusIs(absl::StatusCode::kDeadlineExceeded, HasSubstr("blend_fitting")));
}

TEST(SkeletonStartTest, MaxIterationsCapsTheContraction) {
  // One contraction step leaves a surface, not a curve: still chains, but
  // with the nodes spread over the shell (not checked), and it must not fail.
  const Mesh mesh = CylinderStrip(2, kPi / 2, 6, 20, 60, false);
  SkeletonStartOptions options;
  options.max_iterations = 1;
  auto chains = SkeletonStart(mesh, AllFaces(mesh), options, {});
  ASSERT_THAT(chains, IsOk());
  EXPECT_FALSE(chains->empty());
}

TEST(SkeletonStartTest, RejectsBadPatches) {
  const Mesh mesh = CylinderStrip(2, kPi / 2, 2, 4, 2, false);
  const RunContext none;
  EXPECT_THAT(SkeletonStart(mesh, {}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no faces")));
  EXPECT_THAT(SkeletonStart(mesh, {0, 8}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("face 8 is out of range")));
  EXPECT_THAT(SkeletonStart(mesh, {-1}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("face -1")));
  Mesh bad_corner = mesh;
  bad_corner.faces[1][2] = 99;
  EXPECT_THAT(SkeletonStart(bad_corner, {0, 1}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("refers to vertex 99")));
  Mesh nan = mesh;
  nan.positions[0].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(SkeletonStart(nan, {0}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("non-finite")));
  Mesh flat;
  flat.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0)};
  flat.faces = {{0, 1, 2}, {0, 0, 1}};
  EXPECT_THAT(SkeletonStart(flat, {0, 1}, {}, none),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("zero area")));
}

TEST(SkeletonStartTest, RejectsAMoebiusStrip) {
  Mesh mesh;
  const int n = 40;
  const double big_r = 5, w = 1;
  for (int i = 0; i < n; ++i) {
    const double u = 2 * kPi * i / n;
    for (const double v : {-w, w}) {
      const double rho = big_r + v * std::cos(u / 2);
      mesh.positions.emplace_back(rho * std::cos(u), rho * std::sin(u), v * std::sin(u / 2));
    }
  }
  for (int i = 0; i < n; ++i) {
    const int32_t p = 2 * i, q = p + 1;
    // After a full turn the strip comes back upside down.
    const int32_t s = i + 1 < n ? p + 2 : 1, t = i + 1 < n ? q + 2 : 0;
    mesh.faces.push_back({p, s, t});
    mesh.faces.push_back({p, t, q});
  }
  EXPECT_THAT(SkeletonStart(mesh, AllFaces(mesh), {}, {}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not orientable")));
}

TEST(SkeletonStartTest, RejectsBadOptions) {
  const Mesh mesh = CylinderStrip(2, kPi / 2, 2, 4, 2, false);
  auto with = [](auto change) {
    SkeletonStartOptions options;
    change(options);
    return options;
  };
  const std::vector<std::pair<std::string, SkeletonStartOptions>> cases = {
      {"offset_fraction", with([](SkeletonStartOptions& o) { o.offset_fraction = 1; })},
      {"offset_fraction", with([](SkeletonStartOptions& o) { o.offset_fraction = 0; })},
      {"split_angle_deg", with([](SkeletonStartOptions& o) { o.split_angle_deg = 0; })},
      {"angle_window", with([](SkeletonStartOptions& o) { o.angle_window = -1; })},
      {"spur_length", with([](SkeletonStartOptions& o) {
         o.spur_length = std::numeric_limits<double>::quiet_NaN();
       })},
      {"area_variation", with([](SkeletonStartOptions& o) { o.area_variation = 0; })},
      {"max_iterations", with([](SkeletonStartOptions& o) { o.max_iterations = 0; })},
      {"quality_speed_tradeoff",
       with([](SkeletonStartOptions& o) { o.quality_speed_tradeoff = 0; })},
      {"medially_centered_speed_tradeoff",
       with([](SkeletonStartOptions& o) { o.medially_centered_speed_tradeoff = -1; })},
  };
  for (const auto& [name, options] : cases) {
    EXPECT_THAT(SkeletonStart(mesh, AllFaces(mesh), options, {}),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(name)));
  }
}

}  // namespace
}  // namespace blendseg
