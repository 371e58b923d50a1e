#include "radiosity/scene_solver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <vector>

#include "mesh/cornell.h"
#include "radiosity/bench.h"
#include "radiosity/reference.h"
#include "radiosity/stage_memory.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

TEST(CornellBox, ColourBleedsFromTheSideWalls) {
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 60}});
  EXPECT_TRUE(s.solve.converged);
  // Floor strips next to the red (x ~ 550) and green (x = 0) walls.
  Rgb near_red, near_green;
  for (std::uint32_t p = 0; p < s.mesh.patch_count(); ++p) {
    if (s.mesh.surface_names[s.mesh.surface({p})] != "floor") continue;
    const Vec3 c = s.mesh.centroid({p});
    if (c.z < 50) continue;  // away from the open front
    if (c.x > 480) near_red = near_red + s.mesh.radiosity({p}) * s.mesh.area({p});
    if (c.x < 70) near_green = near_green + s.mesh.radiosity({p}) * s.mesh.area({p});
  }
  EXPECT_GT(near_red[0] / near_red[1], 1.1 * near_green[0] / near_green[1]);
  EXPECT_GT(near_green[1] / near_green[0], 1.1 * near_red[1] / near_red[0]);
  // Everything lit is finite and the light itself is brightest.
  const auto means = test::surface_means(s.mesh);
  for (const auto& [name, b] : means)
    if (name != "light") {
      EXPECT_LT(b.max(), means.at("light").max()) << name;
    }
}

TEST(CornellBox, SameAnswerTranslatedFarFromTheOrigin) {
  const mesh::Scene base = mesh::cornell_box();
  mesh::Scene far = base;
  for (mesh::Polygon& p : far.polygons)
    for (Vec3& v : p.vertices) v += Vec3{1e6, -1e6, 1e6};
  const SceneSolveOptions options{.mesh = {.max_edge = 80}};
  const auto a = test::surface_means(solve_scene(base, options).mesh);
  const auto b = test::surface_means(solve_scene(far, options).mesh);
  for (const auto& [name, rgb] : a)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(b.at(name)[k], rgb[k], 0.005 * rgb[k] + 1e-9) << name << " " << k;
}

TEST(CornellBox, ReportsCountsAndStages) {
  const SceneSolution s = solve_scene(mesh::cornell_box(), {.mesh = {.max_edge = 100}});
  EXPECT_EQ(s.mesh_stats.patches, s.mesh.patch_count());
  EXPECT_GT(s.links, s.mesh.patch_count());
  EXPECT_LT(s.links, s.mesh.patch_count() * s.mesh.patch_count());  // sparse: not every pair
  EXPECT_GT(s.rays, 0u);
  for (const char* stage : {"mesh", "form_factors", "solve"})
    EXPECT_TRUE(s.stage_seconds.contains(stage));
}

// What users see is the smooth vertex radiosity (the PLY's colours, the
// image). Averaged across the blocks' footprints and the lamp's outline it
// was twice the patch values' error on the floor and four times on the
// ceiling (9.5% and 10.6% against 4.0% and 2.7%); split at the contact
// edges it is below them. The default solve (hierarchical) and its
// adaptive form, 1,024 bench points against 2,048-path references (point
// noise about 1.5%).
TEST(CornellBox, SmoothShadingIsNoWorseThanThePatchValues) {
  const mesh::Scene scene = mesh::cornell_box();
  const auto points = bench_points(scene, 1024, 3);
  const auto reference = estimate_radiosity(scene, points, {.samples = 2048});
  for (const bool adaptive : {false, true}) {
    BenchResult r;
    // What `radiosity solve` runs: the hierarchical solver.
    measure_error(solve_scene(scene, {.solve = {.solver = SolverKind::Hierarchical},
                                      .adaptive = {.enabled = adaptive}})
                      .mesh,
                  points, reference, r);
    std::printf(
        "[ measured ] %s: smooth RMS %.4f, flat %.4f; floor %.4f against %.4f, ceiling "
        "%.4f against %.4f\n",
        adaptive ? "adaptive" : "default", r.smooth.rms, r.flat.rms,
        r.smooth.surface_rms.at("floor"), r.flat.surface_rms.at("floor"),
        r.smooth.surface_rms.at("ceiling"), r.flat.surface_rms.at("ceiling"));
    EXPECT_LT(r.smooth.rms, 1.2 * r.flat.rms);
    for (const char* surface : {"floor", "ceiling"})
      EXPECT_LT(r.smooth.surface_rms.at(surface), 1.2 * r.flat.surface_rms.at(surface)) << surface;
  }
}

// Each stage's peak is its own: a stage that touches 256 MB records it,
// the next stage, after that memory is freed, records far less (where the
// kernel lets the high-water mark be reset), and a stage entered again
// keeps its largest peak.
TEST(StageMemory, EachStageRecordsItsOwnPeak) {
  StageMemory& record = StageMemory::process();
  record.finish();
  constexpr std::size_t kBig = 256u << 20;
  record.enter("big");
  {
    std::vector<char> block(kBig);
    for (std::size_t i = 0; i < block.size(); i += 4096) block[i] = 1;
    volatile char sink = block[kBig / 2];
    (void)sink;
  }
  record.enter("small");
  record.enter("big");
  const auto peaks = record.finish();
  ASSERT_TRUE(peaks.count("big") && peaks.count("small"));
  EXPECT_GE(peaks.at("big"), kBig);
  if (record.resettable()) EXPECT_LT(peaks.at("small"), peaks.at("big") - kBig / 2);
  EXPECT_TRUE(record.finish().empty());
}

}  // namespace
}  // namespace rad
