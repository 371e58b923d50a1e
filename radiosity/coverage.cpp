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
    const StrataGrid grid(n);
    const int shift = pairing_offset(n, rng);
    Vec3 origin[8], direction[8];
    RayHit hit[8];
    for (int base = 0; base < n; base += 8) {
      const int count = std::min(8, n - base);
      for (int q = 0; q < count; ++q) {
        // Points and directions in their own strata, paired in another
        // order (a stride prime to n) so that the two do not join up.
        const int k = base + q;
        const auto p = grid.sample(k, rng), d = grid.sample((stride * k + 3 + shift) % n, rng);
        origin[q] = sample_triangle(patches.triangles[i], p[0], p[1]) + normal * rays.offset();
        direction[q] = cosine_direction(normal, d[0], d[1]);
      }
      rays.intersect_many(origin, direction, count, hit);
      for (int q = 0; q < count; ++q) {
        if (!hit[q].hit)
          ++c.escaped;
        else if (dot(patches.normals[hit[q].patch], direction[q]) < 0)
          ++c.front;
      }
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
