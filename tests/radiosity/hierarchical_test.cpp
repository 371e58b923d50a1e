#include "radiosity/hierarchical.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "mesh/cornell.h"
#include "radiosity/scene_solver.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

// The closed furnace: B = 2 everywhere. The BFA oracle bounds the power
// error, so the area-weighted mean holds to 0.5%; a single leaf receives
// the light of its coarse links as its parent's mean and may err more
// (measured up to 27% at the cube's creases: printed, a known limit).
TEST(Hierarchical, ClosedFurnace) {
  for (double eps : {1e-4, 1e-5}) {
    HierarchicalStats stats;
    const mesh::PatchMesh m =
        solve_hierarchical(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
                           {.epsilon = eps, .min_area = 1e-5, .tolerance = 1e-8}, &stats);
    double worst = 0, mean = 0, area = 0;
    for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
      worst = std::max(worst, std::fabs(m.radiosity({p})[0] - 2.0) / 2.0);
      mean += m.radiosity({p})[0] * m.area({p});
      area += m.area({p});
    }
    mean /= area;
    std::printf("[ measured ] furnace eps %.0e: %zu leaves, mean %.5f, worst leaf error %.2e\n",
                eps, stats.leaves, mean, worst);
    EXPECT_NEAR(mean, 2.0, 0.005 * 2.0);
    EXPECT_LT(worst, 0.35);
  }
}

TEST(Hierarchical, AnalyticParallelSquares) {
  // Emitter above a reflecting square: mean B = rho E F with F = 0.19982.
  mesh::Scene s = test::parallel_squares(1.0);
  s.materials[0].emission = {};
  s.materials.push_back({"lamp", {{0, 0, 0}}, {{1, 1, 1}}, "test", 0});
  s.polygons[1].material = 1;
  const auto means =
      test::surface_means(solve_hierarchical(s, {.epsilon = 1e-6, .min_area = 1e-4}));
  EXPECT_NEAR(means.at("bottom")[0], 0.5 * 0.19982, 0.01 * 0.5 * 0.19982);
}

// Same scene, same answer as the full-matrix solve at a similar leaf size,
// within the oracle's tolerance (measured per surface).
TEST(Hierarchical, AgreesWithTheFullSolveOnTheCornellBox) {
  const auto full =
      test::surface_means(solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 40}}).mesh);
  HierarchicalStats stats;
  const auto hier = test::surface_means(
      solve_hierarchical(mesh::cornell_box(), {.epsilon = 1e-5, .min_area = 1e-5}, &stats));
  double worst = 0;
  for (const auto& [name, rgb] : full) {
    if (name == "light") continue;
    for (int k = 0; k < 3; ++k) {
      const double diff = std::fabs(hier.at(name)[k] - rgb[k]) / rgb[k];
      worst = std::max(worst, diff);
      EXPECT_LT(diff, 0.06) << name << " channel " << k;  // measured 5.0e-2
    }
  }
  std::printf(
      "[ measured ] %zu leaves, %zu links: largest surface difference to the full solve %.2e\n",
      stats.leaves, stats.links, worst);
}

TEST(Hierarchical, LinksGrowAboutLinearlyWithLeaves) {
  std::vector<std::pair<double, double>> counts;
  for (double eps : {1e-4, 1e-5, 1e-6}) {
    HierarchicalStats stats;
    solve_hierarchical(mesh::cornell_box(), {.epsilon = eps, .min_area = std::min(2e-5, eps)},
                       &stats);
    std::printf("[ measured ] eps %.0e: %zu leaves, %zu links, %.1f links per leaf\n", eps,
                stats.leaves, stats.links, static_cast<double>(stats.links) / stats.leaves);
    counts.push_back({static_cast<double>(stats.leaves), static_cast<double>(stats.links)});
  }
  // Log-log slope of links against leaves: 2 would be the full matrix.
  const double slope = std::log(counts.back().second / counts.front().second) /
                       std::log(counts.back().first / counts.front().first);
  EXPECT_GT(counts.back().first, 4 * counts.front().first);
  EXPECT_LT(slope, 1.5) << "links grow like leaves^" << slope;
}

}  // namespace
}  // namespace rad
