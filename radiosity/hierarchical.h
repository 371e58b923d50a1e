// Hierarchical radiosity (Hanrahan, Salzman & Aupperle 1991): an element
// hierarchy over the scene's surfaces, links between elements at the level
// a refinement oracle picks, gathering over links, push-pull between levels,
// and refine-solve passes until the oracle is satisfied. Cost follows what
// the lighting needs: links grow about linearly with the leaf elements.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "mesh/mesher.h"
#include "mesh/patch_mesh.h"
#include "mesh/scene.h"
#include "radiosity/adaptive.h"
#include "radiosity/progress.h"

namespace rad {

struct HierarchicalOptions {
  // BF refinement: a link is refined while the power it transports,
  // A_receiver F B_source (largest channel), exceeds epsilon times the
  // scene's emitted power. Links with partial visibility are refined down
  // to a tenth of that.
  // The default (docs/performance.md and docs/accuracy.md) was 3e-6 until
  // the final gather took the faint partly visible links with each leaf's
  // own rays (Hierarchy::add_faint); at 4e-6 with them every Cornell
  // surface's smooth RMS is lower (floor 1.30 -> 0.96%, 8 seeds) in 7% less
  // time, and cube.mgf, corridor.mgf and office2.mgf run 4-10% faster at the
  // same or lower local error (office2 2.18 -> 1.71%).
  double epsilon = 4e-6;
  // Beside BF, the link's own error (Lischinski, Tampieri & Greenberg
  // 1994; Holzschuch & Sillion 1998 bound it by the kernel's variation):
  // an unoccluded element link whose power P is over the threshold is
  // kept where P times this weight times the relative spread of its
  // point-to-element factor over either end is under it, and a second
  // look with enough rays (hidden_check_rays) finds nothing in the way;
  // its receiver is still subdivided as BF would have, its leaves taking
  // the link through the final gather's interpolants. 0: BF alone. At 2,
  // the Cornell box keeps 0.75 M of its 1.05 M links (61 -> 43.5 per
  // leaf) and every surface's smooth RMS within 0.03 points over 8
  // seeds; at 1, 35 per leaf and 0.01-0.03 points worse on every surface,
  // and office2's local RMS 1.64 -> 1.79% (at 2: 1.62%).
  double kernel_spread_weight = 2;
  // Elements are not split below this fraction of the scene's surface area.
  double min_area = 3e-6;
  // Top-level elements: the surfaces meshed to this edge (<= 0: diagonal / 6).
  double top_edge = 0;
  int visibility_rays = 4;  // per link, between jittered points
  int refine_passes = 6;    // refine-solve passes at most
  // Coarse to fine: the first `coarse_passes` refine at epsilon times
  // 4^k (k = coarse_passes, ..., 1), each later one at epsilon.
  // Before each step the links it would make are predicted from the last
  // step's growth; past `max_links` the refinement stays at the epsilon
  // reached (HierarchicalStats::epsilon), so a large scene is solved at
  // what the budget allows instead of exhausting time and memory
  // (office3.mgf at epsilon: 29.8 M links, 60 s; soda.mgf: 26 M, 83 s).
  int coarse_passes = 2;
  std::size_t max_links = 24'000'000;  // 0: no budget
  // Clusters above the top elements (Smits 1994, Sillion 1995): the first
  // links join groups of polygons, not every pair of them.
  bool clusters = true;
  // Planar clusters (members in one plane) may receive, from far sources
  // by the same BF bound, where nothing lies in the link's shaft (shaft.h:
  // a cluster's few visibility samples had missed a shadow on part of it).
  // Off: at the default epsilon they keep no link on the classic scenes,
  // and on fine top meshes they save none and cost time (the Cornell box at
  // a 20 mm top edge: 188 against 186 links per leaf, links stage 10.2
  // against 7.9 s; docs/performance.md).
  bool cluster_receivers = false;
  // A last gather per leaf over its ancestors' links, each element
  // source's factor evaluated over the leaf (smooth where links end at
  // coarse levels).
  bool final_gather = true;
  // Final gathers in turn, each one's leaves the sources of the next: the
  // sweeps push an ancestor's light down unchanged, so the leaf at the
  // foot of a wall gets its element's mean view of the far floor, which it
  // barely sees (a block face's bottom leaf gathered a total factor of
  // 1.14, and the face and the floor next to it brightened each other by
  // 10-25%). The gather's interpolants see that; a second gather from
  // the first's leaves takes most of it out (a third or fourth changed
  // the Cornell box's surfaces by under 0.1%, docs/accuracy.md).
  int final_gathers = 2;
  // The later final gathers replay the first one's rays (GatherTape in
  // hierarchy.h: their outcomes do not depend on the light), with the
  // sources' new radiosity; off, each casts rays of its own (the same
  // estimator, for a check).
  bool replay_gather_rays = true;
  // Smooth shading from the final gather evaluated at each vertex of the
  // output (split at the discontinuities), not from the area mean of the
  // patches around it: the mean moves a steep gradient (a contact shadow,
  // a penumbra) by half a patch. Needs final_gather. The returned mesh is
  // then split at its discontinuities (mesh::split_at_discontinuities).
  bool gather_vertices = true;
  // Leaves next to an occluder (a source close by, out of their plane)
  // see their ancestors' far links to sources behind it with rays of their
  // own (Hierarchy::behind_occluders), not through the ancestors'
  // interpolants, whose visibility rays from all over the ancestor decided.
  bool occluders = true;
  // The output's own refinement (radiosity/hierarchy/leaf_output.h): in
  // up to `output_rounds` rounds, a patch whose vertices' interpolant
  // misses its gathered radiosity by more than `output_tolerance` of its
  // surface's mean is split in four, its parts and new vertices gathered
  // (no new links), the worst first, up to `output_growth` times the
  // leaves of the first solve: the variation passes' leaves count against
  // it, as both refine where the light varies (on the adaptive Cornell
  // box, whose leaves grow 2.2 times, splitting the output as well moved
  // each surface's smooth RMS by at most 0.06 points over 8 seeds, and
  // took 12% of the time: docs/accuracy.md).
  int output_rounds = 2;
  double output_tolerance = 0.01;
  double output_growth = 1.5;
  // In the final gather's interpolants, a source element whose children's
  // radiosities differ by more than a tenth sends each point the mean of
  // theirs weighted by their factors there (Hierarchy::source_radiosity),
  // not its own mean.
  bool source_children = true;
  // Leaves under enclosed top elements (coverage.h) gather with their
  // factors normalised to 1, and the oracle weighs sources there against
  // the radiosity their receiver already sees.
  bool normalize_enclosed = true;
  // Variation passes (a posteriori refinement inside the hierarchy, what
  // `solve --adaptive` runs with this solver): after the solve, the leaves
  // whose radiosity differs from a neighbour's by more than `variation` of
  // the mean (as AdaptiveOptions::variation), worst first, get the oracle's
  // thresholds and smallest area divided by 4 for the links that reach
  // them, while the leaves are predicted to stay within max_leaf_growth
  // times the first solve's; then refine and solve again. Links elsewhere
  // are kept, so a pass costs what it refines, not a new solve.
  int variation_passes = 0;
  double variation = 0.05;
  double max_leaf_growth = 2;
  double tolerance = 1e-5;  // of the gather iterations (relative change of power)
  // Refinement stops with an error (InputError naming --epsilon) before its
  // links and their scratch would pass this many bytes; 0: half of the
  // machine's physical memory.
  std::size_t max_link_bytes = 0;
  std::uint64_t seed = 1;
};

// Bytes the hierarchy's arrays hold (their capacity; the member samples
// their used blocks' part).
struct HierarchyMemory {
  std::size_t links = 0;    // the link array and the receivers' sums over it
  std::size_t samples = 0;  // the cluster-source links' member samples
  std::size_t elements = 0, clusters = 0;
};

// What the final links carry (as the final gather starts, those that
// carry nothing dropped), in thresholds:
// epsilon times the emitted power. BF refinement keeps a link once it
// carries at most one, so where each carries a whole one the links number
// the thresholds carried, and those grow as 1 / epsilon (the total is the
// power the receivers gather: 2 emitted powers in a furnace of reflectance
// 1/2). `under_an_eighth`: links carrying under an eighth of a threshold:
// most made where a bound, not the power, decided (cluster links and the
// element links opened from them), some refined that far on purpose
// (partly visible links, to a tenth), and without the final gather those
// that carry nothing (docs/performance.md).
struct LinkCensus {
  double carried_thresholds = 0;
  std::size_t under_an_eighth = 0;
};

struct HierarchicalStats {
  std::size_t top_elements = 0, clusters = 0, elements = 0, leaves = 0, links = 0;
  std::size_t output_patches = 0;  // of the returned mesh
  std::size_t output_splits = 0;   // leaves' patches the output's refinement split
  std::size_t gather_points = 0;   // points gathered for the output (vertices, split patches)
  std::size_t dropped_links = 0;   // carrying nothing, before the final gather (not in `links`)
  std::size_t cluster_receiver_links = 0;  // of `links`, those to a (planar) cluster
  LinkCensus census;
  std::uint64_t rays = 0;
  int passes = 0;
  double epsilon = 0;        // the finest the refinement reached
  bool link_budget = false;  // it stopped short of HierarchicalOptions::epsilon
  long long iterations = 0;  // gather + push-pull sweeps, all passes
  double residual = 0;       // relative change of the last sweep
  std::size_t link_bytes = 0, element_bytes = 0, cluster_bytes = 0;  // each
  HierarchyMemory memory;     // what the hierarchy holds when its links are final (the most)
  std::size_t bvh_bytes = 0;  // Embree's, over the top elements
  double refine_seconds = 0, sweep_seconds = 0;
  double gather_seconds = 0;         // the final gather
  std::uint64_t gathered_links = 0;  // coarse element links evaluated again per leaf
  bool vertices_gathered = false;    // HierarchicalOptions::gather_vertices took effect
  // Leaves gathered with their factors normalised (coverage.h), and the
  // largest |sum of their factors - 1| before.
  std::size_t normalised_leaves = 0;
  double normalised_deviation = 0;
  // Per solve with variation passes: top elements (as patches), leaves,
  // leaves marked after it, their largest variation, seconds.
  std::vector<AdaptivePass> variation_passes;
};

// The top elements' edge when HierarchicalOptions::top_edge is unset: the
// scene's diagonal / 6.
double default_top_edge(const mesh::Scene& scene);

// The top elements' mesh: `base` (shape, contact edges) at the top edge,
// keeping the contact edges a full-row mesh of the scene keeps. At the top
// edge's own spacing (diagonal / 48) corridor.mgf lost most of its lamps'
// outlines on the ceiling; leaves then straddled the bright spot above a
// lamp and the part of the ceiling the floor sees, and the floor came out
// 15% too bright.
mesh::MeshOptions top_mesh_options(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   mesh::MeshOptions base = {});

// Solves the scene; returns the leaves as patches with their radiosity and
// smooth vertex radiosity (with gather_vertices, split at the
// discontinuities, gathered at each vertex and refined where the
// interpolant misses the gather, output_rounds; else the area mean).
// Leaves next to finer ones are split into fans through the finer corners
// on their edges, so the mesh is conforming within each surface (no
// T-junctions).
mesh::PatchMesh solve_hierarchical(const mesh::Scene& scene, const HierarchicalOptions& options,
                                   HierarchicalStats* stats = nullptr,
                                   const ProgressFn& progress = {});

// The same over a given top-level mesh (adaptive meshing hands it one):
// its patches are the top elements, subdivided further where the oracle asks.
mesh::PatchMesh solve_hierarchical(const mesh::PatchMesh& top_mesh,
                                   const HierarchicalOptions& options,
                                   HierarchicalStats* stats = nullptr,
                                   const ProgressFn& progress = {});
// The same over a top mesh as a soup (mesh_scene_soup: no OpenMesh mesh
// built for the top elements, whose faces it adds on one thread).
mesh::PatchMesh solve_hierarchical(mesh::PatchSoup top_mesh, const HierarchicalOptions& options,
                                   HierarchicalStats* stats = nullptr,
                                   const ProgressFn& progress = {});

}  // namespace rad
