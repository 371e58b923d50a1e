// The shaft between two boxes (radiosity/hierarchy/shaft.h): it holds every
// segment between them, and leaves out what is off to the side, beside the
// hull inside the boxes' union, and in or behind a planar end.
#include "radiosity/hierarchy/shaft.h"

#include <gtest/gtest.h>

#include <random>

namespace rad::hierarchy_detail {
namespace {

Box3 box(Vec3 lo, Vec3 hi) {
  Box3 b;
  b.extend(lo);
  b.extend(hi);
  return b;
}

Box3 around(Vec3 p, double half) {
  return box(p - Vec3{half, half, half}, p + Vec3{half, half, half});
}

// Random box pairs, random points on segments from one to the other: a
// small box or a triangle at each is never left out.
TEST(Shaft, HoldsEverySegmentBetweenTheBoxes) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1), place(-5, 5), size(0, 2);
  int tested = 0;
  for (int pair = 0; pair < 200; ++pair) {
    Box3 a, b;
    for (Box3* x : {&a, &b}) {
      const Vec3 lo{place(rng), place(rng), place(rng)};
      // Some boxes flat on one axis, as a planar cluster's.
      const Vec3 extent{size(rng), pair % 3 == 0 ? 0.0 : size(rng), size(rng)};
      *x = box(lo, lo + extent);
    }
    const Shaft shaft(a, b, 1e-9);
    for (int k = 0; k < 50; ++k) {
      const Vec3 p{a.lo.x + u(rng) * (a.hi.x - a.lo.x), a.lo.y + u(rng) * (a.hi.y - a.lo.y),
                   a.lo.z + u(rng) * (a.hi.z - a.lo.z)};
      const Vec3 q{b.lo.x + u(rng) * (b.hi.x - b.lo.x), b.lo.y + u(rng) * (b.hi.y - b.lo.y),
                   b.lo.z + u(rng) * (b.hi.z - b.lo.z)};
      const Vec3 x = p + (q - p) * u(rng);
      ASSERT_FALSE(shaft.excludes(around(x, 1e-6))) << "pair " << pair << " point " << k;
      ASSERT_FALSE(shaft.excludes(std::array<Vec3, 3>{x, x + Vec3{1e-6, 0, 0}, x}));
      ++tested;
    }
    // Every plane holds every corner of both boxes.
    for (int k = 0; k < shaft.plane_count(); ++k)
      for (const Box3* x : {&a, &b})
        for (int c = 0; c < 8; ++c) {
          const Vec3 corner{c & 1 ? x->hi.x : x->lo.x, c & 2 ? x->hi.y : x->lo.y,
                            c & 4 ? x->hi.z : x->lo.z};
          ASSERT_LE(dot(shaft.plane(k).normal, corner), shaft.plane(k).bound + 1e-9);
        }
  }
  EXPECT_EQ(tested, 10000);
}

TEST(Shaft, LeavesOutWhatIsBesideTheHull) {
  // Two unit cubes on a diagonal: the union's corner box at (10, 0, 0) is
  // inside their union but off the hull, which only the edge planes see.
  const Box3 a = box({0, 0, 0}, {1, 1, 1}), b = box({10, 10, 0}, {11, 11, 1});
  const Shaft shaft(a, b, 1e-9);
  EXPECT_TRUE(shaft.excludes(box({9, 0, 0}, {10, 1, 1})));
  EXPECT_TRUE(shaft.excludes(box({0, 9, 0}, {1, 10, 1})));
  EXPECT_FALSE(shaft.excludes(box({5, 5, 0.4}, {5.2, 5.2, 0.6})));  // on the way
  EXPECT_TRUE(shaft.excludes(box({5, 5, 2}, {6, 6, 3})));           // above the union
  // A triangle across the shaft is in it, though none of its corners is.
  EXPECT_FALSE(
      shaft.excludes(std::array<Vec3, 3>{Vec3{5, 7, 0.5}, Vec3{7, 5, 0.5}, Vec3{20, 20, 9}}));
}

TEST(Shaft, LeavesOutWhatLiesInOrBehindAPlanarEnd) {
  // A floor patch and a lamp above it.
  const Box3 floor = box({0, 0, 0}, {1, 1, 0}), lamp = box({0, 0, 3}, {1, 1, 3});
  Shaft shaft(floor, lamp, 1e-9);
  const std::array<Vec3, 3> on_floor{Vec3{0.2, 0.2, 0}, Vec3{0.8, 0.2, 0}, Vec3{0.2, 0.8, 0}};
  EXPECT_FALSE(shaft.excludes(on_floor));  // the union's faces alone keep it
  shaft.keep_front_of({0, 0, 1}, 0);
  EXPECT_TRUE(shaft.excludes(on_floor));
  const std::array<Vec3, 3> between{Vec3{0.2, 0.2, 1}, Vec3{0.8, 0.2, 1}, Vec3{0.2, 0.8, 1}};
  EXPECT_FALSE(shaft.excludes(between));
  shaft.keep_front_of({0, 0, -1}, -3);  // the lamp faces down
  EXPECT_FALSE(shaft.excludes(between));
  EXPECT_TRUE(
      shaft.excludes(std::array<Vec3, 3>{Vec3{0.2, 0.2, 3}, Vec3{0.8, 0.2, 3}, Vec3{0.2, 0.8, 3}}));
}

}  // namespace
}  // namespace rad::hierarchy_detail
