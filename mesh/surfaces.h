// What meshing needs to know of a scene before any triangulation: which
// polygons form one surface, and where other surfaces touch it. No CGAL
// here (a CGAL translation unit takes ~50 s to compile); internal to mesh/.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "mesh/scene.h"

namespace rad::mesh {

// Surfaces: polygons of one material that are coplanar and share an edge.
// Returns a surface id per polygon, numbered in order of first polygon.
std::vector<std::uint32_t> group_surfaces(const Scene& scene);

// Per surface, the edges of other surfaces' polygons lying in it (to 1e-3
// of the scene's diagonal), or of polygons parallel to it hung just in
// front of it (within a sixteenth of their size, at most 1/64 of the
// diagonal): the contact edges its mesh follows. An edge goes onto at
// most 16 surfaces, the largest (see the .cpp).
std::vector<std::vector<std::array<Vec3, 2>>> contact_segments(
    const Scene& scene, const std::vector<std::uint32_t>& surface_of, std::uint32_t surface_count);

}  // namespace rad::mesh
