// Tests of RemeshInSteps: bit for bit the mesh PMP::isotropic_remeshing makes
// with the same parameters (a jittered sphere, two pieces with a protected
// border between them, constrained vertices and edges, part of the faces
// selected, projection onto the sphere), a check asked after the set-up and
// after every step, and a check that says stop ending it there with a valid
// mesh.
#include "editing/remesh_in_steps.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "mesh/mesh.h"
#include "shapes/shapes.h"

namespace blendseg {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using FaceIndex = EditSurfaceMesh::Face_index;
using VertexIndex = EditSurfaceMesh::Vertex_index;
using EdgeIndex = EditSurfaceMesh::Edge_index;
using Point = EditSurfaceMesh::Point;

// A unit icosphere, its vertices moved off the sphere and along it so that
// remeshing has edges to split, collapse and flip; faces labelled 1 above
// z = 0.3 and 2 below; the vertices with x > 0.9 and the edges with both
// ends at y > 0.8 constrained.
struct Scene {
  EditSurfaceMesh mesh;
  EditSurfaceMesh::Property_map<FaceIndex, int32_t> label;
  EditSurfaceMesh::Property_map<EdgeIndex, bool> edge_constrained;
  EditSurfaceMesh::Property_map<VertexIndex, bool> vertex_constrained;
};

Scene MakeScene() {
  const Mesh sphere = MakeIcosphere(1.0, 3);
  Scene scene;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> jitter(-0.04, 0.04);
  std::vector<VertexIndex> v;
  for (const Eigen::Vector3d& p : sphere.positions) {
    v.push_back(scene.mesh.add_vertex(
        Point(p.x() + jitter(rng), p.y() + jitter(rng), p.z() + jitter(rng))));
  }
  for (const Triangle& t : sphere.faces) scene.mesh.add_face(v[t[0]], v[t[1]], v[t[2]]);
  scene.label = scene.mesh.add_property_map<FaceIndex, int32_t>("f:label", 0).first;
  for (FaceIndex f : scene.mesh.faces()) {
    double z = 0;
    for (VertexIndex w : CGAL::vertices_around_face(scene.mesh.halfedge(f), scene.mesh)) {
      z += scene.mesh.point(w).z() / 3;
    }
    scene.label[f] = z > 0.3 ? 1 : 2;
  }
  scene.vertex_constrained =
      scene.mesh.add_property_map<VertexIndex, bool>("v:constrained", false).first;
  for (VertexIndex w : scene.mesh.vertices()) {
    scene.vertex_constrained[w] = scene.mesh.point(w).x() > 0.9;
  }
  scene.edge_constrained = scene.mesh.add_property_map<EdgeIndex, bool>("e:constrained", false).first;
  for (EdgeIndex e : scene.mesh.edges()) {
    scene.edge_constrained[e] = scene.mesh.point(scene.mesh.vertex(e, 0)).y() > 0.8 &&
                                scene.mesh.point(scene.mesh.vertex(e, 1)).y() > 0.8;
  }
  return scene;
}

// The faces remeshed: those whose first corner has x > -0.5.
std::vector<FaceIndex> Selection(const EditSurfaceMesh& mesh) {
  std::vector<FaceIndex> faces;
  for (FaceIndex f : mesh.faces()) {
    if (mesh.point(mesh.target(mesh.halfedge(f))).x() > -0.5) faces.push_back(f);
  }
  return faces;
}

// Onto the unit sphere.
auto ProjectorOf(const EditSurfaceMesh& mesh) {
  return [&mesh](VertexIndex v) {
    const Point& p = mesh.point(v);
    const double n = std::sqrt(p.x() * p.x() + p.y() * p.y() + p.z() * p.z());
    return Point(p.x() / n, p.y() / n, p.z() / n);
  };
}

// The jittered icosphere's edges are 0.04 to 0.25 long, all below 4/3 of
// the target (isotropic_remeshing's precondition on protected borders); the
// collapses make longer ones that the next iteration splits.
constexpr double kTarget = 0.2;

RemeshInStepsParams ParamsOf(const Scene& scene, int iterations) {
  RemeshInStepsParams params;
  params.target_edge_length = kTarget;
  params.iterations = iterations;
  params.edge_constrained = scene.edge_constrained;
  params.vertex_constrained = scene.vertex_constrained;
  params.face_patch = scene.label;
  params.project = ProjectorOf(scene.mesh);
  return params;
}

// isotropic_remeshing with RemeshInSteps' parameters; `skip` names a step
// to leave out ("split", "collapse", "flip", "relax", "project").
void RemeshWithCgal(Scene* scene, int iterations, const std::string& skip = "") {
  PMP::isotropic_remeshing(Selection(scene->mesh), kTarget, scene->mesh,
                           CGAL::parameters::number_of_iterations(iterations)
                               .edge_is_constrained_map(scene->edge_constrained)
                               .vertex_is_constrained_map(scene->vertex_constrained)
                               .protect_constraints(true)
                               .face_patch_map(scene->label)
                               .projection_functor(ProjectorOf(scene->mesh))
                               .do_split(skip != "split")
                               .do_collapse(skip != "collapse")
                               .do_flip(skip != "flip")
                               .number_of_relaxation_steps(skip == "relax" ? 0 : 1)
                               .do_project(skip != "project"));
}

// Whether the two meshes have the same points under the same indices and
// the same faces.
bool Identical(const Scene& a, const Scene& b) {
  if (a.mesh.number_of_vertices() != b.mesh.number_of_vertices() ||
      a.mesh.number_of_faces() != b.mesh.number_of_faces()) {
    return false;
  }
  for (VertexIndex v : a.mesh.vertices()) {
    if (b.mesh.is_removed(v) || a.mesh.point(v) != b.mesh.point(v)) return false;
  }
  for (FaceIndex f : a.mesh.faces()) {
    if (b.mesh.is_removed(f) || a.mesh.target(a.mesh.halfedge(f)) != b.mesh.target(b.mesh.halfedge(f))) {
      return false;
    }
  }
  return true;
}

// Same elements under the same indices, same points (exact doubles), same
// connectivity and labels.
void ExpectIdentical(const Scene& a, const Scene& b) {
  ASSERT_EQ(a.mesh.number_of_vertices(), b.mesh.number_of_vertices());
  ASSERT_EQ(a.mesh.number_of_faces(), b.mesh.number_of_faces());
  ASSERT_EQ(a.mesh.number_of_removed_faces(), b.mesh.number_of_removed_faces());
  auto bv = b.mesh.vertices().begin();
  for (VertexIndex v : a.mesh.vertices()) {
    ASSERT_EQ(v, *bv);
    ASSERT_EQ(a.mesh.point(v), b.mesh.point(*bv)) << "vertex " << v;
    ++bv;
  }
  auto bf = b.mesh.faces().begin();
  for (FaceIndex f : a.mesh.faces()) {
    ASSERT_EQ(f, *bf);
    std::vector<VertexIndex> ca, cb;
    for (VertexIndex w : CGAL::vertices_around_face(a.mesh.halfedge(f), a.mesh)) ca.push_back(w);
    for (VertexIndex w : CGAL::vertices_around_face(b.mesh.halfedge(f), b.mesh)) cb.push_back(w);
    ASSERT_EQ(ca, cb) << "face " << f;
    ASSERT_EQ(a.label[f], b.label[f]) << "face " << f;
    ++bf;
  }
}

absl::Status NeverStop() { return absl::OkStatus(); }

TEST(RemeshInStepsTest, TheSceneMeetsIsotropicRemeshingsPrecondition) {
  const Scene scene = MakeScene();
  double shortest = 1e9, longest = 0;
  for (EdgeIndex e : scene.mesh.edges()) {
    const double length = std::sqrt(CGAL::squared_distance(scene.mesh.point(scene.mesh.vertex(e, 0)),
                                                           scene.mesh.point(scene.mesh.vertex(e, 1))));
    shortest = std::min(shortest, length);
    longest = std::max(longest, length);
  }
  EXPECT_LT(longest, 4. / 3. * kTarget);
  EXPECT_LT(shortest, 4. / 5. * kTarget);  // some to collapse
}

// Each step changes the result on this scene, so that the comparison below
// covers all five.
TEST(RemeshInStepsTest, EveryStepMattersOnTheScene) {
  Scene full = MakeScene();
  RemeshWithCgal(&full, 3);
  for (const char* skip : {"split", "collapse", "flip", "relax", "project"}) {
    Scene without = MakeScene();
    RemeshWithCgal(&without, 3, skip);
    EXPECT_FALSE(Identical(full, without)) << "without " << skip;
  }
}

TEST(RemeshInStepsTest, GivesIsotropicRemeshingsMeshBitForBit) {
  for (int iterations : {1, 3}) {
    SCOPED_TRACE(::testing::Message() << iterations << " iterations");
    Scene cgal = MakeScene();
    Scene ours = MakeScene();
    const size_t faces_before = cgal.mesh.number_of_faces();
    RemeshWithCgal(&cgal, iterations);
    ASSERT_TRUE(RemeshInSteps(Selection(ours.mesh), ParamsOf(ours, iterations), &ours.mesh,
                              NeverStop)
                    .ok());
    // The remeshing did change the mesh.
    EXPECT_NE(cgal.mesh.number_of_faces(), faces_before);
    ExpectIdentical(cgal, ours);
  }
}

TEST(RemeshInStepsTest, ChecksAfterTheSetUpAndEveryStep) {
  Scene scene = MakeScene();
  int calls = 0;
  ASSERT_TRUE(RemeshInSteps(Selection(scene.mesh), ParamsOf(scene, 3), &scene.mesh, [&calls] {
                ++calls;
                return absl::OkStatus();
              }).ok());
  // Before and after the set-up, then split, collapse, flip, relax and
  // project of each iteration.
  EXPECT_EQ(calls, 2 + 5 * 3);
}

TEST(RemeshInStepsTest, AStopReturnsAtThatStepWithAValidMesh) {
  for (int stop_at : {1, 2, 5, 9}) {
    SCOPED_TRACE(::testing::Message() << "stop at check " << stop_at);
    Scene scene = MakeScene();
    const size_t faces_before = scene.mesh.number_of_faces();
    int calls = 0;
    const absl::Status status =
        RemeshInSteps(Selection(scene.mesh), ParamsOf(scene, 3), &scene.mesh, [&] {
          return ++calls == stop_at ? absl::DeadlineExceededError("edit") : absl::OkStatus();
        });
    EXPECT_EQ(status, absl::DeadlineExceededError("edit"));
    EXPECT_EQ(calls, stop_at);
    EXPECT_TRUE(CGAL::is_valid_polygon_mesh(scene.mesh));
    // Stopped before the first split: nothing changed.
    if (stop_at <= 2) {
      EXPECT_EQ(scene.mesh.number_of_faces(), faces_before);
    }
  }
}

TEST(RemeshInStepsTest, AnEmptyZoneRunsNoStepAndSucceeds) {
  Scene scene = MakeScene();
  int calls = 0;
  EXPECT_TRUE(RemeshInSteps({}, ParamsOf(scene, 3), &scene.mesh, [&calls] {
                ++calls;
                return absl::OkStatus();
              }).ok());
  EXPECT_EQ(calls, 0);
}

}  // namespace
}  // namespace blendseg
