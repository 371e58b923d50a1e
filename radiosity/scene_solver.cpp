#include "radiosity/scene_solver.h"

#include <chrono>

#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/shading.h"

namespace rad {

namespace {
std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

Stopwatch::Stopwatch() : start_ns_(now_ns()) {}
double Stopwatch::seconds() const { return static_cast<double>(now_ns() - start_ns_) * 1e-9; }
void Stopwatch::restart() { start_ns_ = now_ns(); }

SceneSolution solve_scene(const mesh::Scene& scene, const SceneSolveOptions& options,
                          const ProgressFn& progress) {
  SceneSolution solution;
  Stopwatch clock;
  if (progress) progress("mesh", 0.0);
  solution.mesh = mesh::mesh_scene(scene, options.mesh, &solution.mesh_stats);
  if (progress) progress("mesh", 1.0);
  solution.stage_seconds["mesh"] = clock.seconds();

  clock.restart();
  const PatchSet patches = PatchSet::from_mesh(solution.mesh);
  const RayCaster rays(patches);
  FormFactorStats ff_stats;
  const FormFactorMatrix F = compute_form_factors(patches, rays, options.form_factors, &ff_stats, progress);
  solution.links = ff_stats.entries;
  solution.rays = ff_stats.rays;
  solution.form_factor_bytes = F.memory_bytes();
  solution.stage_seconds["form_factors"] = clock.seconds();

  clock.restart();
  SolveOptions solve_options = options.solve;
  if (solve_options.solver == SolverKind::BlockGaussSeidel && solve_options.block_keys.empty())
    solve_options.block_keys = spatial_keys(patches);
  solution.solve = solve_radiosity(F, patches.areas, patches.reflectance, patches.emission,
                                   solve_options, progress);
  for (std::uint32_t i = 0; i < patches.size(); ++i)
    solution.mesh.set_radiosity({i}, solution.solve.radiosity[i]);
  average_vertex_radiosity(solution.mesh);
  solution.stage_seconds["solve"] = clock.seconds();
  return solution;
}

}  // namespace rad
