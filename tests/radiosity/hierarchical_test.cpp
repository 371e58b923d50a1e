#include "radiosity/hierarchical.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <numbers>
#include <optional>
#include <string>
#include <tuple>

#include "mesh/cornell.h"
#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "radiosity/bench.h"
#include "radiosity/hierarchy/hierarchy.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/reference.h"
#include "radiosity/sampling.h"
#include "radiosity/scene_solver.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

// The closed furnace: B = 2 everywhere. Here the factors as the links
// estimate them, without the enclosed leaves' normalisation (which makes
// the furnace exact: hard_cases_test): the BFA oracle bounds the power
// error, so the area-weighted mean holds to 0.5%; a single leaf may err
// more at the cube's creases (measured 8.5% and 11% with the final gather,
// 25% and 33% without it).
TEST(Hierarchical, ClosedFurnaceWithTheLinksOwnFactors) {
  for (double eps : {1e-4, 1e-5}) {
    HierarchicalStats stats;
    const mesh::PatchMesh m = solve_hierarchical(
        test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
        {.epsilon = eps, .min_area = 1e-5, .normalize_enclosed = false, .tolerance = 1e-8}, &stats);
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
    EXPECT_LT(worst, 0.15);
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

// The variation passes refine the links that reach the leaves where the
// light from the square emitter falls off, and keep its analytic mean.
TEST(Hierarchical, VariationPassesKeepTheAnalyticMean) {
  mesh::Scene s = test::parallel_squares(1.0);
  s.materials[0].emission = {};
  s.materials.push_back({"lamp", {{0, 0, 0}}, {{1, 1, 1}}, "test", 0});
  s.polygons[1].material = 1;
  HierarchicalStats stats;
  const auto means = test::surface_means(solve_hierarchical(
      s, {.epsilon = 1e-4, .min_area = 1e-4, .variation_passes = 2, .variation = 0.02}, &stats));
  ASSERT_GE(stats.variation_passes.size(), 2u);
  EXPECT_GT(stats.variation_passes.front().marked, 0u);
  EXPECT_GT(stats.leaves, stats.variation_passes.front().leaves);
  EXPECT_NEAR(means.at("bottom")[0], 0.5 * 0.19982, 0.01 * 0.5 * 0.19982);
}

// The output's own refinement shares the variation passes' budget: the
// leaves and the split patches' parts stay within output_growth times the
// first solve's leaves. (With the leaves' growth held at 1.3 there is room
// left, which the Cornell box's shadows use.)
TEST(Hierarchical, TheOutputsRefinementSharesTheVariationPassesBudget) {
  HierarchicalStats stats;
  solve_hierarchical(mesh::cornell_box(),
                     {.epsilon = 1e-4, .variation_passes = 1, .max_leaf_growth = 1.3}, &stats);
  ASSERT_FALSE(stats.variation_passes.empty());
  const std::size_t first = stats.variation_passes.front().leaves;
  EXPECT_GT(stats.leaves, first);
  EXPECT_GT(stats.output_splits, 0u);
  // A split makes four of one.
  EXPECT_LE(static_cast<double>(stats.leaves + 3 * stats.output_splits),
            HierarchicalOptions{}.output_growth * static_cast<double>(first));
}

// The second final gather replays the first's rays (GatherTape): it casts
// only those of the leaves whose gather went another way (and the near
// clusters'), and gives each leaf what a gather with rays of its own gives,
// within their noise, where it moves a leaf by far more than that (the
// foot of a block's face, whose first gather saw its element's mean view
// of the floor).
TEST(Hierarchical, TheSecondFinalGatherReplaysTheFirstsRays) {
  std::map<std::string, HierarchicalStats> stats;
  std::map<std::string, mesh::PatchMesh> out;
  for (auto [name, passes, replay] :
       {std::tuple{"one", 1, true}, {"replayed", 2, true}, {"own rays", 2, false}}) {
    out.emplace(name, solve_hierarchical(mesh::cornell_box(),
                                         {.epsilon = 3e-5,
                                          .final_gathers = passes,
                                          .replay_gather_rays = replay,
                                          .gather_vertices = false},
                                         &stats[name]));
  }
  const double first = static_cast<double>(stats["one"].rays);
  EXPECT_LT(static_cast<double>(stats["replayed"].rays), 1.05 * first);
  EXPECT_GT(static_cast<double>(stats["own rays"].rays), 1.15 * first);
  // Leaf by leaf (the same leaves: the passes refine nothing), relative to
  // each surface's mean: a misplaced entry would give a leaf another
  // link's visibility.
  const mesh::PatchMesh& replayed = out.at("replayed");
  ASSERT_EQ(replayed.patch_count(), out.at("own rays").patch_count());
  const auto means = test::surface_means(replayed);
  double worst_pass = 0, worst_rays = 0, mean_rays = 0;
  for (std::uint32_t p = 0; p < replayed.patch_count(); ++p) {
    const double b = replayed.radiosity({p}).luminance();
    const double scale = means.at(replayed.surface_names[replayed.surface({p})]).luminance();
    worst_pass =
        std::max(worst_pass, std::fabs(b - out.at("one").radiosity({p}).luminance()) / scale);
    const double d = std::fabs(b - out.at("own rays").radiosity({p}).luminance()) / scale;
    worst_rays = std::max(worst_rays, d);
    mean_rays += d / static_cast<double>(replayed.patch_count());
  }
  std::printf(
      "[ measured ] by the pass %.2e at worst; against rays of its own %.2e at worst, %.1e "
      "on average\n",
      worst_pass, worst_rays, mean_rays);
  // Against rays of its own: the noise of a pool whose rays the new light
  // weighs otherwise (measured 9.6% by the pass; 1.6% against rays of its
  // own at worst, 2.6e-4 on average). (At epsilon 1e-4 the lamp's smooth links
  // (kernel_spread_weight) ended at elements large enough to reach into
  // the short block's penumbra: one floor leaf's open pool took the whole
  // lamp's visibility from its 64 rays there, 9.2% apart from its replay;
  // at 1.6e-5 2.2% and at the default 1.7%, where BF's links gave 2.1%
  // and 3.6%.)
  EXPECT_GT(worst_pass, 0.03);
  EXPECT_LT(worst_rays, 0.5 * worst_pass);
  EXPECT_LT(mean_rays, 1e-3);
}

// Point (x, y) below the unit square at height c: the four rectangles the
// point splits it into, each by Howell's corner form.
double point_below_unit_square_factor(double x, double y, double c) {
  double f = 0;
  for (double a : {x, 1 - x})
    for (double b : {y, 1 - y})
      if (a > 0 && b > 0) f += test::point_to_corner_rectangle(a / c, b / c);
  return f;
}

// A unit lamp `gap` (0.5) over a unit square of reflectance 0.5 ("bottom").
mesh::Scene lamp_over_a_square(double gap = 0.5) {
  mesh::Scene s = test::parallel_squares(gap);
  s.materials[0].emission = {};
  s.materials.push_back({"lamp", {{0, 0, 0}}, {{1, 1, 1}}, "test", 0});
  s.polygons[1].material = 1;
  return s;
}

// The coarse solve of lamp_over_a_square that the tests below look at:
// its links end high in the hierarchy.
HierarchicalOptions coarse_lamp_options() {
  return {.epsilon = 1e-3, .min_area = 1e-4, .top_edge = 0.5};
}

// Over the square's patches grouped by their radiosity (a leaf's, or a
// split leaf's part's, shared bit for bit by the patches of its fan), the
// largest difference from rho E F's exact area mean over the group (36
// points a patch), as a fraction of the square's mean.
double worst_piece_error(const mesh::PatchMesh& m) {
  std::map<double, std::pair<double, double>> pieces;  // radiosity: area, exact integral
  double total = 0, area = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    if (m.surface_names[m.surface({p})] != "bottom") continue;
    const auto t = m.triangle({p});
    double exact = 0;
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) {
        const Vec3 x = sample_triangle(t, (i + 0.5) / 6, (j + 0.5) / 6);
        exact += 0.5 * point_below_unit_square_factor(x.x, x.y, 0.5) / 36;
      }
    auto& piece = pieces[m.radiosity({p})[0]];
    piece.first += m.area({p});
    piece.second += exact * m.area({p});
    total += exact * m.area({p});
    area += m.area({p});
  }
  double error = 0;
  for (const auto& [radiosity, piece] : pieces)
    error = std::max(error, std::fabs(radiosity - piece.second / piece.first));
  return error / (total / area);
}

// A lamp over a reflecting square at a coarse epsilon, where the solve's
// links end high in the hierarchy (the leaves themselves: the output's
// own refinement off, TheOutputIsRefinedWhereItsInterpolantMissesTheGather
// has its parts): every leaf against the exact area mean
// of rho E F(x) over it (Howell's formula by a 36-point rule per exported
// patch; the patches of one leaf, a fan where finer neighbours are, share
// its radiosity bit for bit). Without the final gather the leaves under one
// coarse link share its mean (steps); with it they follow the fall-off.
TEST(Hierarchical, FinalGatherFollowsTheAnalyticFactorAcrossTheLeaves) {
  const mesh::Scene s = lamp_over_a_square();
  std::map<bool, double> worst;
  for (bool gather : {false, true}) {
    HierarchicalStats stats;
    HierarchicalOptions options = coarse_lamp_options();
    options.final_gather = gather;
    options.output_rounds = 0;
    const mesh::PatchMesh m = solve_hierarchical(s, options, &stats);
    worst[gather] = worst_piece_error(m);
    std::printf("[ measured ] final gather %s: %zu leaves, worst %.2e of the mean\n",
                gather ? "on" : "off", stats.leaves, worst[gather]);
  }
  EXPECT_LT(worst[true], 0.5 * worst[false]);
  EXPECT_LT(worst[true], 0.02);
}

// Worst vertex of lamp_over_a_square's bottom against rho E F(x) at the
// vertex (Howell's formula), as a fraction of the mean.
double worst_vertex_error(const mesh::PatchMesh& m, double gap = 0.5) {
  double error = 0, mean = 0;
  int count = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    if (m.surface_names[m.surface({p})] != "bottom") continue;
    for (mesh::VertexId v : m.corners({p})) {
      const Vec3 x = m.position(v);
      const double exact = 0.5 * point_below_unit_square_factor(x.x, x.y, gap);
      error = std::max(error, std::fabs(m.vertex_radiosity(v)[0] - exact));
      mean += exact;
      ++count;
    }
  }
  return error / (mean / count);
}

// Smooth shading from the final gather at each vertex: the lamp over a
// reflecting square again, every vertex of the bottom against rho E F(x)
// at the vertex itself (Howell's formula). The area mean of the patches
// around a vertex moves the factor's slope by half a leaf: at the
// square's edge it is the mean over leaves that lie inside.
TEST(Hierarchical, VertexRadiosityIsGatheredAtTheVertex) {
  const mesh::Scene s = lamp_over_a_square();
  std::map<bool, double> worst;
  for (bool gather : {false, true}) {
    HierarchicalOptions options = coarse_lamp_options();
    options.gather_vertices = gather;
    worst[gather] = worst_vertex_error(solve_hierarchical(s, options));
    std::printf("[ measured ] vertices %s: worst %.2e of the mean\n",
                gather ? "gathered" : "averaged", worst[gather]);
  }
  // Measured 2.0e-2 against 1.5e-1 (the ancestors' links reach the
  // vertex through their linear interpolants).
  EXPECT_LT(worst[true], 0.25 * worst[false]);
  EXPECT_LT(worst[true], 0.03);
}

// The error-based test beside BF (HierarchicalOptions::kernel_spread_weight):
// the lamp's links from a unit gap away, where its factor hardly varies
// over their ends, stay coarse, and the square's vertices follow Howell's
// fall-off through the final gather's interpolants within 1%. Measured:
// 47,256 -> 24,732 links, 558 -> 495 leaves, worst vertex 0.51% -> 0.69%
// (at a gap of 2: 13,379 -> 4,139 links, 0.23% -> 0.67%; each link's
// error is bounded by the threshold, not by the power it carries).
TEST(Hierarchical, SmoothLinksKeepTheAnalyticFallOffWithFewerLinks) {
  const double gap = 1.0;
  const mesh::Scene s = lamp_over_a_square(gap);
  std::map<double, HierarchicalStats> stats;
  std::map<double, double> worst;
  for (double weight : {0.0, 2.0}) {
    const mesh::PatchMesh m = solve_hierarchical(
        s, {.epsilon = 1e-5, .kernel_spread_weight = weight, .min_area = 1e-5}, &stats[weight]);
    worst[weight] = worst_vertex_error(m, gap);
    std::printf("[ measured ] spread weight %.0f: %zu leaves, %zu links, worst vertex %.2e\n",
                weight, stats[weight].leaves, stats[weight].links, worst[weight]);
  }
  EXPECT_LT(stats[2.0].links, 0.6 * stats[0.0].links);
  EXPECT_GT(stats[2.0].leaves, 0.85 * stats[0.0].leaves);  // the receivers still subdivided
  EXPECT_LT(worst[2.0], 0.01);
  EXPECT_LT(worst[2.0], 1.5 * worst[0.0]);
}

// Where a shadow's outline starts at a vertex (the short block's corner
// on the Cornell box's floor, lit on one side and in the block's shadow
// on the other), the radiosity at the vertex depends on the side it is
// approached from: the vertex is split into one per patch there
// (mesh::split_at_discontinuities), each with its own leaf's gather. Lit
// points 2 and 4 mm from the corner against the path-traced reference
// (16,384 paths, noise 0.5%): measured 2.8% RMS of the mean gathered, 4.2%
// averaged, the patch values 5.3% (one vertex there, the mean of its
// leaves' gathers by angle: 14.9%, and 11.0% before the second final
// gather).
TEST(Hierarchical, SmoothShadingAtTheCornerOfAShadow) {
  const mesh::Scene scene = mesh::cornell_box();
  std::vector<SurfacePoint> points;
  for (int a = -30; a <= 150; a += 30)
    for (double r : {2.0, 4.0}) {
      const double t = a * std::numbers::pi / 180;
      points.push_back({{290 + r * std::cos(t), 0, 114 + r * std::sin(t)},
                        {0, 1, 0},
                        static_cast<int>(points.size()) + 1});
    }
  const auto reference = estimate_radiosity(scene, points, {.samples = 16384});
  std::map<bool, BenchResult> result;
  for (bool gather : {false, true}) {
    const SceneSolution solved = solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical},
                                                     .hierarchical = {.gather_vertices = gather}});
    measure_error(solved.mesh, points, reference, result[gather]);
  }
  std::printf(
      "[ measured ] corner of the short block's shadow, smooth RMS of the mean: %.4f "
      "gathered, %.4f averaged (flat %.4f)\n",
      result[true].smooth.rms, result[false].smooth.rms, result[true].flat.rms);
  EXPECT_LT(result[true].smooth.rms, 0.05);
  EXPECT_LT(result[true].smooth.rms, result[false].smooth.rms);
  EXPECT_LT(result[true].smooth.rms, result[true].flat.rms);
}

// Two places where coarse links decided for the leaves under them, each
// against the path-traced reference (16,384 paths, noise about 0.6%), in
// the smooth shading users see. The short block's penumbra near the red
// wall (10 points): links from the lamp whose four rays all hit at a
// coarse floor element took the lamp from its lit part too (before: RMS
// 22%, worst 32% dark; measured now 4.6% / 8.1%). The foot of the block's
// east face (floor 1 and 3 mm from it, the face 1 and 3 mm up; 12
// points): the face's bottom leaves gathered their ancestors' view of the
// far floor, and face and floor brightened each other (before 6.5% RMS,
// worst +12%; measured now 2.3% / 5.4%).
TEST(Hierarchical, CoarseLinksDoNotDecideForTheLeavesUnderThem) {
  const mesh::Scene scene = mesh::cornell_box();
  std::vector<SurfacePoint> penumbra, foot;
  for (double x : {5.0, 10.0, 15.0, 20.0, 25.0})
    for (double z : {140.0, 150.0})
      penumbra.push_back({{x, 0, z}, {0, 1, 0}, static_cast<int>(penumbra.size()) + 1});
  const Vec3 outward = normalize(Vec3{158, 0, 50});
  for (double t : {0.3, 0.5, 0.7}) {
    const Vec3 base{290 - 50 * t, 0, 114 + 158 * t};
    for (double d : {1.0, 3.0})
      foot.push_back({base + outward * d, {0, 1, 0}, static_cast<int>(foot.size()) + 1});
    for (double h : {1.0, 3.0})
      foot.push_back({base + Vec3{0, h, 0}, outward, static_cast<int>(foot.size()) + 1});
  }
  const mesh::PatchMesh solved =
      solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical}}).mesh;
  auto relative_errors = [&](const std::vector<SurfacePoint>& points, const char* what) {
    const auto reference = estimate_radiosity(scene, points, {.samples = 16384});
    BenchResult result;
    measure_error(solved, points, reference, result);
    double worst = 0, sum_sq = 0;
    for (std::size_t k = 0; k < points.size(); ++k) {
      const double expected = reference[k].radiosity.luminance();
      const double e = (result.smooth.values[k] - expected) / expected;
      worst = std::max(worst, std::fabs(e));
      sum_sq += e * e;
    }
    const double rms = std::sqrt(sum_sq / static_cast<double>(points.size()));
    std::printf("[ measured ] %s: smooth RMS %.3f, worst %.3f against the reference\n", what, rms,
                worst);
    return std::pair{rms, worst};
  };
  const auto [penumbra_rms, penumbra_worst] = relative_errors(penumbra, "penumbra by the red wall");
  EXPECT_LT(penumbra_rms, 0.07);
  EXPECT_LT(penumbra_worst, 0.12);
  const auto [foot_rms, foot_worst] = relative_errors(foot, "foot of the short block's face");
  EXPECT_LT(foot_rms, 0.04);
  EXPECT_LT(foot_worst, 0.07);
}

// The floor 1 and 3 mm in front of the blocks' faces, three places along
// each face (48 points), against the path-traced reference (16,384 paths,
// noise about 0.5% a point): a coarse floor element's links to the walls
// and the ceiling behind a block, whose rays from all over it came out
// open, reached the leaves at the block's foot through the element's
// interpolants, though the block hides those sources from them. The
// leaves next to an occluder see those links with rays of their own
// (Hierarchy::behind_occluders).
TEST(Hierarchical, TheFloorAtABlocksFootDoesNotSeeThroughIt) {
  const mesh::Scene scene = mesh::cornell_box();
  std::vector<SurfacePoint> points;
  using Outline = std::array<std::array<double, 2>, 4>;
  for (const Outline& block : {Outline{{{130, 65}, {82, 225}, {240, 272}, {290, 114}}},
                               Outline{{{423, 247}, {265, 296}, {314, 456}, {472, 406}}}}) {
    const double cx = (block[0][0] + block[1][0] + block[2][0] + block[3][0]) / 4;
    const double cz = (block[0][1] + block[1][1] + block[2][1] + block[3][1]) / 4;
    for (int k = 0; k < 4; ++k) {
      const auto& a = block[k];
      const auto& b = block[(k + 1) % 4];
      for (double t : {0.25, 0.5, 0.75}) {
        const double x = a[0] + (b[0] - a[0]) * t, z = a[1] + (b[1] - a[1]) * t;
        double nx = b[1] - a[1], nz = a[0] - b[0];
        const double length = std::hypot(nx, nz);
        nx /= length, nz /= length;
        if (nx * (x - cx) + nz * (z - cz) < 0) nx = -nx, nz = -nz;  // away from the block
        for (double d : {1.0, 3.0})
          points.push_back(
              {{x + nx * d, 0, z + nz * d}, {0, 1, 0}, static_cast<int>(points.size()) + 1});
      }
    }
  }
  const auto reference = estimate_radiosity(scene, points, {.samples = 16384});
  std::map<bool, double> bias;
  for (bool occluders : {false, true}) {
    const SceneSolution solved = solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical},
                                                     .hierarchical = {.occluders = occluders}});
    BenchResult result;
    measure_error(solved.mesh, points, reference, result);
    double sum = 0, expected = 0;
    for (std::size_t k = 0; k < points.size(); ++k) {
      sum += result.smooth.values[k];
      expected += reference[k].radiosity.luminance();
    }
    bias[occluders] = sum / expected - 1;
    std::printf(
        "[ measured ] floor at the blocks' feet, occluders %s: smooth mean %+.2f%% against the "
        "reference\n",
        occluders ? "seen" : "not seen", 100 * bias[occluders]);
  }
  // Measured +5.7% -> +3.6% (the reference's noise on the mean: 0.1%).
  // Every far element link seen per leaf made it +3.3%: the rest is not
  // theirs (docs/accuracy.md).
  EXPECT_LT(bias[true], 0.75 * bias[false]);
  EXPECT_LT(std::fabs(bias[true]), 0.045);
}

// The output's own refinement (radiosity/hierarchy/leaf_output.h): the
// lamp over a reflecting square at a coarse epsilon, the smooth shading
// at 400 points of the square against rho E F(x) there (Howell's
// formula): where the interpolant between a leaf's vertices misses what
// the leaf gathered, it is split and its new vertices gathered.
TEST(Hierarchical, TheOutputIsRefinedWhereItsInterpolantMissesTheGather) {
  const mesh::Scene s = lamp_over_a_square();
  std::vector<SurfacePoint> points;
  std::vector<ReferenceEstimate> exact;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) {
      const Vec3 x{(i + 0.5) / 20, (j + 0.5) / 20, 0};
      points.push_back({x, {0, 0, 1}, static_cast<int>(points.size()) + 1});
      const double b = 0.5 * point_below_unit_square_factor(x.x, x.y, 0.5);
      exact.push_back({x, {b, b, b}, {}});
    }
  std::map<int, double> rms;
  for (int rounds : {0, 2}) {
    HierarchicalStats stats;
    HierarchicalOptions options = coarse_lamp_options();
    options.output_rounds = rounds;
    options.output_tolerance = 0.002;
    const mesh::PatchMesh m = solve_hierarchical(s, options, &stats);
    BenchResult result;
    measure_error(m, points, exact, result);
    rms[rounds] = result.smooth.rms;
    // The flat values (a split leaf's parts: their area means by a
    // quadratic rule, keeping the leaf's mean).
    const double worst_flat = worst_piece_error(m);
    std::printf(
        "[ measured ] output rounds %d: %zu leaves, %zu patches (%zu split), smooth RMS %.2e, "
        "worst patch %.2e of the mean\n",
        rounds, stats.leaves, stats.output_patches, stats.output_splits, rms[rounds], worst_flat);
    if (rounds > 0) {
      EXPECT_GT(stats.output_splits, 0u);
    }
    // Measured 0.83% for the leaves, 2.2% with the parts: their corners'
    // vertex values are off by up to 2% here (VertexRadiosityIsGathered-
    // AtTheVertex) and the ancestors' interpolants at a part's centre are
    // linear; the leaf's mean is kept.
    EXPECT_LT(worst_flat, rounds == 0 ? 0.015 : 0.03);
  }
  // Measured 1.47e-2 -> 7.96e-3.
  EXPECT_LT(rms[2], 0.7 * rms[0]);
}

// Relative, over the surfaces but the light and the colour channels.
template <typename Means>
double largest_surface_difference(const Means& full, const Means& hier) {
  double worst = 0;
  for (const auto& [name, rgb] : full) {
    if (name == "light") continue;
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, std::fabs(hier.at(name)[k] - rgb[k]) / rgb[k]);
  }
  return worst;
}

// Same scene, same answer as the full-matrix solve at a similar leaf size,
// within the oracle's tolerance (measured per surface).
TEST(Hierarchical, AgreesWithTheFullSolveOnTheCornellBox) {
  const auto full =
      test::surface_means(solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 40}}).mesh);
  HierarchicalStats stats;
  const auto hier = test::surface_means(
      solve_hierarchical(mesh::cornell_box(), {.epsilon = 1e-5, .min_area = 1e-5}, &stats));
  const double worst = largest_surface_difference(full, hier);
  EXPECT_LT(worst, 0.05);  // measured 3.9e-2 (5.1e-2 without the final gather)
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

// A closed 3 x 3 x 2.8 room lit by a lamp under its ceiling, at x0.
void add_closed_room(mesh::Scene& s, double x0) {
  const auto wall = test::add_material(s, {{0.6, 0.6, 0.6}}, {}, "wall");
  const auto lamp = test::add_material(s, {{0.5, 0.5, 0.5}}, {{10, 10, 10}}, "lamp");
  const double a = 3, h = 2.8;
  auto at = [x0](double x, double y, double z) { return Vec3{x0 + x, y, z}; };
  // Inward faces (counter-clockwise seen from inside).
  test::add_polygon(s, {at(0, 0, 0), at(a, 0, 0), at(a, a, 0), at(0, a, 0)}, wall, "floor");
  test::add_polygon(s, {at(0, 0, h), at(0, a, h), at(a, a, h), at(a, 0, h)}, wall, "ceiling");
  test::add_polygon(s, {at(0, 0, 0), at(0, a, 0), at(0, a, h), at(0, 0, h)}, wall, "x0");
  test::add_polygon(s, {at(a, 0, 0), at(a, 0, h), at(a, a, h), at(a, a, 0)}, wall, "x1");
  test::add_polygon(s, {at(0, 0, 0), at(0, 0, h), at(a, 0, h), at(a, 0, 0)}, wall, "y0");
  test::add_polygon(s, {at(0, a, 0), at(a, a, 0), at(a, a, h), at(0, a, h)}, wall, "y1");
  test::add_polygon(s, {at(1.2, 1.2, 2.7), at(1.2, 1.8, 2.7), at(1.8, 1.8, 2.7), at(1.8, 1.2, 2.7)},
                    lamp, "lamp");
}

// Two closed rooms side by side: neither sees into the other, and the
// links between them (the clusters' first links join every top element)
// carry nothing; the solve keeps about twice one room's links, not the
// links that cross the walls. One room alone at twice epsilon and min
// area refines to the same absolute thresholds (both are fractions of
// the scene's power and area).
TEST(Hierarchical, ClosedRoomsSideBySideKeepNoLinkThroughTheirWalls) {
  mesh::Scene one, two;
  add_closed_room(one, 0);
  add_closed_room(two, 0);
  add_closed_room(two, 4);
  HierarchicalStats alone, both;
  solve_hierarchical(one, {.epsilon = 2e-4, .min_area = 2e-4, .top_edge = 0.5}, &alone);
  solve_hierarchical(two, {.epsilon = 1e-4, .min_area = 1e-4, .top_edge = 0.5}, &both);
  std::printf(
      "[ measured ] one room: %zu links (%zu dropped); two rooms: %zu links (%zu dropped)\n",
      alone.links, alone.dropped_links, both.links, both.dropped_links);
  // Measured 2.50 and 2.07 times one room's links.
  EXPECT_GT(both.links + both.dropped_links, 2.35 * alone.links);  // the crossing links were made
  EXPECT_LT(both.links, 2.2 * alone.links);
}

// Planar cluster receivers on fine top meshes: links per leaf fall as the
// top elements shrink (measured 129.9 -> 58.5; 120, 68, 51, 47 from 24 k to
// 10^6 leaves before the receivers' shaft test). The fall is the
// refinement's: at a 20 mm top edge, 57.6 with the receivers and 55.7
// with elements alone (docs/performance.md).
TEST(Hierarchical, ClusterReceiversKeepLinksPerLeafFalling) {
  std::vector<double> leaves, per_leaf;
  const double diagonal = mesh::cornell_box().bounds().diagonal();
  for (double division : {24.0, 48.0}) {
    HierarchicalStats stats;
    solve_hierarchical(mesh::cornell_box(),
                       {.epsilon = 2e-5,
                        .min_area = 2e-5,
                        .top_edge = diagonal / division,
                        .cluster_receivers = true},
                       &stats);
    leaves.push_back(static_cast<double>(stats.leaves));
    per_leaf.push_back(static_cast<double>(stats.links) / leaves.back());
    std::printf("[ measured ] top diag/%.0f: %zu leaves, %zu links, %.1f links per leaf\n",
                division, stats.leaves, stats.links, per_leaf.back());
  }
  EXPECT_GT(leaves[1], 2.5 * leaves[0]);
  EXPECT_LT(per_leaf[1], 0.8 * per_leaf[0]);  // measured 189 -> 120
}

// The same receivers keep the furnace and the full solve's surface means.
TEST(Hierarchical, ClusterReceiversKeepTheFurnaceAndTheFullSolve) {
  // The links' own factors, without the enclosed leaves' normalisation.
  HierarchicalStats stats;
  const mesh::PatchMesh furnace =
      solve_hierarchical(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
                         {.epsilon = 2e-5,
                          .min_area = 2e-5,
                          .top_edge = 0.1,
                          .cluster_receivers = true,
                          .normalize_enclosed = false,
                          .tolerance = 1e-8},
                         &stats);
  double mean = 0, area = 0;
  for (std::uint32_t p = 0; p < furnace.patch_count(); ++p) {
    mean += furnace.radiosity({p})[0] * furnace.area({p});
    area += furnace.area({p});
  }
  std::printf("[ measured ] furnace with cluster receivers: %zu leaves, mean %.5f\n", stats.leaves,
              mean / area);
  EXPECT_NEAR(mean / area, 2.0, 0.005 * 2.0);

  const auto full =
      test::surface_means(solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 40}}).mesh);
  const auto hier = test::surface_means(solve_hierarchical(
      mesh::cornell_box(), {.epsilon = 1e-5, .top_edge = 40, .cluster_receivers = true}));
  const double worst = largest_surface_difference(full, hier);
  EXPECT_LT(worst, 0.06);
  std::printf("[ measured ] cluster receivers: largest surface difference to the full solve %.2e\n",
              worst);
}

// A plate 1 m over a floor, under a lamp at 3 m: its shadow falls on part
// of the floor's planar clusters. Receiving clusters keep a link only
// where nothing is in its shaft (shaft.h); with their samples alone they
// spread the light those saw over the shadowed members: the umbra's
// vertices came out at 0.39 of the unshadowed centre, against 0.034 now
// and 0.037 with elements alone, which the plate's underside lights
// (about 0.01 by Lambert's formula).
TEST(Hierarchical, AShadowOnPartOfAReceivingClusterIsKept) {
  mesh::Scene s;
  const auto floor = test::add_material(s, {{0.5, 0.5, 0.5}}, {}, "floor");
  const auto plate = test::add_material(s, {{0.5, 0.5, 0.5}}, {}, "plate");
  const auto lamp = test::add_material(s, {}, {{10, 10, 10}}, "lamp");
  test::add_polygon(s, {{-3, -3, 0}, {3, -3, 0}, {3, 3, 0}, {-3, 3, 0}}, floor, "floor");
  test::add_polygon(s, {{-0.3, -0.3, 1}, {0.3, -0.3, 1}, {0.3, 0.3, 1}, {-0.3, 0.3, 1}}, plate,
                    "plate top");
  test::add_polygon(s, {{-0.3, -0.3, 1}, {-0.3, 0.3, 1}, {0.3, 0.3, 1}, {0.3, -0.3, 1}}, plate,
                    "plate bottom");
  const std::vector<Vec3> lamp_corners{
      {-0.5, -0.5, 3}, {-0.5, 0.5, 3}, {0.5, 0.5, 3}, {0.5, -0.5, 3}};
  test::add_polygon(s, lamp_corners, lamp, "lamp");
  HierarchicalStats stats;
  const mesh::PatchMesh out =
      solve_hierarchical(s, {.epsilon = 1e-3, .top_edge = 0.1, .cluster_receivers = true}, &stats);
  // The floor's direct light (Lambert's formula): the umbra is where the
  // plate hides all of the lamp (|x|, |y| <= 0.2), the floor unshadowed
  // past 0.7; the plate's underside sends the floor next to nothing.
  auto direct = [&](Vec3 x) {
    double f = 0;
    for (const std::array<Vec3, 3>& t :
         {std::array<Vec3, 3>{lamp_corners[0], lamp_corners[1], lamp_corners[2]},
          std::array<Vec3, 3>{lamp_corners[0], lamp_corners[2], lamp_corners[3]}})
      f += point_triangle_form_factor(x, {0, 0, 1}, t);
    return 0.5 * 10 * f;
  };
  const double scale = direct({0, 0, 0});
  double umbra_flat = 0, umbra_smooth = 0, lit_worst = 0, lit_sum_sq = 0;
  int umbra_patches = 0, lit_patches = 0;
  for (std::uint32_t p = 0; p < out.patch_count(); ++p) {
    if (out.surface({p}) != 0) continue;
    double r = 0;  // the patch's farthest corner from the centre (max norm)
    for (const Vec3& v : out.triangle({p})) r = std::max({r, std::fabs(v.x), std::fabs(v.y)});
    if (r < 0.18) {
      umbra_flat = std::max(umbra_flat, out.radiosity({p}).luminance() / scale);
      for (const mesh::VertexId v : out.corners({p}))
        umbra_smooth = std::max(umbra_smooth, out.vertex_radiosity(v).luminance() / scale);
      ++umbra_patches;
    } else if (const Vec3 c = out.centroid({p});
               std::min(std::fabs(c.x), std::fabs(c.y)) > 0.8 && r < 2) {
      const double expected = direct(c);
      const double e = std::fabs(out.radiosity({p}).luminance() - expected) / expected;
      lit_worst = std::max(lit_worst, e);
      lit_sum_sq += e * e;
      ++lit_patches;
    }
  }
  const double lit_rms = std::sqrt(lit_sum_sq / std::max(1, lit_patches));
  std::printf(
      "[ measured ] %zu links, %zu to clusters; umbra (%d patches) at most %.4f (flat) %.4f "
      "(smooth) of the unshadowed centre; lit floor (%d patches) RMS %.4f, worst %.4f off\n",
      stats.links, stats.cluster_receiver_links, umbra_patches, umbra_flat, umbra_smooth,
      lit_patches, lit_rms, lit_worst);
  EXPECT_GT(stats.cluster_receiver_links, 1000u);  // the floor receives as clusters
  EXPECT_GT(umbra_patches, 50);
  // Measured 0.034 and 0.114 (the flat values are leaves that reach into
  // the penumbra); 0.39 and 0.40 with the samples alone.
  EXPECT_LT(umbra_smooth, 0.06);
  EXPECT_LT(umbra_flat, 0.15);
  // Measured 0.076 (0.052 with elements alone: a cluster hands all its
  // members its mean, where an element link is interpolated over its
  // leaves).
  EXPECT_LT(lit_rms, 0.10);
}

// A hierarchy larger than its memory budget stops with an input error
// naming --epsilon (classroom.mgf needs more than 9.6 GB), not bad_alloc or
// the kernel's OOM killer.
TEST(Hierarchical, LinksBeyondTheMemoryBudgetAreAClearError) {
  try {
    solve_hierarchical(mesh::cornell_box(), {.max_link_bytes = std::size_t{1} << 20});
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "--epsilon");
    EXPECT_NE(e.message().find("MB of links"), std::string::npos) << e.message();
  }
  HierarchicalStats stats;  // and within a budget that fits, the same solve runs
  solve_hierarchical(mesh::cornell_box(),
                     {.epsilon = 2e-5, .min_area = 2e-5, .max_link_bytes = std::size_t{1} << 30},
                     &stats);
  EXPECT_GT(stats.links, 0u);
}

// Coarse to fine under a link budget: where the next step of epsilon is
// predicted to pass max_links, the refinement stays at the epsilon it
// reached, and the solve is still a solve (against full rows, as above).
// Without a budget in reach it goes down to epsilon.
TEST(Hierarchical, TheLinkBudgetHoldsTheRefinementAtACoarserEpsilon) {
  HierarchicalStats free_stats, held_stats;
  solve_hierarchical(mesh::cornell_box(), {}, &free_stats);
  EXPECT_FALSE(free_stats.link_budget);
  EXPECT_EQ(free_stats.epsilon, HierarchicalOptions{}.epsilon);
  // Well under the links of the free run, so that the held step is the
  // budget's doing and not a near miss of the prediction (the last step
  // at the default epsilon came out 9% over it).
  // The budget holds the refinement's links, before those carrying
  // nothing go (HierarchicalStats::dropped_links).
  auto refined = [](const HierarchicalStats& s) { return s.links + s.dropped_links; };
  const std::size_t budget = refined(free_stats) * 7 / 10;
  const auto held = test::surface_means(
      solve_hierarchical(mesh::cornell_box(), {.max_links = budget}, &held_stats));
  std::printf(
      "[ measured ] no budget: %zu links at eps %.1e; budget %zu: %zu links at eps %.1e, residual "
      "%.1e\n",
      refined(free_stats), free_stats.epsilon, budget, refined(held_stats), held_stats.epsilon,
      held_stats.residual);
  EXPECT_GT(refined(free_stats), budget);  // else this tests nothing
  EXPECT_TRUE(held_stats.link_budget);
  EXPECT_GT(held_stats.epsilon, free_stats.epsilon);
  EXPECT_LE(refined(held_stats), budget);
  EXPECT_LT(held_stats.residual, HierarchicalOptions{}.tolerance);
  const auto full =
      test::surface_means(solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 40}}).mesh);
  EXPECT_LT(largest_surface_difference(full, held), 0.05);
}

// A top element with an edge shorter than the export's vertex grid (1e-9
// of the scene): office2.mgf has such slivers, and the search for finer
// corners on that edge recursed until the stack ran out; and a flat one.
TEST(Hierarchical, SliverTopElementsExportWithoutRunaway) {
  mesh::PatchMesh top;
  top.surface_names = {"floor", "lamp"};
  const mesh::PatchAttributes floor{0, {{0.5, 0.5, 0.5}}, {}}, lamp{1, {}, {{1, 1, 1}}};
  const auto a = top.add_vertex({0, 0, 0}), b = top.add_vertex({1, 0, 0}),
             c = top.add_vertex({1, 1e-12, 0}), d = top.add_vertex({0.5, 1, 0});
  top.add_patch(a, b, d, floor);
  top.add_patch(b, c, d, floor);  // the sliver: edge b-c is 1e-12 long
  const auto e = top.add_vertex({0, 0, 1}), f = top.add_vertex({0.5, 1, 1}),
             g = top.add_vertex({1, 0, 1});
  top.add_patch(e, f, g, lamp);  // faces down
  // And a flat one (collinear corners: no normal, zero area), which put
  // NaN into office2.mgf's solve.
  top.add_patch(top.add_vertex({0, 0.2, 0}), top.add_vertex({0.2, 0.2, 0}),
                top.add_vertex({0.4, 0.2, 0}), floor);
  const mesh::PatchMesh m = solve_hierarchical(top, {.epsilon = 1e-6, .min_area = 1e-4});
  EXPECT_GT(m.patch_count(), 3u);
  for (std::uint32_t p = 0; p < m.patch_count(); ++p)
    EXPECT_TRUE(std::isfinite(m.radiosity({p})[0]));
}

TEST(Hierarchical, ExportedLeavesAreConforming) {
  HierarchicalStats stats;
  const mesh::PatchMesh m =
      solve_hierarchical(mesh::cornell_box(), {.epsilon = 1e-4, .min_area = 1e-4}, &stats);
  const test::Conformity c = test::conformity(m);
  std::printf("[ measured ] %zu leaves exported as %zu patches, %zu T-junctions\n", stats.leaves,
              m.patch_count(), c.t_junctions);
  EXPECT_GT(m.patch_count(), stats.leaves);  // some leaves border finer ones
  EXPECT_LE(c.most_patches_per_edge, 2);
  EXPECT_EQ(c.t_junctions, 0u);
}

// Many input polygons: two facing walls of separate tiles, one wall
// emitting. Without clusters the first links join every facing pair of
// tiles; with clusters far groups of tiles exchange light as groups.
mesh::Scene tiled_walls(int tiles) {
  mesh::Scene scene;
  const std::uint32_t emitter = test::add_material(scene, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}, "lamp");
  const std::uint32_t wall = test::add_material(scene, {{0.5, 0.5, 0.5}}, {}, "wall");
  const double pitch = 4.0 / tiles, size = 0.75 * pitch;
  for (int i = 0; i < tiles; ++i)
    for (int j = 0; j < tiles; ++j) {
      const double x = i * pitch, y = j * pitch;
      const std::string name = std::to_string(i) + "_" + std::to_string(j);
      test::add_polygon(scene,
                        {{x, y, 0}, {x + size, y, 0}, {x + size, y + size, 0}, {x, y + size, 0}},
                        emitter, "lamp" + name);
      test::add_polygon(scene,
                        {{x, y, 1}, {x, y + size, 1}, {x + size, y + size, 1}, {x + size, y, 1}},
                        wall, "wall" + name);
    }
  return scene;
}

TEST(Hierarchical, ClustersAvoidQuadraticInitialLinks) {
  const mesh::Scene scene = tiled_walls(16);  // 512 tiles, 2 triangles each
  const double size = 0.75 * 4.0 / 16;
  HierarchicalStats clustered, flat;
  const HierarchicalOptions options{.epsilon = 1e-4, .min_area = 1e-4, .top_edge = 2 * size};
  const mesh::PatchMesh with = solve_hierarchical(scene, options, &clustered);
  HierarchicalOptions no_clusters = options;
  no_clusters.clusters = false;
  solve_hierarchical(scene, no_clusters, &flat);
  std::printf("[ measured ] %zu top elements: %zu links with clusters, %zu without\n",
              clustered.top_elements, clustered.links, flat.links);
  EXPECT_GT(clustered.clusters, 0u);
  EXPECT_LT(clustered.links, flat.links / 3);
  // Against the full-matrix solve of the same tiles (analytic factors).
  const auto full = test::surface_means(
      solve_scene(scene, {.mesh = {.max_edge = size},
                          .form_factors = {.method = FormFactorMethod::Analytic}})
          .mesh);
  const auto hier = test::surface_means(with);
  double full_wall = 0, hier_wall = 0;
  int walls = 0;
  for (const auto& [name, rgb] : full)
    if (name.rfind("wall", 0) == 0) full_wall += rgb[0], hier_wall += hier.at(name)[0], ++walls;
  ASSERT_EQ(walls, 16 * 16);
  std::printf("[ measured ] mean wall radiosity / full solve's: %.4f\n", hier_wall / full_wall);
  EXPECT_NEAR(hier_wall / full_wall, 1.0, 0.02)
      << hier_wall / walls << " against " << full_wall / walls;
}

// Lamps hanging just under a ceiling (corridor.mgf): each lamp's back
// lights a bright spot on the ceiling right above it, which the lamp hides
// from the floor. The top elements must keep the lamps' outlines as
// contact edges, or leaves straddle the hidden spot and the part of the
// ceiling the floor sees (corridor's floor came out 15% too bright). Nine
// 0.2 m lamps 0.06 m apart, 3 mm under the ceiling of an open 4 x 4 x 2.5 m
// room: the gaps are under the top edge / 8 but over a full-row patch / 8.
// Measured with the top edge's own spacing (10 of 36 contact edges): RMS
// 7.6% against 2.5%, floor mean 5.4% over the full solve's.
mesh::Scene lamps_under_a_ceiling() {
  mesh::Scene scene;
  const std::uint32_t floor = test::add_material(scene, {{0.5, 0.5, 0.5}}, {}, "floor");
  const std::uint32_t ceiling = test::add_material(scene, {{0.8, 0.8, 0.8}}, {}, "ceiling");
  const std::uint32_t lamp = test::add_material(scene, {}, {{1, 1, 1}}, "lamp");
  test::add_polygon(scene, {{0, 0, 0}, {4, 0, 0}, {4, 4, 0}, {0, 4, 0}}, floor, "floor");
  test::add_polygon(scene, {{0, 0, 2.5}, {0, 4, 2.5}, {4, 4, 2.5}, {4, 0, 2.5}}, ceiling,
                    "ceiling");
  const double size = 0.2, pitch = 0.26, z = 2.5 - 0.003;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const double x = 2 - 1.5 * pitch + i * pitch, y = 2 - 1.5 * pitch + j * pitch;
      const std::string name = "lamp" + std::to_string(3 * i + j);
      // Two-sided: one polygon facing down, one facing up.
      test::add_polygon(scene,
                        {{x, y, z}, {x, y + size, z}, {x + size, y + size, z}, {x + size, y, z}},
                        lamp, name + "_down");
      test::add_polygon(scene,
                        {{x, y, z}, {x + size, y, z}, {x + size, y + size, z}, {x, y + size, z}},
                        lamp, name + "_up");
    }
  return scene;
}

TEST(Hierarchical, LampOutlinesOnTheCeilingKeepTheFloorRight) {
  const mesh::Scene scene = lamps_under_a_ceiling();
  const HierarchicalOptions options{};
  mesh::MeshStats full_rows, top;
  mesh::mesh_scene(scene, {}, &full_rows);
  mesh::mesh_scene(scene, top_mesh_options(scene, options), &top);
  EXPECT_EQ(full_rows.contact_edges, 36u);
  EXPECT_EQ(top.contact_edges, full_rows.contact_edges);
  // The floor against a path-traced reference at points under the lamps.
  std::vector<SurfacePoint> points;
  SampleStream rng(3, 0x666c);
  for (int k = 0; k < 32; ++k)
    points.push_back(
        {{1.2 + 1.6 * (k % 8 + rng.next()) / 8, 1.2 + 1.6 * (k / 8 + rng.next()) / 4, 0},
         {0, 0, 1},
         k + 1});
  const auto reference = estimate_radiosity(scene, points, {.samples = 4096});
  double mean = 0, noise = 0;
  for (const auto& r : reference) mean += r.radiosity[0] / reference.size();
  for (const auto& r : reference) noise += r.standard_error[0] * r.standard_error[0];
  noise = std::sqrt(noise / reference.size()) / mean;
  BenchResult kept, lost;
  const mesh::PatchMesh with_outlines =
      solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical}, .hierarchical = options})
          .mesh;
  measure_error(with_outlines, points, reference, kept);
  // The same top edge at its own contact spacing (the outlines left out).
  mesh::MeshStats sparse;
  const mesh::PatchMesh coarse_top =
      mesh::mesh_scene(scene, {.max_edge = default_top_edge(scene)}, &sparse);
  measure_error(solve_hierarchical(coarse_top, options), points, reference, lost);
  std::printf(
      "[ measured ] floor under the lamps, RMS of the mean: %.4f with the outlines, %.4f with %zu "
      "of %zu contact edges; reference noise %.4f\n",
      kept.flat.rms, lost.flat.rms, sparse.contact_edges, full_rows.contact_edges, noise);
  EXPECT_LT(kept.flat.rms, 3 * noise);
  // The floor's mean against the full-row solve of the default mesh (its
  // own patches keep the outlines).
  const double full = test::surface_means(solve_scene(scene, {}).mesh).at("floor")[0],
               hierarchical = test::surface_means(with_outlines).at("floor")[0];
  std::printf("[ measured ] floor mean / full rows': %.4f\n", hierarchical / full);
  EXPECT_NEAR(hierarchical / full, 1.0, 0.02);
}

// A link whose few rays all hit carries nothing, so the BF oracle never
// refines it; where it is in fact partly visible (a penumbra its rays
// missed) every leaf under its receiver goes dark. On the Cornell box the
// red wall behind the tall block came out 20% too dark that way (z = 280 to
// 340 mm at y = 100 mm, against the path-traced reference); such links
// now get a second look with more rays where they could matter. Measured
// over these points: RMS 16%, worst 27% before; 6.0% and 8.7% after.
TEST(Hierarchical, PenumbraBehindTheTallBlockIsNotLost) {
  const mesh::Scene scene = mesh::cornell_box();
  std::vector<SurfacePoint> points;
  for (int k = 0; k < 12; ++k) {
    const double y = 100, z = 250 + 10 * k;
    // On the left wall's plane (its corners are not quite coplanar; the
    // reference snaps the point onto the surface).
    points.push_back({{552.8 - 3.2 * z / 559.2 + 3.2 * y / 548.8, y, z}, {-1, 0, 0}, k + 1});
  }
  const auto reference = estimate_radiosity(scene, points, {.samples = 4096});
  const mesh::PatchMesh solved =
      solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical}}).mesh;
  const std::vector<std::int64_t> found = patches_at(solved, points);
  double worst = 0, sum_sq = 0;
  for (std::size_t k = 0; k < points.size(); ++k) {
    ASSERT_GE(found[k], 0);
    const double value = solved.radiosity({static_cast<std::uint32_t>(found[k])}).luminance(),
                 expected = reference[k].radiosity.luminance();
    worst = std::max(worst, std::fabs(value - expected) / expected);
    sum_sq += (value - expected) * (value - expected) / (expected * expected);
  }
  const double rms = std::sqrt(sum_sq / points.size());
  std::printf(
      "[ measured ] red wall behind the tall block, relative to the reference: RMS %.3f, worst "
      "%.3f\n",
      rms, worst);
  // The patch values step across a steep gradient (the reference falls by
  // a fifth over 20 mm here), the reference's noise is under 2%.
  EXPECT_LT(rms, 0.08);
  EXPECT_LT(worst, 0.12);
}

// The default solve of the classic scenes converges: corridor.mgf's
// sweeps once grew without bound (10^100 after 526 sweeps) when the
// receivers' factor sums were taken before the links drew their carried
// visibility, so that the normalisation's noise and light disagreed.
TEST(Hierarchical, DefaultSolvesOfTheClassicScenesConverge) {
  const std::string root = std::string(RADIOSITY_SOURCE_DIR) + "/../shared/scenes/mgf/";
  if (!std::filesystem::exists(root + "corridor.mgf"))
    GTEST_SKIP() << "no ../shared/scenes/mgf here";
  for (const char* name : {"corridor.mgf", "cube.mgf"}) {
    const SceneSolution s =
        solve_scene(mesh::load_scene(root + name), {.solve = {.solver = SolverKind::Hierarchical}});
    const double per_leaf =
        static_cast<double>(s.hierarchical.links) / static_cast<double>(s.hierarchical.leaves);
    std::printf(
        "[ measured ] %s: %lld sweeps, residual %.2e, %zu leaves normalised, %.1f links per "
        "leaf\n",
        name, s.solve.iterations, s.solve.residual, s.normalised, per_leaf);
    EXPECT_TRUE(s.solve.converged) << name;
    EXPECT_GT(s.normalised, 0u) << name;
    // Issue 15's bound: cube.mgf 21.8 (33.0 with BF alone), corridor.mgf
    // 38.8 (56.2 before the coarser top meshes and the near clusters'
    // slack).
    EXPECT_LE(per_leaf, 50) << name;
  }
}

// What the links carry (LinkCensus) is the power the receivers gather:
// in the closed furnace each gathers its whole view at B = E / (1 - rho) =
// 2, so the links carry twice the emitted power, 2 / epsilon thresholds.
// As in the test above, the links' own factors (not normalised), whose
// area mean errs as the furnace's mean does (within 0.5%): F and B each
// within 0.5%, so what they carry within 1%. (Normalised, the furnace's
// links stay at their first, coarse cluster estimates, which sum 1.8% low;
// the enclosed leaves' normalisation takes that out of the solve.)
TEST(Hierarchical, TheLinksCarryTheFurnacesGatheredPower) {
  for (double eps : {1e-4, 1e-5}) {
    HierarchicalStats stats;
    solve_hierarchical(
        test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}),
        {.epsilon = eps, .min_area = 1e-5, .normalize_enclosed = false, .tolerance = 1e-8}, &stats);
    const double carried = stats.census.carried_thresholds * eps;
    std::printf(
        "[ measured ] furnace eps %.0e: %zu links carry %.5f emitted powers, %zu under an eighth "
        "of a threshold\n",
        eps, stats.links, carried, stats.census.under_an_eighth);
    EXPECT_NEAR(carried, 2.0, 0.01 * 2.0);
    EXPECT_LE(stats.census.under_an_eighth, stats.links);
  }
}

// The default solve of the Cornell box: links per leaf within issue 15's
// 50 (measured 43.5 with the smooth links; 61.1 with BF alone, whose
// element links between the walls grow as 1 / epsilon).
TEST(Hierarchical, TheCornellBoxsDefaultSolveKeepsLinksPerLeafUnderFifty) {
  HierarchicalStats stats, bf;
  solve_hierarchical(mesh::cornell_box(), {}, &stats);
  solve_hierarchical(mesh::cornell_box(), {.kernel_spread_weight = 0}, &bf);
  const double per_leaf = static_cast<double>(stats.links) / static_cast<double>(stats.leaves);
  const double bf_per_leaf = static_cast<double>(bf.links) / static_cast<double>(bf.leaves);
  std::printf("[ measured ] %zu leaves, %.1f links per leaf (BF alone: %zu leaves, %.1f)\n",
              stats.leaves, per_leaf, bf.leaves, bf_per_leaf);
  EXPECT_LE(per_leaf, 50);
  EXPECT_LT(per_leaf, 0.8 * bf_per_leaf);
  EXPECT_GT(static_cast<double>(stats.leaves), 0.95 * static_cast<double>(bf.leaves));
}

// The other classic scenes at a coarse epsilon (their default solves take
// 30-90 s each: bench, not CTest): they load, mesh to a bounded number of
// top elements and converge. soda.mgf's sweeps diverged (the residual grew
// 0.6% a sweep from the third pass on) where a small leaf's links summed to
// F = 2.8, until each leaf's gain was capped (gathered_factor).
// office2.mgf has surfaces with no red reflectance and dark corners: the
// ambient step's correction (c < 0) took such leaves below zero, and the
// final gather passed the negative light on (3,000 faces and 3,900
// vertices down to -2.5e-3). What is exported is never below the
// emission, faces and vertices alike.
TEST(Hierarchical, NoExportedRadiosityIsBelowTheEmission) {
  const std::string path =
      std::string(RADIOSITY_SOURCE_DIR) + "/../shared/scenes/mgf/office2/office2.mgf";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no ../shared/scenes/mgf here";
  const mesh::PatchMesh m =
      solve_scene(mesh::load_scene(path), {.solve = {.solver = SolverKind::Hierarchical},
                                           .hierarchical = {.epsilon = 1e-3}})
          .mesh;
  std::size_t below = 0;
  double lowest = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const Rgb b = m.radiosity({p}), e = m.emission({p});
    for (int c = 0; c < 3; ++c) {
      below += b[c] < e[c];
      lowest = std::min(lowest, b[c]);
    }
  }
  for (std::uint32_t v = 0; v < m.vertex_count(); ++v)
    for (int c = 0; c < 3; ++c) {
      const double b = m.vertex_radiosity({v})[c];
      below += b < 0;
      lowest = std::min(lowest, b);
    }
  EXPECT_EQ(below, 0u) << "lowest " << lowest;
}

// The default solve meshes its top elements as a soup (no OpenMesh build):
// the patch set it solves over is the one the OpenMesh mesh gave, bit for
// bit: the Cornell box on 1 and 16 threads, and graz.mgf's 200,000 top
// elements when ../shared is here.
template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

void expect_same_patch_set(const PatchSet& a, const PatchSet& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_EQ(std::memcmp(&a.origin, &b.origin, sizeof(Vec3)), 0) << what;
  EXPECT_EQ(a.scale, b.scale) << what;
  EXPECT_TRUE(same_bits(a.triangles, b.triangles)) << what;
  EXPECT_TRUE(same_bits(a.normals, b.normals)) << what;
  EXPECT_TRUE(same_bits(a.centroids, b.centroids)) << what;
  EXPECT_TRUE(same_bits(a.areas, b.areas)) << what;
  EXPECT_TRUE(same_bits(a.reflectance, b.reflectance)) << what;
  EXPECT_TRUE(same_bits(a.emission, b.emission)) << what;
  EXPECT_TRUE(same_bits(a.surface, b.surface)) << what;
  EXPECT_TRUE(same_bits(a.discontinuities, b.discontinuities)) << what;
}

TEST(Hierarchical, TheTopMeshAsASoupGivesTheMeshsPatchSet) {
  std::vector<std::pair<std::string, mesh::Scene>> scenes;
  scenes.emplace_back("Cornell box", mesh::cornell_box());
  const std::string root = std::string(RADIOSITY_SOURCE_DIR) + "/../shared/scenes/mgf/";
  if (std::filesystem::exists(root + "office1/graz.mgf"))
    scenes.emplace_back("graz.mgf", mesh::load_scene(root + "office1/graz.mgf"));
  for (const auto& [name, scene] : scenes) {
    const mesh::MeshOptions options = top_mesh_options(scene, {});
    const mesh::PatchMesh top = mesh::mesh_scene(scene, options);
    const PatchSet from_mesh = PatchSet::from_mesh(top);
    for (const int threads : name == "graz.mgf" ? std::vector{0} : std::vector{1, 16}) {
      std::optional<parallel::ThreadLimit> limit;
      if (threads > 0) limit.emplace(threads);
      const mesh::PatchSoup soup = mesh::mesh_scene_soup(scene, options);
      EXPECT_EQ(soup.surface_names, top.surface_names) << name;
      expect_same_patch_set(from_mesh, PatchSet::from_soup(soup),
                            name + " on " + std::to_string(threads) + " threads");
    }
  }
}

TEST(Hierarchical, TheClassicScenesSolveAtACoarseEpsilon) {
  const std::string root = std::string(RADIOSITY_SOURCE_DIR) + "/../shared/scenes/mgf/";
  if (!std::filesystem::exists(root + "soda.mgf")) GTEST_SKIP() << "no ../shared/scenes/mgf here";
  // soda.mgf where it diverged: every pass at 1e-3 (no coarse passes).
  const std::vector<std::pair<const char*, HierarchicalOptions>> runs = {
      {"soda.mgf", {.epsilon = 1e-3, .coarse_passes = 0}},
      {"office1/graz.mgf", {.epsilon = 1e-2}},
      {"hospital/hosp.mgf", {.epsilon = 1e-2}}};
  for (const auto& [name, options] : runs) {
    const mesh::Scene scene = mesh::load_scene(root + name);
    HierarchicalStats stats;
    const mesh::PatchMesh m = solve_hierarchical(scene, options, &stats);
    const double polygons = static_cast<double>(scene.polygons.size());
    std::printf(
        "[ measured ] %s: %zu polygons, %zu top elements, %zu links, %d passes, %lld "
        "sweeps, residual %.1e\n",
        name, scene.polygons.size(), stats.top_elements, stats.links, stats.passes,
        stats.iterations, stats.residual);
    EXPECT_LT(stats.residual, HierarchicalOptions{}.tolerance) << name;
    EXPECT_LT(stats.iterations, 60LL * stats.passes) << name;
    // At most ~6 top elements a polygon (graz.mgf's keyboards once made 25).
    EXPECT_LT(static_cast<double>(stats.top_elements), 6 * polygons) << name;
    for (std::uint32_t p = 0; p < m.patch_count(); ++p)
      ASSERT_TRUE(std::isfinite(m.radiosity({p}).max())) << name;
  }
}

}  // namespace

// Links' visibility rays share packets of eight (PackedVisibility): each
// ray counts for its own link. Over a unit square at z = 0 a plate at
// z = 0.5 covers x > 1: links of three rays each (so packets hold parts
// of three links) between strips at z = 0 and z = 1 are open where both
// ends lie at x < 1, hidden where both lie at x > 1.
TEST(Hierarchical, SharedPacketsKeepEachLinksRays) {
  mesh::PatchMesh m;
  const mesh::PatchAttributes grey{0, {{0.5, 0.5, 0.5}}, {}};
  const mesh::VertexId a = m.add_vertex({1, -1, 0.5}), b = m.add_vertex({3, -1, 0.5}),
                       c = m.add_vertex({3, 2, 0.5}), d = m.add_vertex({1, 2, 0.5});
  m.add_patch(a, b, c, grey);
  m.add_patch(a, c, d, grey);
  const PatchSet patches = PatchSet::from_mesh(m);
  const RayCaster rays(patches);
  // In the ray caster's frame (PatchSet::origin).
  auto strip = [&](double x0, double z) {
    const Vec3 o = patches.origin;
    return std::array<Vec3, 3>{Vec3{x0, 0, z} - o, Vec3{x0 + 0.4, 0, z} - o, Vec3{x0, 0.4, z} - o};
  };
  const Vec3 up{0, 0, 1}, down{0, 0, -1};
  // Open, hidden, open, hidden, ...: seven links, 21 rays.
  std::vector<hierarchy_detail::Visibility> shared(7), alone(7);
  {
    hierarchy_detail::PackedVisibility packed(rays);
    for (int k = 0; k < 7; ++k) {
      const double x = k % 2 == 0 ? 0.1 : 1.5;
      SampleStream rng(5, static_cast<std::uint64_t>(k));
      packed.add(strip(x, 0), up, strip(x, 1), down, 3, rng, &shared[k]);
    }
  }
  for (int k = 0; k < 7; ++k) {
    const double x = k % 2 == 0 ? 0.1 : 1.5;
    SampleStream rng(5, static_cast<std::uint64_t>(k));
    hierarchy_detail::PackedVisibility packed(rays);
    packed.add(strip(x, 0), up, strip(x, 1), down, 3, rng, &alone[k]);
    packed.flush();
    EXPECT_EQ(shared[k].rays, 3) << k;
    EXPECT_EQ(shared[k].open, k % 2 == 0 ? 3 : 0) << k;
    EXPECT_EQ(shared[k].open, alone[k].open) << k;
  }
}

namespace {

// Two facing triangles, R at z = 0 and S at z = 1 (in the ray caster's
// frame), and a plate at z = 0.5 over [0.3, 0.9]^2 between them.
struct PlateBetweenTriangles {
  static PatchSet plate() {
    mesh::PatchMesh m;
    const mesh::PatchAttributes grey{0, {{0.5, 0.5, 0.5}}, {}};
    const mesh::VertexId a = m.add_vertex({0.3, 0.3, 0.5}), b = m.add_vertex({0.9, 0.3, 0.5}),
                         c = m.add_vertex({0.9, 0.9, 0.5}), d = m.add_vertex({0.3, 0.9, 0.5});
    m.add_patch(a, b, c, grey);
    m.add_patch(a, c, d, grey);
    return PatchSet::from_mesh(m);
  }
  const PatchSet patches = plate();
  const RayCaster rays{patches};
  const Vec3 o = patches.origin;
  const std::array<Vec3, 3> R{Vec3{0, 0, 0} - o, Vec3{2, 0, 0} - o, Vec3{0, 2, 0} - o};
  const std::array<Vec3, 3> S{Vec3{0, 0, 1} - o, Vec3{0, 2, 1} - o, Vec3{2, 0, 1} - o};
  const Vec3 up{0, 0, 1}, down{0, 0, -1};
};

}  // namespace

// A link's carried visibility weights each ray by the factor's kernel
// (WeightedVisibility), and its rays pair the two ends' strata shifted at
// random. A plate half-way between two facing triangles hides the pairs
// whose midpoint lies over it: more of the uniform pairs (many long and
// slanted, with a small kernel) than of the kernel's. Against int K V /
// int K (0.658) and int V / A^2 (0.617) by a million independent point
// pairs (the plate's shadow test: the pair's midpoint in it), over 1,000
// links of 64 rays, the weighted fraction matches the first and the plain
// fraction of the same rays the second. With the strata paired in a fixed
// order both read 0.035 high (0.689, 0.655).
TEST(Hierarchical, CarriedVisibilityIsWeightedByTheKernel) {
  const PlateBetweenTriangles t;
  const std::array<Vec3, 3>&R = t.R, &S = t.S;
  const Vec3 o = t.o, up = t.up, down = t.down;
  double kernel = 0, kernel_open = 0, open = 0;
  const int pairs = 1'000'000;
  SampleStream reference(17, 0);
  for (int k = 0; k < pairs; ++k) {
    const Vec3 x = sample_triangle(R, reference.next(), reference.next()) + o;
    const Vec3 y = sample_triangle(S, reference.next(), reference.next()) + o;
    const Vec3 mid = (x + y) * 0.5, dxy = y - x;
    const bool hidden = mid.x > 0.3 && mid.x < 0.9 && mid.y > 0.3 && mid.y < 0.9;
    const double r2 = dot(dxy, dxy), w = dxy.z * dxy.z / (r2 * r2);
    kernel += w;
    if (!hidden) kernel_open += w, open += 1;
  }
  const double weighted_reference = kernel_open / kernel, plain_reference = open / pairs;
  double weighted = 0, plain = 0;
  const int links = 1000;
  std::vector<hierarchy_detail::WeightedVisibility> carried(links);
  std::vector<hierarchy_detail::Visibility> counted(links);
  {
    hierarchy_detail::PackedVisibility packed(t.rays);
    for (int k = 0; k < links; ++k) {
      SampleStream rng(3, static_cast<std::uint64_t>(k)), same(3, static_cast<std::uint64_t>(k));
      packed.add_weighted(R, up, S, down, 64, rng, &carried[k]);
      packed.add(R, up, S, down, 64, same, &counted[k]);
    }
  }
  for (int k = 0; k < links; ++k) {
    EXPECT_EQ(carried[k].rays, 64);
    weighted += carried[k].fraction() / links;
    plain += counted[k].fraction() / links;
  }
  std::printf(
      "[ measured ] visible fraction: kernel-weighted %.4f (reference %.4f), plain %.4f "
      "(reference %.4f)\n",
      weighted, weighted_reference, plain, plain_reference);
  ASSERT_GT(std::fabs(plain_reference - weighted_reference), 0.03);  // the case tells them apart
  EXPECT_NEAR(weighted, weighted_reference, 0.012);
  EXPECT_NEAR(plain, plain_reference, 0.012);
}

// Weighted links sharing packets get what each would alone.
TEST(Hierarchical, SharedPacketsKeepEachWeightedLinksRays) {
  const PlateBetweenTriangles t;
  const std::array<Vec3, 3>&R = t.R, &S = t.S;
  const Vec3 up = t.up, down = t.down;
  // Links of 1 to 13 rays, so that packets hold parts of several and a
  // link spans packets.
  std::vector<hierarchy_detail::WeightedVisibility> shared(13), alone(13);
  {
    hierarchy_detail::PackedVisibility packed(t.rays);
    for (int k = 0; k < 13; ++k) {
      SampleStream rng(9, static_cast<std::uint64_t>(k));
      packed.add_weighted(R, up, S, down, k + 1, rng, &shared[k]);
    }
  }
  int partial = 0;
  for (int k = 0; k < 13; ++k) {
    SampleStream rng(9, static_cast<std::uint64_t>(k));
    hierarchy_detail::PackedVisibility packed(t.rays);
    packed.add_weighted(R, up, S, down, k + 1, rng, &alone[k]);
    packed.flush();
    EXPECT_EQ(shared[k].rays, k + 1) << k;
    EXPECT_EQ(shared[k].level, alone[k].level) << k;
    partial += shared[k].level > 0 && shared[k].level < 255;
  }
  EXPECT_GT(partial, 3);  // the weights were tested, not only all-or-nothing
}

}  // namespace rad
