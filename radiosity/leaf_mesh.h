// The hierarchical solver's leaves as a patch mesh. Leaves of a quadtree
// over triangles meet finer neighbours at T-junctions (their corners on a
// coarser leaf's edge), where smooth shading would crack; such a leaf is
// split into a fan around its centroid through those points, so the mesh is
// conforming within each surface.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mesh/geometry.h"
#include "mesh/patch_mesh.h"
#include "mesh/patch_soup.h"
#include "parallel/huge_pages.h"

namespace rad {

struct Leaf {
  std::array<Vec3, 3> triangle;  // in a frame at `origin` (the ray caster's)
  Vec3 centroid;
  std::uint32_t surface = 0;
  Rgb rho, emission, radiosity;
  std::uint8_t discontinuities = 0;  // bit k: edge triangle[k] to triangle[k + 1]
};

// Arrays of leaves (the export's records, the output rounds') are filled
// by parallel loops that write every element, so they are left unwritten
// until then: zeroed on one thread, a round's fresh 184-byte leaves were
// most of its serial time (page faults, parallel/huge_pages.h).
template <>
inline constexpr bool kAssignedBeforeRead<Leaf> = true;
using Leaves = HugeVector<Leaf>;

// Midpoint subdivision (the hierarchy's, and the output's refinement's):
// the children at the corners, then the middle one, each with the bits of
// its edges that lie on an edge of the parent marked as the parent's are.
struct Quarter {
  std::array<Vec3, 3> triangle;
  std::uint8_t discontinuities = 0;
};
std::array<Quarter, 4> quartered(const std::array<Vec3, 3>& t, std::uint8_t discontinuities);

// A position in the leaves' frame on a grid of 1e-9 of `scale`: where two
// coincide (a vertex shared by leaves, a point gathered once).
std::array<long long, 3> snapped(Vec3 local, double scale);
// A key of (an index, a snapped position) for hash maps whose entries are
// numbered in the order they are made (never iterated: the same ids and
// bytes as an ordered map).
using SnappedKey = std::pair<std::uint32_t, std::array<long long, 3>>;
struct SnappedKeyHash {
  std::size_t operator()(const SnappedKey& k) const;
};

// Vertices shared within a surface where they coincide (to 1e-9 of
// `scale`). `leaf_of_patch` (if given): per patch, the index of its leaf.
// The leaves' discontinuities mark the patches' edges on them (a fan's
// spokes are inside its leaf). Vertex radiosity is left unset.
mesh::PatchMesh conforming_leaf_mesh(std::span<const Leaf> leaves, Vec3 origin, double scale,
                                     std::vector<std::string> surface_names,
                                     std::vector<std::uint32_t>* leaf_of_patch = nullptr);
// The same as a soup (the output rounds', mesh/patch_soup.h).
mesh::PatchSoup conforming_leaf_soup(std::span<const Leaf> leaves, Vec3 origin, double scale,
                                     std::vector<std::string> surface_names,
                                     std::vector<std::uint32_t>* leaf_of_patch = nullptr);

}  // namespace rad
