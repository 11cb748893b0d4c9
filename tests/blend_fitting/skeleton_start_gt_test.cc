// Skeleton start on the ground-truth parts (BLENDSEG_SHARED_DIR/data/gt):
// every edge blend (not the corner patches, which have no trajectory) of
// ten 40k-face parts, two of them noisy, is contracted, and its nodes are
// measured against the true ball-centre trajectory in units of the local
// ball radius. This is the figure the eq. 10 iteration starts from; the
// test fails if a patch errors, gives no chain, starts on the wrong side of
// the surface (a node a ball radius or more from the trajectory) or covers
// less than 60 % of the trajectory (the shortest blends, 92 faces, 6 r
// long, cover 69 % or more).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "blend_fitting/skeleton_start.h"
#include "client/json_value.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::JsonValue;
using Vec3 = Eigen::Vector3d;

// ReadGtPly reads the ground truth's PLY layout (binary_little_endian; float
// x, y, z; list uchar int vertex_indices; int patch), nothing else.
bool ReadGtPly(const std::string& path, Mesh* mesh, std::vector<int32_t>* patch) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::string line, header;
  size_t vertices = 0, faces = 0;
  while (std::getline(in, line) && line != "end_header") {
    header += line + "\n";
    std::istringstream words(line);
    std::string word, element;
    words >> word;
    if (word == "element") {
      size_t count = 0;
      words >> element >> count;
      (element == "vertex" ? vertices : faces) = count;
    }
  }
  const std::string expected =
      "property float x\nproperty float y\nproperty float z\nelement face " +
      std::to_string(faces) + "\nproperty list uchar int vertex_indices\nproperty int patch\n";
  if (header.find("format binary_little_endian 1.0") == std::string::npos ||
      header.find(expected) == std::string::npos) {
    return false;
  }
  mesh->positions.resize(vertices);
  for (Vec3& p : mesh->positions) {
    float xyz[3];
    in.read(reinterpret_cast<char*>(xyz), sizeof(xyz));
    p = Vec3(xyz[0], xyz[1], xyz[2]);
  }
  mesh->faces.resize(faces);
  patch->resize(faces);
  for (size_t f = 0; f < faces; ++f) {
    unsigned char n = 0;
    in.read(reinterpret_cast<char*>(&n), 1);
    if (n != 3) return false;
    in.read(reinterpret_cast<char*>(mesh->faces[f].data()), 3 * sizeof(int32_t));
    in.read(reinterpret_cast<char*>(&(*patch)[f]), sizeof(int32_t));
  }
  return static_cast<bool>(in);
}

Vec3 ToVec3(const JsonValue& v) { return Vec3(v[0].number, v[1].number, v[2].number); }

// Nearest point of the trajectory polyline: distance and the ball radius
// there (interpolated along the segment).
struct Nearest {
  double distance = std::numeric_limits<double>::infinity();
  double radius = 0;
};
Nearest NearestOnTrajectory(const Vec3& p, const std::vector<Vec3>& points,
                            const std::vector<double>& radii) {
  Nearest best;
  for (size_t i = 1; i < points.size(); ++i) {
    const Vec3 d = points[i] - points[i - 1];
    const double t = std::clamp((p - points[i - 1]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    const double distance = (p - (points[i - 1] + t * d)).norm();
    if (distance < best.distance) best = {distance, (1 - t) * radii[i - 1] + t * radii[i]};
  }
  return best;
}

TEST(SkeletonStartGtTest, NodesAgainstTheTrueBallCentreTrajectory) {
  const std::string dir = std::string(BLENDSEG_SHARED_DIR) + "/data/gt";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << "no ground truth at " << dir;
  const char* names[] = {"boss_plate",    "boss_plate_noise0006",    "bracket",   "flange",
                         "rounded_block", "rounded_block_noise0006", "rib_plate", "cone_shaft",
                         "dome_block",    "variable_fillet"};
  double worst_mean = 0, sum_mean = 0;
  int patches = 0;
  for (const char* name : names) {
    SCOPED_TRACE(name);
    Mesh mesh;
    std::vector<int32_t> patch_of;
    ASSERT_TRUE(ReadGtPly(dir + "/" + name + ".ply", &mesh, &patch_of)) << "cannot read the PLY";
    auto json = ::blendseg::testing::ParseJsonFile(dir + "/" + name + ".json");
    ASSERT_THAT(json, IsOk());
    for (const JsonValue& patch : (*json)["patches"].array) {
      if (patch["role"].string != "blend" || !patch["blend"]["trajectory"].is_array() ||
          patch["blend"]["trajectory"].array.size() < 2) {
        continue;
      }
      const int32_t id = static_cast<int32_t>(patch["id"].number);
      SCOPED_TRACE(absl::StrCat("patch ", id));
      std::vector<Vec3> trajectory;
      std::vector<double> radii;
      for (const JsonValue& p : patch["blend"]["trajectory"].array) trajectory.push_back(ToVec3(p));
      for (const JsonValue& r : patch["blend"]["trajectory_radius"].array)
        radii.push_back(r.number);
      ASSERT_EQ(radii.size(), trajectory.size());
      std::vector<int32_t> faces;
      for (size_t f = 0; f < patch_of.size(); ++f) {
        if (patch_of[f] == id) faces.push_back(static_cast<int32_t>(f));
      }
      auto chains = SkeletonStart(mesh, faces, {}, {});
      ASSERT_THAT(chains, IsOk());
      ASSERT_FALSE(chains->empty());
      double sum = 0, worst = 0;
      int nodes = 0;
      for (const SkeletonChain& chain : *chains) {
        for (const Vec3& p : chain.nodes) {
          const Nearest nearest = NearestOnTrajectory(p, trajectory, radii);
          const double relative = nearest.distance / nearest.radius;
          // Between the surface (1 r away) and the ball centre.
          EXPECT_LT(relative, 1.0);
          sum += relative;
          worst = std::max(worst, relative);
          ++nodes;
        }
      }
      const double mean = sum / nodes;
      // Coverage: the share of the trajectory with a node within 1.5 ball
      // radii (the nodes are ~0.5 r off, and contraction shortens open
      // chains by about half the shell's cross-section at each end).
      int covered = 0;
      for (size_t i = 0; i < trajectory.size(); ++i) {
        double nearest = std::numeric_limits<double>::infinity();
        for (const SkeletonChain& chain : *chains) {
          for (const Vec3& p : chain.nodes) nearest = std::min(nearest, (p - trajectory[i]).norm());
        }
        covered += nearest < 1.5 * radii[i];
      }
      const double coverage = static_cast<double>(covered) / static_cast<double>(trajectory.size());
      EXPECT_GE(coverage, 0.6);
      std::printf(
          "%-24s patch %2d  %5zu faces  r %5.2f  %zu chain(s)  %4d nodes  "
          "distance / r: mean %.3f  max %.3f  coverage %.2f\n",
          name, id, faces.size(), radii.front(), chains->size(), nodes, mean, worst, coverage);
      worst_mean = std::max(worst_mean, mean);
      sum_mean += mean;
      ++patches;
    }
  }
  ASSERT_GT(patches, 0);
  std::printf("%d edge blends: mean of the per-patch mean distance %.3f r, worst patch %.3f r\n",
              patches, sum_mean / patches, worst_mean);
  RecordProperty("mean_distance_over_r", std::to_string(sum_mean / patches));
  RecordProperty("worst_patch_mean_distance_over_r", std::to_string(worst_mean));
}

}  // namespace
}  // namespace blendseg
