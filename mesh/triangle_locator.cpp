#include "mesh/triangle_locator.h"

#include <algorithm>
#include <cmath>

namespace rad::mesh {

Vec3 closest_on_triangle(Vec3 p, const std::array<Vec3, 3>& t) {
  const Vec3 a = t[0], b = t[1], c = t[2];
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

TriangleLocator::TriangleLocator(std::vector<std::array<Vec3, 3>> triangles)
    : triangles_(std::move(triangles)) {
  for (const auto& t : triangles_)
    for (const Vec3& v : t) box_.extend(v);
  if (triangles_.empty()) return;
  // About one cell per triangle, the cells as close to cubes as the box allows.
  const Vec3 extent = box_.hi - box_.lo;
  const double largest = std::max({extent.x, extent.y, extent.z});
  const double floor_extent = largest * 1e-3;
  double volume = 1;
  for (int k = 0; k < 3; ++k) volume *= std::max(extent[k], floor_extent);
  const double cell = largest > 0 ? std::cbrt(volume / static_cast<double>(triangles_.size())) : 1;
  for (int k = 0; k < 3; ++k) {
    dims_[k] = std::clamp(static_cast<int>(std::ceil(extent[k] / cell)), 1, 1024);
    cell_size_[k] = extent[k] > 0 ? extent[k] / dims_[k] : 1;
  }
  const std::size_t cells = static_cast<std::size_t>(dims_[0]) * dims_[1] * dims_[2];
  auto for_cells = [&](const std::array<Vec3, 3>& t, auto&& visit) {
    Box3 b;
    for (const Vec3& v : t) b.extend(v);
    const auto lo = cell_of(b.lo), hi = cell_of(b.hi);
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y)
        for (int x = lo[0]; x <= hi[0]; ++x)
          visit((static_cast<std::size_t>(z) * dims_[1] + y) * dims_[0] + x);
  };
  cell_start_.assign(cells + 1, 0);
  for (const auto& t : triangles_) for_cells(t, [&](std::size_t c) { ++cell_start_[c + 1]; });
  for (std::size_t c = 0; c < cells; ++c) cell_start_[c + 1] += cell_start_[c];
  items_.resize(cell_start_[cells]);
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::uint32_t i = 0; i < triangles_.size(); ++i)
    for_cells(triangles_[i], [&](std::size_t c) { items_[fill[c]++] = i; });
}

std::array<int, 3> TriangleLocator::cell_of(Vec3 p) const {
  std::array<int, 3> c{};
  for (int k = 0; k < 3; ++k) {
    const double t = std::floor((p[k] - box_.lo[k]) / cell_size_[k]);
    c[k] = std::isfinite(t) ? static_cast<int>(std::clamp(t, 0.0, dims_[k] - 1.0)) : 0;
  }
  return c;
}

TriangleLocator::Hit TriangleLocator::nearest(Vec3 point, const Filter& accept) const {
  Hit best;
  if (triangles_.empty()) return best;
  const auto center = cell_of(point);
  // A cell r + 1 shells away differs by r + 1 cells along an axis the grid
  // divides, so it lies at least r cell sizes from the point (from its
  // projection onto the box, and projecting only shortens distances).
  double shell_step = INFINITY;
  int shells = 0;
  for (int k = 0; k < 3; ++k)
    if (dims_[k] > 1) {
      shell_step = std::min(shell_step, cell_size_[k]);
      shells = std::max(shells, dims_[k]);
    }
  for (int r = 0; r <= shells; ++r) {
    int lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::max(0, center[k] - r);
      hi[k] = std::min(dims_[k] - 1, center[k] + r);
    }
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y)
        for (int x = lo[0]; x <= hi[0]; ++x) {
          const int ring =
              std::max({std::abs(x - center[0]), std::abs(y - center[1]), std::abs(z - center[2])});
          if (ring != r) continue;
          const std::size_t c = (static_cast<std::size_t>(z) * dims_[1] + y) * dims_[0] + x;
          for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
            const std::uint32_t i = items_[k];
            if (accept && !accept(i)) continue;
            const Vec3 q = closest_on_triangle(point, triangles_[i]);
            const double d = length(q - point);
            if (d < best.distance || (d == best.distance && i < best.triangle)) best = {i, d, q};
          }
        }
    if (best.distance < r * shell_step) break;
  }
  return best;
}

}  // namespace rad::mesh
