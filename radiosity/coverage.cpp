#include "radiosity/coverage.h"

#include <algorithm>
#include <numeric>

#include "parallel/threading.h"
#include "radiosity/sampling.h"

namespace rad {

std::vector<Coverage> coverage(const PatchSet& patches, const RayCaster& rays,
                               const CoverageOptions& options) {
  const int n = std::max(1, options.rays);
  int stride = 5;
  while (std::gcd(stride, n) != 1) stride += 2;
  std::vector<Coverage> out(patches.size());
  parallel::for_each_index(patches.size(), 16, [&](std::size_t i) {
    SampleStream rng(options.seed ^ 0x636f766572ULL, i);
    const Vec3 normal = patches.normals[i];
    Coverage& c = out[i];
    c.rays = static_cast<std::uint32_t>(n);
    for (int k = 0; k < n; ++k) {
      // Points and directions in their own strata, paired in another order
      // (a stride prime to n) so that the two do not join up.
      const auto p = stratified_2d(k, n, rng), d = stratified_2d((stride * k + 3) % n, n, rng);
      const Vec3 origin =
          sample_triangle(patches.triangles[i], p[0], p[1]) + normal * rays.offset();
      const Vec3 direction = cosine_direction(normal, d[0], d[1]);
      const RayHit hit = rays.intersect(origin, direction);
      if (!hit.hit)
        ++c.escaped;
      else if (dot(patches.normals[hit.patch], direction) < 0)
        ++c.front;
    }
  });
  return out;
}

std::vector<std::uint8_t> enclosed_patches(const PatchSet& patches, const RayCaster& rays,
                                           const CoverageOptions& options) {
  const std::size_t n = patches.size();
  CoverageOptions o = options;
  if (n > 0)
    o.rays = static_cast<int>(
        std::clamp<std::size_t>(options.ray_budget / n, 16, std::max(16, options.rays)));
  const std::vector<Coverage> seen = coverage(patches, rays, o);
  std::uint32_t surfaces = 0;
  for (std::uint32_t s : patches.surface) surfaces = std::max(surfaces, s + 1);
  std::vector<std::size_t> surface_rays(surfaces, 0);
  std::vector<std::uint8_t> surface_closed(surfaces, 1);
  for (std::size_t i = 0; i < n; ++i) {
    surface_rays[patches.surface[i]] += seen[i].rays;
    if (seen[i].escaped > 0) surface_closed[patches.surface[i]] = 0;
  }
  std::vector<std::uint8_t> enclosed(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t s = patches.surface[i];
    enclosed[i] = seen[i].front == seen[i].rays && surface_closed[s] &&
                  surface_rays[s] >= static_cast<std::size_t>(options.min_surface_rays);
  }
  return enclosed;
}

}  // namespace rad
