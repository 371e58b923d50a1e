// Google Benchmark for the kernels: a form-factor row, a Gauss-Seidel sweep,
// occlusion rays; the raw Embree rate beside the form-factor ray rate.
#include <benchmark/benchmark.h>

#include "mesh/cornell.h"
#include "mesh/mesher.h"
#include "radiosity/form_factor.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/sampling.h"
#include "radiosity/solver.h"

namespace {

using namespace rad;

struct Fixture {
  mesh::PatchMesh mesh = mesh::mesh_scene(mesh::cornell_box(), {});
  PatchSet patches = PatchSet::from_mesh(mesh);
  RayCaster rays{patches};
};
Fixture& fixture() {
  static Fixture f;
  return f;
}

void BM_PointTriangleFormFactor(benchmark::State& state) {
  const std::array<Vec3, 3> t = {Vec3{0, 0, 1}, Vec3{0, 1, 1}, Vec3{1, 1, 1}};
  double x = 0.1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(point_triangle_form_factor({x, 0.2, 0}, {0, 0, 1}, t));
    x += 1e-9;
  }
}
BENCHMARK(BM_PointTriangleFormFactor);

// All rows of the default Cornell mesh (time per row = time / rows).
void BM_FormFactorRows(benchmark::State& state) {
  Fixture& f = fixture();
  std::uint64_t rays = 0;
  for (auto _ : state) {
    FormFactorStats stats;
    const FormFactorMatrix F = compute_form_factors(f.patches, f.rays, {}, &stats);
    rays += stats.rays;
    benchmark::DoNotOptimize(F.entries());
  }
  state.counters["rays/s"] =
      benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
  state.counters["rows"] = static_cast<double>(f.patches.size());
}
BENCHMARK(BM_FormFactorRows)->Unit(benchmark::kMillisecond)->Iterations(2);

void BM_GaussSeidelSolve(benchmark::State& state) {
  Fixture& f = fixture();
  static const FormFactorMatrix F = compute_form_factors(f.patches, f.rays, {}, nullptr);
  for (auto _ : state) {
    const SolveResult r = solve_radiosity(F, f.patches.areas, f.patches.reflectance,
                                          f.patches.emission, {.tolerance = 1e-6});
    state.counters["sweeps"] = static_cast<double>(r.iterations);
  }
}
BENCHMARK(BM_GaussSeidelSolve)->Unit(benchmark::kMillisecond);

void BM_RawOcclusionRays(benchmark::State& state) {
  Fixture& f = fixture();
  const std::size_t n = f.patches.size();
  SampleStream rng(3, 0);
  std::uint64_t rays = 0;
  for (auto _ : state) {
    const std::size_t a = static_cast<std::size_t>(rng.next() * n),
                      b = static_cast<std::size_t>(rng.next() * n);
    const Vec3 from = f.patches.centroids[a] + f.patches.normals[a] * f.rays.offset();
    const Vec3 to = f.patches.centroids[b] + f.patches.normals[b] * f.rays.offset();
    benchmark::DoNotOptimize(f.rays.occluded(from, to));
    ++rays;
  }
  state.counters["rays/s"] =
      benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RawOcclusionRays);

}  // namespace

BENCHMARK_MAIN();
