#include "mesh/mesher.h"

#include "mesh/box_grid.h"
#include "mesh/input_error.h"

// Before any CGAL header: CGAL's containers allocate from a monotonic arena
// (see monotonic_arena.h for why).
#include "mesh/monotonic_arena.h"
#include "mesh/surfaces.h"
#include "parallel/threading.h"
#include "parallel/trace.h"
#define CGAL_ALLOCATOR(T) rad::mesh::detail::ArenaAllocator<T>

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Delaunay_mesh_face_base_2.h>
#include <CGAL/Delaunay_mesh_size_criteria_2.h>
#include <CGAL/Delaunay_mesh_vertex_base_2.h>
#include <CGAL/Delaunay_mesher_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <functional>
#include <map>
#include <numbers>
#include <numeric>
#include <optional>
#include <tuple>
#include <unordered_map>

namespace rad::mesh {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using VertexBase = CGAL::Delaunay_mesh_vertex_base_2<Kernel>;
using FaceBase = CGAL::Delaunay_mesh_face_base_2<Kernel>;
using Tds = CGAL::Triangulation_data_structure_2<VertexBase, FaceBase>;
// Exact_predicates_tag: overlapping input polygons give intersecting
// constraints, which this tag supports.
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<Kernel, Tds, CGAL::Exact_predicates_tag>;
using Point2 = Cdt::Point;

// The plane of a surface, with 2D coordinates on an integer grid of
// `unit` = extent / 2^30. Snapping the outline to that grid makes CGAL see
// exactly the same input for a translated or scaled copy of the scene (its
// predicates are exact), so the mesh does not depend on where the scene is
// or on its units.
struct Frame {
  Vec3 origin, u, v, n;
  double unit = 1;
  Point2 project(Vec3 p) const {
    const Vec3 d = p - origin;
    return {std::round(dot(d, u) / unit), std::round(dot(d, v) / unit)};
  }
  double height(Vec3 p) const { return dot(p - origin, n); }
  Vec3 lift(double x, double y, double h) const {
    return origin + u * (x * unit) + v * (y * unit) + n * h;
  }
};

Frame make_frame(Vec3 normal, Vec3 origin, double extent) {
  Frame f;
  f.unit = (extent > 0 ? extent : 1.0) * 0x1.0p-30;
  f.n = normalize(normal);
  tangent_frame(f.n, f.u, f.v);  // u x v = n: counter-clockwise in (u, v) is front-facing
  f.origin = origin;
  return f;
}

// Size criteria whose bound varies over the surface: the mesher's own
// criteria with the bound evaluated at each triangle's centroid.
class LocalSizeCriteria : public virtual CGAL::Delaunay_mesh_criteria_2<Cdt> {
 public:
  using Base = CGAL::Delaunay_mesh_criteria_2<Cdt>;
  using SizeAt = std::function<double(double, double)>;
  using Quality = CGAL::Delaunay_mesh_size_criteria_2<Cdt>::Quality;

  LocalSizeCriteria(double shape_bound, double shape_min_edge, SizeAt size_at)
      : Base(shape_bound),
        shape_min_squared_(shape_min_edge * shape_min_edge),
        size_at_(std::move(size_at)) {}

  class Is_bad : public Base::Is_bad {
   public:
    Is_bad(double shape_bound, double shape_min_squared, const SizeAt* size_at)
        : Base::Is_bad(shape_bound, Kernel()),
          shape_min_squared_(shape_min_squared),
          size_at_(size_at) {}
    CGAL::Mesh_2::Face_badness operator()(const Quality q) const {
      if (q.size() > 1) return CGAL::Mesh_2::IMPERATIVELY_BAD;
      return q.sine() < this->B ? CGAL::Mesh_2::BAD : CGAL::Mesh_2::NOT_BAD;
    }
    CGAL::Mesh_2::Face_badness operator()(const Cdt::Face_handle& fh, Quality& q) const {
      const Point2& a = fh->vertex(0)->point();
      const Point2& b = fh->vertex(1)->point();
      const Point2& c = fh->vertex(2)->point();
      double e[3] = {CGAL::to_double(CGAL::squared_distance(b, c)),
                     CGAL::to_double(CGAL::squared_distance(c, a)),
                     CGAL::to_double(CGAL::squared_distance(a, b))};
      std::sort(e, e + 3);
      const double size = (*size_at_)((a.x() + b.x() + c.x()) / 3, (a.y() + b.y() + c.y()) / 3);
      q.second = e[2] / (size * size);
      if (q.size() > 1) {
        q.first = 1;
        return CGAL::Mesh_2::IMPERATIVELY_BAD;
      }
      const double area = 2 * CGAL::to_double(CGAL::area(a, b, c));
      // A triangle under the shape's smallest edge counts as well shaped.
      q.first = e[2] < shape_min_squared_ ? 1.0 : area * area / (e[2] * e[1]);
      return q.sine() < this->B ? CGAL::Mesh_2::BAD : CGAL::Mesh_2::NOT_BAD;
    }

   private:
    double shape_min_squared_;
    const SizeAt* size_at_;
  };
  Is_bad is_bad_object() const { return Is_bad(this->bound(), shape_min_squared_, &size_at_); }

 private:
  double shape_min_squared_;
  SizeAt size_at_;
};

struct Polygon2 {
  std::vector<Point2> points;
  std::vector<double> heights;  // offsets of the 3D vertices from the frame's plane
};

bool point_in_polygon(const Polygon2& poly, double x, double y) {
  bool inside = false;
  const auto& p = poly.points;
  for (std::size_t i = 0, j = p.size() - 1; i < p.size(); j = i++) {
    const double xi = p[i].x(), yi = p[i].y(), xj = p[j].x(), yj = p[j].y();
    if ((yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

// Mean value interpolation (Floater 2003; Hormann & Floater 2006, eq. 5) of
// the vertex heights at (x, y): linear along edges, exact at vertices, smooth
// inside, defined for concave polygons too.
double mean_value_height(const Polygon2& poly, double x, double y) {
  const std::size_t n = poly.points.size();
  std::vector<double> dx(n), dy(n), r(n);
  for (std::size_t i = 0; i < n; ++i) {
    dx[i] = poly.points[i].x() - x;
    dy[i] = poly.points[i].y() - y;
    r[i] = std::hypot(dx[i], dy[i]);
    if (r[i] < 1e-300) return poly.heights[i];
  }
  std::vector<double> t(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t j = (i + 1) % n;
    const double area = dx[i] * dy[j] - dx[j] * dy[i];
    const double dotp = dx[i] * dx[j] + dy[i] * dy[j];
    if (std::fabs(area) <= 1e-14 * r[i] * r[j] && dotp < 0) {
      const double s = r[i] / (r[i] + r[j]);  // on the edge: linear
      return poly.heights[i] * (1 - s) + poly.heights[j] * s;
    }
    t[i] = (r[i] * r[j] - dotp) / area;
  }
  double weight_sum = 0, value = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = (t[(i + n - 1) % n] + t[i]) / r[i];
    weight_sum += w;
    value += w * poly.heights[i];
  }
  return weight_sum != 0 ? value / weight_sum : 0.0;
}

double triangle_min_angle_degrees(Vec3 a, Vec3 b, Vec3 c) {
  auto angle = [](Vec3 p, Vec3 q, Vec3 r) {
    const Vec3 u = normalize(q - p), v = normalize(r - p);
    return std::acos(std::clamp(dot(u, v), -1.0, 1.0));
  };
  return std::min({angle(a, b, c), angle(b, c, a), angle(c, a, b)}) * 180.0 / std::numbers::pi;
}

// Exact orientation of (a, b, c) on the frame's integer grid (coordinates
// below 2^31, so the products fit in 128 bits): -1, 0 or 1.
int orientation(const Point2& a, const Point2& b, const Point2& c) {
  const auto x = [](double v) { return static_cast<__int128>(static_cast<long long>(v)); };
  const __int128 det =
      (x(b.x()) - x(a.x())) * (x(c.y()) - x(a.y())) - (x(b.y()) - x(a.y())) * (x(c.x()) - x(a.x()));
  return det > 0 ? 1 : (det < 0 ? -1 : 0);
}

// Whether c, collinear with [a, b], lies inside it (ends excluded).
bool strictly_between(const Point2& a, const Point2& b, const Point2& c) {
  return c != a && c != b && std::min(a.x(), b.x()) <= c.x() && c.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= c.y() && c.y() <= std::max(a.y(), b.y());
}

// Whether segments [p, q] and [a, b] meet anywhere but at a shared end
// (crossing, touching or overlapping), by exact predicates.
bool segments_interfere(const Point2& p, const Point2& q, const Point2& a, const Point2& b) {
  const int o1 = orientation(p, q, a), o2 = orientation(p, q, b);
  const int o3 = orientation(a, b, p), o4 = orientation(a, b, q);
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;  // proper crossing
  return (o1 == 0 && strictly_between(p, q, a)) || (o2 == 0 && strictly_between(p, q, b)) ||
         (o3 == 0 && strictly_between(a, b, p)) || (o4 == 0 && strictly_between(a, b, q)) ||
         (o1 == 0 && o2 == 0 && ((p == a && q == b) || (p == b && q == a)));
}

double point_segment_distance(const Point2& c, const Point2& a, const Point2& b) {
  const double dx = b.x() - a.x(), dy = b.y() - a.y(), len2 = dx * dx + dy * dy;
  const double t =
      len2 > 0 ? std::clamp(((c.x() - a.x()) * dx + (c.y() - a.y()) * dy) / len2, 0.0, 1.0) : 0.0;
  return std::hypot(c.x() - (a.x() + t * dx), c.y() - (a.y() + t * dy));
}

// Whether two segments that meet nowhere else come closer than `spacing`,
// or, sharing an end, leave an angle under 30 degrees there: Delaunay
// refinement fills such a gap or wedge with triangles of its width
// (measured: 14 M patches on corridor.mgf before this test).
bool too_close(const Point2& p, const Point2& q, const Point2& a, const Point2& b, double spacing) {
  for (const auto& [v, far1, far2] :
       {std::tuple{p, q, a == p ? b : a}, std::tuple{q, p, a == q ? b : a}})
    if (v == a || v == b) {
      const double ux = far1.x() - v.x(), uy = far1.y() - v.y();
      const double wx = far2.x() - v.x(), wy = far2.y() - v.y();
      return ux * wx + uy * wy >
             std::cos(std::numbers::pi / 6) * std::hypot(ux, uy) * std::hypot(wx, wy);
    }
  return std::min({point_segment_distance(p, a, b), point_segment_distance(q, a, b),
                   point_segment_distance(a, p, q), point_segment_distance(b, p, q)}) < spacing;
}

// Contact segments that can be constraints without CGAL constructing an
// intersection point (its Exact_predicates_tag computes those inexactly,
// which crashed on cube.mgf): inside the surface, and meeting the
// outlines and the segments taken before only at shared ends. Segments
// along an outline (a wall's foot on the floor's edge) and repeats (an
// edge of two polygons) fall out by the same test; so do segments too
// close to another constraint for the patch size (too_close).
// The outline of a surface made of several polygons: their edges but those
// two of them share (on the frame's integer grid), which lie inside it. A
// triangulated quad's diagonal constrains nothing, so the contact edges of
// a block standing across it stay usable (a glTF or triangulated OBJ floor
// lost 4 of the Cornell box's 12 contact edges to its diagonal).
std::vector<std::array<Point2, 2>> boundary_edges(const std::vector<Polygon2>& outlines) {
  auto key = [](const Point2& a, const Point2& b) {
    std::array<double, 4> k{a.x(), a.y(), b.x(), b.y()};
    if (std::tie(k[2], k[3]) < std::tie(k[0], k[1])) k = {k[2], k[3], k[0], k[1]};
    return k;
  };
  std::map<std::array<double, 4>, int> uses;
  for (const Polygon2& o : outlines)
    for (std::size_t k = 0; k < o.points.size(); ++k)
      ++uses[key(o.points[k], o.points[(k + 1) % o.points.size()])];
  std::vector<std::array<Point2, 2>> out;
  for (const Polygon2& o : outlines)
    for (std::size_t k = 0; k < o.points.size(); ++k) {
      const Point2 &a = o.points[k], &b = o.points[(k + 1) % o.points.size()];
      if (a != b && uses[key(a, b)] == 1) out.push_back({a, b});
    }
  return out;
}

Box2 segment_box(const Point2& a, const Point2& b, double margin) {
  Box2 box;
  box.extend(a.x(), a.y());
  box.extend(b.x(), b.y());
  return box.grown(margin);
}

std::vector<std::array<Point2, 2>> usable_contacts(
    const std::vector<std::array<Point2, 2>>& candidates,
    const std::vector<std::array<Point2, 2>>& fixed,
    const std::function<bool(double, double)>& inside, double spacing, const Box2& bounds) {
  std::vector<std::array<Point2, 2>> taken;
  // Segments that cross, touch or come within `spacing` have boxes within
  // `spacing` of each other: the grids hand over all of them (the margin
  // covers rounding on the integer grid), so the answer is the full scan's.
  BoxGrid2 fixed_grid(bounds, fixed.size()), taken_grid(bounds, candidates.size());
  for (std::uint32_t k = 0; k < fixed.size(); ++k)
    fixed_grid.insert(segment_box(fixed[k][0], fixed[k][1], 0), k);
  for (const auto& candidate : candidates) {
    const Point2 &p = candidate[0], &q = candidate[1];
    if (p == q || !inside(0.5 * (p.x() + q.x()), 0.5 * (p.y() + q.y()))) continue;
    auto interferes = [&](const std::array<Point2, 2>& e) {
      return segments_interfere(p, q, e[0], e[1]) || too_close(p, q, e[0], e[1], spacing);
    };
    const Box2 near = segment_box(p, q, 1.01 * spacing + 1);
    if (fixed_grid.any(near, [&](std::uint32_t k) { return interferes(fixed[k]); }) ||
        taken_grid.any(near, [&](std::uint32_t k) { return interferes(taken[k]); }))
      continue;
    taken_grid.insert(segment_box(p, q, 0), static_cast<std::uint32_t>(taken.size()));
    taken.push_back({p, q});
  }
  return taken;
}

// Whether [p, q] is a piece of one of the contact segments (its ends on
// the segment: refinement splits constraints at midpoints, which stay on
// them to rounding).
bool on_contact(const Point2& p, const Point2& q,
                const std::vector<std::array<Point2, 2>>& contacts, const BoxGrid2& grid) {
  for (const std::uint32_t index : grid.at(p.x(), p.y())) {
    const Point2 &a = contacts[index][0], &b = contacts[index][1];
    const double length = std::hypot(b.x() - a.x(), b.y() - a.y());
    if (length <= 0) continue;
    auto on = [&](const Point2& x) {
      const double along =
          ((x.x() - a.x()) * (b.x() - a.x()) + (x.y() - a.y()) * (b.y() - a.y())) / length;
      return point_segment_distance(x, a, b) <= 1e-6 * length + 0.5 && along >= -0.5 &&
             along <= length + 0.5;
    };
    if (on(p) && on(q)) return true;
  }
  return false;
}

}  // namespace

PatchMesh mesh_outlines(const Scene& scene) {
  return mesh_scene(scene, {.max_edge = 1e300, .shape_bound = 0.0, .contact_edges = false});
}

double default_max_edge(const Scene& scene) {
  return scene.bounds().diagonal() / 20.0;
}

double refined_contact_spacing(const Scene& scene, double max_edge) {
  // A sixteenth of the default patch, not an eighth: the classroom's lamp
  // housings are 8 cm wide, 2 cm under the ceiling, and the ceiling over
  // each is a band 15 cm wide at a third of the open ceiling's radiosity
  // (the path-traced reference: 3.5 -> 1.2). Their outlines, 8 cm apart,
  // were left out at 10 cm, and the band's leaves came out at the open
  // ceiling's value (classroom.mgf's smooth local RMS 10.5% -> 7.8%).
  return std::min(max_edge, default_max_edge(scene)) / 16;
}

std::vector<std::uint32_t> polygon_surfaces(const Scene& scene) {
  return group_surfaces(scene);
}

double least_patch_count(const Scene& scene, double max_edge) {
  double area = 0;
  for (const Polygon& polygon : scene.polygons) area += polygon_area(polygon.vertices);
  return area / (std::sqrt(3.0) / 4 * max_edge * max_edge);
}

namespace {

// One surface meshed on its own (a CGAL triangulation of its plane): its
// vertices in the order they were made and its triangles, each with the
// number of vertices made before it, so that adding them to a PatchMesh
// in that order gives the ids a serial run gave.
struct MeshedSurface {
  struct Triangle {
    std::array<std::uint32_t, 3> corners;
    std::uint8_t discontinuities = 0;
    std::size_t vertices_before = 0;
  };
  std::string name;
  std::vector<Vec3> vertices;
  std::vector<Triangle> triangles;
  std::size_t contact_edges = 0;
  double min_angle = 180.0;
  std::string warning;  // refinement stopped on its budget
};

// A surface's polygons in the frame of its plane: their outlines on the
// integer grid (with the heights of corners off the plane), the edges of
// the surface's outline, and a grid to find the polygon at a point.
struct SurfaceOutline {
  Frame frame;
  std::vector<Polygon2> polygons;
  std::vector<std::array<Point2, 2>> boundary;
  Box2 bounds;
  BoxGrid2 grid;
  bool any_height = false;
  std::map<std::pair<double, double>, double> corner_heights;  // only where any_height

  SurfaceOutline(const Scene& scene, const std::vector<std::uint32_t>& polys)
      : frame(frame_of(scene, polys)),
        polygons(projected(scene, polys, frame)),
        boundary(boundary_edges(polygons)),
        bounds(bounds_of(polygons)),
        grid(bounds, polygons.size()) {
    for (std::uint32_t k = 0; k < polygons.size(); ++k) {
      Box2 box;
      for (const Point2& q : polygons[k].points) box.extend(q.x(), q.y());
      grid.insert(box, k);
      for (double h : polygons[k].heights) any_height = any_height || std::fabs(h) > 0;
    }
    if (any_height)  // a corner shared by polygons takes the first one's height
      for (const Polygon2& o : polygons)
        for (std::size_t k = 0; k < o.points.size(); ++k)
          corner_heights.emplace(std::pair{o.points[k].x(), o.points[k].y()}, o.heights[k]);
  }
  // The first polygon (in input order) containing (x, y), or null.
  const Polygon2* containing(double x, double y) const {
    for (const std::uint32_t k : grid.at(x, y))
      if (point_in_polygon(polygons[k], x, y)) return &polygons[k];
    return nullptr;
  }
  bool inside(double x, double y) const { return containing(x, y) != nullptr; }
  // Height of a point off the frame's plane: a corner's own, else from the
  // polygon that contains it (mean value interpolation); zero for exactly
  // planar surfaces.
  double height_at(const Point2& q) const {
    if (!any_height) return 0.0;
    const auto corner = corner_heights.find({q.x(), q.y()});
    if (corner != corner_heights.end()) return corner->second;
    if (const Polygon2* o = containing(q.x(), q.y())) return mean_value_height(*o, q.x(), q.y());
    // On the outline itself (point_in_polygon is half-open): nearest polygon.
    return mean_value_height(polygons.front(), q.x(), q.y());
  }

 private:
  static Frame frame_of(const Scene& scene, const std::vector<std::uint32_t>& polys) {
    const Polygon& first = scene.polygons[polys.front()];
    Vec3 normal{};
    for (std::uint32_t p : polys) normal += newell_vector(scene.polygons[p].vertices);
    double extent = 0;
    for (std::uint32_t p : polys)
      for (Vec3 v : scene.polygons[p].vertices)
        extent = std::max(extent, length(v - first.vertices.front()));
    return make_frame(normal, first.vertices.front(), extent);
  }
  static std::vector<Polygon2> projected(const Scene& scene,
                                         const std::vector<std::uint32_t>& polys,
                                         const Frame& frame) {
    std::vector<Polygon2> out;
    for (std::uint32_t p : polys) {
      Polygon2 outline;
      for (Vec3 v : scene.polygons[p].vertices) {
        outline.points.push_back(frame.project(v));
        outline.heights.push_back(frame.height(v));
      }
      out.push_back(std::move(outline));
    }
    return out;
  }
  static Box2 bounds_of(const std::vector<Polygon2>& polygons) {
    Box2 bounds;
    for (const Polygon2& o : polygons)
      for (const Point2& q : o.points) bounds.extend(q.x(), q.y());
    return bounds;
  }
};

// The faces of the refined triangulation inside the surface, as the
// surface's vertices (corners keep their 3D positions, CGAL's points are
// lifted onto the polygon) and triangles (the pieces of contact
// constraints marked as discontinuities).
void export_faces(const Cdt& cdt, const SurfaceOutline& outline, const Scene& scene,
                  const std::vector<std::uint32_t>& polys,
                  const std::vector<std::array<Point2, 2>>& taken, const BoxGrid2& contact_grid,
                  MeshedSurface& out) {
  const Frame& frame = outline.frame;
  std::map<std::pair<double, double>, Vec3> corners;
  for (std::uint32_t p : polys)
    for (Vec3 v : scene.polygons[p].vertices) {
      const Point2 q = frame.project(v);
      corners.emplace(std::pair{q.x(), q.y()}, v);
    }
  std::map<Cdt::Vertex_handle, std::uint32_t> vertex_ids;
  auto vertex_of = [&](Cdt::Vertex_handle vh) {
    auto it = vertex_ids.find(vh);
    if (it != vertex_ids.end()) return it->second;
    const Point2& q = vh->point();
    // Input corners keep their exact 3D position; points CGAL added are
    // lifted from the grid onto the polygon.
    auto corner = corners.find({q.x(), q.y()});
    const auto id = static_cast<std::uint32_t>(out.vertices.size());
    out.vertices.push_back(
        corner != corners.end() ? corner->second : frame.lift(q.x(), q.y(), outline.height_at(q)));
    vertex_ids.emplace(vh, id);
    return id;
  };
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    if (!f->is_in_domain()) continue;
    const std::uint32_t a = vertex_of(f->vertex(0)), b = vertex_of(f->vertex(1)),
                        c = vertex_of(f->vertex(2));
    // A face CGAL left flat (collinear corners, as office2.mgf's slivers
    // give) has no normal: a patch of it would put NaN into the solve.
    const Vec3 pa = out.vertices[a], pb = out.vertices[b], pc = out.vertices[c];
    if (!(length(cross(pb - pa, pc - pa)) > 0)) continue;
    // Edge a-b is CGAL's edge 2 (opposite vertex 2), b-c edge 0, c-a edge 1:
    // the pieces of contact constraints are the patch's discontinuities.
    std::uint8_t discontinuities = 0;
    for (int k = 0; k < 3; ++k) {
      const int edge = (k + 2) % 3;
      if (f->is_constrained(edge) &&
          on_contact(f->vertex(k)->point(), f->vertex((k + 1) % 3)->point(), taken, contact_grid))
        discontinuities |= static_cast<std::uint8_t>(1 << k);
    }
    out.triangles.push_back({{a, b, c}, discontinuities, out.vertices.size()});
    out.min_angle = std::min(out.min_angle, triangle_min_angle_degrees(pa, pb, pc));
  }
}

MeshedSurface mesh_surface(const Scene& scene, const std::vector<std::uint32_t>& polys,
                           const std::vector<std::array<Vec3, 2>>& contacts,
                           std::uint32_t surface_id, const MeshOptions& options, double max_edge) {
  const Polygon& first = scene.polygons[polys.front()];
  MeshedSurface out;
  out.name = first.group.empty() ? scene.materials[first.material].name : first.group;
  const SurfaceOutline outline(scene, polys);
  const Frame& frame = outline.frame;
  const Box2& bounds = outline.bounds;
  auto inside_surface = [&](double x, double y) { return outline.inside(x, y); };

  // The thread's arena, or a fresh one should this thread's be in use
  // (a surface meshed inside another's task).
  detail::MonotonicArena& reused = detail::MonotonicArena::of_this_thread();
  std::optional<detail::MonotonicArena> fresh;
  if (detail::MonotonicArena::current() == &reused) fresh.emplace();
  detail::MonotonicArena& arena = fresh ? *fresh : reused;
  arena.reset();
  const detail::ArenaScope arena_scope(arena);
  Cdt cdt;
  for (const Polygon2& o : outline.polygons)
    for (const Point2& q : o.points) cdt.insert(q);
  for (const auto& [a, b] : outline.boundary) cdt.insert_constraint(a, b);
  std::vector<std::array<Point2, 2>> candidates;
  for (const auto& [a, b] : contacts) candidates.push_back({frame.project(a), frame.project(b)});
  // Rounded to float like the size criterion below (a scaled scene must
  // take the same contacts).
  const double spacing = static_cast<float>(
      (options.contact_spacing > 0 ? options.contact_spacing : max_edge / 8) / frame.unit);
  const std::vector<std::array<Point2, 2>> taken =
      usable_contacts(candidates, outline.boundary, inside_surface, spacing, bounds);
  // Each contact listed where a point on it (to on_contact's tolerance) may lie.
  BoxGrid2 contact_grid(bounds, taken.size());
  for (std::uint32_t k = 0; k < taken.size(); ++k) {
    const auto& [a, b] = taken[k];
    const double length = std::hypot(b.x() - a.x(), b.y() - a.y());
    contact_grid.insert(segment_box(a, b, 1e-6 * length + 1), k);
  }
  for (const auto& [p, q] : taken) {
    cdt.insert_constraint(p, q);
    ++out.contact_edges;
  }
  // Seeds mark the regions CGAL must leave alone: every face of the
  // outline's triangulation outside all polygons (holes, concavities).
  std::vector<Point2> seeds;
  // A face may cross an edge that two polygons share (not a constraint),
  // and its centroid lie on it, where the half-open point-in-polygon test
  // gives no polygon (a rectangle's two halves, read across the other
  // diagonal): the face is outside only when its centroid and the points
  // halfway from it to each corner are all outside.
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    const Point2 &p0 = f->vertex(0)->point(), &p1 = f->vertex(1)->point(),
                 &p2 = f->vertex(2)->point();
    const Point2 c = CGAL::centroid(p0, p1, p2);
    const std::array<Point2, 4> probes{c, CGAL::midpoint(c, p0), CGAL::midpoint(c, p1),
                                       CGAL::midpoint(c, p2)};
    if (std::none_of(probes.begin(), probes.end(),
                     [&](const Point2& q) { return inside_surface(q.x(), q.y()); }))
      seeds.push_back(c);
  }
  LocalSizeCriteria criteria(
      options.shape_bound,
      static_cast<double>(static_cast<float>(options.shape_min_edge / frame.unit)),
      [&](double x, double y) {
        double size = max_edge;
        if (options.size_field) {
          const double local = options.size_field(frame.lift(x, y, 0), surface_id);
          if (local > 0) size = std::min(size, local);
        }
        // Rounded to float: a scaled copy of the scene computes this ratio with
        // a different last bit, and CGAL's size test must not see that.
        return static_cast<double>(static_cast<float>(size / frame.unit));
      });
  // Step by step with a budget: Ruppert refinement need not terminate for
  // input angles under 60 degrees or near-coincident constraints, and a
  // runaway surface must not eat the machine's memory.
  double outline_area = 0;
  std::size_t outline_points = 2 * taken.size();
  for (std::uint32_t p : polys) {
    outline_area += polygon_area(scene.polygons[p].vertices);
    outline_points += scene.polygons[p].vertices.size();
  }
  const double finest =
      options.size_field
          ? std::min(max_edge, options.min_size > 0 ? options.min_size : max_edge / 64)
          : max_edge;
  // A budget that grows with the outline's points, not a fixed one per
  // surface: small surfaces with nearly touching edges spent all of a
  // fixed 20,000 points (graz.mgf: 11 keyboard surfaces, the largest with
  // 29,310 patches; most of the scene's 348,000 top elements).
  const std::size_t budget =
      std::min<std::size_t>(20000, 256 + 32 * outline_points) +
      static_cast<std::size_t>(std::min(5e7, 8 * outline_area / (finest * finest)));
  CGAL::Delaunay_mesher_2<Cdt, LocalSizeCriteria> mesher(cdt, criteria);
  mesher.set_seeds(seeds.begin(), seeds.end(), false);
  mesher.init();
  while (!mesher.is_refinement_done() && cdt.number_of_vertices() < budget)
    if (!mesher.step_by_step_refine_mesh()) break;
  if (!mesher.is_refinement_done())
    out.warning =
        "surface '" + out.name + "': refinement stopped at " +
        std::to_string(cdt.number_of_vertices()) +
        " points (sharp or nearly touching input edges); its angles may be below the bound";

  export_faces(cdt, outline, scene, polys, taken, contact_grid, out);
  return out;
}

// Adds a meshed surface's vertices and patches to the mesh in the order a
// serial run made them: a patch that OpenMesh cannot add to the manifold
// gets copies of its corners (PatchMesh::add_patch), which shifts the ids
// of every vertex made after it.
void add_surface(PatchMesh& mesh, const MeshedSurface& surface, const PatchAttributes& attributes) {
  std::vector<VertexId> ids;
  ids.reserve(surface.vertices.size());
  auto add_vertices = [&](std::size_t upto) {
    while (ids.size() < upto) ids.push_back(mesh.add_vertex(surface.vertices[ids.size()]));
  };
  for (const auto& t : surface.triangles) {
    add_vertices(t.vertices_before);
    mesh.add_patch(ids[t.corners[0]], ids[t.corners[1]], ids[t.corners[2]], attributes,
                   t.discontinuities);
  }
  add_vertices(surface.vertices.size());
}

}  // namespace

namespace {

// The scene's surfaces, each meshed on its own (mesh_surface), in surface
// order, with their materials; the stats but the counts of the mesh.
struct SceneSurfaces {
  std::vector<MeshedSurface> meshed;
  std::vector<PatchAttributes> attributes;  // per surface
  std::vector<std::string> names;
};

SceneSurfaces mesh_surfaces(const Scene& scene, const MeshOptions& options, MeshStats* stats) {
  const double max_edge = options.max_edge > 0 ? options.max_edge : default_max_edge(scene);
  if (options.max_patches > 0) {
    const double least = least_patch_count(scene, max_edge);
    if (least > static_cast<double>(options.max_patches)) {
      char message[200];
      std::snprintf(message, sizeof message,
                    "a longest edge of %.4g makes at least %.3g patches of this scene; at most "
                    "%zu are allowed (a larger --max-edge)",
                    max_edge, least, options.max_patches);
      throw InputError("--max-edge", message);
    }
  }
  const std::vector<std::uint32_t> surface_of = [&] {
    const parallel::TraceSpan step("surfaces grouped");
    return group_surfaces(scene);
  }();
  const std::uint32_t surface_count =
      surface_of.empty() ? 0 : *std::max_element(surface_of.begin(), surface_of.end()) + 1;
  std::vector<std::vector<std::uint32_t>> members(surface_count);
  for (std::uint32_t i = 0; i < surface_of.size(); ++i) members[surface_of[i]].push_back(i);

  const auto contacts = [&] {
    const parallel::TraceSpan step("contact edges");
    return options.contact_edges ? contact_segments(scene, surface_of, surface_count)
                                 : std::vector<std::vector<std::array<Vec3, 2>>>(surface_count);
  }();

  // Surfaces are independent triangulations, meshed in parallel (each in
  // its own arena, so CGAL's address-ordered maps see the same order on any
  // thread): the mesh is the serial one.
  SceneSurfaces out{.meshed = std::vector<MeshedSurface>(surface_count)};
  std::vector<std::exception_ptr> failures(surface_count);
  const parallel::TraceSpan step("surfaces meshed");
  parallel::for_each_index(surface_count, 1, [&](std::size_t s) {
    try {
      out.meshed[s] = mesh_surface(scene, members[s], contacts[s], static_cast<std::uint32_t>(s),
                                   options, max_edge);
    } catch (...) {
      failures[s] = std::current_exception();  // no exception crosses a task
    }
  });
  double min_angle = 180.0;
  std::size_t contact_edges = 0;
  for (std::uint32_t s = 0; s < surface_count; ++s) {
    if (failures[s]) std::rethrow_exception(failures[s]);
    const Material& material = scene.materials[scene.polygons[members[s].front()].material];
    out.attributes.push_back({s, material.reflectance, material.emission});
    out.names.push_back(std::move(out.meshed[s].name));
    min_angle = std::min(min_angle, out.meshed[s].min_angle);
    contact_edges += out.meshed[s].contact_edges;
    if (stats && !out.meshed[s].warning.empty()) stats->warnings.push_back(out.meshed[s].warning);
  }
  if (stats) {
    stats->surfaces = surface_count;
    stats->max_edge = max_edge;
    stats->min_angle_degrees = min_angle;
    stats->contact_edges = contact_edges;
  }
  return out;
}

}  // namespace

PatchMesh mesh_scene(const Scene& scene, const MeshOptions& options, MeshStats* stats) {
  SceneSurfaces surfaces = mesh_surfaces(scene, options, stats);
  const parallel::TraceSpan step("surfaces added in order");
  PatchMesh mesh;
  for (std::size_t s = 0; s < surfaces.meshed.size(); ++s) {
    add_surface(mesh, surfaces.meshed[s], surfaces.attributes[s]);
    surfaces.meshed[s] = {};
  }
  mesh.surface_names = std::move(surfaces.names);
  if (stats) {
    stats->patches = mesh.patch_count();
    stats->vertices = mesh.vertex_count();
  }
  return mesh;
}

PatchSoup mesh_scene_soup(const Scene& scene, const MeshOptions& options, MeshStats* stats) {
  SceneSurfaces surfaces = mesh_surfaces(scene, options, stats);
  // Each surface's vertices and patches at its offsets, surfaces in
  // parallel (the arrays' pages first touched there): mesh_scene's
  // patches and corners, without OpenMesh's half-edges, whose faces are
  // added on one thread (office3.mgf: 106-110 ms of its serial time).
  const parallel::TraceSpan step("surfaces joined");
  const std::size_t count = surfaces.meshed.size();
  std::vector<std::size_t> vertex_at(count + 1, 0), patch_at(count + 1, 0);
  for (std::size_t s = 0; s < count; ++s) {
    vertex_at[s + 1] = vertex_at[s] + surfaces.meshed[s].vertices.size();
    patch_at[s + 1] = patch_at[s] + surfaces.meshed[s].triangles.size();
  }
  PatchSoup soup;
  soup.resize(vertex_at[count], patch_at[count]);
  parallel::for_each_index(count, 1, [&](std::size_t s) {
    MeshedSurface& m = surfaces.meshed[s];
    const auto first = static_cast<std::uint32_t>(vertex_at[s]);
    for (std::size_t v = 0; v < m.vertices.size(); ++v)
      soup.set_vertex({first + static_cast<std::uint32_t>(v)}, m.vertices[v]);
    for (std::size_t t = 0; t < m.triangles.size(); ++t) {
      const auto& c = m.triangles[t].corners;
      soup.set_patch({static_cast<std::uint32_t>(patch_at[s] + t)},
                     {VertexId{first + c[0]}, VertexId{first + c[1]}, VertexId{first + c[2]}},
                     surfaces.attributes[s], m.triangles[t].discontinuities);
    }
    m = {};
  });
  soup.surface_names = std::move(surfaces.names);
  if (stats) {
    stats->patches = soup.patch_count();
    stats->vertices = soup.vertex_count();
  }
  return soup;
}

}  // namespace rad::mesh
