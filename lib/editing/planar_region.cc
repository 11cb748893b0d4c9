// planar_region.cc: see planar_region.h.
#include "editing/planar_region.h"

#include <array>
#include <cmath>
#include <deque>
#include <map>
#include <set>

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Constrained_triangulation_face_base_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/boost/graph/Euler_operations.h>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace blendseg {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using VertexIndex = EditSurfaceMesh::Vertex_index;
using FaceIndex = EditSurfaceMesh::Face_index;
using HalfedgeIndex = EditSurfaceMesh::Halfedge_index;

struct CdtVertexInfo {
  int32_t border_index = -1;  // into the border vertex list
};
struct CdtFaceInfo {
  int nesting = -1;  // constrained edges crossed from the infinite face
  bool inside() const { return nesting % 2 == 1; }
};
using CdtVertexBase = CGAL::Triangulation_vertex_base_with_info_2<CdtVertexInfo, Kernel>;
using CdtFaceBase = CGAL::Constrained_triangulation_face_base_2<
    Kernel, CGAL::Triangulation_face_base_with_info_2<CdtFaceInfo, Kernel>>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<
    Kernel, CGAL::Triangulation_data_structure_2<CdtVertexBase, CdtFaceBase>,
    CGAL::Exact_predicates_tag>;

// Nesting level of every face: 0 outside all loops, +1 across each loop
// (the flood fill of CGAL's polygon-with-holes example).
void MarkNesting(Cdt* cdt) {
  std::deque<std::pair<Cdt::Face_handle, int>> fronts = {{cdt->infinite_face(), 0}};
  while (!fronts.empty()) {
    auto [start, level] = fronts.front();
    fronts.pop_front();
    if (start->info().nesting != -1) continue;
    std::deque<Cdt::Face_handle> queue = {start};
    start->info().nesting = level;
    while (!queue.empty()) {
      Cdt::Face_handle f = queue.front();
      queue.pop_front();
      for (int i = 0; i < 3; ++i) {
        Cdt::Face_handle n = f->neighbor(i);
        if (n->info().nesting != -1) continue;
        if (cdt->is_constrained(Cdt::Edge(f, i))) {
          fronts.push_back({n, level + 1});
        } else {
          n->info().nesting = level;
          queue.push_back(n);
        }
      }
    }
  }
}

// Delaunay refinement of the inside only: the circumcentre of every
// triangle that is too big or has too small an angle is inserted, unless it
// is outside the region or encroaches on a border edge (lies in its
// diametral circle). Ruppert would split that border edge; here the border
// is shared with the faces around and stays as it is, so such triangles are
// left (they are next to a border that is itself that fine or that sharp).
void RefineInside(double target_edge, Cdt* cdt) {
  const double max_circumradius = 0.7 * target_edge;
  // Radius-edge ratio of a 25 degree smallest angle: 1 / (2 sin 25).
  const double max_ratio = 1.0 / (2.0 * std::sin(25.0 * M_PI / 180.0));
  std::vector<std::pair<Kernel::Point_2, Kernel::Point_2>> border_edges;
  for (auto e = cdt->constrained_edges_begin(); e != cdt->constrained_edges_end(); ++e) {
    border_edges.push_back({e->first->vertex(Cdt::ccw(e->second))->point(),
                            e->first->vertex(Cdt::cw(e->second))->point()});
  }
  auto encroaches = [&](const Kernel::Point_2& c) {
    for (const auto& [a, b] : border_edges) {
      if ((a - c) * (b - c) <= 0) return true;
    }
    return false;
  };
  // Bounded: each pass inserts at most one point per face, and the size
  // criterion alone stops at area / target_edge^2 points.
  for (int pass = 0; pass < 64; ++pass) {
    // Bad triangles by their corners: one inserted centre removes every
    // triangle whose circumcircle holds it, and those must not add theirs.
    std::vector<std::array<Cdt::Vertex_handle, 3>> bad;
    for (auto f = cdt->finite_faces_begin(); f != cdt->finite_faces_end(); ++f) {
      if (!f->info().inside()) continue;
      const Kernel::Point_2 &p0 = f->vertex(0)->point(), &p1 = f->vertex(1)->point(),
                            &p2 = f->vertex(2)->point();
      const Kernel::Point_2 c = CGAL::circumcenter(p0, p1, p2);
      const double radius = std::sqrt(CGAL::squared_distance(c, p0));
      const double shortest = std::sqrt(std::min({CGAL::squared_distance(p0, p1),
                                                  CGAL::squared_distance(p1, p2),
                                                  CGAL::squared_distance(p2, p0)}));
      if (radius > max_circumradius || radius > max_ratio * shortest) {
        bad.push_back({f->vertex(0), f->vertex(1), f->vertex(2)});
      }
    }
    int inserted = 0;
    for (const auto& corners : bad) {
      if (!cdt->is_face(corners[0], corners[1], corners[2])) continue;
      const Kernel::Point_2 c =
          CGAL::circumcenter(corners[0]->point(), corners[1]->point(), corners[2]->point());
      Cdt::Locate_type type;
      int index = 0;
      const Cdt::Face_handle f = cdt->locate(c, type, index);
      if (type != Cdt::FACE || !f->info().inside() || encroaches(c)) continue;
      const int level = f->info().nesting;
      const Cdt::Vertex_handle vh = cdt->insert(c, f);
      // An insertion re-triangulates a star around the new point, inside
      // the one region it lies in.
      Cdt::Face_circulator around = cdt->incident_faces(vh), first = around;
      do {
        around->info().nesting = level;
      } while (++around != first);
      ++inserted;
    }
    if (inserted == 0) break;
  }
}

}  // namespace

absl::StatusOr<std::vector<FaceIndex>> RetriangulatePlanarRegion(
    const std::vector<FaceIndex>& region, const Eigen::Vector3d& plane_point,
    const Eigen::Vector3d& outward_normal, double target_edge, int32_t label,
    EditSurfaceMesh::Property_map<FaceIndex, int32_t> face_label, EditSurfaceMesh* mesh) {
  if (region.empty()) return std::vector<FaceIndex>{};
  const std::set<FaceIndex> in_region(region.begin(), region.end());

  // Border halfedges: of region faces, facing out of the region. A vertex
  // may be on the border more than once (two pieces of the region touch
  // there); the triangulation takes it once.
  std::vector<HalfedgeIndex> border;
  for (FaceIndex f : region) {
    for (HalfedgeIndex h : CGAL::halfedges_around_face(mesh->halfedge(f), *mesh)) {
      const FaceIndex other = mesh->face(mesh->opposite(h));
      if (other == EditSurfaceMesh::null_face() || !in_region.count(other)) border.push_back(h);
    }
  }
  if (border.empty()) {
    return absl::FailedPreconditionError("the planar region has no border");
  }

  // The plane's frame, right-handed about the outward normal, so that the
  // region lies left of its border halfedges.
  const Eigen::Vector3d n = outward_normal.normalized();
  const Eigen::Vector3d u = n.unitOrthogonal();
  const Eigen::Vector3d v = n.cross(u);
  std::vector<VertexIndex> border_vertices;
  std::map<VertexIndex, int32_t> border_index;
  Cdt cdt;
  std::vector<Cdt::Vertex_handle> handles;
  for (HalfedgeIndex h : border) {
    const VertexIndex vertex = mesh->source(h);
    if (border_index.count(vertex)) continue;
    const auto& p = mesh->point(vertex);
    const Eigen::Vector3d d = Eigen::Vector3d(p.x(), p.y(), p.z()) - plane_point;
    if (std::abs(d.dot(n)) > 0.01 * target_edge) {
      return absl::FailedPreconditionError(absl::StrCat(
          "a border vertex of the planar region is ", std::abs(d.dot(n)), " off its plane"));
    }
    const Cdt::Vertex_handle handle = cdt.insert(Kernel::Point_2(d.dot(u), d.dot(v)));
    if (handle->info().border_index != -1) {
      return absl::FailedPreconditionError("two border vertices of the planar region coincide");
    }
    handle->info().border_index = static_cast<int32_t>(border_vertices.size());
    border_index[vertex] = static_cast<int32_t>(border_vertices.size());
    border_vertices.push_back(vertex);
    handles.push_back(handle);
  }
  for (HalfedgeIndex h : border) {
    cdt.insert_constraint(handles[border_index.at(mesh->source(h))],
                          handles[border_index.at(mesh->target(h))]);
  }
  // Crossing loops add intersection points.
  if (cdt.number_of_vertices() != border_vertices.size()) {
    return absl::FailedPreconditionError("the planar region's border crosses itself in the plane");
  }
  MarkNesting(&cdt);
  // The region is left of every border halfedge: inside there, outside on
  // the right (otherwise the border folds over itself).
  for (HalfedgeIndex h : border) {
    const Cdt::Vertex_handle source = handles[border_index.at(mesh->source(h))];
    Cdt::Face_handle face;
    int opposite = 0;
    if (!cdt.is_edge(source, handles[border_index.at(mesh->target(h))], face, opposite)) {
      return absl::FailedPreconditionError("a border edge of the planar region was lost");
    }
    Cdt::Face_handle left = face, right = face->neighbor(opposite);
    if (face->vertex(Cdt::ccw(opposite)) != source) std::swap(left, right);
    if (!left->info().inside() || right->info().inside()) {
      return absl::FailedPreconditionError(
          "the planar region's border turns the wrong way round somewhere (it folds)");
    }
  }

  RefineInside(target_edge, &cdt);

  // The mesh changes from here on.
  for (FaceIndex f : region) CGAL::Euler::remove_face(mesh->halfedge(f), *mesh);
  std::vector<VertexIndex> vertex_of(border_vertices);
  for (auto vh = cdt.finite_vertices_begin(); vh != cdt.finite_vertices_end(); ++vh) {
    if (vh->info().border_index != -1) continue;
    const Eigen::Vector3d p = plane_point + vh->point().x() * u + vh->point().y() * v;
    vh->info().border_index = static_cast<int32_t>(vertex_of.size());
    vertex_of.push_back(mesh->add_vertex(EditSurfaceMesh::Point(p.x(), p.y(), p.z())));
  }
  // Add faces next to faces already there, so that every addition extends
  // the surface along an edge.
  std::vector<FaceIndex> added;
  std::set<Cdt::Face_handle> done;
  std::deque<Cdt::Face_handle> queue;
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    if (!f->info().inside()) continue;
    bool on_border = false;
    for (int i = 0; i < 3; ++i) on_border = on_border || cdt.is_constrained(Cdt::Edge(f, i));
    if (on_border && done.insert(f).second) queue.push_back(f);
  }
  while (!queue.empty()) {
    Cdt::Face_handle f = queue.front();
    queue.pop_front();
    const FaceIndex face = mesh->add_face(vertex_of[f->vertex(0)->info().border_index],
                                          vertex_of[f->vertex(1)->info().border_index],
                                          vertex_of[f->vertex(2)->info().border_index]);
    if (face == EditSurfaceMesh::null_face()) {
      return absl::InternalError("re-triangulating a planar region left a non-manifold vertex");
    }
    face_label[face] = label;
    added.push_back(face);
    for (int i = 0; i < 3; ++i) {
      Cdt::Face_handle n = f->neighbor(i);
      if (n->info().inside() && !cdt.is_infinite(n) && done.insert(n).second) queue.push_back(n);
    }
  }
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    if (f->info().inside() && !done.count(f)) {
      return absl::InternalError("a piece of the planar region is not reached from its border");
    }
  }
  return added;
}

}  // namespace blendseg
