// Tests of DIR/trajectories.ply: every blend's ball-centre polyline (or its
// sections') as PLY vertices and edges, closed curves with their closing edge.
#include "trajectories_ply.h"

#include <array>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "segmentation_ply.h"

namespace blendseg::client {
namespace {

v1::Vec3 V(double x, double y, double z) {
  v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / name).string();
}

TEST(TrajectoriesPlyTest, WritesOpenAndClosedPolylinesWithPatchColours) {
  std::vector<v1::Patch> patches(3);
  patches[0].set_id(0);
  patches[0].mutable_plane();
  patches[1].set_id(4);  // open, 3 points
  for (int i = 0; i < 3; ++i) *patches[1].mutable_blend()->mutable_trajectory()->add_points() = V(i, 0, 0);
  patches[2].set_id(7);  // closed, 4 points
  v1::Trajectory* ring = patches[2].mutable_blend()->mutable_trajectory();
  ring->set_closed(true);
  for (const auto& p : {V(1, 0, 5), V(0, 1, 5), V(-1, 0, 5), V(0, -1, 5)}) *ring->add_points() = p;

  const std::string path = TempPath("trajectories.ply");
  ASSERT_TRUE(WriteTrajectoriesPly(path, patches).ok());
  std::istringstream in(ReadAll(path));
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_GE(lines.size(), 3u);
  EXPECT_EQ(lines[0], "ply");
  EXPECT_NE(ReadAll(path).find("element vertex 7\n"), std::string::npos);
  // 2 edges of the open curve, 4 of the ring (including the closing one).
  EXPECT_NE(ReadAll(path).find("element edge 6\n"), std::string::npos);
  size_t header_end = 0;
  while (lines[header_end] != "end_header") ++header_end;
  ASSERT_EQ(lines.size(), header_end + 1 + 7 + 6);
  EXPECT_EQ(lines[header_end + 1], "0 0 0");
  const std::array<uint8_t, 3> c7 = PatchColor(7);
  const std::string closing = "6 3 7 " + std::to_string(c7[0]) + " " + std::to_string(c7[1]) +
                              " " + std::to_string(c7[2]);
  EXPECT_EQ(lines.back(), closing);
  EXPECT_EQ(lines[header_end + 8].substr(0, 6), "0 1 4 ");
}

TEST(TrajectoriesPlyTest, SectionsReplaceTheMainTrajectoryAndNoBlendsGiveAnEmptyFile) {
  std::vector<v1::Patch> patches(1);
  patches[0].set_id(2);
  v1::BlendParams* blend = patches[0].mutable_blend();
  for (int i = 0; i < 2; ++i) *blend->mutable_trajectory()->add_points() = V(i, 0, 0);
  for (int s = 0; s < 2; ++s) {
    v1::Trajectory* t = blend->add_sections()->mutable_trajectory();
    for (int i = 0; i < 3; ++i) *t->add_points() = V(i, s, 0);
  }
  const std::string path = TempPath("sections.ply");
  ASSERT_TRUE(WriteTrajectoriesPly(path, patches).ok());
  EXPECT_NE(ReadAll(path).find("element vertex 6\n"), std::string::npos);
  EXPECT_NE(ReadAll(path).find("element edge 4\n"), std::string::npos);

  const std::string empty = TempPath("empty.ply");
  ASSERT_TRUE(WriteTrajectoriesPly(empty, {}).ok());
  EXPECT_NE(ReadAll(empty).find("element vertex 0\n"), std::string::npos);
  EXPECT_NE(ReadAll(empty).find("element edge 0\n"), std::string::npos);

  EXPECT_EQ(WriteTrajectoriesPly("/nonexistent-dir/x.ply", patches).code(),
            absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace blendseg::client
