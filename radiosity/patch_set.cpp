#include "radiosity/patch_set.h"

#include <algorithm>
#include <cmath>

#include "parallel/block_partition.h"
#include "parallel/threading.h"

namespace rad {

namespace {

// A set of n patches in the frame of the corners' bounds `box`.
PatchSet framed(const Box3& box, bool any_vertex, std::size_t n) {
  PatchSet set;
  set.origin = any_vertex ? box.center() : Vec3{};
  set.scale = any_vertex ? std::max(box.diagonal(), 1e-300) : 1.0;
  set.triangles.resize(n);
  set.normals.resize(n);
  set.centroids.resize(n);
  set.areas.resize(n);
  set.reflectance.resize(n);
  set.emission.resize(n);
  set.surface.resize(n);
  set.discontinuities.resize(n);
  return set;
}

// Patch i, its corners `t` in world coordinates.
void set_patch(PatchSet& set, std::size_t i, std::array<Vec3, 3> t, Vec3 normal, double area,
               const mesh::PatchAttributes& a, std::uint8_t discontinuities) {
  for (Vec3& v : t) v -= set.origin;
  set.triangles[i] = t;
  set.centroids[i] = (t[0] + t[1] + t[2]) / 3.0;
  set.normals[i] = normal;
  set.areas[i] = area;
  set.reflectance[i] = a.reflectance;
  set.emission[i] = a.emission;
  set.surface[i] = a.surface;
  set.discontinuities[i] = discontinuities;
}

}  // namespace

PatchSet PatchSet::from_soup(const mesh::PatchSoup& soup) {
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
  PatchSet set = framed(box, soup.vertex_count() > 0, soup.patch_count());
  parallel::for_each_index(set.size(), 1024, [&](std::size_t i) {
    const mesh::PatchId p{static_cast<std::uint32_t>(i)};
    const auto t = soup.triangle(p);
    const Vec3 normal = cross(t[1] - t[0], t[2] - t[0]);  // as PatchMesh::add_patch
    set_patch(set, i, t, normalize(normal), 0.5 * length(normal), soup.attributes(p),
              soup.discontinuities(p));
  });
  return set;
}

PatchSet PatchSet::from_mesh(const mesh::PatchMesh& mesh) {
  const Box3 box = mesh.bounds();
  PatchSet set = framed(box, mesh.vertex_count() > 0, mesh.patch_count());
  parallel::for_each_index(set.size(), 1024, [&](std::size_t i) {
    const mesh::PatchId p{static_cast<std::uint32_t>(i)};
    set_patch(set, i, mesh.triangle(p), mesh.normal(p), mesh.area(p),
              {mesh.surface(p), mesh.reflectance(p), mesh.emission(p)}, mesh.discontinuities(p));
  });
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
