#include "radiosity/patch_set.h"

#include <algorithm>
#include <cmath>

#include "parallel/block_partition.h"

namespace rad {

PatchSet PatchSet::from_mesh(const mesh::PatchMesh& mesh) {
  PatchSet set;
  Box3 box;
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) box.extend(mesh.position({v}));
  set.origin = mesh.vertex_count() ? box.center() : Vec3{};
  set.scale = mesh.vertex_count() ? std::max(box.diagonal(), 1e-300) : 1.0;
  const std::size_t n = mesh.patch_count();
  set.triangles.resize(n);
  set.normals.resize(n);
  set.centroids.resize(n);
  set.areas.resize(n);
  set.reflectance.resize(n);
  set.emission.resize(n);
  set.surface.resize(n);
  set.discontinuities.resize(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    const mesh::PatchId p{i};
    auto t = mesh.triangle(p);
    for (Vec3& v : t) v -= set.origin;
    set.triangles[i] = t;
    set.centroids[i] = (t[0] + t[1] + t[2]) / 3.0;
    set.normals[i] = mesh.normal(p);
    set.areas[i] = mesh.area(p);
    set.reflectance[i] = mesh.reflectance(p);
    set.emission[i] = mesh.emission(p);
    set.surface[i] = mesh.surface(p);
    set.discontinuities[i] = mesh.discontinuities(p);
  }
  return set;
}

std::vector<std::uint64_t> spatial_keys(const PatchSet& patches) {
  Box3 box;
  for (Vec3 c : patches.centroids) box.extend(c);
  const Vec3 size = box.hi - box.lo;
  const double extent = std::max({size.x, size.y, size.z, 1e-300});
  std::vector<std::uint64_t> keys(patches.size());
  auto cell = [&](double v, double lo) {
    return static_cast<std::uint32_t>(std::clamp((v - lo) / extent, 0.0, 1.0) * ((1 << 21) - 1));
  };
  for (std::size_t i = 0; i < patches.size(); ++i) {
    const Vec3 c = patches.centroids[i];
    keys[i] = parallel::morton_code(cell(c.x, box.lo.x), cell(c.y, box.lo.y), cell(c.z, box.lo.z));
  }
  return keys;
}

}  // namespace rad
