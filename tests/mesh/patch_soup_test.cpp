// The output rounds' indexed patches (mesh/patch_soup.h): their rings, and
// their way into OpenMesh.
#include "mesh/patch_soup.h"

#include <gtest/gtest.h>

#include <cmath>

#include "parallel/threading.h"

namespace rad::mesh {
namespace {

const PatchAttributes kGrey{0, {{0.5, 0.5, 0.5}}, {}};

TEST(PatchSoup, RingsListEachVertexsPatchesInPatchOrder) {
  // A fan of four around the centre o = 4.
  PatchSoup s;
  for (Vec3 x : {Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{1, 1, 0}, Vec3{0, 1, 0}, Vec3{0.5, 0.5, 0}})
    s.add_vertex(x);
  for (std::uint32_t k = 0; k < 4; ++k) s.add_patch({k}, {(k + 1) % 4}, {4}, kGrey);
  s.index_rings();
  const std::vector<PatchId> centre = s.patches_around({4});
  ASSERT_EQ(centre.size(), 4u);
  for (std::uint32_t k = 0; k < 4; ++k) EXPECT_EQ(centre[k].index, k);
  const std::vector<PatchId> corner = s.patches_around({0});  // patches 0 (k = 0) and 3 (k = 3)
  ASSERT_EQ(corner.size(), 2u);
  EXPECT_EQ(corner[0].index, 0u);
  EXPECT_EQ(corner[1].index, 3u);
}

TEST(PatchSoup, IntoOpenMeshKeepsPatchesAndRadiosity) {
  PatchSoup s;
  const VertexId a = s.add_vertex({0, 0, 0}), b = s.add_vertex({2, 0, 0}),
                 c = s.add_vertex({0, 2, 0}), d = s.add_vertex({2, 2, 0});
  s.add_patch(a, b, c, kGrey, 0b001);
  s.add_patch(b, d, c, {1, {{0.25, 0.5, 0.75}}, {{1, 2, 3}}});
  s.set_radiosity({0}, {{0.1, 0.2, 0.3}});
  s.set_vertex_radiosity(d, {{4, 5, 6}});
  // The emission, until a value is set.
  EXPECT_EQ(s.radiosity({1})[2], 3.0);
  const PatchMesh m = s.to_patch_mesh();
  ASSERT_EQ(m.patch_count(), 2u);
  ASSERT_EQ(m.vertex_count(), 4u);
  EXPECT_EQ(m.radiosity({0})[1], 0.2);
  EXPECT_EQ(m.radiosity({1})[0], 1.0);
  EXPECT_EQ(m.surface({1}), 1u);
  EXPECT_EQ(m.reflectance({1})[2], 0.75);
  EXPECT_EQ(m.discontinuities({0}), 0b001);
  EXPECT_EQ(m.vertex_radiosity(d)[1], 5.0);
  EXPECT_DOUBLE_EQ(m.area({0}), 2.0);
  // And back: the same corners.
  const PatchSoup back = PatchSoup::from(m);
  for (std::uint32_t p = 0; p < 2; ++p)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(back.corners({p})[k], m.corners({p})[k]);
}

TEST(PatchSoup, AFaceOpenMeshRefusesGetsCornersWithTheOriginalsRadiosity) {
  // Three triangles on the edge a-b: the half-edge structure takes two, the
  // third gets copies of its corners, which keep their smooth radiosity.
  PatchSoup s;
  const VertexId a = s.add_vertex({0, 0, 0}), b = s.add_vertex({1, 0, 0}),
                 c = s.add_vertex({0.5, 1, 0}), d = s.add_vertex({0.5, -1, 0}),
                 e = s.add_vertex({0.5, 0, 1});
  for (std::uint32_t v = 0; v < 5; ++v) s.set_vertex_radiosity({v}, {{1.0 + v, 0, 0}});
  s.add_patch(a, b, c, kGrey);
  s.add_patch(b, a, d, kGrey);
  s.add_patch(a, b, e, kGrey);
  const PatchMesh m = s.to_patch_mesh();
  ASSERT_EQ(m.patch_count(), 3u);
  ASSERT_EQ(m.vertex_count(), 8u);
  for (VertexId v : m.corners({2})) {
    const Vec3 x = m.position(v);
    const double expected = x.z == 1 ? 5.0 : x.x == 0 ? 1.0 : 2.0;
    EXPECT_EQ(m.vertex_radiosity(v)[0], expected) << v.index;
  }
}

// The output's vertices go into OpenMesh in one step (add_vertices): the
// ids, points and zero radiosity that add_vertex gives one at a time, on
// any thread count, and faces join them as they join add_vertex's.
TEST(PatchSoup, VerticesAddedAtOnceAreThoseAddedInTurn) {
  std::vector<Vec3> points;
  for (int k = 0; k < 10'000; ++k) points.push_back({0.001 * k, std::sin(0.01 * k), 0.5 * (k % 7)});
  PatchMesh one;
  for (const Vec3& x : points) one.add_vertex(x);
  for (const int threads : {1, 16}) {
    const parallel::ThreadLimit limit(threads);
    PatchMesh bulk;
    const VertexId lone = bulk.add_vertex({9, 9, 9});
    EXPECT_EQ(bulk.add_vertices(points).index, lone.index + 1);
    ASSERT_EQ(bulk.vertex_count(), points.size() + 1);
    for (std::uint32_t v = 0; v < points.size(); ++v) {
      const Vec3 a = one.position({v}), b = bulk.position({v + 1});
      ASSERT_TRUE(a.x == b.x && a.y == b.y && a.z == b.z) << v;
      ASSERT_EQ(bulk.vertex_radiosity({v + 1})[0], 0.0);
    }
    const PatchId p = bulk.add_patch({1}, {2}, {3}, kGrey);
    const PatchId q = bulk.add_patch({3}, {2}, {4}, kGrey);
    EXPECT_EQ(bulk.vertex_count(), points.size() + 1);  // no copies: both faces joined
    EXPECT_EQ(bulk.corners(p)[0].index, 1u);
    EXPECT_EQ(bulk.corners(q)[2].index, 4u);
  }
}

}  // namespace
}  // namespace rad::mesh
