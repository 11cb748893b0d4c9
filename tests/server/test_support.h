// test_support.h: helpers shared by the server tests: a one-shot
// notification, bounded polling, a subdivided cube built in code, and the
// Draco bytes of a point cloud.
#ifndef BLENDSEG_TESTS_SERVER_TEST_SUPPORT_H_
#define BLENDSEG_TESTS_SERVER_TEST_SUPPORT_H_

#include <array>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <Eigen/Core>
#include <draco/compression/encode.h>
#include <draco/point_cloud/point_cloud_builder.h>

#include "blendseg/v1/blendseg.pb.h"
#include "mesh/mesh.h"

namespace blendseg::testing {

// Generous bound of every wait in these tests; reaching it means the
// behaviour under test is broken, not that the machine is slow.
inline constexpr std::chrono::seconds kWaitLimit{20};

// Notification is a one-shot event that one thread notifies and others
// wait for, with a bound.
class Notification {
 public:
  void Notify() {
    std::lock_guard<std::mutex> lock(mu_);
    notified_ = true;
    cv_.notify_all();
  }
  bool HasBeenNotified() const {
    std::lock_guard<std::mutex> lock(mu_);
    return notified_;
  }
  // Returns true once notified, false when `timeout` passed first.
  bool WaitFor(std::chrono::milliseconds timeout = kWaitLimit) const {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [this] { return notified_; });
  }

 private:
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  bool notified_ = false;
};

// PollUntil calls `done` every few milliseconds until it is true (returns
// true) or `timeout` passed (returns false).
inline bool PollUntil(const std::function<bool()>& done,
                      std::chrono::milliseconds timeout = kWaitLimit) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

// MakeSubdividedCube builds the closed, outward-oriented cube [0, size]^3
// with every side an n x n grid of quads split into two triangles
// (12 n^2 faces, 6 n^2 + 2 vertices), vertices shared between sides.
inline Mesh MakeSubdividedCube(int n, double size = 10.0) {
  Mesh mesh;
  std::map<std::array<int, 3>, int32_t> index;
  auto vertex = [&](const std::array<int, 3>& grid) {
    auto [it, inserted] = index.emplace(grid, static_cast<int32_t>(mesh.positions.size()));
    if (inserted) {
      mesh.positions.emplace_back(grid[0] * size / n, grid[1] * size / n, grid[2] * size / n);
    }
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis) {
    const int u_axis = (axis + 1) % 3;
    const int v_axis = (axis + 2) % 3;
    for (int side = 0; side < 2; ++side) {
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          auto corner = [&](int di, int dj) {
            std::array<int, 3> grid{};
            grid[axis] = side * n;
            grid[u_axis] = i + di;
            grid[v_axis] = j + dj;
            return vertex(grid);
          };
          const int32_t a = corner(0, 0), b = corner(1, 0), c = corner(1, 1), d = corner(0, 1);
          // (u, v, axis) is right-handed, so a-b-c turns counter-clockwise
          // seen from +axis: keep it on the far side, flip it on the near
          // side so that normals point out.
          if (side == 1) {
            mesh.faces.push_back({a, b, c});
            mesh.faces.push_back({a, c, d});
          } else {
            mesh.faces.push_back({a, c, b});
            mesh.faces.push_back({a, d, c});
          }
        }
      }
    }
  }
  return mesh;
}

// ToRawMesh converts a mesh into the API's RawMesh (float positions).
inline v1::Mesh ToRawMesh(const Mesh& mesh) {
  v1::Mesh out;
  v1::RawMesh* raw = out.mutable_raw();
  for (const Eigen::Vector3d& p : mesh.positions) {
    raw->add_positions(static_cast<float>(p.x()));
    raw->add_positions(static_cast<float>(p.y()));
    raw->add_positions(static_cast<float>(p.z()));
  }
  for (const Triangle& face : mesh.faces) {
    for (int32_t v : face) raw->add_indices(static_cast<uint32_t>(v));
  }
  return out;
}

// DracoPointCloud encodes `points` points (no faces) with Draco's point
// cloud encoder; empty on failure (callers assert non-empty).
inline std::string DracoPointCloud(int points = 4) {
  draco::PointCloudBuilder builder;
  builder.Start(points);
  const int attribute =
      builder.AddAttribute(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32);
  for (int i = 0; i < points; ++i) {
    const float xyz[3] = {static_cast<float>(i), 0.5f * static_cast<float>(i), 0.0f};
    builder.SetAttributeValueForPoint(attribute, draco::PointIndex(i), xyz);
  }
  std::unique_ptr<draco::PointCloud> cloud = builder.Finalize(false);
  if (cloud == nullptr) return {};
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::POINT_CLOUD_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  if (!encoder.EncodePointCloudToBuffer(*cloud, &buffer).ok()) return {};
  return std::string(buffer.data(), buffer.size());
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_SERVER_TEST_SUPPORT_H_
