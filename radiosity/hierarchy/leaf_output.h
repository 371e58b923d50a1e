// The hierarchy's output mesh: its leaves as a conforming mesh (leaf_mesh.h),
// split at the discontinuities, each vertex's radiosity gathered at the
// vertex, and the leaves refined further for the output where the linear
// interpolant between their vertices misses what they gathered; last, each
// vertex limited to the range of its patches' values (shading.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mesh/patch_mesh.h"
#include "radiosity/hierarchy/hierarchy.h"
#include "radiosity/leaf_mesh.h"

namespace rad::hierarchy_detail {

struct LeafOutputOptions {
  // Rounds of the output's refinement (each halves a marked patch's edges)
  // and what marks a patch: the mean of its corners' vertex radiosity (the
  // interpolant's mean over it) off its gathered value by more than this
  // fraction of its surface's mean radiosity.
  int refine_rounds = 2;
  double tolerance = 0.01;
  // Patches at most this many times `growth_base` leaves (0: the leaves
  // given), the worst (by area times the error squared, their part of the
  // surface's mean square error) split first.
  double max_growth = 1.5;
  std::size_t growth_base = 0;
};

struct LeafOutputStats {
  std::size_t split = 0;   // output patches split
  std::size_t points = 0;  // points gathered (vertices and split patches' centres)
};

// `leaves`: the output's leaves in the hierarchy's frame (`origin`,
// `scale`: the ray caster's), their radiosity gathered, and `element` the
// hierarchy leaf of each. Called between Hierarchy::begin_final_gather and
// end_final_gather: every point is gathered from the same sources as the
// leaves.
mesh::PatchMesh leaf_output(Hierarchy& h, Leaves leaves, std::vector<std::uint32_t> element,
                            Vec3 origin, double scale,
                            const std::vector<std::string>& surface_names,
                            const LeafOutputOptions& options, LeafOutputStats* stats = nullptr);

}  // namespace rad::hierarchy_detail
