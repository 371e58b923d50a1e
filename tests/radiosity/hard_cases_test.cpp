// Where radiosity codes usually fail: albedo near 1, near-singular geometry,
// precision, open scenes, conservation. Each test asserts a bound.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "mesh/cornell.h"
#include "radiosity/bench.h"
#include "radiosity/coverage.h"
#include "radiosity/ray_caster.h"
#include "radiosity/reference.h"
#include "radiosity/scene_solver.h"
#include "radiosity/solver.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

constexpr double kPi = std::numbers::pi;

// Parallel coaxial a x b rectangles a distance c apart (Howell C-11).
double parallel_rectangles(double a, double b, double c) {
  const double X = a / c, Y = b / c;
  const double x1 = 1 + X * X, y1 = 1 + Y * Y;
  return 2 / (kPi * X * Y) *
         (std::log(std::sqrt(x1 * y1 / (x1 + Y * Y))) +
          X * std::sqrt(y1) * std::atan(X / std::sqrt(y1)) +
          Y * std::sqrt(x1) * std::atan(Y / std::sqrt(x1)) - X * std::atan(X) - Y * std::atan(Y));
}

class HighAlbedoFurnace : public ::testing::TestWithParam<double> {};

// B = E / (1 - rho): 100 at 0.99, 1000 at 0.999. The error bound of the
// iteration is residual / (1 - rho), so the tolerance is set from it; the
// analytic method's rows sum to 1 to float precision, as a closed scene needs.
TEST_P(HighAlbedoFurnace, ConvergesToEOverOneMinusRho) {
  const double rho = GetParam();
  const test::Solved s =
      test::form_factors_of(test::closed_cube(1.0, {{rho, rho, rho}}, {{1, 1, 1}}), 0.34,
                            {.method = FormFactorMethod::Analytic});
  for (SolverKind kind :
       {SolverKind::GaussSeidel, SolverKind::BlockGaussSeidel, SolverKind::Southwell}) {
    const SolveResult r =
        solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
                        {.solver = kind, .tolerance = 1e-5 * (1 - rho)});
    std::printf("[ measured ] rho %.3f %s: %lld iterations, residual %.2e\n", rho,
                solver_name(kind).c_str(), r.iterations, r.residual);
    EXPECT_TRUE(r.converged);
    const double expected = 1 / (1 - rho);
    for (const Rgb& b : r.radiosity)
      for (int k = 0; k < 3; ++k) {
        ASSERT_TRUE(std::isfinite(b[k]));
        EXPECT_NEAR(b[k], expected, 1e-4 * expected) << solver_name(kind);
      }
  }
}
INSTANTIATE_TEST_SUITE_P(Albedo, HighAlbedoFurnace, ::testing::Values(0.99, 0.999));

// The furnace through the default pipeline (solve_scene with the default
// options but the solver): every exported face and vertex within 0.1% of
// E / (1 - rho). A row-sum error e becomes e / (1 - rho) in B, 1000 e at
// rho = 0.999, so this holds only because enclosed receivers' factors are
// normalised (coverage.h) and the iterations take the ambient step.
struct FurnaceCase {
  SolverKind solver;
  double rho;
};
class DefaultFurnace : public ::testing::TestWithParam<FurnaceCase> {};

void expect_uniform(const mesh::PatchMesh& m, double expected, double tolerance,
                    const std::string& what) {
  double worst_face = 0, worst_vertex = 0;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p)
    for (int k = 0; k < 3; ++k)
      worst_face = std::max(worst_face, std::fabs(m.radiosity({p})[k] / expected - 1));
  for (std::uint32_t v = 0; v < m.vertex_count(); ++v)
    for (int k = 0; k < 3; ++k)
      worst_vertex = std::max(worst_vertex, std::fabs(m.vertex_radiosity({v})[k] / expected - 1));
  std::printf("[ measured ] %s: %zu faces, worst face %.2e, worst vertex %.2e\n", what.c_str(),
              m.patch_count(), worst_face, worst_vertex);
  EXPECT_LT(worst_face, tolerance) << what;
  EXPECT_LT(worst_vertex, tolerance) << what;
}

TEST_P(DefaultFurnace, EveryFaceAndVertexWithinATenthOfAPercent) {
  const auto [solver, rho] = GetParam();
  const SceneSolution s = solve_scene(test::closed_cube(1.0, {{rho, rho, rho}}, {{1, 1, 1}}),
                                      {.solve = {.solver = solver}});
  expect_uniform(s.mesh, 1 / (1 - rho), 1e-3, solver_name(solver) + " rho " + std::to_string(rho));
  // A uniformly lit enclosure needs nothing below the top elements.
  if (solver == SolverKind::Hierarchical) {
    EXPECT_LE(s.hierarchical.leaves, 10000u);
    EXPECT_EQ(s.hierarchical.leaves, s.hierarchical.top_elements);
  }
}
INSTANTIATE_TEST_SUITE_P(Solvers, DefaultFurnace,
                         ::testing::Values(FurnaceCase{SolverKind::Hierarchical, 0.9},
                                           FurnaceCase{SolverKind::Hierarchical, 0.99},
                                           FurnaceCase{SolverKind::Hierarchical, 0.999},
                                           FurnaceCase{SolverKind::GaussSeidel, 0.9},
                                           FurnaceCase{SolverKind::GaussSeidel, 0.99},
                                           FurnaceCase{SolverKind::GaussSeidel, 0.999},
                                           FurnaceCase{SolverKind::BlockGaussSeidel, 0.999},
                                           FurnaceCase{SolverKind::Jacobi, 0.999},
                                           FurnaceCase{SolverKind::Southwell, 0.999}));

// A closed box with an occluder floating inside it (a closed block, all
// of it emitting and reflecting alike): still B = E / (1 - rho) on every
// face of both, shadows and all.
TEST(HardCases, FurnaceWithAnInnerOccluder) {
  const double rho = 0.9;
  mesh::Scene scene = test::closed_cube(1.0, {{rho, rho, rho}}, {{1, 1, 1}});
  test::add_block(scene, {0.3, 0.35, 0.2}, {0.6, 0.65, 0.55}, 0);
  for (SolverKind solver : {SolverKind::Hierarchical, SolverKind::GaussSeidel}) {
    const SceneSolution s = solve_scene(scene, {.solve = {.solver = solver}});
    expect_uniform(s.mesh, 1 / (1 - rho), 1e-3, "occluder, " + solver_name(solver));
  }
}

// An open scene's factors add up to the fraction of each receiver's
// hemisphere that meets geometry, here estimated independently by 2,048
// cosine rays per patch (coverage.h, on the solved mesh). The open box
// (no top) emits E = 1 everywhere and reflects rho = 1e-3, so that
// B = E + rho F_total (E + O(rho)) and F_total = (B - 1) / rho to 0.1%.
// Its bottom's mean covered fraction is 1 - 0.19982 (parallel squares),
// each side's 1 - 0.20004 (perpendicular squares).
struct CoverageMatch {
  double rms = 0, noise = 0, worst = 0;  // area RMS of F - c, its rays' share, worst beyond 4 sigma
  double mean = 0;                       // the mean total factor of surface `mean_of`
};

// Each patch's total factor (B - 1) / rho (E = 1, rho small) against its
// covered fraction from n cosine rays (coverage.h, on the solved mesh):
// within 4 sigma and what the factors themselves may err by on one patch,
// 4% of F. Every patch, or those of surface `only`.
CoverageMatch expect_factors_match_coverage(const SceneSolution& s, double rho,
                                            const std::string& what, const std::string& mean_of,
                                            const std::string& only = "") {
  const PatchSet patches = PatchSet::from_mesh(s.mesh);
  const RayCaster rays(patches);
  const int n = 2048;
  const std::vector<Coverage> covered = coverage(patches, rays, {.rays = n, .seed = 99});
  double sum_sq = 0, noise_sq = 0, area = 0, surface = 0, surface_area = 0;
  CoverageMatch out;
  for (std::uint32_t p = 0; p < patches.size(); ++p) {
    const std::string& name = s.mesh.surface_names[patches.surface[p]];
    const double total = (s.mesh.radiosity({p})[0] - 1) / rho;
    if (name == mean_of) surface += total * patches.areas[p], surface_area += patches.areas[p];
    if (!only.empty() && name != only) continue;
    const double c = covered[p].covered_fraction();
    // Binomial standard error (stratification only lowers it).
    const double sigma = std::sqrt(std::max(c * (1 - c), 1.0 / n) / n);
    EXPECT_LT(std::fabs(total - c), 4 * sigma + 0.04)
        << what << " patch " << p << ": F " << total << ", covered " << c;
    out.worst = std::max(out.worst, std::fabs(total - c) - 4 * sigma);
    sum_sq += (total - c) * (total - c) * patches.areas[p];
    noise_sq += sigma * sigma * patches.areas[p];
    area += patches.areas[p];
  }
  out.rms = std::sqrt(sum_sq / area);
  out.noise = std::sqrt(noise_sq / area);
  out.mean = surface / surface_area;
  std::printf(
      "[ measured ] %s: total factor against covered fraction RMS %.2e (rays' noise %.2e), "
      "worst %.3f beyond 4 sigma; %s's mean %.5f\n",
      what.c_str(), out.rms, out.noise, out.worst, mean_of.c_str(), out.mean);
  return out;
}

TEST(HardCases, OpenBoxFactorsAddUpToTheCoveredFraction) {
  const double rho = 1e-3;
  for (SolverKind solver : {SolverKind::Hierarchical, SolverKind::GaussSeidel}) {
    const SceneSolution s = solve_scene(
        test::open_box(1.0, {{rho, rho, rho}}, {{1, 1, 1}}),
        {.solve = {.solver = solver, .tolerance = 1e-10}, .hierarchical = {.tolerance = 1e-10}});
    const CoverageMatch m =
        expect_factors_match_coverage(s, rho, "open box, " + solver_name(solver), "z0");
    // The factors' own RMS error (the rays' noise taken out) within 1%.
    EXPECT_LT(m.rms * m.rms - m.noise * m.noise, 1e-4) << solver_name(solver);
    EXPECT_NEAR(m.mean, 1 - 0.19982, 2e-3) << solver_name(solver);
  }
}

// A strip 2 cm under a large plate, like the top of a lamp housing under
// the classroom's ceiling: its top sees almost nothing but the plate.
// The plate's cluster, sampled by area from the strip, put its few points
// on the far part of the plate (the strip's top gathered 1-3% of its
// hemisphere at a coarse epsilon, and the classroom's housings came out
// 99% dark); the final gather's cosine rays from each leaf and point
// (near_cluster_light, multiple importance sampling) find it.
TEST(HardCases, AStripJustUnderAPlateGathersThePlate) {
  const double rho = 1e-3;
  mesh::Scene scene;
  const std::uint32_t m = test::add_material(scene, {{rho, rho, rho}}, {{1, 1, 1}});
  // The plate large, so that the strip's links to it carry little of
  // the scene's power and stay at the clusters (the classroom's ceiling).
  test::add_polygon(scene, {{0, 0, 1}, {0, 20, 1}, {20, 20, 1}, {20, 0, 1}}, m, "plate");
  const double z = 0.98;
  test::add_polygon(scene, {{9.96, 9.3, z}, {10.04, 9.3, z}, {10.04, 10.7, z}, {9.96, 10.7, z}}, m,
                    "strip top");
  test::add_polygon(scene, {{9.96, 9.3, z}, {9.96, 10.7, z}, {10.04, 10.7, z}, {10.04, 9.3, z}}, m,
                    "strip bottom");
  // Every patch of the strip's top at a coarse epsilon, where its links
  // to the plate stay at the clusters (the plate over it is left out: its
  // leaves end coarser than the strip's shadow on it, a limit of the
  // refinement). Measured: the top's mean total factor 0.289 before,
  // 1.0002 now; at the default epsilon 0.273 before, 1.0006 now.
  const SceneSolution coarse =
      solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical},
                          .hierarchical = {.epsilon = 1e-3, .tolerance = 1e-10}});
  EXPECT_GT(
      expect_factors_match_coverage(coarse, rho, "strip, epsilon 1e-3", "strip top", "strip top")
          .mean,
      0.99);
  const SceneSolution fine = solve_scene(
      scene, {.solve = {.solver = SolverKind::Hierarchical}, .hierarchical = {.tolerance = 1e-10}});
  double top = 0, area = 0;
  for (std::uint32_t p = 0; p < fine.mesh.patch_count(); ++p)
    if (fine.mesh.surface_names[fine.mesh.surface({p})] == "strip top") {
      top += (fine.mesh.radiosity({p})[0] - 1) / rho * fine.mesh.area({p});
      area += fine.mesh.area({p});
    }
  std::printf("[ measured ] strip, default epsilon: the top's mean total factor %.4f\n",
              top / area);
  EXPECT_GT(top / area, 0.97);
}

// A polygon facing `normal` (the corners' order turned to match).
void add_facing(mesh::Scene& scene, std::vector<Vec3> corners, Vec3 normal, std::uint32_t m,
                const std::string& group) {
  if (dot(cross(corners[1] - corners[0], corners[2] - corners[0]), normal) < 0)
    std::ranges::reverse(corners);
  test::add_polygon(scene, std::move(corners), m, group);
}

// office2.mgf's lamp: a trough 20 cm wide, open below, its top 4 cm under
// a white ceiling, a tube inside. The ceiling over it is lit by the room,
// which the trough hides from a band about 30 cm wide: a shadow of the
// indirect light that no one link carries (each brings under a hundredth
// of the ceiling's light), all of them together do. Across the band, the
// default output's smooth and flat values against the path-traced
// reference.
TEST(HardCases, TheCeilingOverAHangingLampKeepsItsShadow) {
  const double h = 2.8;
  mesh::Scene scene = test::closed_cube(1.0, {{0.7, 0.7, 0.7}}, {{0, 0, 0}});
  // The room 3 x 3 x 2.8 m, its floor and walls in 25 cm tiles, as a
  // furnished room's light comes from many small sources.
  std::vector<mesh::Polygon> tiles;
  for (const mesh::Polygon& p : scene.polygons) {
    std::vector<Vec3> c;
    for (const Vec3& v : p.vertices) c.push_back({v.x * 3, v.y * 3, v.z * h});
    const bool ceiling = p.group == "z1";
    const int n = ceiling ? 1 : 12;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        auto at = [&](double u, double v) {
          return c[0] + (c[1] - c[0]) * (u / n) + (c[3] - c[0]) * (v / n);
        };
        tiles.push_back({.vertices = {at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)},
                         .material = p.material,
                         .group = p.group});
      }
  }
  scene.polygons = std::move(tiles);
  const std::uint32_t grey = test::add_material(scene, {{0.8, 0.8, 0.8}}, {{0, 0, 0}}, "grey");
  const std::uint32_t tube =
      test::add_material(scene, {{0.4, 0.4, 0.4}}, {{400, 400, 400}}, "tube");
  // The trough's profile (y, z), outside and 2 mm in, from x0 to x1.
  auto trough = [&](double inset, double sign) {
    const double x0 = 1.1 + inset, x1 = 2.5 - inset;
    const double y[4] = {1.40 + inset, 1.46 + inset, 1.54 - inset, 1.60 - inset};
    const double z[4] = {h - 0.12 - inset, h - 0.04 - inset, h - 0.04 - inset, h - 0.12 - inset};
    for (int k = 0; k < 3; ++k) {
      const Vec3 outward = {0, z[k + 1] - z[k] == 0 ? 0 : (k == 0 ? -1.0 : 1.0), 1};
      add_facing(
          scene,
          {{x0, y[k], z[k]}, {x1, y[k], z[k]}, {x1, y[k + 1], z[k + 1]}, {x0, y[k + 1], z[k + 1]}},
          outward * sign, grey, "trough");
    }
    for (double x : {x0, x1})
      add_facing(scene, {{x, y[0], z[0]}, {x, y[1], z[1]}, {x, y[2], z[2]}, {x, y[3], z[3]}},
                 Vec3{x == x0 ? -1.0 : 1.0, 0, 0} * sign, grey, "trough");
  };
  trough(0, 1);
  trough(0.002, -1);
  add_facing(scene,
             {{1.15, 1.48, h - 0.06},
              {2.45, 1.48, h - 0.06},
              {2.45, 1.52, h - 0.06},
              {1.15, 1.52, h - 0.06}},
             {0, 0, -1}, tube, "tube");
  std::vector<SurfacePoint> points;
  for (double x : {1.3, 1.8})
    for (int k = 0; k <= 25; ++k)
      points.push_back({.position = {x, 1.0 + 0.04 * k, h}, .normal = {0, 0, -1}});
  const auto reference = estimate_radiosity(scene, points, {.samples = 131072});
  double stderr_max = 0, lowest = INFINITY, highest = 0;
  for (const ReferenceEstimate& r : reference) {
    stderr_max = std::max(stderr_max, r.standard_error[0] / r.radiosity[0]);
    lowest = std::min(lowest, r.radiosity[0]);
    highest = std::max(highest, r.radiosity[0]);
  }
  const SceneSolution s = solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical}});
  BenchResult result;
  measure_error(s.mesh, points, reference, result);
  std::printf(
      "[ measured ] ceiling over the trough: reference %.3f to %.3f (relative standard error up "
      "to %.4f); smooth RMS %.4f, worst %.4f; flat RMS %.4f, worst %.4f (of the mean)\n",
      lowest, highest, stderr_max, result.smooth.rms, result.smooth.max, result.flat.rms,
      result.flat.max);
  // The reference's noise is about 1% of the mean here. Measured: smooth
  // RMS 1.8%, worst point 3.8%, flat RMS 3.1%, worst 14.5%, since the
  // trough's outline is on the ceiling's mesh (mesh/surfaces.cpp kNearGap
  // an eighth: its 4 cm gap is under an eighth of its size, 0.37 m); with
  // the band's leaves straddling the outline, smooth RMS 2.3%, worst 7.6%,
  // flat worst 10%; before the faint links carried their own visibility,
  // 4.1%, 13.5%, 16%, the band's middle a quarter too bright.
  EXPECT_LT(result.smooth.rms, 0.025);
  EXPECT_LT(result.smooth.max, 0.06);
  EXPECT_LT(result.flat.max, 0.17);
}

// The default solve's error at `points` against the path-traced
// reference of `samples` paths a point, and the reference's largest
// relative standard error there.
struct AgainstReference {
  BenchResult result;
  double stderr_max = 0;
};
AgainstReference default_against_reference(const mesh::Scene& scene,
                                           const std::vector<SurfacePoint>& points, int samples) {
  const auto reference = estimate_radiosity(scene, points, {.samples = samples});
  const SceneSolution s = solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical}});
  AgainstReference out;
  measure_error(s.mesh, points, reference, out.result);
  for (const ReferenceEstimate& r : reference)
    out.stderr_max = std::max(out.stderr_max, r.standard_error[0] / r.radiosity[0]);
  return out;
}

// cube.mgf's lamp: a 1 m square emitting both ways, hung 1 cm under the
// ceiling of a 6 x 6 x 4 m room. The ceiling square over it comes out
// 60 times the walls' radiosity and reaches the room only through the
// gap: from the far wall a strip a few cm wide of it is visible. Two ways
// that light leaked: a wall element's link to the square, strong enough
// unoccluded to outweigh many thresholds, judged hidden after 20 rays and
// then carried with its 4 own rays, one of which got through (cube.mgf's
// wall 7% bright over a square metre); and the enclosed leaves'
// normalisation, which took each leaf's factor error at the radiosity of
// its noisiest links, those to the square. Along the wall under the lamp
// and over the room, the default output against the path-traced
// reference.
TEST(HardCases, AWallSeesTheCeilingOverAHangingLampOnlyThroughTheGap) {
  // The ceiling in nine rectangles, one of them over the lamp (as
  // cube.mgf's), or one polygon, whose mesh then takes the lamp's outline
  // from the near-contact edges (mesh/surfaces.cpp).
  for (const bool split_ceiling : {true, false}) {
    const double a = 6, h = 4;
    mesh::Scene scene = test::closed_cube(1.0, {{0.7, 0.7, 0.7}}, {{0, 0, 0}});
    for (mesh::Polygon& p : scene.polygons)
      for (Vec3& v : p.vertices) v = {v.x * a, v.y * a, v.z * h};
    if (split_ceiling) {
      std::erase_if(scene.polygons, [](const mesh::Polygon& p) { return p.group == "z1"; });
      const double cuts[4] = {0, 2.5, 3.5, a};
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          add_facing(scene,
                     {{cuts[i], cuts[j], h},
                      {cuts[i + 1], cuts[j], h},
                      {cuts[i + 1], cuts[j + 1], h},
                      {cuts[i], cuts[j + 1], h}},
                     {0, 0, -1}, 0, "ceiling");
    }
    const std::uint32_t lamp =
        test::add_material(scene, {{0.5, 0.5, 0.5}}, {{400, 400, 400}}, "lamp");
    const double z = h - 0.01;
    const std::vector<Vec3> square = {{2.5, 2.5, z}, {3.5, 2.5, z}, {3.5, 3.5, z}, {2.5, 3.5, z}};
    add_facing(scene, square, {0, 0, -1}, lamp, "lamp");
    std::vector<std::size_t> back;  // the lamp's top, as MGF's two-sided surfaces are made
    mesh::add_back_copy(scene, scene.polygons.back(), lamp, back);
    mesh::shift_back_copies(scene, back);
    std::vector<SurfacePoint> points;
    for (double x : {2.6, 3.0, 3.4})
      for (double zk : {2.4, 2.8, 3.2, 3.6})
        points.push_back({.position = {x, a, zk}, .normal = {0, -1, 0}});
    // And the rest of the room, which the cavity's light reaches only
    // through the gap too.
    for (const Vec3 p : {Vec3{1, 1, 0}, Vec3{3, 3, 0}, Vec3{5, 2, 0}})
      points.push_back({.position = p, .normal = {0, 0, 1}});
    for (const Vec3 p : {Vec3{1, 1, h}, Vec3{3, 4.5, h}})
      points.push_back({.position = p, .normal = {0, 0, -1}});
    points.push_back({.position = {0, 3, 2}, .normal = {1, 0, 0}});
    const auto [result, stderr_max] = default_against_reference(scene, points, 65536);
    std::printf(
        "[ measured ] %s ceiling, the room around the lamp: reference relative standard error up "
        "to %.4f; smooth RMS %.4f, worst %.4f; flat RMS %.4f, worst %.4f (of the mean)\n",
        split_ceiling ? "split" : "one-polygon", stderr_max, result.smooth.rms, result.smooth.max,
        result.flat.rms, result.flat.max);
    // The reference's noise is up to 0.9% a point. Measured, split: smooth
    // RMS 0.9%, worst 1.8%, flat RMS 2.0% (with 16 rays for every second
    // look the worst was 6.1%; without the normalisation's cap, gather.cpp
    // normalised_light, RMS 35%, the whole room bright). One polygon:
    // smooth RMS 1.7%, worst 5.6% (one vertex; its patch 1.1%), flat RMS
    // 1.7% (without the near-contact edges every point 5-9% bright).
    EXPECT_LT(result.smooth.rms, split_ceiling ? 0.015 : 0.025);
    EXPECT_LT(result.smooth.max, split_ceiling ? 0.035 : 0.08);
    EXPECT_LT(result.flat.rms, 0.03);
  }
}

// corridor.mgf's lamps: a 40 cm square emitting both ways, 2 cm under the
// ceiling. The ceiling over it is lit 30 times as brightly as the rest,
// and falls off within a few centimetres of the lamp's outline. The
// vertices there are gathered at the vertex, on the bright side of that
// fall, and a coarse patch's interpolant spread them over the dim
// ceiling (corridor.mgf: the smooth output 67% bright at a bench point
// 1 cm off a lamp). Across the outline, the default output's smooth
// values against the path-traced reference, each relative to the larger
// of the two and the points' mean, as the bench's local error.
TEST(HardCases, TheCeilingAroundALampJustUnderItStaysDimPastTheOutline) {
  // A hall as the corridor's, 20 x 20 x 10 m: its top elements are
  // metres long and the leaves at the outline centimetres.
  const double a = 20, h = 10;
  mesh::Scene scene = test::closed_cube(1.0, {{0.7, 0.7, 0.7}}, {{0, 0, 0}});
  for (mesh::Polygon& p : scene.polygons)
    for (Vec3& v : p.vertices) v = {v.x * a, v.y * a, v.z * h};
  const std::uint32_t lamp = test::add_material(scene, {{0, 0, 0}}, {{400, 400, 400}}, "lamp");
  const double z = h - 0.02, lo = a / 2 - 0.2, hi = a / 2 + 0.2;
  add_facing(scene, {{lo, lo, z}, {hi, lo, z}, {hi, hi, z}, {lo, hi, z}}, {0, 0, -1}, lamp, "lamp");
  std::vector<std::size_t> back;  // the lamp's top, as MGF's two-sided surfaces are made
  mesh::add_back_copy(scene, scene.polygons.back(), lamp, back);
  mesh::shift_back_copies(scene, back);
  std::vector<SurfacePoint> points;
  for (double d : {0.01, 0.02, 0.04, 0.07, 0.1, 0.15, 0.25, 0.4})
    for (double y : {0.0, 0.13})
      points.push_back({.position = {hi + d, a / 2 + y, h}, .normal = {0, 0, -1}});
  for (double x : {0.0, 0.1})  // over the lamp
    points.push_back({.position = {a / 2 + x, a / 2 + 0.05, h}, .normal = {0, 0, -1}});
  const auto [result, stderr_max] = default_against_reference(scene, points, 65536);
  std::printf(
      "[ measured ] the ceiling around the lamp: reference relative standard error up to %.4f; "
      "smooth local RMS %.4f; flat local RMS %.4f\n",
      stderr_max, result.smooth.rms_local, result.flat.rms_local);
  // The reference's noise is up to 6% of the dim points (0.2% of the
  // points' mean). Measured: smooth local RMS 21.5%, flat 23.4%; the
  // points 2 and 4 cm off the outline (reference 40 and 13, the ceiling
  // over the lamp 278) come out 61 and 35. Without the limit (shading.h)
  // smooth 51%, those points 91 and 51.
  EXPECT_LT(result.smooth.rms_local, 0.3);
  EXPECT_LT(result.smooth.rms_local, result.flat.rms_local);
}

// A block standing on the furnace's floor (no bottom face): the floor
// under it sees only the block's back faces and keeps B = E; everywhere
// else B = E / (1 - rho). Smooth shading must keep both sides of the
// footprint's outline apart: every vertex of a patch has its patch's
// value (vertices averaged across the outline would come out near 5.5).
TEST(HardCases, FurnaceWithABlockStandingOnItsFloor) {
  const double rho = 0.9;
  mesh::Scene scene = test::closed_cube(1.0, {{rho, rho, rho}}, {{1, 1, 1}});
  test::add_block(scene, {0.3, 0.35, 0.0}, {0.6, 0.65, 0.4}, 0, false);
  for (SolverKind solver : {SolverKind::Hierarchical, SolverKind::GaussSeidel}) {
    const SceneSolution s = solve_scene(scene, {.solve = {.solver = solver}});
    const mesh::PatchMesh& m = s.mesh;
    double worst_face = 0, worst_vertex = 0;
    std::size_t under = 0;
    for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
      const Vec3 c = m.centroid({p});
      const bool footprint = m.surface_names[m.surface({p})] == "z0" && c.x > 0.3 && c.x < 0.6 &&
                             c.y > 0.35 && c.y < 0.65;
      const double expected = footprint ? 1.0 : 1 / (1 - rho);
      under += footprint ? 1 : 0;
      worst_face = std::max(worst_face, std::fabs(m.radiosity({p})[0] / expected - 1));
      for (mesh::VertexId v : m.corners({p}))
        worst_vertex = std::max(worst_vertex, std::fabs(m.vertex_radiosity(v)[0] / expected - 1));
    }
    std::printf(
        "[ measured ] block on the floor, %s: %zu patches under it, worst face %.2e, "
        "worst vertex %.2e\n",
        solver_name(solver).c_str(), under, worst_face, worst_vertex);
    EXPECT_GT(under, 0u);
    EXPECT_LT(worst_face, 1e-3) << solver_name(solver);
    EXPECT_LT(worst_vertex, 1e-3) << solver_name(solver);
  }
}

TEST(HardCases, SampledRowsNeverSendMoreThanEverything) {
  // The default sampled method on the same closed cube, its rows as
  // estimated (not normalised): noisy but never above 1, so even
  // rho = 0.999 converges, to a finite answer.
  const test::Solved s =
      test::form_factors_of(test::closed_cube(1.0, {{0.999, 0.999, 0.999}}, {{1, 1, 1}}), 0.34,
                            {.normalize_enclosed = false});
  for (std::size_t i = 0; i < s.patches.size(); ++i) EXPECT_LE(s.F.row_sum(i), 1.0 + 1e-6);
  const SolveResult r =
      solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission, {});
  EXPECT_TRUE(r.converged);
  for (const Rgb& b : r.radiosity)
    EXPECT_TRUE(std::isfinite(b[0]) && b[0] > 0 && b[0] <= 1000 * (1 + 1e-6));
}

TEST(HardCases, PerpendicularPatchesWithACommonEdge) {
  // The kernel is singular along the shared edge; the analytic inner
  // integral keeps the estimate bounded and right.
  const test::Solved s = test::form_factors_of(test::perpendicular_squares(), 0.05);
  EXPECT_NEAR(test::surface_form_factor(s, 0, 1), 0.20004, 0.003 * 0.20004);
}

TEST(HardCases, ParallelPlatesAThousandthApart) {
  const double exact = parallel_rectangles(1, 1, 1e-3);  // 0.998...
  ASSERT_GT(exact, 0.997);
  for (FormFactorMethod method : {FormFactorMethod::Raytrace, FormFactorMethod::Analytic}) {
    const test::Solved s =
        test::form_factors_of(test::parallel_squares(1e-3), 0.1, {.method = method});
    const double f = test::surface_form_factor(s, 0, 1);
    std::printf("[ measured ] plates 1e-3 apart, %s: %.6f vs %.6f\n",
                form_factor_method_name(method).c_str(), f, exact);
    EXPECT_NEAR(f, exact, 2e-3) << form_factor_method_name(method);
  }
}

TEST(HardCases, TinyPatchNextToAHugeOne) {
  // A 1e-3 x 1e-3 square (area ratio 1e6) facing a unit square 0.5 away, both
  // centred: F(tiny -> huge) is the point value; reciprocity gives the other.
  mesh::Scene s;
  s.source = "tiny_huge";
  const auto m = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(
      s, {{-0.0005, -0.0005, 0}, {0.0005, -0.0005, 0}, {0.0005, 0.0005, 0}, {-0.0005, 0.0005, 0}},
      m);
  test::add_polygon(s, {{-0.5, -0.5, 0.5}, {-0.5, 0.5, 0.5}, {0.5, 0.5, 0.5}, {0.5, -0.5, 0.5}}, m);
  const test::Solved solved = test::form_factors_of(s, 0.1);
  // Four corner rectangles with X = Y = 1 (Howell C-11's point form).
  const double exact = 4 * test::point_to_corner_rectangle(1, 1);
  EXPECT_NEAR(test::surface_form_factor(solved, 0, 1), exact, 0.01 * exact);
  EXPECT_NEAR(test::surface_form_factor(solved, 1, 0), exact * 1e-6, 0.01 * exact * 1e-6);
}

TEST(HardCases, LongSliver) {
  // A 1 x 0.01 strip under a parallel 1 x 0.01 strip 0.1 away.
  mesh::Scene s;
  s.source = "slivers";
  const auto m = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 0.01, 0}, {0, 0.01, 0}}, m);
  test::add_polygon(s, {{0, 0, 0.1}, {0, 0.01, 0.1}, {1, 0.01, 0.1}, {1, 0, 0.1}}, m);
  const test::Solved solved = test::form_factors_of(s, 0.05);
  const double exact = parallel_rectangles(1, 0.01, 0.1);
  EXPECT_NEAR(test::surface_form_factor(solved, 0, 1), exact, 0.01 * exact);
}

TEST(HardCases, CoplanarAndBackFacingPairsExchangeNothing) {
  mesh::Scene s;
  s.source = "coplanar";
  const auto m = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  test::add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, m);  // faces +z
  test::add_polygon(s, {{2, 0, 0}, {3, 0, 0}, {3, 1, 0}, {2, 1, 0}}, m);  // coplanar
  test::add_polygon(s, {{0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}, m);  // above, facing away (+z)
  const test::Solved solved = test::form_factors_of(s, 0.3);
  EXPECT_EQ(solved.F.entries(), 0u);
}

// Radiosity is invariant under translation and uniform scaling: the mesher
// snaps each surface to a grid relative to its own extent, so a moved or
// scaled copy gets the same mesh and the same (scaled) samples, and the
// radiosities agree far inside the 0.5% (measured: 1e-8 or better).
// Scales of 1e-20 and 1e9 reach Embree's float at the limits (its edge
// tests underflowed at 1e-20 and every shadow was lost, the floor 2.3 times
// too bright): the ray caster hands Embree the scene scaled to size ~1.
TEST(HardCases, TranslatedAndScaledCornellBoxGiveTheSameRadiosity) {
  const mesh::Scene base = mesh::cornell_box();
  const auto reference = test::surface_means(solve_scene(base, {.mesh = {.max_edge = 70}}).mesh);
  for (const auto& [offset, scale] : std::vector<std::pair<double, double>>{
           {1e6, 1.0}, {0.0, 1e-3}, {0.0, 1e3}, {0.0, 1e-20}, {0.0, 1e9}}) {
    mesh::Scene moved = base;
    for (mesh::Polygon& p : moved.polygons)
      for (Vec3& v : p.vertices) v = v * scale + Vec3{offset, offset, -offset};
    const auto means =
        test::surface_means(solve_scene(moved, {.mesh = {.max_edge = 70 * scale}}).mesh);
    double worst = 0;
    for (const auto& [name, rgb] : reference)
      worst = std::max(worst, std::fabs(means.at(name)[1] - rgb[1]) / rgb[1]);
    std::printf("[ measured ] offset %g, scale %g: largest surface difference %.2e\n", offset,
                scale, worst);
    for (const auto& [name, rgb] : reference)
      for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(means.at(name)[k], rgb[k], 1e-4 * rgb[k])
            << name << " offset " << offset << " scale " << scale;
  }
}

// Emitted power = absorbed + escaped through the open front, where
// absorbed = sum A_i (1 - rho_i) H_i, H_i = sum_j F_ij B_j, and
// escaped = sum A_i B_i (1 - sum_j F_ij). It holds only as far as the
// sampled factors are reciprocal, so it checks them too.
TEST(HardCases, CornellBoxConservesPower) {
  const test::Solved s = test::form_factors_of(mesh::cornell_box(), 60);
  const SolveResult r = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                        s.patches.emission, {.tolerance = 1e-8});
  for (int k = 0; k < 3; ++k) {
    double emitted = 0, absorbed = 0, escaped = 0;
    for (std::size_t i = 0; i < s.patches.size(); ++i) {
      double h = 0;
      for (std::size_t e = s.F.row_start[i]; e < s.F.row_start[i + 1]; ++e)
        h += s.F.value[e] * r.radiosity[s.F.column[e]][k];
      emitted += s.patches.areas[i] * s.patches.emission[i][k];
      absorbed += s.patches.areas[i] * (1 - s.patches.reflectance[i][k]) * h;
      escaped += s.patches.areas[i] * r.radiosity[i][k] * (1 - s.F.row_sum(i));
    }
    std::printf("[ measured ] channel %d: (absorbed + escaped) / emitted = %.5f (escaped %.3f)\n",
                k, (absorbed + escaped) / emitted, escaped / emitted);
    EXPECT_NEAR(absorbed + escaped, emitted, 0.005 * emitted) << "channel " << k;
  }
}

TEST(HardCases, OpenSceneManyEmittersAndAReflectingEmitter) {
  // Two facing squares that both emit and reflect, nothing else: open, so
  // energy escapes; B_a = E_a + rho F B_b with F = 0.19982 for each.
  mesh::Scene s = test::parallel_squares(1.0);
  s.materials[0].emission = {{2, 1, 0.5}};
  const SceneSolution solution =
      solve_scene(s, {.mesh = {.max_edge = 0.2}, .solve = {.tolerance = 1e-10}});
  const double F = 0.19982, rho = 0.5;
  // Symmetric: B = E / (1 - rho F) for the surface mean (patch values vary).
  double mean = 0, area = 0;
  for (std::uint32_t p = 0; p < solution.mesh.patch_count(); ++p) {
    mean += solution.mesh.radiosity({p})[0] * solution.mesh.area({p});
    area += solution.mesh.area({p});
  }
  mean /= area;
  EXPECT_NEAR(mean, 2 / (1 - rho * F), 0.005 * 2 / (1 - rho * F));
}

}  // namespace
}  // namespace rad
