#include "radiosity/hierarchical.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

#include "mesh/mesher.h"
#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/adaptive.h"
#include "radiosity/hierarchy/hierarchy.h"
#include "radiosity/hierarchy/leaf_output.h"
#include "radiosity/leaf_mesh.h"
#include "radiosity/patch_set.h"
#include "radiosity/ray_caster.h"
#include "radiosity/scene_solver.h"
#include "radiosity/shading.h"
#include "radiosity/solver.h"
#include "radiosity/stage_memory.h"

namespace rad {

using hierarchy_detail::Cluster;
using hierarchy_detail::Element;
using hierarchy_detail::Hierarchy;
using hierarchy_detail::kEmphasis;
using hierarchy_detail::Link;

double default_top_edge(const mesh::Scene& scene) {
  return scene.bounds().diagonal() / 6;
}

mesh::MeshOptions top_mesh_options(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   mesh::MeshOptions base) {
  base.max_edge = options.top_edge > 0 ? options.top_edge : default_top_edge(scene);
  // The angle bound only down to a quarter of the top edge: small
  // polygons stay as their outlines' triangulation (the hierarchy splits
  // what the light needs), or thin strips and furniture parts fill with
  // tiny well-shaped triangles (office3.mgf: 290,442 top elements from
  // 24,536 surfaces with the bound everywhere, 100,582 down to a
  // sixteenth, 57,300 down to a quarter; docs/performance.md). Coarser
  // than a sixteenth, the output's vertices at contacts spread their dark
  // corner over longer patches until the vertices were limited
  // (shading.h: limit_vertex_radiosity).
  if (base.shape_min_edge <= 0) base.shape_min_edge = base.max_edge / 4;
  if (base.contact_spacing <= 0)
    base.contact_spacing = mesh::refined_contact_spacing(scene, base.max_edge);
  return base;
}

namespace {

// The refinement's epsilon pass by pass (HierarchicalOptions::coarse_passes):
// the first pass refines with the emitters' radiosity alone (the
// reflectors' is not solved yet), so the second refines at the same
// epsilon with solved radiosities: what the links grow by from the
// first pass to the second is not epsilon's (office2.mgf 14.5, and
// salon/classroom.mgf went from under 5 M to 33 M links where 3 were
// predicted). Then a step to the next finer epsilon is taken while the
// links it is predicted to make stay within the budget: they grow by the
// last step's ratio again, by kFirstGrowth at the first step (per step of
// 4 with solved radiosities: Cornell box 3.5, cube.mgf 2.4, corridor.mgf
// 2.2, office2.mgf 2.5). Where a whole step would pass the budget, a half
// step that would not is the last.
struct EpsilonSchedule {
  static constexpr double kEpsilonStep = 4, kFirstGrowth = 3;
  double target, epsilon;
  std::size_t max_links, last_links = 0;
  int steps = 0;
  double growth = kFirstGrowth;
  bool held = false;
  explicit EpsilonSchedule(const HierarchicalOptions& o)
      : target(o.epsilon),
        epsilon(o.epsilon * std::pow(kEpsilonStep, std::max(0, o.coarse_passes))),
        max_links(o.max_links) {}
  bool final() const { return held || epsilon <= target; }
  // Before each refinement, with the links there are: the first two
  // refine at the coarsest epsilon, and the growth is measured from the
  // second on.
  void step(std::size_t links) {
    if (++steps > 3 && last_links > 0)
      growth = std::max(1.0, static_cast<double>(links) / static_cast<double>(last_links));
    last_links = links;
    if (final() || steps <= 2) return;
    if (max_links > 0 && static_cast<double>(links) * growth > static_cast<double>(max_links)) {
      // One last half step where it is predicted within the budget: a step
      // by s grows the links by about growth^(log s / log 4). salon/
      // classroom.mgf stopped at 1.6e-5 with 5.8 M links, the step to 4e-6
      // predicted past 24 M; at 8e-6 it makes 7.6 M and its local error
      // falls 6.85 -> 5.63% (docs/performance.md).
      held = true;
      if (static_cast<double>(links) * std::sqrt(growth) <= static_cast<double>(max_links))
        epsilon = std::max(target, epsilon / std::sqrt(kEpsilonStep));
      return;
    }
    epsilon = std::max(target, epsilon / kEpsilonStep);
  }
};

// Every patch's and vertex's radiosity finite, and none past a few times
// E_max / (1 - rho_max), what a leaf that gathers at most all of its
// hemisphere can reach: beyond, a solve gone wrong (the sweeps
// diverging), not a radiosity.
void check_output(const mesh::PatchMesh& out) {
  std::vector<Rgb> patches, vertices;
  double emission = 0, rho = 0;
  for (std::uint32_t p = 0; p < out.patch_count(); ++p) {
    patches.push_back(out.radiosity({p}));
    emission = std::max(emission, out.emission({p}).max());
    rho = std::max(rho, out.reflectance({p}).max());
  }
  for (std::uint32_t v = 0; v < out.vertex_count(); ++v)
    vertices.push_back(out.vertex_radiosity({v}));
  check_finite(patches, "hierarchical");
  check_finite(vertices, "hierarchical vertices");
  check_bounded(patches, 4 * emission / (1 - rho), "hierarchical");
  check_bounded(vertices, 4 * emission / (1 - rho), "hierarchical vertices");
}

// The solve over the top elements `top`: the work of every overload.
mesh::PatchMesh solve_over(const PatchSet& top, const std::vector<std::string>& surface_names,
                           const HierarchicalOptions& options, HierarchicalStats* stats,
                           const ProgressFn& progress) {
  // The trace's steps (each emplace ends the last one).
  std::optional<parallel::TraceSpan> step(std::in_place, "Embree BVH build");
  const RayCaster rays(top);
  step.emplace("hierarchy and clusters");
  Hierarchy h(top, rays, options);
  if (progress) progress("hierarchical", 0.0);
  step.emplace("top-level links");
  h.link_top_level();
  step.reset();
  long long iterations = 0;
  double residual = 0;
  int passes = 0;
  EpsilonSchedule schedule(options);
  double refine_seconds = 0, sweep_seconds = 0;
  // Refine-solve passes (each refinement decides with the radiosities of
  // the last solve) until the oracle splits no more links.
  auto refine_and_solve = [&](double progress_from, double progress_to) {
    for (int pass = 0; pass < options.refine_passes; ++pass) {
      ++passes;
      schedule.step(h.link_count());
      h.set_epsilon(schedule.epsilon);
      Stopwatch clock;
      StageMemory::process().enter("form_factors");  // links and their visibility
      step.emplace("refine");
      const std::size_t refined = h.refine();
      step.emplace("carried visibility");
      if (refined == 0 || pass + 1 == options.refine_passes) h.draw_carried_visibility();
      step.reset();
      refine_seconds += clock.seconds();
      clock.restart();
      StageMemory::process().enter("solve");
      step.emplace("sweeps");
      for (int it = 0; it < 500; ++it) {
        residual = h.sweep();
        ++iterations;
        if (residual < options.tolerance) break;
      }
      step.reset();
      sweep_seconds += clock.seconds();
      if (progress)
        progress("hierarchical", progress_from + (progress_to - progress_from) * (pass + 1) /
                                                     options.refine_passes);
      if (refined == 0 && pass > 0 && schedule.final()) break;
    }
  };
  auto as_leaves = [&](const std::vector<std::uint32_t>& ids) {
    // In parallel (on one thread, office3.mgf's 0.13 M took 0.055 s).
    Leaves out(ids.size());
    parallel::for_each_index(ids.size(), 4096, [&](std::size_t k) {
      const auto& e = h.elements()[ids[k]];
      out[k] = {e.triangle, e.centroid,  e.surface,        e.rho,
                e.emission, e.radiosity, e.discontinuities};
    });
    return out;
  };
  const int solves = 1 + std::max(0, options.variation_passes);
  Stopwatch pass_clock;
  refine_and_solve(0, 1.0 / solves);

  // Variation passes: where the solved leaves' radiosity jumps between
  // neighbours (shadow edges, the light's surroundings, and the blotches
  // of links ending at coarse levels), the links that reach the worst
  // leaves are refined further; everything else keeps its links.
  std::vector<AdaptivePass> variation_passes;
  std::size_t leaf_budget = 0;     // max_leaf_growth times the uniform solve's leaves
  std::size_t uniform_leaves = 0;  // the first solve's (0: no variation passes)
  for (int pass = 0; pass < solves && options.variation_passes > 0; ++pass) {
    const std::vector<std::uint32_t> ids = h.leaves();
    if (pass == 0) {
      uniform_leaves = ids.size();
      leaf_budget =
          static_cast<std::size_t>(options.max_leaf_growth * static_cast<double>(ids.size()));
    }
    std::vector<std::uint32_t> leaf_of_patch;
    // A soup, not a PatchMesh: OpenMesh adds faces on one thread (30 ms a
    // pass on the adaptive Cornell box), and only the rings are read.
    mesh::PatchSoup solved =
        conforming_leaf_soup(as_leaves(ids), top.origin, top.scale, {}, &leaf_of_patch);
    solved.index_rings();
    const std::vector<double> patch_variation = lighting_variation(solved);
    std::vector<double> variation(ids.size(), 0.0);
    for (std::size_t p = 0; p < patch_variation.size(); ++p)
      variation[leaf_of_patch[p]] = std::max(variation[leaf_of_patch[p]], patch_variation[p]);
    const std::vector<std::uint32_t> ranked = worst_first(variation, options.variation);
    // A marked leaf is expected to become about four.
    std::size_t marked = 0;
    if (pass + 1 < solves && leaf_budget > ids.size())
      marked = std::min(ranked.size(), (leaf_budget - ids.size()) / 3);
    variation_passes.push_back(
        {.patches = h.top_count(),
         .leaves = ids.size(),
         .marked = marked,
         .max_variation = variation.empty() ? 0.0 : std::ranges::max(variation),
         .seconds = pass_clock.seconds()});
    pass_clock.restart();
    if (marked == 0) break;
    for (std::size_t k = 0; k < marked; ++k) h.emphasize(ids[ranked[k]], kEmphasis);
    refine_and_solve(static_cast<double>(pass + 1) / solves,
                     static_cast<double>(pass + 2) / solves);
  }

  // The output: the leaves as a conforming mesh, with gather_vertices split
  // at the discontinuities, gathered at its vertices and refined where the
  // interpolant misses what the leaves gathered (leaf_output.h).
  const std::vector<std::uint32_t> leaves = h.leaves();
  // Before the final gather drops the links that carry nothing: what the
  // refinement's peak held, which the stages' peaks are compared with.
  const HierarchyMemory held = h.memory();
  const bool gather_vertices = options.final_gather && options.gather_vertices;
  double gather_seconds = 0;
  std::uint64_t gathered_links = 0;
  hierarchy_detail::LeafOutputStats output_stats;
  mesh::PatchMesh out;
  // What the final links carry: with the final gather, once it has dropped
  // those that carry nothing.
  LinkCensus census = options.final_gather ? LinkCensus{} : h.link_census();
  if (options.final_gather) {
    Stopwatch clock;
    StageMemory::process().enter("solve");
    step.emplace("final gather: setup");
    gathered_links += h.begin_final_gather();
    census = h.link_census();
    step.emplace("final gather: leaves");
    OverwrittenVector<Rgb> radiosity =
        h.gather_leaves(leaves, options.final_gathers > 1 && options.replay_gather_rays);
    for (int pass = 1; pass < options.final_gathers; ++pass) {
      step.emplace("final gather: next pass");
      h.next_final_gather(leaves, radiosity);
      radiosity = h.gather_leaves(leaves);
    }
    h.end_leaf_passes();
    step.reset();
    if (gather_vertices) {
      step.emplace("leaf records");
      Leaves records = as_leaves(leaves);
      for (std::size_t k = 0; k < leaves.size(); ++k) records[k].radiosity = radiosity[k];
      step.reset();
      out = hierarchy_detail::leaf_output(h, std::move(records), leaves, top.origin, top.scale,
                                          surface_names,
                                          {.refine_rounds = options.output_rounds,
                                           .tolerance = options.output_tolerance,
                                           .max_growth = options.output_growth,
                                           .growth_base = uniform_leaves},
                                          &output_stats);
    }
    step.emplace("final gather: end");
    h.end_final_gather(leaves, radiosity);
    step.reset();
    gather_seconds = clock.seconds();
  }
  if (!gather_vertices) {
    out = conforming_leaf_mesh(as_leaves(leaves), top.origin, top.scale, surface_names);
    average_vertex_radiosity(out);
  }
  step.emplace("output checked");
  check_output(out);
  step.reset();
  if (stats) {
    stats->top_elements = h.top_count();
    stats->clusters = h.cluster_count();
    stats->elements = h.elements().size();
    stats->leaves = leaves.size();
    stats->output_patches = out.patch_count();
    stats->output_splits = output_stats.split;
    stats->gather_points = output_stats.points;
    stats->links = h.link_count();
    stats->cluster_receiver_links = h.cluster_receiver_links();
    stats->dropped_links = h.dropped_links();
    stats->census = census;
    stats->rays = h.rays();
    stats->passes = passes;
    stats->epsilon = schedule.epsilon;
    stats->link_budget = schedule.held;
    stats->iterations = iterations;
    stats->residual = residual;
    stats->link_bytes = sizeof(Link);
    stats->element_bytes = sizeof(Element);
    stats->cluster_bytes = sizeof(Cluster);
    stats->bvh_bytes = rays.memory_bytes();
    stats->memory = held;
    stats->refine_seconds = refine_seconds;
    stats->sweep_seconds = sweep_seconds;
    stats->gather_seconds = gather_seconds;
    stats->gathered_links = gathered_links;
    stats->vertices_gathered = gather_vertices;
    stats->normalised_leaves = h.normalised_leaves();
    stats->normalised_deviation = h.normalised_deviation();
    stats->variation_passes = std::move(variation_passes);
  }
  // Ends after the hierarchy's arrays are given back (h is destroyed
  // first: 4 ms of munmap on the Cornell box).
  step.emplace("hierarchy freed");
  return out;
}

}  // namespace

mesh::PatchMesh solve_hierarchical(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   HierarchicalStats* stats, const ProgressFn& progress) {
  return solve_hierarchical(mesh::mesh_scene_soup(scene, top_mesh_options(scene, options)), options,
                            stats, progress);
}

mesh::PatchMesh solve_hierarchical(const mesh::PatchMesh& top_mesh,
                                   const HierarchicalOptions& options, HierarchicalStats* stats,
                                   const ProgressFn& progress) {
  std::optional<parallel::TraceSpan> step(std::in_place, "top patch set");
  const PatchSet top = PatchSet::from_mesh(top_mesh);
  step.reset();
  return solve_over(top, top_mesh.surface_names, options, stats, progress);
}

mesh::PatchMesh solve_hierarchical(mesh::PatchSoup top_mesh, const HierarchicalOptions& options,
                                   HierarchicalStats* stats, const ProgressFn& progress) {
  std::optional<parallel::TraceSpan> step(std::in_place, "top patch set");
  const PatchSet top = PatchSet::from_soup(top_mesh);
  const std::vector<std::string> names = std::move(top_mesh.surface_names);
  top_mesh = {};  // the patch set holds what the solve reads
  step.reset();
  return solve_over(top, names, options, stats, progress);
}

}  // namespace rad
