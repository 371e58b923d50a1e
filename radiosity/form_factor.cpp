#include "radiosity/form_factor.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <numbers>

#include "mesh/input_error.h"
#include "parallel/threading.h"
#include "radiosity/coverage.h"
#include "radiosity/sampling.h"

namespace rad {

namespace {

// atan(t) / t from t^2, for t^2 <= tan^2(15 deg): the series to t^18 (off
// by under t^20 / 21 < 5e-14), by Estrin's scheme (the terms in pairs, a
// short dependency chain).
double atan_over_t(double t2) {
  const double t4 = t2 * t2, t8 = t4 * t4;
  const double p01 = 1 - t2 / 3, p23 = 1.0 / 5 - t2 / 7, p45 = 1.0 / 9 - t2 / 11,
               p67 = 1.0 / 13 - t2 / 15, p89 = 1.0 / 17 - t2 / 19;
  return (p01 + t4 * p23) + t8 * ((p45 + t4 * p67) + t8 * p89);
}
constexpr double kTan15 = 0.26794919243112270;

// One edge's term of Lambert's formula, F = 1/(2 pi) sum_k beta_k cos
// gamma_k, with beta_k the angle the edge a -> b (relative to x) subtends
// at x and gamma_k the angle between n and the edge's plane normal (Cohen &
// Wallace 1993, eq. 4.23): beta (n . g) / |g|, g = a x b.
double lambert_edge_term(Vec3 n, Vec3 a, Vec3 b) {
  const Vec3 g = cross(a, b);
  const double gg = dot(g, g), c = dot(a, b);
  if (gg <= 0.0) return 0.0;
  // beta / |g| with beta = atan(|g| / c): for an edge that subtends under
  // 15 degrees (a far source's), atan(t) / t / c from t^2, without the
  // square root.
  if (c > 0 && gg < kTan15 * kTan15 * c * c) return dot(n, g) * atan_over_t(gg / (c * c)) / c;
  const double g_length = std::sqrt(gg);
  return edge_angle(g_length, c) * dot(n, g) / g_length;
}

}  // namespace

double edge_angle(double y, double x) {
  // atan2(y, x) = base + sign atan(n / d) with 0 <= n <= d after one of
  // three reductions; then atan(a) = pi/6 + atan((a sqrt3 - 1) / (a +
  // sqrt3)) above tan(15 deg) leaves |r| <= tan(15 deg), where the series
  // to r^19 is off by under r^21 / 21 < 5e-14. One division.
  if (!(y > 0)) return x < 0 ? std::numbers::pi : 0.0;
  constexpr double kPi = std::numbers::pi;
  constexpr double kSqrt3 = std::numbers::sqrt3;
  const double ax = std::fabs(x);
  const bool near_axis = ax >= y;  // |atan2| within 45 degrees of the x axis
  const double n = std::min(ax, y), d = std::max(ax, y);
  const bool reduced = n > kTan15 * d;
  const double num = reduced ? n * kSqrt3 - d : n, den = reduced ? n + d * kSqrt3 : d;
  const double r = num / den;
  const double atan_nd = (reduced ? kPi / 6 : 0.0) + r * atan_over_t(r * r);  // in [0, pi/4]
  const double near = x > 0 ? atan_nd : kPi - atan_nd;
  const double far = x > 0 ? kPi / 2 - atan_nd : kPi / 2 + atan_nd;
  return near_axis ? near : far;
}

double point_triangle_form_factor(Vec3 x, Vec3 n, const std::array<Vec3, 3>& triangle) {
  const std::array<Vec3, 3> a = {triangle[0] - x, triangle[1] - x, triangle[2] - x};
  // One-sided patches: only the front side sends or receives light.
  const Vec3 triangle_normal = cross(triangle[1] - triangle[0], triangle[2] - triangle[0]);
  if (dot(triangle_normal, a[0]) >= 0.0) return 0.0;
  const std::array<double, 3> h = {dot(n, a[0]), dot(n, a[1]), dot(n, a[2])};
  double sum = 0.0;
  if (h[0] > 0 && h[1] > 0 && h[2] > 0) {
    // Wholly above x's tangent plane, as most sources are: no clipping
    // (the clip below would keep the same three corners).
    for (int k = 0; k < 3; ++k) sum += lambert_edge_term(n, a[k], a[(k + 1) % 3]);
    return std::fabs(sum) / (2.0 * std::numbers::pi);
  }
  // Sutherland-Hodgman clip against the tangent plane of x: only the part of
  // the triangle above the hemisphere's base contributes.
  std::array<Vec3, 4> clipped;
  int count = 0;
  for (int k = 0; k < 3; ++k) {
    const int next = (k + 1) % 3;
    if (h[k] > 0) clipped[count++] = a[k];
    if ((h[k] > 0) != (h[next] > 0) && h[k] != h[next]) {
      const double t = h[k] / (h[k] - h[next]);
      if (count < 4) clipped[count++] = a[k] + (a[next] - a[k]) * t;
    }
  }
  if (count < 3) return 0.0;
  for (int k = 0; k < count; ++k) sum += lambert_edge_term(n, clipped[k], clipped[(k + 1) % count]);
  return std::fabs(sum) / (2.0 * std::numbers::pi);
}

bool partly_in_front(Vec3 normal, Vec3 point, const std::array<Vec3, 3>& other, double tolerance) {
  for (const Vec3& v : other)
    if (dot(normal, v - point) > tolerance) return true;
  return false;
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

namespace {}  // namespace

namespace {

struct Entry {
  std::uint32_t column;
  float value;
};

struct RowContext {
  const PatchSet& patches;
  const RayCaster& rays;
  const FormFactorOptions& options;
  double lift;
  double plane_tolerance;
};

bool may_exchange(const RowContext& ctx, std::size_t i, std::size_t j) {
  const PatchSet& p = ctx.patches;
  return j != i &&
         partly_in_front(p.normals[i], p.triangles[i][0], p.triangles[j], ctx.plane_tolerance) &&
         partly_in_front(p.normals[j], p.triangles[j][0], p.triangles[i], ctx.plane_tolerance);
}

// Dunavant (1985) degree-4 rule on a triangle: barycentrics and weights.
constexpr double kQuadratureA = 0.445948490915965, kQuadratureB = 0.091576213509771;
constexpr std::array<std::array<double, 4>, 6> kQuadrature = {{
    {1 - 2 * kQuadratureA, kQuadratureA, kQuadratureA, 0.223381589678011},
    {kQuadratureA, 1 - 2 * kQuadratureA, kQuadratureA, 0.223381589678011},
    {kQuadratureA, kQuadratureA, 1 - 2 * kQuadratureA, 0.223381589678011},
    {1 - 2 * kQuadratureB, kQuadratureB, kQuadratureB, 0.109951743655322},
    {kQuadratureB, 1 - 2 * kQuadratureB, kQuadratureB, 0.109951743655322},
    {kQuadratureB, kQuadratureB, 1 - 2 * kQuadratureB, 0.109951743655322},
}};

std::array<Vec3, kQuadrature.size()> quadrature_points(const std::array<Vec3, 3>& t) {
  std::array<Vec3, kQuadrature.size()> points;
  for (std::size_t k = 0; k < kQuadrature.size(); ++k)
    points[k] = t[0] * kQuadrature[k][0] + t[1] * kQuadrature[k][1] + t[2] * kQuadrature[k][2];
  return points;
}

}  // namespace

double receiver_mean_form_factor(const std::array<Vec3, 3>& receiver, Vec3 receiver_normal,
                                 const std::array<Vec3, 3>& source) {
  const auto points = quadrature_points(receiver);
  double f = 0.0;
  for (std::size_t k = 0; k < kQuadrature.size(); ++k)
    f += kQuadrature[k][3] * point_triangle_form_factor(points[k], receiver_normal, source);
  return f;
}

double receiver_mean_form_factor_far(const std::array<Vec3, 3>& receiver, Vec3 receiver_normal,
                                     const std::array<Vec3, 3>& source) {
  double f = 0.0;
  for (int k = 0; k < 3; ++k) {
    const Vec3 x =
        receiver[k] * (2.0 / 3) + (receiver[(k + 1) % 3] + receiver[(k + 2) % 3]) * (1.0 / 6);
    f += point_triangle_form_factor(x, receiver_normal, source);
  }
  return f / 3;
}

namespace {

// FormFactorMethod::Raytrace, see compute_form_factors. The shadow rays
// go to Embree in packets: a near pair's few together, the far pairs' one
// each gathered over consecutive pairs (their entries are written when the
// packet returns, so the row keeps its order).
std::uint64_t raytrace_row(const RowContext& ctx, std::size_t i, std::vector<Entry>& row) {
  const PatchSet& patches = ctx.patches;
  const int samples = std::max(1, ctx.options.samples);
  SampleStream rng(ctx.options.seed, i);
  std::vector<Vec3> points(samples), lifted(samples);
  for (int k = 0; k < samples; ++k) {
    const auto u = stratified_2d(k, samples, rng);
    points[k] = sample_triangle(patches.triangles[i], u[0], u[1]);
    lifted[k] = points[k] + patches.normals[i] * ctx.lift;
  }
  std::uint64_t cast = 0;
  const Vec3 ci = patches.centroids[i], ni = patches.normals[i];
  constexpr int kPacket = 8;
  std::array<Vec3, kPacket> far_from, far_to;
  std::array<std::size_t, kPacket> far_slot;
  std::array<std::uint8_t, kPacket> far_open;
  int pending = 0;
  auto flush = [&] {
    ctx.rays.open_segments(far_from.data(), far_to.data(), pending, far_open.data());
    for (int k = 0; k < pending; ++k)
      if (!far_open[k]) row[far_slot[k]].value = 0;
    cast += static_cast<std::uint64_t>(pending);
    pending = 0;
  };
  std::vector<Vec3> near_from(samples), near_to(samples);
  std::vector<double> near_factor(samples);
  std::vector<std::uint8_t> near_open(samples);
  for (std::size_t j = 0; j < patches.size(); ++j) {
    if (!may_exchange(ctx, i, j)) continue;
    SampleStream pair_rng(ctx.options.seed, i, j + 1);
    const Vec3 nj = patches.normals[j];
    const Vec3 separation = patches.centroids[j] - ci;
    const double near2 = ctx.options.near_distance * ctx.options.near_distance *
                         (patches.areas[i] + patches.areas[j]);
    if (dot(separation, separation) < near2) {
      // Near: the analytic inner integral at the same jittered points as the
      // far pairs use, so that each point's factors over all j stay
      // consistent (row sums of a closed scene within 1%; quadrature points
      // here and jittered ones there measured up to 3%).
      int rays = 0;
      for (int k = 0; k < samples; ++k) {
        const double f = point_triangle_form_factor(points[k], ni, patches.triangles[j]);
        if (f <= 0.0) continue;
        near_from[rays] = lifted[k];
        near_to[rays] =
            sample_triangle(patches.triangles[j], pair_rng.next(), pair_rng.next()) + nj * ctx.lift;
        near_factor[rays++] = f;
      }
      ctx.rays.open_segments(near_from.data(), near_to.data(), rays, near_open.data());
      cast += static_cast<std::uint64_t>(rays);
      double sum = 0.0;
      for (int k = 0; k < rays; ++k)
        if (near_open[k]) sum += near_factor[k];
      const double estimate = sum / samples;
      if (estimate > 0.0)
        row.push_back({static_cast<std::uint32_t>(j), static_cast<float>(estimate)});
      continue;
    }
    // Far: the kernel at the receiver's strata paired with strata of j
    // (cheap, averages the kernel's variation over both patches);
    // visibility from one of those pairs, chosen per pair so that the
    // strata are used evenly.
    const int shadow_k = static_cast<int>((j + i) % static_cast<std::size_t>(samples));
    double kernel_sum = 0.0;
    Vec3 shadow_target{};
    for (int k = 0; k < samples; ++k) {
      const auto u = stratified_2d(k, samples, pair_rng);
      const Vec3 y = sample_triangle(patches.triangles[j], u[0], u[1]);
      kernel_sum += form_factor_kernel(points[k], ni, y, nj);
      if (k == shadow_k) shadow_target = y + nj * ctx.lift;
    }
    if (kernel_sum <= 0.0) continue;
    const double estimate = kernel_sum * patches.areas[j] / (std::numbers::pi * samples);
    if (!(estimate > 0.0)) continue;
    row.push_back({static_cast<std::uint32_t>(j), static_cast<float>(estimate)});
    far_from[pending] = lifted[shadow_k];
    far_to[pending] = shadow_target;
    far_slot[pending++] = row.size() - 1;
    if (pending == kPacket) flush();
  }
  flush();
  // Far pairs found blocked.
  std::erase_if(row, [](const Entry& e) { return e.value == 0; });
  return cast;
}

std::uint64_t analytic_row(const RowContext& ctx, std::size_t i, std::vector<Entry>& row) {
  const PatchSet& patches = ctx.patches;
  const auto points = quadrature_points(patches.triangles[i]);
  std::array<Vec3, kQuadrature.size()> lifted;
  for (std::size_t k = 0; k < kQuadrature.size(); ++k)
    lifted[k] = points[k] + patches.normals[i] * ctx.lift;
  std::uint64_t cast = 0;
  for (std::size_t j = 0; j < patches.size(); ++j) {
    if (!may_exchange(ctx, i, j)) continue;
    SampleStream pair_rng(ctx.options.seed, i, j + 1);
    double sum = 0.0;
    for (std::size_t k = 0; k < kQuadrature.size(); ++k) {
      const double f =
          point_triangle_form_factor(points[k], patches.normals[i], patches.triangles[j]);
      if (f <= 0.0) continue;
      const Vec3 target = sample_triangle(patches.triangles[j], pair_rng.next(), pair_rng.next()) +
                          patches.normals[j] * ctx.lift;
      ++cast;
      if (!ctx.rays.occluded(lifted[k], target)) sum += kQuadrature[k][3] * f;
    }
    if (sum > 0.0) row.push_back({static_cast<std::uint32_t>(j), static_cast<float>(sum)});
  }
  return cast;
}

std::uint64_t hemicube_row(const RowContext& ctx, std::size_t i, std::vector<Entry>& row,
                           std::vector<double>& dense, std::vector<std::uint32_t>& touched) {
  const PatchSet& patches = ctx.patches;
  const int res = std::max(2, ctx.options.hemicube_resolution / 2 * 2);
  const Vec3 n = patches.normals[i];
  Vec3 t, b;
  tangent_frame(n, t, b);
  const Vec3 origin = patches.centroids[i] + n * ctx.lift;
  const double pixel = 2.0 / res, area = pixel * pixel;
  std::uint64_t cast = 0;
  auto add = [&](Vec3 direction, double delta) {
    ++cast;
    const RayHit hit = ctx.rays.intersect(origin, direction);
    if (!hit.hit || hit.patch == i || dot(patches.normals[hit.patch], direction) >= 0) return;
    if (dense[hit.patch] == 0.0) touched.push_back(hit.patch);
    dense[hit.patch] += delta;
  };
  for (int py = 0; py < res; ++py) {
    const double y = -1 + (py + 0.5) * pixel;
    for (int px = 0; px < res; ++px) {
      const double x = -1 + (px + 0.5) * pixel;
      const double r = x * x + y * y + 1;
      add(t * x + b * y + n, area / (std::numbers::pi * r * r));
    }
    // Side faces: the height z in (0, 1] over the base plane, y along the face.
    for (int pz = 0; pz < res / 2; ++pz) {
      const double z = (pz + 0.5) * pixel;
      const double r = y * y + z * z + 1;
      const double delta = z * area / (std::numbers::pi * r * r);
      add(t + b * y + n * z, delta);
      add(-t + b * y + n * z, delta);
      add(b + t * y + n * z, delta);
      add(-b + t * y + n * z, delta);
    }
  }
  std::sort(touched.begin(), touched.end());
  for (std::uint32_t j : touched) {
    row.push_back({j, static_cast<float>(dense[j])});
    dense[j] = 0.0;
  }
  touched.clear();
  return cast;
}

}  // namespace

FormFactorMethod parse_form_factor_method(const std::string& name) {
  if (name == "raytrace") return FormFactorMethod::Raytrace;
  if (name == "analytic") return FormFactorMethod::Analytic;
  if (name == "hemicube") return FormFactorMethod::Hemicube;
  throw InputError("--form-factors",
                   "unknown method '" + name + "' (raytrace, analytic, hemicube)");
}

std::string form_factor_method_name(FormFactorMethod method) {
  switch (method) {
    case FormFactorMethod::Raytrace:
      return "raytrace";
    case FormFactorMethod::Analytic:
      return "analytic";
    case FormFactorMethod::Hemicube:
      return "hemicube";
  }
  return "?";
}

FormFactorMatrix compute_form_factors(const PatchSet& patches, const RayCaster& rays,
                                      const FormFactorOptions& options, FormFactorStats* stats,
                                      const ProgressFn& progress) {
  const std::size_t n = patches.size();
  const RowContext ctx{patches, rays, options, rays.offset(), 1e-9 * patches.scale};
  std::vector<std::vector<Entry>> rows(n);
  std::vector<std::uint64_t> row_rays(n, 0);
  std::vector<std::uint8_t> clamped(n, 0);
  std::vector<double> enclosed_deviation(n, -1.0);  // -1: not enclosed
  const std::vector<std::uint8_t> enclosed_row =
      options.normalize_enclosed
          ? enclosed_patches(patches, rays, {.rays = options.coverage_rays, .seed = options.seed})
          : std::vector<std::uint8_t>(n, 0);
  ProgressCounter counter(progress, "form factors", n);

  parallel::for_chunks(n, 8, [&](std::size_t begin, std::size_t end) {
    std::vector<double> dense;
    std::vector<std::uint32_t> touched;
    if (options.method == FormFactorMethod::Hemicube) dense.assign(n, 0.0);
    for (std::size_t i = begin; i < end; ++i) {
      switch (options.method) {
        case FormFactorMethod::Raytrace:
          row_rays[i] = raytrace_row(ctx, i, rows[i]);
          break;
        case FormFactorMethod::Analytic:
          row_rays[i] = analytic_row(ctx, i, rows[i]);
          break;
        case FormFactorMethod::Hemicube:
          row_rays[i] = hemicube_row(ctx, i, rows[i], dense, touched);
          break;
      }
      // An enclosed receiver's row sums to 1 (coverage.h). Elsewhere a patch
      // cannot send more than all of its light: sampling noise can push a
      // row's sum above 1, and with rho near 1 that would make the
      // iteration diverge. Such rows are scaled back to 1.
      double sum = 0.0;
      for (const Entry& e : rows[i]) sum += e.value;
      const bool enclosed = enclosed_row[i] && sum > 0.0;
      if (enclosed) enclosed_deviation[i] = std::fabs(sum - 1.0);
      if (enclosed || sum > 1.0) {
        for (Entry& e : rows[i]) e.value = static_cast<float>(e.value / sum);
        clamped[i] = enclosed ? 0 : 1;
      }
      counter.add(1);
    }
  });

  FormFactorMatrix matrix;
  matrix.row_start.resize(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i)
    matrix.row_start[i + 1] = matrix.row_start[i] + rows[i].size();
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
    stats->clamped_rows = static_cast<std::size_t>(std::count(clamped.begin(), clamped.end(), 1));
    for (double d : enclosed_deviation) {
      if (d < 0) continue;
      ++stats->enclosed_rows;
      stats->enclosed_deviation = std::max(stats->enclosed_deviation, d);
    }
  }
  return matrix;
}

}  // namespace rad
