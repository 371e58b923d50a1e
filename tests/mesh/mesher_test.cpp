#include "mesh/mesher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>

#include "mesh/cornell.h"
#include "mesh/input_error.h"
#include "mesh/surfaces.h"
#include "parallel/threading.h"
#include "support/test_scenes.h"

namespace rad::mesh {
namespace {

double total_area(const PatchMesh& m, int surface = -1) {
  double a = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p)
    if (surface < 0 || m.surface({p}) == static_cast<std::uint32_t>(surface)) a += m.area({p});
  return a;
}

double min_angle(const std::array<Vec3, 3>& t) {
  double best = 180;
  for (int k = 0; k < 3; ++k) {
    const Vec3 u = normalize(t[(k + 1) % 3] - t[k]), v = normalize(t[(k + 2) % 3] - t[k]);
    best = std::min(best, std::acos(std::clamp(dot(u, v), -1.0, 1.0)) * 180 / std::numbers::pi);
  }
  return best;
}

TEST(Mesher, PatchAreasSumToPolygonAreas) {
  const Scene scene = cornell_box();
  const PatchMesh m = mesh_scene(scene, {.max_edge = 40});
  const std::vector<std::uint32_t> surface = polygon_surfaces(scene);
  std::map<std::uint32_t, double> expected;
  for (std::size_t i = 0; i < scene.polygons.size(); ++i)
    expected[surface[i]] += polygon_area(scene.polygons[i].vertices);
  // Planar polygons: exact up to the mesher's 2^-29 grid; the published left
  // wall is non-planar, and its curved (mean-value) surface is 3e-6 larger
  // than its projection.
  for (const auto& [s, area] : expected) {
    const double tolerance = m.surface_names[s] == "left" ? 1e-5 : 1e-8;
    EXPECT_NEAR(total_area(m, static_cast<int>(s)), area, tolerance * area) << m.surface_names[s];
  }
}

// Floor patches crossed inside by a block's bottom edge (the edge passes
// through the patch's interior, not along its sides).
std::size_t patches_straddling_the_footprints(const Scene& scene, const PatchMesh& m) {
  std::vector<std::array<Vec3, 2>> footprint;
  for (const Polygon& p : scene.polygons) {
    if (p.group.find("block") == std::string::npos) continue;
    for (std::size_t k = 0; k < p.vertices.size(); ++k) {
      const Vec3 a = p.vertices[k], b = p.vertices[(k + 1) % p.vertices.size()];
      if (a.y == 0 && b.y == 0) footprint.push_back({a, b});
    }
  }
  EXPECT_EQ(footprint.size(), 8u);  // four sides of each block
  std::size_t straddling = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    if (m.surface_names[m.surface({p})] != "floor") continue;
    const auto t = m.triangle({p});
    for (const auto& [a, b] : footprint) {
      // Signed distances of the corners from the edge's line (in x, z),
      // and where the line crosses the triangle, as a parameter along a-b.
      const double dx = b.x - a.x, dz = b.z - a.z, len = std::hypot(dx, dz);
      std::array<double, 3> side;
      for (int k = 0; k < 3; ++k) side[k] = (dx * (t[k].z - a.z) - dz * (t[k].x - a.x)) / len;
      double lo = INFINITY, hi = -INFINITY;
      for (int k = 0; k < 3; ++k) {
        const int j = (k + 1) % 3;
        if ((side[k] > 1e-6 && side[j] < -1e-6) || (side[k] < -1e-6 && side[j] > 1e-6)) {
          const Vec3 x = t[k] + (t[j] - t[k]) * (side[k] / (side[k] - side[j]));
          const double along = ((x.x - a.x) * dx + (x.z - a.z) * dz) / (len * len);
          lo = std::min(lo, along);
          hi = std::max(hi, along);
        }
      }
      if (hi > 1e-6 && lo < 1 - 1e-6 && hi > lo) {
        ++straddling;
        break;
      }
    }
  }
  return straddling;
}

// Where a block stands on the floor the floor is meshed along its
// footprint: no patch averages the lit floor with the dark one under the
// block. Without the contact edges many do (the test sees them).
TEST(Mesher, FloorIsMeshedAlongTheBlocksFootprints) {
  const Scene scene = cornell_box();
  MeshStats with, without;
  const PatchMesh meshed = mesh_scene(scene, {.max_edge = 40}, &with);
  const PatchMesh plain = mesh_scene(scene, {.max_edge = 40, .contact_edges = false}, &without);
  EXPECT_EQ(patches_straddling_the_footprints(scene, meshed), 0u);
  EXPECT_GT(patches_straddling_the_footprints(scene, plain), 8u);
  EXPECT_GE(with.contact_edges, 8u);
  EXPECT_EQ(without.contact_edges, 0u);
  // The surfaces keep their area: the footprints are constraints, not holes.
  EXPECT_NEAR(total_area(meshed), total_area(plain), 1e-6 * total_area(plain));
}

// A lamp hung 1 cm under a ceiling (a twentieth of its size) covers a
// pocket of the ceiling whose light is orders brighter than the rest: its
// outline is meshed into the ceiling like a contact's, though it does not
// touch. A panel 0.5 m under it is a shadow, not a pocket, and its outline
// is left to the refinement.
TEST(Mesher, AnOutlineHungJustUnderASurfaceIsMeshedIntoIt) {
  Scene scene;
  const auto white = test::add_material(scene, {{0.7, 0.7, 0.7}}, {});
  const auto lamp = test::add_material(scene, {{0.5, 0.5, 0.5}}, {{10, 10, 10}}, "lamp");
  // All facing down (counter-clockwise seen from below).
  auto square = [&](double x0, double x1, double z, std::uint32_t m, const std::string& name) {
    test::add_polygon(scene, {{x0, x0, z}, {x0, x1, z}, {x1, x1, z}, {x1, x0, z}}, m, name);
  };
  square(0, 6, 4, white, "ceiling");
  square(2.5, 3.5, 3.99, lamp, "lamp");
  square(4, 5, 3.5, white, "panel");
  MeshStats stats;
  const PatchMesh m = mesh_scene(scene, {.max_edge = 2}, &stats);
  // Ceiling patches with corners strictly inside and strictly outside the
  // square [x0, x1]^2 (in x, y).
  auto straddling = [&](double x0, double x1) {
    std::size_t n = 0;
    for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
      if (m.surface_names[m.surface({p})] != "ceiling") continue;
      bool in = false, out = false;
      for (const Vec3& v : m.triangle({p})) {
        const double margin = std::min({v.x - x0, x1 - v.x, v.y - x0, x1 - v.y});
        in = in || margin > 1e-6;
        out = out || margin < -1e-6;
      }
      n += in && out ? 1 : 0;
    }
    return n;
  };
  std::printf(
      "[ measured ] %zu contact edges; ceiling patches across the lamp %zu, the panel %zu\n",
      stats.contact_edges, straddling(2.5, 3.5), straddling(4, 5));
  EXPECT_EQ(stats.contact_edges, 4u);
  EXPECT_EQ(straddling(2.5, 3.5), 0u);
  EXPECT_GT(straddling(4, 5), 0u);
}

// The footprints' and the lamp's outline pieces are the patches' marked
// discontinuities, and nothing else is: every marked edge lies on a
// footprint (floor) or the lamp's outline (ceiling), and the marked floor
// edges add up to the footprints' perimeter (the blocks' bottom edges
// fall wholly inside the floor).
TEST(Mesher, ContactEdgesAreMarkedAsDiscontinuities) {
  const Scene scene = cornell_box();
  MeshStats stats;
  const PatchMesh m = mesh_scene(scene, {.max_edge = 40}, &stats);
  std::vector<std::array<Vec3, 2>> outline;  // footprints (y = 0) and the lamp (y = 548.7)
  double footprint_length = 0;
  for (const Polygon& p : scene.polygons) {
    const bool block = p.group.find("block") != std::string::npos, lamp = p.group == "light";
    for (std::size_t k = 0; k < p.vertices.size() && (block || lamp); ++k) {
      const Vec3 a = p.vertices[k], b = p.vertices[(k + 1) % p.vertices.size()];
      if (lamp || (a.y == 0 && b.y == 0)) outline.push_back({a, b});
      if (block && a.y == 0 && b.y == 0) footprint_length += length(b - a);
    }
  }
  auto on_outline = [&](Vec3 x) {
    for (const auto& [a, b] : outline) {
      const Vec3 d = b - a;
      const double t = std::clamp(dot(x - a, d) / dot(d, d), 0.0, 1.0);
      const Vec3 q = a + d * t;
      if (std::hypot(x.x - q.x, x.z - q.z) < 1e-6) return true;
    }
    return false;
  };
  double marked_floor = 0;
  std::size_t marked = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const auto c = m.corners({p});
    for (int k = 0; k < 3; ++k) {
      if (!((m.discontinuities({p}) >> k) & 1)) continue;
      ++marked;
      const Vec3 a = m.position(c[k]), b = m.position(c[(k + 1) % 3]);
      EXPECT_TRUE(on_outline(a) && on_outline(b) && on_outline((a + b) * 0.5));
      if (m.surface_names[m.surface({p})] == "floor") marked_floor += length(b - a);
    }
  }
  EXPECT_GT(marked, 0u);
  // Each contact piece is marked by the patch on either side.
  EXPECT_NEAR(marked_floor, 2 * footprint_length, 1e-6 * footprint_length);
}

// A square of four triangles around its centre, one spoke (centre to a
// corner) marked: the corner, on the square's outline, gets one vertex per
// side; the centre, whose ring one cut cannot divide, stays one.
TEST(Mesher, SplitAtDiscontinuitiesKeepsTheRingsACutDoesNotDivide) {
  PatchMesh m;
  const VertexId a = m.add_vertex({0, 0, 0}), b = m.add_vertex({1, 0, 0}),
                 c = m.add_vertex({1, 1, 0}), d = m.add_vertex({0, 1, 0}),
                 o = m.add_vertex({0.5, 0.5, 0});
  const PatchAttributes attributes{0, {{0.5, 0.5, 0.5}}, {}};
  m.add_patch(a, b, o, attributes, 0b100);  // edge o-a marked
  m.add_patch(b, c, o, attributes);
  m.add_patch(c, d, o, attributes);
  m.add_patch(d, a, o, attributes, 0b010);  // edge a-o marked
  for (std::uint32_t p = 0; p < 4; ++p) m.set_radiosity({p}, {{1.0 + p, 0, 0}});
  const PatchMesh split = split_at_discontinuities(m);
  EXPECT_EQ(split.patch_count(), 4u);
  EXPECT_EQ(split.vertex_count(), 6u);  // a twice
  for (std::uint32_t p = 0; p < 4; ++p) {
    EXPECT_EQ(split.radiosity({p})[0], 1.0 + p);
    EXPECT_EQ(split.discontinuities({p}), m.discontinuities({p}));
  }
  // The two patches on either side of the cut no longer share a.
  const auto first = split.corners({0}), last = split.corners({3});
  std::set<std::uint32_t> shared;
  for (VertexId v : first)
    for (VertexId w : last)
      if (v == w) shared.insert(v.index);
  EXPECT_EQ(shared.size(), 1u);  // only the centre
  // Marking all four spokes divides the centre too: four copies of it.
  PatchMesh star;
  for (int k = 0; k < 5; ++k) star.add_vertex(m.position({static_cast<std::uint32_t>(k)}));
  for (int k = 0; k < 4; ++k)
    star.add_patch({static_cast<std::uint32_t>(k)}, {static_cast<std::uint32_t>((k + 1) % 4)}, {4},
                   attributes, 0b110);
  EXPECT_EQ(split_at_discontinuities(star).vertex_count(), 4u * 2 + 4u);
}

// Where the discontinuity edges turn at a vertex (a block's corner on the
// floor) every patch gets its own copy of it; where they go straight
// through, one copy per side.
TEST(Mesher, SplitAtDiscontinuitiesGivesEveryPatchItsOwnCornerOfAnOutline) {
  // Four patches (k, k + 1, o) around the centre o; in each one's bits,
  // 2 marks (k + 1)-o and 4 marks o-k. The centre's copies after the split:
  auto copies_of_centre = [](std::array<std::uint8_t, 4> bits) {
    PatchMesh m;
    for (Vec3 x : {Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{1, 1, 0}, Vec3{0, 1, 0}, Vec3{0.5, 0.5, 0}})
      m.add_vertex(x);
    const PatchAttributes attributes{0, {{0.5, 0.5, 0.5}}, {}};
    for (std::uint32_t k = 0; k < 4; ++k) m.add_patch({k}, {(k + 1) % 4}, {4}, attributes, bits[k]);
    const PatchMesh split = split_at_discontinuities(m);
    std::set<std::uint32_t> centre;
    for (std::uint32_t p = 0; p < split.patch_count(); ++p)
      centre.insert(split.corners({p})[2].index);
    return centre.size();
  };
  // Spokes o-0 and o-1 cut, at a right angle: every patch its own copy.
  EXPECT_EQ(copies_of_centre({0b110, 0, 0, 0b010}), 4u);
  // Spokes o-0 and o-2: one straight cut, two sides.
  EXPECT_EQ(copies_of_centre({0b100, 0b010, 0b100, 0b010}), 2u);
}

// Boxes standing on a floor whose footprints cross each other and the
// floor's edge: constraints that cross would make CGAL construct their
// intersection inexactly (cube.mgf crashed in it), so a side that crosses
// a side taken before or the floor's edge is left out; the floor is meshed
// whole either way.
TEST(Mesher, CrossingFootprintsAreLeftOutAndTheRestTaken) {
  Scene scene;
  const auto m = test::add_material(scene, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(scene, {{0, 0, 0}, {0, 0, 10}, {10, 0, 10}, {10, 0, 0}}, m, "floor");
  auto add_box = [&](double x0, double z0, double x1, double z1, const std::string& name) {
    const std::array<std::array<double, 2>, 4> c = {{{x0, z0}, {x1, z0}, {x1, z1}, {x0, z1}}};
    for (int k = 0; k < 4; ++k) {
      const auto a = c[k], b = c[(k + 1) % 4];
      test::add_polygon(scene, {{a[0], 0, a[1]}, {b[0], 0, b[1]}, {b[0], 1, b[1]}, {a[0], 1, a[1]}},
                        m, name);
    }
  };
  add_box(2, 2, 4, 4, "alone");
  add_box(6, 5, 8, 8, "crossed");
  add_box(7, 6, 9, 9, "crossing");  // overlaps "crossed"
  add_box(9, 1, 11, 3, "outside");  // over the floor's edge
  MeshStats stats;
  const PatchMesh meshed = mesh_scene(scene, {.max_edge = 1}, &stats);
  const PatchMesh plain = mesh_scene(scene, {.max_edge = 1, .contact_edges = false});
  // "alone" gives 4, "crossed" (first) 4, "crossing" the 2 sides that
  // cross nothing taken before, "outside" its one side inside the floor.
  EXPECT_EQ(stats.contact_edges, 11u);
  EXPECT_NEAR(total_area(meshed, 0), 100.0, 1e-6);
  EXPECT_NEAR(total_area(plain, 0), 100.0, 1e-6);
  std::printf("[ measured ] %zu contact edges taken\n", stats.contact_edges);
}

TEST(Mesher, RespectsMaxEdgeAndAngleBound) {
  MeshStats stats;
  const PatchMesh m = mesh_scene(cornell_box(), {.max_edge = 50}, &stats);
  EXPECT_GT(m.patch_count(), 500u);
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const auto t = m.triangle({p});
    for (int k = 0; k < 3; ++k) EXPECT_LE(length(t[k] - t[(k + 1) % 3]), 50 * (1 + 1e-9));
    // CGAL's bound B = 0.125 <=> 20.7 degrees; the Cornell box has no input
    // corner sharper than that.
    EXPECT_GE(min_angle(t), 20.6) << p;
  }
  EXPECT_GE(stats.min_angle_degrees, 20.6);
  EXPECT_EQ(stats.surfaces, 16u);  // 5 walls, 5 + 5 block faces, the light
}

// Under shape_min_edge the angle bound is not enforced: a thin strip (the
// top of a shelf) stays a few triangles, while a large square beside it
// still meets the bound wherever its triangles are longer than that.
TEST(Mesher, AngleBoundOnlyAboveTheShapesSmallestEdge) {
  Scene s;
  s.source = "strip";
  const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(s, {{0, 0, 0}, {2, 0, 0}, {2, 0.01, 0}, {0, 0.01, 0}}, m0);  // 200:1
  test::add_polygon(s, {{0, 1, 1}, {1, 1, 1}, {1, 2, 1}, {0, 2, 1}}, m0);
  validate_scene(s);
  auto strip_patches = [](const PatchMesh& m) {
    std::size_t n = 0;
    for (std::uint32_t p = 0; p < m.patch_count(); ++p) n += m.triangle({p})[0].z < 0.5 ? 1 : 0;
    return n;
  };
  const PatchMesh bounded = mesh_scene(s, {.max_edge = 4, .contact_edges = false});
  const double shape_min = 0.25;
  const PatchMesh relaxed =
      mesh_scene(s, {.max_edge = 4, .shape_min_edge = shape_min, .contact_edges = false});
  std::printf("[ measured ] strip: %zu patches with the angle bound everywhere, %zu above %.2f\n",
              strip_patches(bounded), strip_patches(relaxed), shape_min);
  // With the bound everywhere, triangles of at least 20.7 degrees tile a
  // 2 x 0.01 strip with about a hundred of them; above a quarter, the
  // strip's own longest edge (2) is refined to under a quarter: 16-ish.
  EXPECT_GT(strip_patches(bounded), 100u);
  EXPECT_LT(strip_patches(relaxed), 40u);
  for (std::uint32_t p = 0; p < relaxed.patch_count(); ++p) {
    const auto t = relaxed.triangle({p});
    double longest = 0;
    for (int k = 0; k < 3; ++k) longest = std::max(longest, length(t[k] - t[(k + 1) % 3]));
    if (longest >= shape_min * (1 + 1e-6)) {
      EXPECT_GE(min_angle(t), 20.6) << p;
    }
  }
  EXPECT_NEAR(total_area(relaxed), 2 * 0.01 + 1, 1e-9);
}

TEST(Mesher, NormalsFaceTheFrontSide) {
  const PatchMesh m = mesh_scene(cornell_box(), {.max_edge = 100});
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const std::string& name = m.surface_names[m.surface({p})];
    if (name == "floor") {
      EXPECT_GT(m.normal({p}).y, 0.999);
    }
    if (name == "light") {
      EXPECT_LT(m.normal({p}).y, -0.999);
    }
  }
}

// Two coplanar squares of one material sharing an edge form one surface:
// their mesh shares vertices along the edge, so the only boundary edges are
// those of the outer outline, and no vertex lies inside another edge.
TEST(Mesher, ConformingAcrossSharedEdge) {
  Scene s;
  s.source = "two_squares";
  const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, m0);
  test::add_polygon(s, {{1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}}, m0);
  const PatchMesh m = mesh_scene(s, {.max_edge = 0.13});
  EXPECT_EQ(m.surface_count(), 1u);
  double boundary_length = 0;
  std::size_t interior_edges_on_seam = 0;
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edge_faces;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const auto c = m.corners({p});
    for (int k = 0; k < 3; ++k) {
      auto a = c[k].index, b = c[(k + 1) % 3].index;
      edge_faces[{std::min(a, b), std::max(a, b)}]++;
    }
  }
  for (const auto& [e, faces] : edge_faces) {
    EXPECT_LE(faces, 2);
    const Vec3 a = m.position({e.first}), b = m.position({e.second});
    if (faces == 1) boundary_length += length(b - a);
    // Points added on the seam lie on it to the mesher's grid (2^-30 of the extent).
    if (faces == 2 && std::fabs(a.x - 1) < 1e-8 && std::fabs(b.x - 1) < 1e-8)
      ++interior_edges_on_seam;
  }
  EXPECT_NEAR(boundary_length, 6.0, 1e-9);  // the 2 x 1 outline, not the seam
  // The seam is inside the surface and constrains nothing: the two squares
  // mesh exactly as one hexagon with the same six corners (a triangulated
  // floor's diagonal must not steer its mesh, nor block its contact edges).
  Scene one;
  one.source = "one_rectangle";
  test::add_polygon(one, {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {0, 1, 0}},
                    test::add_material(one, {{0.5, 0.5, 0.5}}, {}));
  const PatchMesh single = mesh_scene(one, {.max_edge = 0.13});
  ASSERT_EQ(single.patch_count(), m.patch_count());
  std::size_t seam_edges_single = 0;
  for (std::uint32_t p = 0; p < single.patch_count(); ++p) {
    const auto c = single.corners({p});
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = single.position(c[k]), b = single.position(c[(k + 1) % 3]);
      if (std::fabs(a.x - 1) < 1e-8 && std::fabs(b.x - 1) < 1e-8) ++seam_edges_single;
    }
  }
  EXPECT_EQ(2 * interior_edges_on_seam, seam_edges_single);
  auto sorted_points = [](const PatchMesh& mesh) {
    std::vector<std::array<double, 2>> points;
    for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v)
      points.push_back({mesh.position({v}).x, mesh.position({v}).y});
    std::sort(points.begin(), points.end());
    return points;
  };
  const auto a = sorted_points(m), b = sorted_points(single);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i][0], b[i][0], 1e-8);
    EXPECT_NEAR(a[i][1], b[i][1], 1e-8);
  }
}

// Surfaces are meshed in parallel and added in order: the same mesh, ids
// included, on any number of threads (the Cornell box with its contact
// edges, fine enough that every surface is a task of its own).
// The same ids, positions, corners, discontinuities and surfaces.
void expect_same_mesh(const PatchMesh& one, const PatchMesh& other, int threads) {
  ASSERT_EQ(other.patch_count(), one.patch_count()) << threads;
  ASSERT_EQ(other.vertex_count(), one.vertex_count()) << threads;
  for (std::uint32_t v = 0; v < one.vertex_count(); ++v) {
    const Vec3 a = one.position({v}), b = other.position({v});
    ASSERT_TRUE(a.x == b.x && a.y == b.y && a.z == b.z) << threads << " threads, vertex " << v;
  }
  for (std::uint32_t p = 0; p < one.patch_count(); ++p) {
    ASSERT_TRUE(one.corners({p}) == other.corners({p})) << threads << " threads, patch " << p;
    ASSERT_EQ(one.discontinuities({p}), other.discontinuities({p}));
    ASSERT_EQ(one.surface({p}), other.surface({p}));
  }
  EXPECT_EQ(one.surface_names, other.surface_names);
}

TEST(Mesher, TheSameMeshOnAnyThreadCount) {
  const Scene scene = cornell_box();
  auto mesh_with = [&](int threads) {
    const parallel::ThreadLimit limit(threads);
    MeshStats stats;
    PatchMesh mesh = mesh_scene(scene, {.max_edge = 25}, &stats);
    EXPECT_GT(stats.contact_edges, 0u);
    return mesh;
  };
  const PatchMesh one = mesh_with(1);
  for (const int threads : {2, 16}) expect_same_mesh(one, mesh_with(threads), threads);
}

// Its vertices' rings are grouped in parallel: the copies are made in the
// same order on any thread count.
TEST(Mesher, SplitAtDiscontinuitiesTheSameOnAnyThreadCount) {
  const PatchMesh mesh = mesh_scene(cornell_box(), {.max_edge = 25});
  ASSERT_GT(mesh.vertex_count(), 1024u);  // many chunks of 256
  auto split_with = [&](int threads) {
    const parallel::ThreadLimit limit(threads);
    return split_at_discontinuities(mesh);
  };
  const PatchMesh one = split_with(1);
  EXPECT_GT(one.vertex_count(), mesh.vertex_count());  // the contact edges split
  for (const int threads : {2, 16}) expect_same_mesh(one, split_with(threads), threads);
}

TEST(Mesher, DifferentMaterialsOrPlanesAreSeparateSurfaces) {
  Scene s;
  s.source = "creases";
  const auto a = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  const auto b = test::add_material(s, {{0.2, 0.2, 0.2}}, {});
  test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, a);
  test::add_polygon(s, {{1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}}, b);
  test::add_polygon(s, {{0, 0, 0}, {0, 0, 1}, {1, 0, 1}, {1, 0, 0}}, a);
  const PatchMesh m = mesh_scene(s, {.max_edge = 0.3});
  EXPECT_EQ(m.surface_count(), 3u);
  // No vertex shared between surfaces.
  for (std::uint32_t v = 0; v < m.vertex_count(); ++v) {
    std::set<std::uint32_t> surfaces;
    for (PatchId p : m.patches_around({v})) surfaces.insert(m.surface(p));
    EXPECT_LE(surfaces.size(), 1u);
  }
}

TEST(Mesher, ConcavePolygonIsMeshedInsideOnly) {
  Scene s;
  s.source = "L";
  const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  // An L of area 3.
  test::add_polygon(s, {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}}, m0);
  const PatchMesh m = mesh_scene(s, {.max_edge = 0.2});
  EXPECT_NEAR(total_area(m), 3.0, 1e-9);
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const Vec3 c = m.centroid({p});
    EXPECT_FALSE(c.x > 1 && c.y > 1) << "patch in the notch at " << c.x << "," << c.y;
  }
}

TEST(Mesher, NonPlanarQuadStaysOnItsPolygon) {
  const Scene scene = cornell_box();
  const Polygon& left = scene.polygons[3];  // the published, non-planar red wall
  ASSERT_EQ(left.group, "left");
  const PatchMesh m = mesh_scene(scene, {.max_edge = 30});
  const std::vector<std::uint32_t> surface = polygon_surfaces(scene);
  // Bilinear patch through the four corners: every mesh vertex must lie on
  // the polygon within the published non-planarity (3.2 mm), and the patch
  // areas must sum to the polygon's (projected) area.
  const double area = polygon_area(left.vertices);
  EXPECT_NEAR(total_area(m, static_cast<int>(surface[3])), area, 1e-5 * area);
  const Vec3 n = normalize(newell_vector(left.vertices));
  double lo = 1e9, hi = -1e9;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    if (m.surface({p}) != surface[3]) continue;
    for (Vec3 v : m.triangle({p})) {
      const double h = dot(v - left.vertices[0], n);
      lo = std::min(lo, h);
      hi = std::max(hi, h);
    }
  }
  double corner_lo = 1e9, corner_hi = -1e9;
  for (Vec3 v : left.vertices) {
    corner_lo = std::min(corner_lo, dot(v - left.vertices[0], n));
    corner_hi = std::max(corner_hi, dot(v - left.vertices[0], n));
  }
  EXPECT_GT(corner_hi - corner_lo, 1.0);  // it really is non-planar
  EXPECT_GE(lo, corner_lo - 1e-9);        // mean value interpolation stays within the corners
  EXPECT_LE(hi, corner_hi + 1e-9);
}

// A floor of k x k coplanar quads (a tiled scene) meshes in time about
// linear in k^2: the point-in-surface and contact tests look only at the
// quads near each point (box_grid.h). Before, 14,400 quads took 2.1 s of
// pairwise tests and 1,000,000 hung. 6.25 times the quads may take at
// most 15 times as long (quadratic would be 39; the old code took 6.8
// times as long for 4 times the quads at this size), and the area is kept.
TEST(Mesher, ManyCoplanarQuadsMeshInAboutLinearTime) {
  auto tiled = [](int k) {
    Scene s;
    s.source = "tiles";
    const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < k; ++j)
        test::add_polygon(s,
                          {{i + 0.0, j + 0.0, 0},
                           {i + 1.0, j + 0.0, 0},
                           {i + 1.0, j + 1.0, 0},
                           {i + 0.0, j + 1.0, 0}},
                          m0);
    return s;
  };
  auto seconds_to_mesh = [&](int k) {
    const Scene s = tiled(k);
    double best = 1e9;
    for (int run = 0; run < 3; ++run) {
      const auto start = std::chrono::steady_clock::now();
      const PatchMesh m = mesh_scene(s, {.max_edge = 1.0});
      best = std::min(
          best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      EXPECT_NEAR(total_area(m), k * k, 1e-9 * k * k);
      EXPECT_EQ(m.surface_count(), 1u);
    }
    return best;
  };
  const double small = seconds_to_mesh(60), large = seconds_to_mesh(150);
  std::printf("[ measured ] %.4f s for 3,600 quads, %.4f s for 22,500: ratio %.1f (linear 6.25)\n",
              small, large, large / small);
  // 6.25 times the quads: measured 8.4-9.4 times the time alone, 15.1 once beside other tests
  // on 2 cores; a quadratic step would make it 39.
  EXPECT_LT(large, 20 * small) << small << " s for 3,600 quads, " << large << " s for 22,500";
}

// Exact copies of a polygon are dropped with one warning (and the copy that
// a two-sided surface makes, facing the other way, is kept).
TEST(Mesher, DuplicatePolygonsAreDroppedWithOneWarning) {
  Scene s;
  s.source = "dups";
  const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
  for (int copy = 0; copy < 1000; ++copy)
    test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, m0);
  test::add_polygon(s, {{1, 1, 0}, {0, 1, 0}, {0, 0, 0}, {1, 0, 0}}, m0);  // rotated: a copy
  test::add_polygon(s, {{0, 1, 0}, {1, 1, 0}, {1, 0, 0}, {0, 0, 0}}, m0);  // the back side
  validate_scene(s);
  ASSERT_EQ(s.polygons.size(), 2u);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("1000 polygons duplicating"), std::string::npos) << s.warnings[0];
  EXPECT_LT(dot(newell_vector(s.polygons[0].vertices), newell_vector(s.polygons[1].vertices)), 0);
}

// A polygon thinner than 1e-6 of its length is dropped with a warning; one
// just above that meshes within its refinement budget.
TEST(Mesher, SliversAreDroppedAndThinPolygonsMeshInBoundedSize) {
  for (const double height : {1e-7, 1e-5}) {
    Scene s;
    s.source = "thin";
    const auto m0 = test::add_material(s, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
    test::add_polygon(s, {{0, 0, 1}, {1, 0, 1}, {0, 1, 1}}, m0);
    test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {0.5, height, 0}}, m0);
    validate_scene(s);
    if (height < 1e-6) {
      EXPECT_EQ(s.polygons.size(), 1u);
      ASSERT_EQ(s.warnings.size(), 1u);
      EXPECT_NE(s.warnings[0].find("too thin"), std::string::npos) << s.warnings[0];
    } else {
      ASSERT_EQ(s.polygons.size(), 2u);
      MeshStats stats;
      const PatchMesh m = mesh_scene(s, {}, &stats);
      EXPECT_LT(m.patch_count(), 50000u);
      EXPECT_NEAR(total_area(m), 0.5 + 0.5 * height, 1e-6);
    }
  }
}

// A --max-edge far too fine for the scene is refused before meshing.
TEST(Mesher, MaxEdgeBeyondThePatchLimitIsRefusedUpFront) {
  const Scene scene = cornell_box();
  EXPECT_GT(least_patch_count(scene, 1.0), 1e6);
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THROW(mesh_scene(scene, {.max_edge = 1.0, .max_patches = 100000}), InputError);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 0.5);
  EXPECT_GT(mesh_scene(scene, {.max_edge = 100.0, .max_patches = 100000}).patch_count(),
            static_cast<std::size_t>(least_patch_count(scene, 100.0)));
}

// Nested coplanar squares, 1 mm apart: each edge lies on every larger one.
Scene nested_squares(int count) {
  Scene nested;
  nested.source = "nested";
  const auto m0 = test::add_material(nested, {{0.5, 0.5, 0.5}}, {});
  for (int i = 0; i < count; ++i) {
    const double r = 1 + 0.001 * i;
    test::add_polygon(nested, {{-r, -r, 0}, {r, -r, 0}, {r, r, 0}, {-r, r, 0}}, m0);
  }
  return nested;
}

// The contact search runs by chunks of polygons in parallel: the same
// segments in the same order on any thread count.
TEST(Mesher, ContactSegmentsTheSameOnAnyThreadCount) {
  const Scene nested = nested_squares(300), cornell = cornell_box();
  for (const Scene* scene : {&nested, &cornell}) {
    const std::vector<std::uint32_t> surface_of = group_surfaces(*scene);
    const auto surfaces = *std::max_element(surface_of.begin(), surface_of.end()) + 1;
    auto contacts_with = [&](int threads) {
      const parallel::ThreadLimit limit(threads);
      return contact_segments(*scene, surface_of, surfaces);
    };
    const auto one = contacts_with(1);
    std::size_t count = 0;
    for (const auto& s : one) count += s.size();
    EXPECT_GT(count, 0u) << scene->source;
    for (const int threads : {2, 16}) {
      const auto other = contacts_with(threads);
      ASSERT_EQ(other.size(), one.size());
      for (std::size_t s = 0; s < one.size(); ++s) {
        ASSERT_EQ(other[s].size(), one[s].size()) << scene->source << ", surface " << s;
        for (std::size_t k = 0; k < one[s].size(); ++k)
          for (int e = 0; e < 2; ++e)
            ASSERT_TRUE(other[s][k][e].x == one[s][k][e].x && other[s][k][e].y == one[s][k][e].y &&
                        other[s][k][e].z == one[s][k][e].z)
                << scene->source << ", " << threads << " threads, surface " << s;
      }
    }
  }
}

// Overlapping coplanar surfaces would make contact candidates
// quadratically (each nested square's edges lie on every larger square,
// and on the few smaller ones within 1e-3 of the diagonal): each edge goes
// onto the 16 largest surfaces it lies on, every polygon's edges included
// (a cap on the total had left the last ones without any: office3.mgf's
// carpet at the walls' feet), and the mesh is made in bounded time.
TEST(Mesher, AnEdgeGoesOntoTheSixteenLargestSurfacesItLiesOn) {
  const Scene nested = nested_squares(300);
  const std::vector<std::uint32_t> surface_of = group_surfaces(nested);
  ASSERT_EQ(*std::max_element(surface_of.begin(), surface_of.end()), 299u);
  const auto segments = contact_segments(nested, surface_of, 300);
  std::size_t total = 0;
  for (std::uint32_t s = 0; s < 300; ++s) {
    total += segments[s].size();
    // The 16 largest are squares 284-299; the smallest of the larger ones
    // an edge of square 284 or above lies on are within a few of it.
    if (s < 280) EXPECT_TRUE(segments[s].empty()) << "square " << s;
  }
  EXPECT_LE(total, 16u * 4 * 300);
  // Every square's edges, the last polygons' too, are on the largest.
  EXPECT_EQ(segments[299].size(), 4u * 299) << "the largest square";
  MeshStats stats;
  const auto start = std::chrono::steady_clock::now();
  const PatchMesh m = mesh_scene(nested_squares(2000), {.max_edge = 1.0}, &stats);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 60);
  EXPECT_EQ(m.surface_count(), 2000u);
}

}  // namespace
}  // namespace rad::mesh
