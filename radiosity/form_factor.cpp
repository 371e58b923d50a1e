#include "radiosity/form_factor.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numbers>

#include "parallel/threading.h"
#include "radiosity/sampling.h"

namespace rad {

double point_triangle_form_factor(Vec3 x, Vec3 n, const std::array<Vec3, 3>& triangle) {
  const Vec3 triangle_normal = cross(triangle[1] - triangle[0], triangle[2] - triangle[0]);
  // One-sided patches: only the front side sends or receives light.
  if (dot(triangle_normal, x - triangle[0]) <= 0.0) return 0.0;

  // Sutherland-Hodgman clip against the tangent plane of x: only the part of
  // the triangle above the hemisphere's base contributes.
  std::array<Vec3, 4> clipped;
  int count = 0;
  for (int k = 0; k < 3; ++k) {
    const Vec3 a = triangle[k] - x, b = triangle[(k + 1) % 3] - x;
    const double ha = dot(n, a), hb = dot(n, b);
    if (ha > 0) clipped[count++] = a;
    if ((ha > 0) != (hb > 0) && ha != hb) {
      const double t = ha / (ha - hb);
      if (count < 4) clipped[count++] = a + (b - a) * t;
    }
  }
  if (count < 3) return 0.0;

  // Lambert: F = 1/(2 pi) sum_k beta_k cos gamma_k, with beta_k the angle the
  // edge subtends at x and gamma_k the angle between n and the edge's plane
  // normal (Cohen & Wallace 1993, eq. 4.23).
  double sum = 0.0;
  for (int k = 0; k < count; ++k) {
    const Vec3 a = clipped[k], b = clipped[(k + 1) % count];
    const Vec3 g = cross(a, b);
    const double g_length = length(g);
    if (g_length <= 0.0) continue;
    const double beta = std::atan2(g_length, dot(a, b));
    sum += beta * dot(n, g) / g_length;
  }
  return std::fabs(sum) / (2.0 * std::numbers::pi);
}

double FormFactorMatrix::row_sum(std::size_t i) const {
  double sum = 0.0;
  for (std::size_t e = row_start[i]; e < row_start[i + 1]; ++e) sum += value[e];
  return sum;
}

std::size_t FormFactorMatrix::memory_bytes() const {
  return row_start.capacity() * sizeof(std::size_t) + column.capacity() * sizeof(std::uint32_t) +
         value.capacity() * sizeof(float);
}

FormFactorMatrix FormFactorMatrix::transposed() const {
  const std::size_t n = rows();
  FormFactorMatrix t;
  t.row_start.assign(n + 1, 0);
  for (std::uint32_t j : column) ++t.row_start[j + 1];
  for (std::size_t i = 0; i < n; ++i) t.row_start[i + 1] += t.row_start[i];
  t.column.resize(entries());
  t.value.resize(entries());
  std::vector<std::size_t> fill(t.row_start.begin(), t.row_start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t e = row_start[i]; e < row_start[i + 1]; ++e) {
      const std::size_t slot = fill[column[e]]++;
      t.column[slot] = static_cast<std::uint32_t>(i);
      t.value[slot] = value[e];
    }
  }
  return t;
}

namespace {

// Some corner of `b` strictly in front of `a`'s plane: otherwise no light
// can pass from one to the other (coplanar or back-to-back patches).
bool in_front(const PatchSet& p, std::size_t a, std::size_t b, double tolerance) {
  for (const Vec3& v : p.triangles[b])
    if (dot(p.normals[a], v - p.triangles[a][0]) > tolerance) return true;
  return false;
}

}  // namespace

FormFactorMatrix compute_form_factors(const PatchSet& patches, const RayCaster& rays,
                                      const FormFactorOptions& options, FormFactorStats* stats,
                                      const ProgressFn& progress) {
  const std::size_t n = patches.size();
  const int samples = std::max(1, options.samples);
  const double lift = rays.offset();
  const double plane_tolerance = 1e-9 * patches.scale;
  struct Entry {
    std::uint32_t column;
    float value;
  };
  std::vector<std::vector<Entry>> rows(n);
  std::vector<std::uint64_t> row_rays(n, 0);
  ProgressCounter counter(progress, "form factors", n);

  parallel::for_each_index(n, 8, [&](std::size_t i) {
    SampleStream rng(options.seed, i);
    std::vector<Vec3> points(samples), lifted(samples);
    for (int k = 0; k < samples; ++k) {
      const auto u = stratified_2d(k, samples, rng);
      points[k] = sample_triangle(patches.triangles[i], u[0], u[1]);
      lifted[k] = points[k] + patches.normals[i] * lift;
    }
    std::vector<Entry>& row = rows[i];
    std::uint64_t cast = 0;
    const Vec3 ci = patches.centroids[i], ni = patches.normals[i];
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      if (!in_front(patches, i, j, plane_tolerance) || !in_front(patches, j, i, plane_tolerance)) continue;
      SampleStream pair_rng(options.seed, i, j + 1);
      const Vec3 nj = patches.normals[j];
      const Vec3 separation = patches.centroids[j] - ci;
      const double near2 = options.near_distance * options.near_distance * (patches.areas[i] + patches.areas[j]);
      double estimate = 0.0;
      if (dot(separation, separation) < near2) {
        double sum = 0.0;
        for (int k = 0; k < samples; ++k) {
          const double f = point_triangle_form_factor(points[k], ni, patches.triangles[j]);
          if (f <= 0.0) continue;
          const Vec3 target =
              sample_triangle(patches.triangles[j], pair_rng.next(), pair_rng.next()) + nj * lift;
          ++cast;
          if (!rays.occluded(lifted[k], target)) sum += f;
        }
        estimate = sum / samples;
      } else {
        // The kernel at the receiver's strata paired with strata of j (cheap,
        // averages the kernel's variation over both patches); visibility from
        // one of those pairs, chosen per pair so that the strata are used evenly.
        const int shadow_k = static_cast<int>((j + i) % static_cast<std::size_t>(samples));
        double kernel_sum = 0.0;
        Vec3 shadow_target{};
        for (int k = 0; k < samples; ++k) {
          const auto u = stratified_2d(k, samples, pair_rng);
          const Vec3 y = sample_triangle(patches.triangles[j], u[0], u[1]);
          const Vec3 d = y - points[k];
          const double r2 = dot(d, d);
          const double cos_i = dot(ni, d), cos_j = -dot(nj, d);
          if (cos_i > 0.0 && cos_j > 0.0) kernel_sum += cos_i * cos_j / (r2 * r2);
          if (k == shadow_k) shadow_target = y + nj * lift;
        }
        if (kernel_sum <= 0.0) continue;
        ++cast;
        if (!rays.occluded(lifted[shadow_k], shadow_target))
          estimate = kernel_sum * patches.areas[j] / (std::numbers::pi * samples);
      }
      if (estimate > 0.0) row.push_back({static_cast<std::uint32_t>(j), static_cast<float>(estimate)});
    }
    row_rays[i] = cast;
    counter.add(1);
  });

  FormFactorMatrix matrix;
  matrix.row_start.resize(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) matrix.row_start[i + 1] = matrix.row_start[i] + rows[i].size();
  matrix.column.reserve(matrix.row_start[n]);
  matrix.value.reserve(matrix.row_start[n]);
  std::uint64_t total_rays = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (const Entry& e : rows[i]) {
      matrix.column.push_back(e.column);
      matrix.value.push_back(e.value);
    }
    std::vector<Entry>().swap(rows[i]);
    total_rays += row_rays[i];
  }
  counter.finish();
  if (stats) {
    stats->rays = total_rays;
    stats->entries = matrix.entries();
  }
  return matrix;
}

}  // namespace rad
