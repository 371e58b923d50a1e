#include "radiosity/adaptive.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "mesh/cornell.h"
#include "radiosity/bench.h"
#include "radiosity/reference.h"
#include "radiosity/scene_solver.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

// Floor footprints of the Cornell blocks (x, z), from mesh/cornell.cpp.
const double kShortBlock[4][2] = {{290, 114}, {240, 272}, {82, 225}, {130, 65}};
const double kTallBlock[4][2] = {{423, 247}, {472, 406}, {314, 456}, {265, 296}};

double distance_to_segment(double px, double pz, const double a[2], const double b[2]) {
  const double dx = b[0] - a[0], dz = b[1] - a[1];
  const double t =
      std::clamp(((px - a[0]) * dx + (pz - a[1]) * dz) / (dx * dx + dz * dz), 0.0, 1.0);
  return std::hypot(px - a[0] - t * dx, pz - a[1] - t * dz);
}
// Signed: negative inside the (convex) footprint.
double footprint_distance(double x, double z, const double quad[4][2]) {
  double d = INFINITY;
  bool inside = true;
  for (int k = 0; k < 4; ++k) {
    const double* a = quad[k];
    const double* b = quad[(k + 1) % 4];
    d = std::min(d, distance_to_segment(x, z, a, b));
    const double side = (b[0] - a[0]) * (z - a[1]) - (b[1] - a[1]) * (x - a[0]);
    if (side > 0) inside = false;
  }
  return inside ? -d : d;
}

// Full rows; the hierarchical solver with variation passes (its leaves
// refined where the lighting varies, its links kept); and the hierarchical
// solver over the adaptive mesh as its top elements, re-meshed each pass.
enum class Mode { FullRows, Hierarchical, HierarchicalRemesh };

SolverKind solver_of(Mode mode) {
  return mode == Mode::FullRows ? SolverKind::GaussSeidel : SolverKind::Hierarchical;
}

SceneSolution adaptive_cornell(std::size_t max_patches, double variation = 0.05,
                               Mode mode = Mode::FullRows, unsigned seed = 1, int max_passes = 4,
                               int output_rounds = HierarchicalOptions{}.output_rounds) {
  return solve_scene(
      mesh::cornell_box(),
      {.form_factors = {.seed = seed},
       .solve = {.solver = solver_of(mode)},
       .hierarchical = {.epsilon = 2e-5, .min_area = 2e-5, .output_rounds = output_rounds},
       .adaptive = {.enabled = true,
                    .variation = variation,
                    .max_patches = max_patches,
                    .max_passes = max_passes,
                    .remesh_hierarchical = mode == Mode::HierarchicalRemesh}});
}

class AdaptiveWith : public ::testing::TestWithParam<Mode> {};
INSTANTIATE_TEST_SUITE_P(Solvers, AdaptiveWith,
                         ::testing::Values(Mode::FullRows, Mode::Hierarchical,
                                           Mode::HierarchicalRemesh),
                         [](const auto& info) {
                           switch (info.param) {
                             case Mode::FullRows:
                               return std::string("FullRows");
                             case Mode::Hierarchical:
                               return std::string("Hierarchical");
                             default:
                               return std::string("HierarchicalRemesh");
                           }
                         });

// Patches (or leaves) of the floor within 40 mm outside a block's base
// (contact shadows, penumbrae), and of the middle of the back wall.
struct ShadowAndWall {
  double shadow_area = 0, wall_area = 0;
  int shadow_count = 0, wall_count = 0;
};
ShadowAndWall shadow_and_wall(const mesh::PatchMesh& m) {
  ShadowAndWall out;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const std::string& name = m.surface_names[m.surface({p})];
    const Vec3 c = m.centroid({p});
    if (name == "floor") {
      const double d = std::min(footprint_distance(c.x, c.z, kShortBlock),
                                footprint_distance(c.x, c.z, kTallBlock));
      if (d > 0 && d < 40) out.shadow_area += m.area({p}), ++out.shadow_count;
    }
    if (name == "back" && c.x > 180 && c.x < 380 && c.y > 300 && c.y < 450)
      out.wall_area += m.area({p}), ++out.wall_count;
  }
  return out;
}

TEST_P(AdaptiveWith, ShadowsGetSmallerPatchesThanTheMiddleOfTheBackWall) {
  // A variation bound of 20% leaves the smooth gradients alone.
  const SceneSolution s = adaptive_cornell(4000, 0.2, GetParam());
  ASSERT_GE(s.adaptive_passes.size(), 2u);
  if (GetParam() == Mode::Hierarchical) {
    // The oracle alone already splits the penumbrae finer than the wall:
    // what the variation passes add is what counts. From the uniform
    // solve (one pass) the shadows gain several times the leaves the
    // middle of the back wall gains. The one pass without the output's
    // own refinement, which splits leaves for the smooth shading (the
    // wall's 104 -> 189) and which the variation passes' budget leaves no
    // room for after them.
    const ShadowAndWall before =
        shadow_and_wall(adaptive_cornell(4000, 0.2, GetParam(), 1, 1, 0).mesh);
    const ShadowAndWall after = shadow_and_wall(s.mesh);
    ASSERT_GT(before.shadow_count, 0);
    ASSERT_GT(before.wall_count, 0);
    const double shadow_growth = static_cast<double>(after.shadow_count) / before.shadow_count;
    const double wall_growth = static_cast<double>(after.wall_count) / before.wall_count;
    std::printf("[ measured ] shadow leaves %d -> %d, middle of the back wall %d -> %d\n",
                before.shadow_count, after.shadow_count, before.wall_count, after.wall_count);
    EXPECT_GT(shadow_growth, 1.5);
    EXPECT_GT(shadow_growth, 2 * wall_growth)
        << "shadow leaves " << before.shadow_count << " -> " << after.shadow_count << ", back wall "
        << before.wall_count << " -> " << after.wall_count;
    return;
  }
  // What adaptive meshing made: the hierarchical solver's top elements
  // (its leaves refine them again where power flows).
  const mesh::PatchMesh& m = s.top_mesh.patch_count() > 0 ? s.top_mesh : s.mesh;
  ASSERT_EQ(m.patch_count(), s.adaptive_passes.back().patches);
  const ShadowAndWall c = shadow_and_wall(m);
  ASSERT_GT(c.shadow_count, 0);
  ASSERT_GT(c.wall_count, 0);
  const double shadow_mean = c.shadow_area / c.shadow_count, wall_mean = c.wall_area / c.wall_count;
  EXPECT_LT(shadow_mean, 0.5 * wall_mean) << shadow_mean << " mm^2 against " << wall_mean;
}

TEST_P(AdaptiveWith, MeshIsConformingWithinEverySurface) {
  const SceneSolution s = adaptive_cornell(3000, 0.05, GetParam());
  const mesh::PatchMesh& m = s.mesh;
  // Every edge has one patch (outline) or two; no vertex of a surface lies
  // inside an edge of that surface (a T-junction).
  const test::Conformity c = test::conformity(m);
  EXPECT_LE(c.most_patches_per_edge, 2);
  EXPECT_EQ(c.t_junctions, 0u);
}

TEST_P(AdaptiveWith, BeatsItsStartMeshAgainstTheReference) {
  const mesh::Scene scene = mesh::cornell_box();
  const auto points = bench_points(scene, 48, 7);
  const auto reference = estimate_radiosity(scene, points, {.samples = 2048});
  // What adaptive meshing and the variation passes gain, without the
  // output's own refinement (hierarchical.h: output_rounds) on either
  // side: it splits the start's leaves for the smooth shading as well, and
  // took most of the gap (with it, measured: variation passes 2.99%
  // against 3.16%, re-meshing 3.35% against 3.84%).
  // Means over three seeds: from one seed to the next the adaptive mesh's
  // error moves by up to 0.6% of the mean (hierarchical, measured 2.8% to
  // 4.9%), more than the margin a single run would leave.
  const double start_edge = scene.bounds().diagonal() / 10;
  double start = 0, adaptive = 0;
  // Re-meshing's path forks on small changes (a pass marks other
  // patches, and every later pass follows): six seeds there.
  const std::vector<unsigned> seeds = GetParam() == Mode::HierarchicalRemesh
                                          ? std::vector<unsigned>{1, 2, 3, 4, 5, 6}
                                          : std::vector<unsigned>{1, 2, 3};
  for (unsigned seed : seeds) {
    BenchResult uniform, refined;
    measure_error(
        solve_scene(scene,
                    {.mesh = {.max_edge = start_edge},
                     .form_factors = {.seed = seed},
                     .solve = {.solver = solver_of(GetParam())},
                     // The variation passes start from the solver's own
                     // uniform solve; re-meshing, from diagonal / 10.
                     .hierarchical = {.epsilon = 2e-5,
                                      .min_area = 2e-5,
                                      .top_edge = GetParam() == Mode::Hierarchical ? 0 : start_edge,
                                      .output_rounds = 0}})
            .mesh,
        points, reference, uniform);
    const SceneSolution s = adaptive_cornell(5000, 0.05, GetParam(), seed, 4, 0);
    measure_error(s.mesh, points, reference, refined);
    std::printf("[ measured ] seed %u: RMS error %.4f adaptive against %.4f at the start mesh\n",
                seed, refined.flat.rms, uniform.flat.rms);
    EXPECT_LE(s.adaptive_passes.back().patches, 5000u);
    start += uniform.flat.rms / seeds.size();
    adaptive += refined.flat.rms / seeds.size();
  }
  // The reference's own noise at 2,048 paths is about 0.7% RMS of the mean.
  // Measured means: full rows 3.52% against 6.89%, re-meshed hierarchical
  // 3.87% against 5.20%; the variation passes 3.21% against 3.54% (from
  // the solver's own uniform solve, which they keep within twice its
  // leaves; every seed gains 7.5-12%; 3.22% against 3.80% before the
  // links carried independent visibility, which improved the start).
  // With the final gather's source children (hierarchical.h) re-meshing
  // gives 3.69% against 4.70%: both better, the start by more.
  // With the occluders and the penumbrae's rays (hierarchical.h) the
  // start gains more than the re-meshed result: 3.49% against 4.30%.
  // Re-meshing over six seeds (24 December 2026): 3.80% against 4.41% with
  // each final gather's own rays, 3.97% against 4.41% with the second
  // replaying the first's (hierarchical.h: replay_gather_rays), its seeds'
  // ratios 0.61-1.23 either way; over the first three alone 3.72% against
  // 4.54% and 4.26% against 4.54%. So it is asked not to lose to its start.
  const double gain = GetParam() == Mode::Hierarchical ? 0.93
                      : GetParam() == Mode::FullRows   ? 0.8
                                                       : 1.0;
  EXPECT_LT(adaptive, gain * start) << adaptive << " against " << start;
}

TEST_P(AdaptiveWith, RefinesPolygonsSmallerThanItsStartEdge) {
  // A floor of 20 x 20 tiles, each smaller than the start edge, under a
  // small lamp: the start mesh is the tiles themselves. A pass that halved
  // the tiles' target (the start edge) instead of their size asked for
  // nothing finer than they were, and the mesh grew by under 1%
  // (corridor.mgf's 10,898 top elements grew to 10,956 that way).
  mesh::Scene scene;
  scene.source = "tiles under a lamp";
  // A checkerboard of two greys: tiles of one material sharing an edge
  // would be one surface, meshed as a whole.
  const std::uint32_t greys[2] = {test::add_material(scene, {{0.5, 0.5, 0.5}}, {}, "a"),
                                  test::add_material(scene, {{0.4, 0.4, 0.4}}, {}, "b")};
  const auto lamp = test::add_material(scene, {}, {{10, 10, 10}}, "lamp");
  constexpr int kTiles = 20;
  for (int i = 0; i < kTiles; ++i)
    for (int j = 0; j < kTiles; ++j) {
      const double x0 = static_cast<double>(i) / kTiles, x1 = static_cast<double>(i + 1) / kTiles;
      const double y0 = static_cast<double>(j) / kTiles, y1 = static_cast<double>(j + 1) / kTiles;
      test::add_polygon(scene, {{x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}},
                        greys[(i + j) % 2], "floor");
    }
  test::add_polygon(
      scene, {{0.45, 0.45, 0.15}, {0.45, 0.55, 0.15}, {0.55, 0.55, 0.15}, {0.55, 0.45, 0.15}}, lamp,
      "lamp");
  const SceneSolution s =
      solve_scene(scene, {.solve = {.solver = solver_of(GetParam())},
                          .hierarchical = {.epsilon = 1e-4, .min_area = 1e-4},
                          .adaptive = {.enabled = true,
                                       .max_patches = 6000,
                                       .max_passes = 2,
                                       .remesh_hierarchical = GetParam() != Mode::Hierarchical}});
  ASSERT_EQ(s.adaptive_passes.size(), 2u);
  // The variation passes refine leaves, not the top elements.
  const auto count = [](const AdaptivePass& pass) {
    return GetParam() == Mode::Hierarchical ? pass.leaves : pass.patches;
  };
  const std::size_t start = count(s.adaptive_passes[0]), next = count(s.adaptive_passes[1]);
  EXPECT_GE(start, 2u * kTiles * kTiles);
  // The variation passes keep within twice the first solve's leaves
  // (measured: 1,636 -> 2,398); re-meshing may grow the patches fourfold.
  const double growth = GetParam() == Mode::Hierarchical ? 1.3 : 1.5;
  EXPECT_GT(static_cast<double>(next), growth * static_cast<double>(start))
      << next << " patches after " << start;
}

TEST(Adaptive, ClosedFurnaceIsEvenSoNothingIsRefined) {
  const SceneSolution s =
      solve_scene(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
                  {.form_factors = {.method = FormFactorMethod::Analytic},
                   .solve = {.tolerance = 1e-8},
                   .adaptive = {.enabled = true, .variation = 0.02, .start_edge = 0.3}});
  EXPECT_EQ(s.adaptive_passes.size(), 1u);
  EXPECT_EQ(s.adaptive_passes.front().marked, 0u);
  for (std::uint32_t p = 0; p < s.mesh.patch_count(); ++p)
    EXPECT_NEAR(s.mesh.radiosity({p})[0], 2.0, 0.01);
}

TEST(Adaptive, HierarchicalFurnaceNeedsNoVariationPass) {
  // B = E / (1 - rho) = 2 everywhere, and the enclosed leaves' factors are
  // normalised (coverage.h): the uniform solve is exact, no leaf differs
  // from its neighbours, and no pass runs. (Before the normalisation the
  // creases' leaves differed by up to 19% and a pass doubled the leaves.)
  const SceneSolution s =
      solve_scene(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
                  {.solve = {.solver = SolverKind::Hierarchical},
                   .hierarchical = {.epsilon = 1e-4, .min_area = 1e-5, .tolerance = 1e-8},
                   .adaptive = {.enabled = true, .variation = 0.02}});
  ASSERT_EQ(s.adaptive_passes.size(), 1u);
  EXPECT_EQ(s.adaptive_passes.front().marked, 0u);
  EXPECT_EQ(s.hierarchical.leaves, s.adaptive_passes.front().leaves);
  for (std::uint32_t p = 0; p < s.mesh.patch_count(); ++p)
    EXPECT_NEAR(s.mesh.radiosity({p})[0], 2.0, 1e-6 * 2.0);
}

TEST(Adaptive, PlanKeepsToTheBudgetWorstFirst) {
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 120}});
  const std::vector<double> variation = lighting_variation(s.mesh);
  const std::vector<double> target(s.mesh.patch_count(), 120.0);
  const std::size_t n = s.mesh.patch_count();
  const RefinementPlan plan =
      plan_refinement(s.mesh, target, {.variation = 0.01, .max_patches = n + 30}, 1.0);
  EXPECT_EQ(plan.marked, 10u);
  double smallest_marked = INFINITY, largest_unmarked = 0;
  for (std::size_t p = 0; p < n; ++p) {
    if (plan.target[p] < 120)
      smallest_marked = std::min(smallest_marked, variation[p]);
    else
      largest_unmarked = std::max(largest_unmarked, variation[p]);
  }
  EXPECT_GE(smallest_marked, largest_unmarked);
  // No refinement below the minimum edge.
  EXPECT_EQ(plan_refinement(s.mesh, target, {.variation = 0.01}, 100.0).marked, 0u);
}

TEST(Adaptive, CarriesTheSolutionOverSurfaceBySurface) {
  const mesh::Scene scene = mesh::cornell_box();
  const SceneSolution coarse = solve_scene(scene, {.mesh = {.max_edge = 150}});
  const mesh::PatchMesh fine = mesh::mesh_scene(scene, {.max_edge = 60});
  const std::vector<Rgb> carried = carry_radiosity(coarse.mesh, SurfaceLocator(coarse.mesh), fine);
  ASSERT_EQ(carried.size(), fine.patch_count());
  // Each value is one of its own surface's coarse values (never another surface's).
  for (std::uint32_t p = 0; p < fine.patch_count(); ++p) {
    bool found = false;
    for (std::uint32_t q = 0; q < coarse.mesh.patch_count() && !found; ++q)
      found = coarse.mesh.surface({q}) == fine.surface({p}) &&
              coarse.mesh.radiosity({q})[0] == carried[p][0];
    EXPECT_TRUE(found) << p;
  }
}

}  // namespace
}  // namespace rad
