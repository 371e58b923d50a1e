#include "radiosity/scene_solver.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <vector>

#include "mesh/cornell.h"
#include "mesh/gltf/writer.h"
#include "mesh/mesher.h"
#include "mesh/scene.h"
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
  if (record.resettable()) {
    EXPECT_LT(peaks.at("small"), peaks.at("big") - kBig / 2);
  }
  EXPECT_TRUE(record.finish().empty());
}

// glTF through the default pipeline. Surfaces are compared by their plane
// and material (glTF has no OBJ groups, and Blender triangulates): the
// area-weighted mean luminance of every plane of the OBJ's solution.
std::map<std::array<long, 5>, double> plane_means(const mesh::PatchMesh& m) {
  std::map<std::array<long, 5>, std::array<double, 2>> sums;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const Vec3 n = m.normal({p});
    const std::array<long, 5> key{std::lround(m.reflectance({p})[0] * 1000), std::lround(n.x * 10),
                                  std::lround(n.y * 10), std::lround(n.z * 10),
                                  std::lround(dot(n, m.centroid({p})) / 10)};
    sums[key][0] += m.radiosity({p}).luminance() * m.area({p});
    sums[key][1] += m.area({p});
  }
  std::map<std::array<long, 5>, double> out;
  for (const auto& [key, s] : sums) out[key] = s[0] / s[1];
  return out;
}

// Every lit plane of `expected` (above 1% of the brightest wall's mean) has
// the same mean in `got` within `tolerance`; returns the worst difference.
double worst_plane_difference(const mesh::PatchMesh& expected, const mesh::PatchMesh& got,
                              double tolerance, const char* what) {
  const auto a = plane_means(expected), b = plane_means(got);
  double worst = 0, brightest = 0;
  for (const auto& [key, mean] : a) brightest = std::max(brightest, key[0] == 780 ? 0.0 : mean);
  for (const auto& [key, mean] : a) {
    if (key[0] == 780 || mean < 0.01 * brightest) continue;  // the lamp; the dark insides
    if (!b.count(key)) {
      ADD_FAILURE() << what << ": no plane at " << key[4] * 10;
      continue;
    }
    worst = std::max(worst, std::fabs(b.at(key) / mean - 1));
    EXPECT_NEAR(b.at(key) / mean, 1, tolerance) << what << ": plane " << key[4] * 10;
  }
  std::printf("[ measured ] %s: worst plane mean %.2f%% off the OBJ's\n", what, 100 * worst);
  return worst;
}

const SceneSolveOptions kDefault{.solve = {.solver = SolverKind::Hierarchical}};

TEST(Gltf, BlendersExportOfTheCornellBoxSolvesLikeTheObj) {
  // Blender's defaults make every material double-sided: the back copies
  // (walls seen from outside, blocks from inside) must not change the room.
  const std::string dir = std::string(RADIOSITY_SOURCE_DIR) + "/scenes/";
  const SceneSolution obj = solve_scene(mesh::load_scene(dir + "cornell.obj"), kDefault);
  const SceneSolution gltf = solve_scene(mesh::load_scene(dir + "cornell_blender.glb"), kDefault);
  worst_plane_difference(obj.mesh, gltf.mesh, 0.0075, "Blender's .glb");  // 0.40% measured
}

TEST(Gltf, TheCornellBoxWrittenAndReadBackSolvesLikeTheObj) {
  test::TempDir dir;
  const mesh::Scene scene =
      mesh::load_scene(std::string(RADIOSITY_SOURCE_DIR) + "/scenes/cornell.obj");
  // The scene as the project writes it: its polygons meshed as coarsely as
  // they go, with their materials in the extras.
  mesh::write_gltf(mesh::mesh_scene(scene, {.max_edge = 1e300, .contact_edges = false}),
                   dir.file("cornell.gltf"), {});
  const SceneSolution obj = solve_scene(scene, kDefault);
  const SceneSolution gltf = solve_scene(mesh::load_scene(dir.file("cornell.gltf")), kDefault);
  worst_plane_difference(obj.mesh, gltf.mesh, 0.0075, "written and read back");  // 0.40%
}

TEST(Gltf, AFurnaceReadFromAGlbIsUniformToATenthOfAPercent) {
  // Exact: B = E / (1 - rho) on every face and vertex of the closed cube.
  test::TempDir dir;
  const double rho = 0.9;
  mesh::write_gltf(mesh::mesh_scene(test::closed_cube(1.0, {{rho, rho, rho}}, {{1, 1, 1}}),
                                    {.max_edge = 1e300, .contact_edges = false}),
                   dir.file("furnace.glb"), {});
  const SceneSolution s = solve_scene(mesh::load_scene(dir.file("furnace.glb")), kDefault);
  for (std::uint32_t p = 0; p < s.mesh.patch_count(); ++p)
    EXPECT_NEAR(s.mesh.radiosity({p})[0] * (1 - rho), 1, 1e-3);
  for (std::uint32_t v = 0; v < s.mesh.vertex_count(); ++v)
    EXPECT_NEAR(s.mesh.vertex_radiosity({v})[0] * (1 - rho), 1, 1e-3);
}

}  // namespace
}  // namespace rad
