// Flat, cache-friendly copy of the patch geometry for the hot loops, in a
// local frame centred on the scene: differences of nearby points keep full
// precision however far the scene sits from the origin.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "mesh/geometry.h"
#include "mesh/patch_mesh.h"
#include "mesh/patch_soup.h"

namespace rad {

struct PatchSet {
  Vec3 origin;                                 // world position of the local frame's origin
  double scale = 1;                            // scene bounding-box diagonal
  std::vector<std::array<Vec3, 3>> triangles;  // local coordinates
  std::vector<Vec3> normals, centroids;
  std::vector<double> areas;
  std::vector<Rgb> reflectance, emission;
  std::vector<std::uint32_t> surface;
  std::vector<std::uint8_t> discontinuities;  // PatchMesh::discontinuities

  std::size_t size() const { return areas.size(); }
  static PatchSet from_mesh(const mesh::PatchMesh& mesh);
  // The same from a soup, in parallel: each patch's normal and area as
  // PatchMesh computes them from its corners.
  static PatchSet from_soup(const mesh::PatchSoup& soup);
};

// Morton codes of the patch centroids on a 2^21 grid over the scene: sorting
// by them groups nearby patches (for block partitions).
std::vector<std::uint64_t> spatial_keys(const PatchSet& patches);

}  // namespace rad
