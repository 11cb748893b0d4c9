// raw_segment_tool: sends one mesh file to a server as a RawMesh Segment
// request (the `blendseg` CLI always sends Draco) and prints the face count
// of the result. Used by measure_memory.sh --raw; not a test.
//
// Usage: raw_segment_tool MESH_FILE HOST:PORT
#include <cstdio>
#include <memory>

#include "client.h"
#include "mesh/mesh_io.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s MESH_FILE HOST:PORT\n", argv[0]);
    return 2;
  }
  absl::StatusOr<blendseg::Mesh> mesh = blendseg::ReadMeshFile(argv[1]);
  if (!mesh.ok()) {
    std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
    return 1;
  }
  blendseg::v1::SegmentRequest request;
  blendseg::v1::RawMesh* raw = request.mutable_mesh()->mutable_raw();
  for (const Eigen::Vector3d& p : mesh->positions) {
    raw->add_positions(static_cast<float>(p.x()));
    raw->add_positions(static_cast<float>(p.y()));
    raw->add_positions(static_cast<float>(p.z()));
  }
  for (const blendseg::Triangle& face : mesh->faces) {
    for (const int32_t v : face) raw->add_indices(static_cast<uint32_t>(v));
  }
  blendseg::client::ConnectionOptions options;
  options.target = argv[2];
  absl::StatusOr<std::unique_ptr<blendseg::client::Client>> client =
      blendseg::client::Client::Connect(options);
  if (!client.ok()) {
    std::fprintf(stderr, "%s\n", client.status().ToString().c_str());
    return 1;
  }
  absl::StatusOr<blendseg::client::SegmentReply> reply = (*client)->Segment(request);
  if (!reply.ok()) {
    std::fprintf(stderr, "%s\n", reply.status().ToString().c_str());
    return 1;
  }
  std::printf("%zu\n", reply->face_patch.size());
  return 0;
}
