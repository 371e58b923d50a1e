#include "mesh/triangle_locator.h"

#include <gtest/gtest.h>

#include <random>

namespace rad::mesh {
namespace {

std::vector<std::array<Vec3, 3>> random_triangles(int count, double spread, double size,
                                                  std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<std::array<Vec3, 3>> triangles;
  for (int i = 0; i < count; ++i) {
    const Vec3 c{spread * u(rng), spread * u(rng), 0.05 * spread * u(rng)};  // a flattish box
    triangles.push_back(
        {c, c + Vec3{size * u(rng), size * u(rng), 0}, c + Vec3{0, size * u(rng), size * u(rng)}});
  }
  return triangles;
}

TEST(TriangleLocator, AgreesWithBruteForce) {
  std::mt19937_64 rng(3);
  const auto triangles = random_triangles(2000, 100, 3, rng);
  const TriangleLocator locator(triangles);
  std::uniform_real_distribution<double> u(-20, 120);
  for (int q = 0; q < 500; ++q) {
    const Vec3 p{u(rng), u(rng), u(rng) * 0.2};
    const bool odd_only = q % 2 == 1;
    double best = INFINITY;
    for (std::uint32_t i = 0; i < triangles.size(); ++i) {
      if (odd_only && i % 2 == 0) continue;
      best = std::min(best, length(closest_on_triangle(p, triangles[i]) - p));
    }
    const auto hit = locator.nearest(p, [&](std::uint32_t i) { return !odd_only || i % 2 == 1; });
    ASSERT_GE(hit.triangle, 0);
    EXPECT_DOUBLE_EQ(hit.distance, best) << q;
    if (odd_only) {
      EXPECT_EQ(hit.triangle % 2, 1);
    }
  }
}

TEST(TriangleLocator, ClosestPointOnTheTriangle) {
  const std::array<Vec3, 3> t{Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{0, 1, 0}};
  const Vec3 inside = closest_on_triangle({0.2, 0.3, 5}, t);
  EXPECT_NEAR(inside.x, 0.2, 1e-15);
  EXPECT_NEAR(inside.y, 0.3, 1e-15);
  EXPECT_NEAR(inside.z, 0.0, 1e-15);
  const Vec3 edge = closest_on_triangle({1, 1, 0}, t);  // onto the hypotenuse
  EXPECT_NEAR(edge.x, 0.5, 1e-15);
  EXPECT_NEAR(edge.y, 0.5, 1e-15);
  const Vec3 corner = closest_on_triangle({-1, -1, 0}, t);
  EXPECT_EQ(corner.x, 0.0);
  EXPECT_EQ(corner.y, 0.0);
}

TEST(TriangleLocator, EmptyAndFilteredOut) {
  const TriangleLocator empty({});
  EXPECT_LT(empty.nearest({0, 0, 0}).triangle, 0);
  const TriangleLocator one({{Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{0, 1, 0}}});
  EXPECT_EQ(one.nearest({5, 5, 5}).triangle, 0);
  EXPECT_LT(one.nearest({5, 5, 5}, [](std::uint32_t) { return false; }).triangle, 0);
}

}  // namespace
}  // namespace rad::mesh
