#include "radiosity/patch_set.h"

#include <algorithm>
#include <cmath>

#include "parallel/block_partition.h"
#include "parallel/threading.h"

namespace rad {

void PatchSet::resize(std::size_t n) {
  triangles.resize(n);
  normals.resize(n);
  centroids.resize(n);
  areas.resize(n);
  reflectance.resize(n);
  emission.resize(n);
  surface.resize(n);
  discontinuities.resize(n);
}

PatchSet PatchSet::from_soup(const mesh::PatchSoup& soup) {
  PatchSet set;
  constexpr std::size_t kGrain = 16384;
  Box3 box;  // the corners' bounds: the same in any order
  for (const Box3& part : parallel::per_chunk<Box3>(
           soup.vertex_count(), kGrain, [&](std::size_t begin, std::size_t end) {
             Box3 b;
             for (std::size_t v = begin; v < end; ++v)
               b.extend(soup.position({static_cast<std::uint32_t>(v)}));
             return b;
           }))
    if (part.lo.x <= part.hi.x) box.extend(part.lo), box.extend(part.hi);
  set.origin = soup.vertex_count() ? box.center() : Vec3{};
  set.scale = soup.vertex_count() ? std::max(box.diagonal(), 1e-300) : 1.0;
  const std::size_t n = soup.patch_count();
  set.resize(n);
  parallel::for_each_index(n, 1024, [&](std::size_t i) {
    const mesh::PatchId p{static_cast<std::uint32_t>(i)};
    auto t = soup.triangle(p);
    const Vec3 normal = cross(t[1] - t[0], t[2] - t[0]);  // as PatchMesh::add_patch
    set.normals[i] = normalize(normal);
    set.areas[i] = 0.5 * length(normal);
    for (Vec3& v : t) v -= set.origin;
    set.triangles[i] = t;
    set.centroids[i] = (t[0] + t[1] + t[2]) / 3.0;
    const mesh::PatchAttributes& a = soup.attributes(p);
    set.reflectance[i] = a.reflectance;
    set.emission[i] = a.emission;
    set.surface[i] = a.surface;
    set.discontinuities[i] = soup.discontinuities(p);
  });
  return set;
}

PatchSet PatchSet::from_mesh(const mesh::PatchMesh& mesh) {
  PatchSet set;
  Box3 box;
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) box.extend(mesh.position({v}));
  set.origin = mesh.vertex_count() ? box.center() : Vec3{};
  set.scale = mesh.vertex_count() ? std::max(box.diagonal(), 1e-300) : 1.0;
  const std::size_t n = mesh.patch_count();
  set.resize(n);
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
