// Smooth shading's vertex values (radiosity/shading.h): the limiter that
// keeps a vertex whose fan the interpolant misses within reach of its
// patches' means.
#include "radiosity/shading.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace rad {
namespace {

const mesh::PatchAttributes kGrey{0, {{0.5, 0.5, 0.5}}, {}};

// The unit square in four triangles around its centre (vertex 4), each
// triangle's value the mean over it of f(x, y) = x + 2 y + 1 (exact for a
// linear field: its value at the centroid), each vertex's f there.
mesh::PatchSoup linear_fan() {
  mesh::PatchSoup s;
  for (Vec3 x : {Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{1, 1, 0}, Vec3{0, 1, 0}, Vec3{0.5, 0.5, 0}})
    s.add_vertex(x);
  for (std::uint32_t k = 0; k < 4; ++k) s.add_patch({k}, {(k + 1) % 4}, {4}, kGrey);
  auto f = [](Vec3 x) { return x.x + 2 * x.y + 1; };
  for (std::uint32_t k = 0; k < 4; ++k) {
    const double v = f(s.centroid({k}));
    s.set_radiosity({k}, {{v, v, v}});
  }
  for (std::uint32_t v = 0; v < 5; ++v) {
    const double b = f(s.position({v}));
    s.set_vertex_radiosity({v}, {{b, b, b}});
  }
  s.index_rings();
  return s;
}

// The range of the centre's four patches' means.
std::pair<double, double> centre_range(const mesh::PatchSoup& s) {
  double lo = INFINITY, hi = 0;
  for (std::uint32_t k = 0; k < 4; ++k) {
    lo = std::min(lo, s.radiosity({k})[0]);
    hi = std::max(hi, s.radiosity({k})[0]);
  }
  return {lo, hi};
}

// Every vertex kept, the corners too: a corner's two patches' means (11/6
// and 13/6) do not reach its value 1, but the interpolant fits them.
TEST(Shading, ALinearFieldIsKeptAtEveryVertexCornersIncluded) {
  mesh::PatchSoup s = linear_fan();
  std::vector<double> before;
  for (std::uint32_t v = 0; v < 5; ++v) before.push_back(s.vertex_radiosity({v})[0]);
  limit_vertex_radiosity(s);
  for (std::uint32_t v = 0; v < 5; ++v) EXPECT_DOUBLE_EQ(s.vertex_radiosity({v})[0], before[v]);
}

TEST(Shading, AVertexFarOutsideItsPatchesRangeIsBroughtToItsEdge) {
  mesh::PatchSoup s = linear_fan();
  const auto [lo, hi] = centre_range(s);
  // A bright gather at the centre (the ceiling at a lamp's outline) keeps
  // its colour and is brought to hi + (hi - lo); a dark one (a contact's
  // corner) to lo - (hi - lo); a black one to that too, in the patches'
  // colour.
  s.set_vertex_radiosity({4}, {{50, 100, 150}});
  limit_vertex_radiosity(s);
  const Rgb bright = s.vertex_radiosity({4});
  EXPECT_NEAR(bright.luminance(), hi + (hi - lo), 1e-12);
  EXPECT_NEAR(bright[1] / bright[0], 2.0, 1e-12);
  EXPECT_NEAR(bright[2] / bright[0], 3.0, 1e-12);
  for (const Rgb dark : {Rgb{{0.01, 0.01, 0.01}}, Rgb{}}) {
    s.set_vertex_radiosity({4}, dark);
    limit_vertex_radiosity(s);
    EXPECT_NEAR(s.vertex_radiosity({4})[0], lo - (hi - lo), 1e-12);
  }
  // Within the widened range (the fan missed by a quarter): left as
  // gathered.
  s.set_vertex_radiosity({4}, {{hi + 0.9 * (hi - lo), hi + 0.9 * (hi - lo), hi + 0.9 * (hi - lo)}});
  limit_vertex_radiosity(s);
  EXPECT_DOUBLE_EQ(s.vertex_radiosity({4})[0], hi + 0.9 * (hi - lo));
}

// A near-black gather's colour is noise: raised to the limit, the vertex
// takes its patches' colour, not its own scaled up (office3.mgf's wall
// under the carpet's edge: 1e-4 in the carpet's red came out as red
// specks, red 3x its patches' and green a fifth).
TEST(Shading, ADarkVertexIsRaisedInItsPatchesColourNotItsOwn) {
  mesh::PatchSoup s = linear_fan();
  const auto [lo, hi] = centre_range(s);
  s.set_vertex_radiosity({4}, {{2e-4, 1e-5, 1e-5}});
  limit_vertex_radiosity(s);
  const Rgb raised = s.vertex_radiosity({4});
  EXPECT_NEAR(raised.luminance(), lo - (hi - lo), 1e-9);
  // Every channel between the gather's and the patches' (grey) values.
  for (int c = 0; c < 3; ++c) {
    EXPECT_GE(raised[c], 0.0);
    EXPECT_LE(raised[c], lo) << c;
    EXPECT_NEAR(raised[c] / raised[0], 1.0, 1e-3) << c;
  }
}

TEST(Shading, ALimitUnderZeroLeavesTheVertexBlackNotNegative) {
  mesh::PatchSoup s = linear_fan();
  // Patches 0.1 and 10 around vertex 0: its range reaches below zero.
  s.set_radiosity({0}, {{0.1, 0.1, 0.1}});
  s.set_radiosity({3}, {{10, 10, 10}});
  s.set_vertex_radiosity({0}, {{30, 30, 30}});  // beyond 10 + 9.9: limited
  limit_vertex_radiosity(s);
  EXPECT_NEAR(s.vertex_radiosity({0})[0], 19.9, 1e-12);
  s.set_vertex_radiosity({0}, {});
  limit_vertex_radiosity(s);
  EXPECT_EQ(s.vertex_radiosity({0})[0], 0.0);
}

}  // namespace
}  // namespace rad
