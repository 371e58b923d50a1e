#include "radiosity/scene_solver.h"

#include <chrono>

#include "mesh/input_error.h"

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
double Stopwatch::seconds() const {
  return static_cast<double>(now_ns() - start_ns_) * 1e-9;
}
void Stopwatch::restart() {
  start_ns_ = now_ns();
}

SceneSolution solve_scene(const mesh::Scene& scene, const SceneSolveOptions& options,
                          const ProgressFn& progress) {
  SceneSolution solution;
  Stopwatch clock;
  if (options.solve.solver == SolverKind::Hierarchical) {
    HierarchicalOptions h = options.hierarchical;
    h.seed = options.form_factors.seed;
    solution.mesh = solve_hierarchical(scene, h, &solution.hierarchical, progress);
    const HierarchicalStats& st = solution.hierarchical;
    solution.mesh_stats.patches = solution.mesh.patch_count();
    solution.mesh_stats.vertices = solution.mesh.vertex_count();
    solution.mesh_stats.surfaces = solution.mesh.surface_count();
    solution.links = st.links;
    solution.rays = st.rays;
    solution.form_factor_bytes = st.links * st.link_bytes + st.elements * st.element_bytes;
    solution.solve.iterations = st.iterations;
    solution.solve.residual = st.residual;
    solution.solve.converged = st.residual < h.tolerance;
    solution.stage_seconds["form_factors"] = st.refine_seconds;  // links and their visibility
    solution.stage_seconds["solve"] = st.sweep_seconds;
    solution.stage_seconds["mesh"] =
        std::max(0.0, clock.seconds() - st.refine_seconds - st.sweep_seconds);
    return solution;
  }
  if (progress) progress("mesh", 0.0);
  solution.mesh = mesh::mesh_scene(scene, options.mesh, &solution.mesh_stats);
  if (progress) progress("mesh", 1.0);
  solution.stage_seconds["mesh"] = clock.seconds();

  // Full rows store up to n^2 / 2 entries: refuse what cannot fit rather
  // than run out of memory hours later.
  const std::size_t n = solution.mesh.patch_count();
  if (n > options.max_full_patches)
    throw InputError("--max-edge", "the mesh has " + std::to_string(n) +
                                       " patches; full form-factor rows allow at most " +
                                       std::to_string(options.max_full_patches) +
                                       " (a larger --max-edge, or --solver hierarchical)");
  clock.restart();
  const PatchSet patches = PatchSet::from_mesh(solution.mesh);
  const RayCaster rays(patches);
  FormFactorStats ff_stats;
  const FormFactorMatrix F =
      compute_form_factors(patches, rays, options.form_factors, &ff_stats, progress);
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
