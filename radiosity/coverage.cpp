#include "radiosity/coverage.h"

#include <algorithm>
#include <numeric>

#include "parallel/threading.h"
#include "radiosity/sampling.h"

namespace rad {

std::vector<float> covered_fractions(const PatchSet& patches, const RayCaster& rays,
                                     const CoverageOptions& options) {
  const int n = std::max(1, options.rays);
  int stride = 5;
  while (std::gcd(stride, n) != 1) stride += 2;
  std::vector<float> covered(patches.size(), 0.0f);
  parallel::for_each_index(patches.size(), 16, [&](std::size_t i) {
    SampleStream rng(options.seed ^ 0x636f766572ULL, i);
    const Vec3 normal = patches.normals[i];
    int front = 0;
    for (int k = 0; k < n; ++k) {
      // Points and directions in their own strata, paired in another order
      // (a stride prime to n) so that the two do not join up.
      const auto p = stratified_2d(k, n, rng), d = stratified_2d((stride * k + 3) % n, n, rng);
      const Vec3 origin =
          sample_triangle(patches.triangles[i], p[0], p[1]) + normal * rays.offset();
      const Vec3 direction = cosine_direction(normal, d[0], d[1]);
      const RayHit hit = rays.intersect(origin, direction);
      front += hit.hit && dot(patches.normals[hit.patch], direction) < 0 ? 1 : 0;
    }
    covered[i] = static_cast<float>(front) / static_cast<float>(n);
  });
  return covered;
}

}  // namespace rad
