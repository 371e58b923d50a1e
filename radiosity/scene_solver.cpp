#include "radiosity/scene_solver.h"

#include <chrono>

#include "mesh/input_error.h"

#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/shading.h"
#include "radiosity/stage_memory.h"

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

namespace {

// Form factors and solve on the mesh already in the solution.
void solve_full_rows(SceneSolution& solution, const SceneSolveOptions& options,
                     const ProgressFn& progress) {
  // Full rows store up to n^2 / 2 entries: refuse what cannot fit rather
  // than run out of memory hours later.
  const std::size_t n = solution.mesh.patch_count();
  if (n > options.max_full_patches)
    throw InputError("--max-edge", "the mesh has " + std::to_string(n) +
                                       " patches; full form-factor rows allow at most " +
                                       std::to_string(options.max_full_patches) +
                                       " (a larger --max-edge, or --solver hierarchical)");
  Stopwatch clock;
  StageMemory::process().enter("form_factors");
  const PatchSet patches = PatchSet::from_mesh(solution.mesh);
  const RayCaster rays(patches);
  FormFactorStats ff_stats;
  const FormFactorMatrix F =
      compute_form_factors(patches, rays, options.form_factors, &ff_stats, progress);
  solution.links = ff_stats.entries;
  solution.rays = ff_stats.rays;
  solution.normalised = ff_stats.enclosed_rows;
  solution.normalised_deviation = ff_stats.enclosed_deviation;
  solution.form_factor_bytes = F.memory_bytes();
  solution.bvh_bytes = rays.memory_bytes();
  solution.stage_seconds["form_factors"] = clock.seconds();

  clock.restart();
  StageMemory::process().enter("solve");
  SolveOptions solve_options = options.solve;
  if (solve_options.solver == SolverKind::BlockGaussSeidel && solve_options.block_keys.empty())
    solve_options.block_keys = spatial_keys(patches);
  solution.solve = solve_radiosity(F, patches.areas, patches.reflectance, patches.emission,
                                   solve_options, progress);
  for (std::uint32_t i = 0; i < patches.size(); ++i)
    solution.mesh.set_radiosity({i}, solution.solve.radiosity[i]);
  average_vertex_radiosity(solution.mesh);
  solution.stage_seconds["solve"] = clock.seconds();
}

void copy_hierarchical_stats(SceneSolution& solution, const HierarchicalOptions& h) {
  const HierarchicalStats& st = solution.hierarchical;
  solution.links = st.links;
  solution.rays = st.rays;
  solution.form_factor_bytes = st.memory.links + st.memory.samples + st.memory.elements;
  solution.bvh_bytes = st.bvh_bytes;
  solution.solve.iterations = st.iterations;
  solution.solve.residual = st.residual;
  solution.solve.converged = st.residual < h.tolerance;
  solution.stage_seconds["form_factors"] = st.refine_seconds;  // links and their visibility
  solution.stage_seconds["solve"] = st.sweep_seconds + st.gather_seconds;
  solution.normalised = st.normalised_leaves;
  solution.normalised_deviation = st.normalised_deviation;
}

HierarchicalOptions hierarchical_options(const SceneSolveOptions& options) {
  HierarchicalOptions h = options.hierarchical;
  h.seed = options.form_factors.seed;
  return h;
}

// One pass's solve on the mesh in the solution: full rows over its
// patches, or the hierarchical solver with them as its top elements (the
// solution's mesh becomes the leaves).
void solve_pass(SceneSolution& solution, const SceneSolveOptions& options,
                const ProgressFn& progress) {
  if (options.solve.solver != SolverKind::Hierarchical) {
    solve_full_rows(solution, options, progress);
    return;
  }
  HierarchicalOptions h = hierarchical_options(options);
  // The loop plans on the unsplit leaves (solve_scene splits the last).
  h.gather_vertices = false;
  solution.top_mesh = std::move(solution.mesh);
  solution.mesh = solve_hierarchical(solution.top_mesh, h, &solution.hierarchical, progress);
  copy_hierarchical_stats(solution, h);
}

// The hierarchical solver's uniform solve over its top mesh, with
// `adaptive` the variation passes inside the hierarchy.
SceneSolution solve_hierarchical_scene(const mesh::Scene& scene, const SceneSolveOptions& options,
                                       const ProgressFn& progress, bool adaptive) {
  SceneSolution solution;
  Stopwatch clock;
  HierarchicalOptions h = hierarchical_options(options);
  if (adaptive) {
    const AdaptiveOptions& a = options.adaptive;
    h.variation_passes = std::max(0, a.max_passes - 1);
    h.variation = a.variation;
    if (a.max_growth_over_start > 0) h.max_leaf_growth = a.max_growth_over_start;
  }
  StageMemory::process().enter("mesh");  // and the hierarchy's top level
  solution.mesh = solve_hierarchical(
      mesh::mesh_scene_soup(scene, top_mesh_options(scene, h, options.mesh), &solution.mesh_stats),
      h, &solution.hierarchical, progress);
  solution.mesh_stats.patches = solution.mesh.patch_count();
  solution.mesh_stats.vertices = solution.mesh.vertex_count();
  solution.mesh_stats.surfaces = solution.mesh.surface_count();
  copy_hierarchical_stats(solution, h);
  const HierarchicalStats& st = solution.hierarchical;
  solution.stage_seconds["mesh"] =
      std::max(0.0, clock.seconds() - st.refine_seconds - st.sweep_seconds - st.gather_seconds);
  if (adaptive) {
    solution.adaptive_passes = st.variation_passes;
    for (AdaptivePass& pass : solution.adaptive_passes)
      pass.min_angle_degrees = solution.mesh_stats.min_angle_degrees;
  }
  return solution;
}

// The adaptive loop (adaptive.h): each pass meshes with the size field the
// previous pass planned and starts its solve from the previous solution.
SceneSolution solve_adaptive(const mesh::Scene& scene, const SceneSolveOptions& options,
                             const ProgressFn& progress) {
  AdaptiveOptions a = options.adaptive;
  const bool hierarchical = options.solve.solver == SolverKind::Hierarchical;
  if (hierarchical && !a.remesh_hierarchical)
    return solve_hierarchical_scene(scene, options, progress, true);
  // Both solvers start from diagonal / 10. (The hierarchical solver's own
  // top mesh, diagonal / 6, was tried: on the Cornell bench 1.35% RMS in
  // 5.5 s at twice its 413 top elements, against 1.40% in 5.2 s from
  // 1,117; adaptive_test's hierarchical run then gained nothing on its
  // start.)
  mesh::MeshOptions start = options.mesh;
  start.max_edge = a.start_edge > 0 ? a.start_edge : scene.bounds().diagonal() / 10;
  // Contact edges at the spacing of the default full-row mesh, whatever
  // the start: at start edge / 8 most of corridor.mgf's lamp outlines were
  // dropped (docs/performance.md, contact edges).
  if (start.contact_spacing <= 0)
    start.contact_spacing = mesh::refined_contact_spacing(scene, start.max_edge);
  const double start_edge = start.max_edge;
  const double min_edge = a.min_edge > 0 ? a.min_edge : start_edge / 32;
  SceneSolution solution;
  mesh::SizeField field;
  std::shared_ptr<const SurfaceLocator> near_solved;  // over solution.mesh, once per pass
  RefinementPlan plan;
  // Patches of the last mesh meshed (with the hierarchical solver the solved
  // mesh is its leaves, finer than the top elements the budget counts).
  std::size_t meshed = 0;
  for (int pass = 0; pass < std::max(1, a.max_passes); ++pass) {
    Stopwatch pass_clock;
    SceneSolution next;
    SceneSolveOptions o = options;
    o.mesh = start;
    o.mesh.min_size = min_edge;
    // A halved patch becomes about four, not exactly: where the mesh comes
    // out over the budget, halve fewer patches (worst first) and mesh again.
    for (int attempt = 0;; ++attempt) {
      o.mesh.size_field = field;
      StageMemory::process().enter("mesh");
      next.mesh = mesh::mesh_scene(scene, o.mesh, &next.mesh_stats);
      const std::size_t n = next.mesh.patch_count(), before = meshed;
      if (pass == 0 || n <= a.max_patches || attempt == 3 || plan.marked == 0 || n <= before) break;
      const double fits = static_cast<double>(a.max_patches - std::min(a.max_patches, before)) /
                          static_cast<double>(n - before);
      plan = plan.halving(static_cast<std::size_t>(0.95 * fits * plan.marked));
      field = size_field(near_solved, plan.target);
    }
    next.stage_seconds["mesh"] = pass_clock.seconds();
    meshed = next.mesh.patch_count();
    if (pass == 0 && a.max_growth_over_start > 0)
      a.max_patches =
          std::min(a.max_patches,
                   static_cast<std::size_t>(a.max_growth_over_start * static_cast<double>(meshed)));
    // The hierarchical solver needs no start: its sweeps are cheap next to
    // its links (0.02 of 0.6 s on the Cornell box).
    if (pass > 0 && o.solve.solver != SolverKind::Hierarchical)
      o.solve.initial = carry_radiosity(solution.mesh, *near_solved, next.mesh);
    solve_pass(next, o, progress);
    for (const auto& [stage, seconds] : solution.stage_seconds)
      next.stage_seconds[stage] += seconds;
    next.adaptive_passes = std::move(solution.adaptive_passes);
    solution = std::move(next);

    std::vector<double> target(solution.mesh.patch_count(), start_edge);
    if (pass > 0)
      for (std::uint32_t p = 0; p < target.size(); ++p)
        target[p] = field(solution.mesh.centroid({p}), solution.mesh.surface({p}));
    for (double& t : target) t = t > 0 ? std::min(t, start_edge) : start_edge;
    plan =
        plan_refinement(solution.mesh, target, a, min_edge, meshed,
                        meshed_edges(solution.mesh, hierarchical ? &solution.top_mesh : nullptr));
    const double expected_growth = 3.0 * static_cast<double>(plan.marked) *
                                   static_cast<double>(meshed) /
                                   static_cast<double>(solution.mesh.patch_count());
    const bool last =
        pass + 1 >= a.max_passes || expected_growth < a.min_growth * static_cast<double>(meshed);
    solution.adaptive_passes.push_back({.patches = meshed,
                                        .leaves = hierarchical ? solution.hierarchical.leaves : 0,
                                        .marked = last ? 0 : plan.marked,
                                        .max_variation = plan.max_variation,
                                        .min_angle_degrees = solution.mesh_stats.min_angle_degrees,
                                        .seconds = pass_clock.seconds()});
    if (progress) progress("adaptive pass", static_cast<double>(pass + 1) / a.max_passes);
    if (plan.marked == 0 || last) break;
    near_solved = std::make_shared<const SurfaceLocator>(solution.mesh);
    field = size_field(near_solved, plan.target);
  }
  return solution;
}

SceneSolution solve_unshaded(const mesh::Scene& scene, const SceneSolveOptions& options,
                             const ProgressFn& progress) {
  SceneSolution solution;
  Stopwatch clock;
  if (options.adaptive.enabled) return solve_adaptive(scene, options, progress);
  if (options.solve.solver == SolverKind::Hierarchical)
    return solve_hierarchical_scene(scene, options, progress, false);
  if (progress) progress("mesh", 0.0);
  StageMemory::process().enter("mesh");
  solution.mesh = mesh::mesh_scene(scene, options.mesh, &solution.mesh_stats);
  if (progress) progress("mesh", 1.0);
  solution.stage_seconds["mesh"] = clock.seconds();
  solve_full_rows(solution, options, progress);
  return solution;
}

}  // namespace

SceneSolution solve_scene(const mesh::Scene& scene, const SceneSolveOptions& options,
                          const ProgressFn& progress) {
  // A --max-edge that would make more patches than the solver takes is
  // refused before meshing, not after minutes of it.
  SceneSolveOptions bounded = options;
  if (bounded.mesh.max_patches == 0)
    bounded.mesh.max_patches = options.solve.solver == SolverKind::Hierarchical
                                   ? options.max_top_patches
                                   : options.max_full_patches;
  SceneSolution solution = solve_unshaded(scene, bounded, progress);
  // What a user sees: smooth shading that stops at the contact edges.
  // The passes above plan on the unsplit meshes, where a jump across a
  // contact edge still marks the patches next to it (the remesh loop's
  // error against the Cornell reference rose from 3.87% to 4.0-4.3% on
  // two seeds with the split ones).
  // (The hierarchical solver gathers at the vertices of its split mesh.)
  if (options.solve.solver == SolverKind::Hierarchical && solution.hierarchical.vertices_gathered)
    return solution;
  Stopwatch clock;
  StageMemory::process().enter("solve");
  solution.mesh = mesh::split_at_discontinuities(solution.mesh);
  average_vertex_radiosity(solution.mesh);
  solution.stage_seconds["solve"] += clock.seconds();
  return solution;
}

}  // namespace rad
