// self_intersections.cc: see self_intersections.h. The triangle tests and
// the box set-up follow CGAL 5.5's Polygon_mesh_processing/
// self_intersections.h (do_faces_intersect, self_intersections_impl) line
// for line; self_intersections_test.cc checks the pairs against CGAL's.
#include "editing/self_intersections.h"

#include <CGAL/Bbox_3.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/intersections.h>
#include <CGAL/Kernel/global_functions_3.h>

namespace blendseg {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using FaceIndex = EditSurfaceMesh::Face_index;
using HalfedgeIndex = EditSurfaceMesh::Halfedge_index;
using VertexIndex = EditSurfaceMesh::Vertex_index;
using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, FaceIndex,
                                                      CGAL::Box_intersection_d::ID_FROM_BOX_ADDRESS>;

// The cutoff CGAL's self_intersections_impl gives its box intersection.
constexpr std::ptrdiff_t kBoxCutoff = 2000;

// Thrown from the box callback to leave CGAL's box intersection early
// (enough pairs, or the check said stop); caught in FindSelfIntersections.
struct StopScan {};

// CGAL's do_faces_intersect on the faces of halfedges h and g: whether they
// intersect other than by what they share.
bool FacesIntersect(HalfedgeIndex h, HalfedgeIndex g, const EditSurfaceMesh& mesh) {
  const Kernel kernel;
  const auto do_intersect = kernel.do_intersect_3_object();
  auto point = [&mesh](VertexIndex v) -> const Point3& { return mesh.point(v); };
  const VertexIndex hv[3] = {mesh.target(h), mesh.target(mesh.next(h)), mesh.source(h)};
  const VertexIndex gv[3] = {mesh.target(g), mesh.target(mesh.next(g)), mesh.source(g)};

  // A shared edge: they intersect only when they fold onto each other, g's
  // far corner in h's plane on h's side of the edge.
  const FaceIndex g_face = mesh.face(g);
  for (int i = 0; i < 3; ++i, h = mesh.next(h)) {
    const HalfedgeIndex opposite = mesh.opposite(h);
    if (mesh.face(opposite) != g_face) continue;
    const Point3& apex = point(mesh.target(mesh.next(opposite)));
    const Point3& a = point(hv[i]);
    const Point3& b = point(hv[(i + 1) % 3]);
    const Point3& c = point(hv[(i + 2) % 3]);
    return CGAL::coplanar(a, b, c, apex) && CGAL::coplanar_orientation(c, a, b, apex) == CGAL::POSITIVE;
  }

  // A shared vertex (the first in h's then g's order, as CGAL takes it):
  // they intersect when the edge opposite it of either meets the other.
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (hv[i] != gv[j]) continue;
      const Kernel::Triangle_3 th(point(hv[0]), point(hv[1]), point(hv[2]));
      const Kernel::Triangle_3 tg(point(gv[0]), point(gv[1]), point(gv[2]));
      const Kernel::Segment_3 sh(point(hv[(i + 1) % 3]), point(hv[(i + 2) % 3]));
      const Kernel::Segment_3 sg(point(gv[(j + 1) % 3]), point(gv[(j + 2) % 3]));
      return do_intersect(th, sg) || do_intersect(tg, sh);
    }
  }

  const Kernel::Triangle_3 th(point(hv[0]), point(hv[1]), point(hv[2]));
  const Kernel::Triangle_3 tg(point(gv[0]), point(gv[1]), point(gv[2]));
  return do_intersect(th, tg);
}

}  // namespace

absl::StatusOr<std::vector<FacePair>> FindSelfIntersections(
    const std::vector<FaceIndex>& faces, const EditSurfaceMesh& mesh, size_t max_pairs,
    const std::function<absl::Status()>& check) {
  if (absl::Status s = check(); !s.ok()) return s;
  std::vector<FacePair> pairs;
  auto enough = [&] { return max_pairs != 0 && pairs.size() >= max_pairs; };
  // One box per face; a degenerate face is a pair of its own and gets none.
  std::vector<Box> boxes;
  boxes.reserve(faces.size());
  for (FaceIndex f : faces) {
    const HalfedgeIndex h = mesh.halfedge(f);
    const Point3& p = mesh.point(mesh.target(h));
    const Point3& q = mesh.point(mesh.target(mesh.next(h)));
    const Point3& r = mesh.point(mesh.target(mesh.prev(h)));
    if (CGAL::collinear(p, q, r)) {
      pairs.push_back({f, f});
      if (enough()) return pairs;
    } else {
      boxes.push_back(Box(p.bbox() + q.bbox() + r.bbox(), f));
    }
  }
  std::vector<const Box*> box_pointers;
  box_pointers.reserve(boxes.size());
  for (const Box& b : boxes) box_pointers.push_back(&b);

  absl::Status stopped;
  size_t tested = 0;
  auto test_pair = [&](const Box* a, const Box* b) {
    if (++tested % kSelfIntersectionCheckInterval == 0) {
      stopped = check();
      if (!stopped.ok()) throw StopScan{};
    }
    if (FacesIntersect(mesh.halfedge(a->info()), mesh.halfedge(b->info()), mesh)) {
      pairs.push_back({a->info(), b->info()});
      if (enough()) throw StopScan{};
    }
  };
  try {
    CGAL::box_self_intersection_d<CGAL::Sequential_tag>(box_pointers.begin(), box_pointers.end(),
                                                        test_pair, kBoxCutoff);
  } catch (const StopScan&) {
    if (!stopped.ok()) return stopped;
  }
  return pairs;
}

}  // namespace blendseg
