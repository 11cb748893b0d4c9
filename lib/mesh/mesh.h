// mesh.h: the plain indexed triangle mesh every stage works on.
//
// Layout follows libigl's V/F: positions (#V) and triangles (#F) of vertex
// indices, counter-clockwise seen from outside. Per-face attributes elsewhere
// are arrays indexed by face id, in this face order.
#ifndef BLENDSEG_MESH_MESH_H_
#define BLENDSEG_MESH_MESH_H_

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products everywhere

namespace blendseg {

using Triangle = std::array<int32_t, 3>;

struct Mesh {
  std::vector<Eigen::Vector3d> positions;  // #V
  std::vector<Triangle> faces;             // #F, indices into positions

  size_t num_vertices() const { return positions.size(); }
  size_t num_faces() const { return faces.size(); }
};

// Axis-aligned bounding box of the referenced and unreferenced vertices.
struct BoundingBox {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  double Diagonal() const { return (max - min).norm(); }
  Eigen::Vector3d Center() const { return 0.5 * (min + max); }
};

// ComputeBoundingBox of all positions; an empty mesh gives a zero box.
BoundingBox ComputeBoundingBox(const Mesh& mesh);

// FaceNormal is the unit normal of face f (right-hand rule on its corners);
// the zero vector for a zero-area face.
Eigen::Vector3d FaceNormal(const Mesh& mesh, int32_t f);

// FaceArea is the area of face f.
double FaceArea(const Mesh& mesh, int32_t f);

// FaceCentroid is the mean of face f's corners.
Eigen::Vector3d FaceCentroid(const Mesh& mesh, int32_t f);

// EdgeLengthStats over all face edges (each interior edge counted twice).
struct EdgeLengthStats {
  double mean = 0;
  double median = 0;
  double min = 0;
  double max = 0;
};
EdgeLengthStats ComputeEdgeLengthStats(const Mesh& mesh);

}  // namespace blendseg

#endif  // BLENDSEG_MESH_MESH_H_
