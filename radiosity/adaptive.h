// Adaptive meshing (Cohen & Wallace ch. 8; Heckbert 1992 "Discontinuity
// meshing" for why shadow edges need it): after a solve, patches whose
// lighting differs much from their neighbours' get a smaller target size,
// the surfaces are meshed again by Delaunay refinement with that size field,
// the solution is carried over as the next solve's start, and the loop
// repeats until the lighting is even across every patch or the budget is
// spent. mesh/ only sees a size field; the loop is in solve_scene.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "mesh/mesher.h"
#include "mesh/patch_mesh.h"
#include "mesh/patch_soup.h"
#include "mesh/triangle_locator.h"

namespace rad {

struct AdaptiveOptions {
  bool enabled = false;
  // A patch is refined while its luminance differs from a neighbour's (a
  // patch of its surface sharing a corner) by more than this fraction of
  // the scene's mean luminance: the jump piecewise-constant shading shows,
  // and about twice the error of the patch's value inside it.
  double variation = 0.05;
  std::size_t max_patches = 20000;  // no pass is planned beyond this
  // > 0: nor beyond this many times the first pass's patches (a budget for
  // scenes whose polygons alone make more patches than a fixed one allows).
  double max_growth_over_start = 0;
  int max_passes = 8;
  // Another pass re-meshes and recomputes every row: it is only run when
  // the plan grows the mesh by at least this fraction.
  double min_growth = 0.1;
  // A pass at most multiplies the patches by this. (2 spends the budget
  // over more passes on the worst patches; on the Cornell box that gave
  // 1.7% instead of 1.0% RMS error at 6,000 patches: the smooth gradients
  // of the big walls matter more than the shadow edges.)
  double max_growth = 4.0;
  // With the hierarchical solver: re-mesh its top elements each pass (the
  // loop above) instead of the variation passes inside the hierarchy
  // (HierarchicalOptions::variation_passes), which keep its links.
  bool remesh_hierarchical = false;
  double start_edge = 0;  // first pass's edge (<= 0: scene diagonal / 10)
  double min_edge = 0;    // never below (<= 0: start_edge / 32)
};

struct AdaptivePass {
  std::size_t patches = 0;       // meshed (the hierarchical solver's top elements)
  std::size_t leaves = 0;        // hierarchical: leaf elements solved; 0 with full rows
  std::size_t marked = 0;        // patches whose size is halved for the next pass
  double max_variation = 0;      // largest relative variation of this pass's solution
  double min_angle_degrees = 0;  // of this pass's mesh
  double seconds = 0;            // mesh + form factors + solve of this pass
};

// Per patch: the largest luminance difference to a patch sharing a corner,
// over the area-weighted mean luminance of the mesh (0 for a black scene).
// A soup's rings must be indexed (PatchSoup::index_rings).
std::vector<double> lighting_variation(const mesh::PatchMesh& mesh);
std::vector<double> lighting_variation(const mesh::PatchSoup& mesh);

// The indices whose variation is over `threshold` (and that `eligible`
// accepts, where given), worst first; ties in index order.
std::vector<std::uint32_t> worst_first(const std::vector<double>& variation, double threshold,
                                       const std::function<bool(std::uint32_t)>& eligible = {});

struct RefinementPlan {
  std::vector<double> target;         // next target edge per patch of the solved mesh
  std::vector<std::uint32_t> ranked;  // patches over the variation, worst first
  std::size_t marked = 0;             // the first `marked` of them are halved in target
  double max_variation = 0;
  std::vector<double> kept, halved;  // per patch: its target unmarked, and marked
  // The plan with only the first k of `ranked` halved (k <= ranked.size()),
  // for when the mesh came out larger than predicted.
  RefinementPlan halving(std::size_t k) const;
};
// Halves the target of the patches over the variation, worst first, as long
// as the next mesh is predicted (a halved patch becomes about four) to stay
// within max_patches and max_growth times the current count, and the target
// above min_edge. `meshed`: the patches of the mesh that was solved, where
// the solved mesh is finer (hierarchical leaves); 0: the solved mesh's.
// `edges` (meshed_edges; empty: none): a marked patch meshed at under half
// its target gets half its meshed edge instead.
RefinementPlan plan_refinement(const mesh::PatchMesh& solved, const std::vector<double>& target,
                               const AdaptiveOptions& options, double min_edge,
                               std::size_t meshed = 0, const std::vector<double>& edges = {});

// The patch of a solved mesh nearest to a point, among those of one surface
// (a nearest-triangle grid per surface, so a query never lands on the other
// side of a crease). One per solved mesh serves its size field, its
// re-planned size fields and the carrying over of its solution.
class SurfaceLocator {
 public:
  explicit SurfaceLocator(const mesh::PatchMesh& mesh);
  std::int64_t patch_near(Vec3 point, std::uint32_t surface) const;  // -1: no patch there

 private:
  std::vector<mesh::TriangleLocator> locators_;
  std::vector<std::vector<std::uint32_t>> patches_;
};

// Per patch of `solved`: the longest edge of the patch of `meshed` (same
// surface) nearest to its centroid; without `meshed` (the solved mesh is
// the meshed one), the patch's own. A plan halves what was meshed, not the target it was meshed
// for: polygons smaller than the target (corridor.mgf's) were meshed finer than asked, and halving
// their target changed nothing (passes of 0.5% growth).
std::vector<double> meshed_edges(const mesh::PatchMesh& solved,
                                 const mesh::PatchMesh* meshed = nullptr);

// The size field of a plan: at a point, the target of the solved mesh's
// patch of the same surface nearest to it.
mesh::SizeField size_field(std::shared_ptr<const SurfaceLocator> solved,
                           std::vector<double> target);

// Per patch of `to`: the radiosity of the patch of `from` (same surface)
// nearest to its centroid, the warm start of the next solve.
std::vector<Rgb> carry_radiosity(const mesh::PatchMesh& from, const SurfaceLocator& near_from,
                                 const mesh::PatchMesh& to);

}  // namespace rad
