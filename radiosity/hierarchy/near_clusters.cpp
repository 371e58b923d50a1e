// Hierarchy: the final gather's light from source clusters close to a
// leaf, by multiple importance sampling (near_cluster_light).
#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "radiosity/hierarchy/hierarchy.h"

namespace rad::hierarchy_detail {

bool Hierarchy::near_pair(std::uint32_t r, std::uint32_t s) const {
  return near_pair(length(center_of(s) - center_of(r)), radius_of(r), radius_of(s));
}

std::uint32_t Hierarchy::leaf_at(std::uint32_t e, double b1, double b2) const {
  // quartered()'s children: at corner 0, 1, 2 (where that corner's
  // barycentric is at least 1/2), else the middle one; the point's
  // barycentrics in the child follow from the parent's.
  double b0 = 1 - b1 - b2;
  while (elements_[e].first_child >= 0) {
    const auto first = static_cast<std::uint32_t>(elements_[e].first_child);
    if (b0 >= 0.5) {
      e = first, b0 = 2 * b0 - 1, b1 *= 2, b2 *= 2;
    } else if (b1 >= 0.5) {
      e = first + 1, b0 *= 2, b1 = 2 * b1 - 1, b2 *= 2;
    } else if (b2 >= 0.5) {
      e = first + 2, b0 *= 2, b1 *= 2, b2 = 2 * b2 - 1;
    } else {
      e = first + 3, b0 = 1 - 2 * b0, b1 = 1 - 2 * b1, b2 = 1 - 2 * b2;
    }
  }
  return e;
}

namespace {

// The sum of a strategy's sample terms and of their squares (misses
// included, as zeros), for the estimate's variance.
struct StrategySums {
  double sum = 0, squares = 0;
  void add(double w) { sum += w, squares += w * w; }
  // n Var(term), from the sample variance of n terms.
  double variance(int n) const {
    return n > 1 ? n * std::max(0.0, squares - sum * sum / n) / (n - 1) : 0.0;
  }
};

}  // namespace

Incoming Hierarchy::near_cluster_light(const Element& L, const GatherPoint* point,
                                       std::vector<NearSource>& sources, SampleStream& rng,
                                       std::uint64_t& rays) const {
  // The sources by their place in cluster order (disjoint ranges of
  // order_), with the prefix sums of their power in that order.
  std::ranges::sort(sources, {}, &NearSource::begin);
  double total_power = 0;
  for (NearSource& s : sources) s.power_below = total_power, total_power += s.power;
  const int n_rays = kNearClusterRays, n_points = total_power > 0 ? kNearClusterPoints : 0;
  // Which source holds a top element, or -1.
  auto source_of = [&](std::uint32_t top) {
    const std::uint32_t at = place_[top];
    const auto it = std::ranges::upper_bound(sources, at, {}, &NearSource::begin);
    if (it == sources.begin() || at >= (it - 1)->end) return -1;
    return static_cast<int>(it - 1 - sources.begin());
  };
  // A sample's term per unit radiosity: f(w) / sum_t n_t p_t(w), with
  // f = cos_x / pi (F B = the integral of B cos_x / pi over the
  // hemisphere) and the densities in solid angle: cos_x / pi for the rays,
  // and (P_j / P) / A_j per unit area, times d^2 / cos_y, for the points
  // on source j (drawn by its share of the sources' power, then by area).
  auto term = [&](int j, double cos_x, double cos_y, double d2) {
    const NearSource& c = sources[static_cast<std::size_t>(j)];
    const double per_area = n_points > 0 ? n_points * (c.power / total_power) / c.area : 0.0;
    const double by_direction = cos_x / std::numbers::pi;
    return by_direction / (n_rays * by_direction + per_area * d2 / cos_y);
  };
  Incoming in;
  Rgb light;
  StrategySums by_rays, by_points;
  auto gather = [&](std::uint32_t top, std::array<double, 2> at, double w, StrategySums& sums) {
    light = light + elements_[leaf_at(top, at[0], at[1])].radiosity * w;
    sums.add(w);
  };
  const Vec3 lift = L.normal * rays_.offset();
  auto origin = [&] {
    const double a = rng.next(), b = rng.next();
    return (point ? point->position : sample_triangle(L.triangle, a, b)) + lift;
  };
  // The cosine rays, stratified over the hemisphere: 4 strata around
  // the normal by n_rays / 4 from it.
  std::array<Vec3, kNearClusterRays> from, direction;
  std::array<RayHit, kNearClusterRays> hits;
  for (int k = 0; k < n_rays; ++k) {
    from[k] = origin();
    const double radial = (k / 4 + rng.next()) / (n_rays / 4), around = (k % 4 + rng.next()) / 4;
    direction[k] = cosine_direction(L.normal, radial, around);
  }
  rays_.intersect_many(from.data(), direction.data(), n_rays, hits.data());
  for (int k = 0; k < n_rays; ++k) {
    const RayHit& hit = hits[k];
    const std::uint32_t top = hit.hit ? element_of_patch_[hit.patch] : kNoElement;
    const int j = top != kNoElement ? source_of(top) : -1;
    const double cos_y = j >= 0 ? -dot(direction[k], elements_[top].normal) : 0.0;
    if (!(cos_y > 0)) {
      by_rays.add(0);
      continue;
    }
    const double cos_x = dot(direction[k], L.normal);
    gather(top, {hit.u, hit.v}, term(j, cos_x, cos_y, hit.distance * hit.distance), by_rays);
  }
  // The points by power, in packets of eight (RayCaster::open_segments).
  for (int base = 0; base < n_points; base += 8) {
    const int count = std::min(8, n_points - base);
    Vec3 to[8], start[8];
    std::array<double, 2> at[8];
    int source[8];
    std::uint32_t member[8];
    double cosines[8][2], d2[8];
    std::uint8_t open[8];
    int facing = 0;
    for (int q = 0; q < count; ++q) {
      // Source j with probability P_j / P (stratified).
      const double u = (base + q + rng.next()) / n_points * total_power;
      const auto j = static_cast<std::size_t>(
          std::ranges::upper_bound(sources, u, {}, &NearSource::power_below) - sources.begin() - 1);
      Vec3 normal;
      std::uint32_t m = 0;
      std::array<double, 2> b;
      const Vec3 y = surface_point(sources[j].node, rng, normal, m, 0, 1, &b);
      const Vec3 x = origin();
      const Vec3 d = y - x;
      const double r2 = dot(d, d), inv = r2 > 0 ? 1 / std::sqrt(r2) : 0.0;
      const double cos_x = dot(L.normal, d) * inv, cos_y = -dot(normal, d) * inv;
      if (!(cos_x > 0) || !(cos_y > 0)) {
        by_points.add(0);
        continue;
      }
      start[facing] = x;
      to[facing] = y + normal * rays_.offset();
      at[facing] = b;
      source[facing] = static_cast<int>(j);
      member[facing] = m;
      cosines[facing][0] = cos_x, cosines[facing][1] = cos_y;
      d2[facing] = r2;
      ++facing;
    }
    rays_.open_segments(start, to, facing, open);
    for (int q = 0; q < facing; ++q) {
      if (!open[q]) {
        by_points.add(0);
        continue;
      }
      gather(member[q], at[q], term(source[q], cosines[q][0], cosines[q][1], d2[q]), by_points);
    }
  }
  rays += static_cast<std::uint64_t>(n_rays + n_points);
  in.add(light, by_rays.sum + by_points.sum,
         by_rays.variance(n_rays) + by_points.variance(n_points));
  return in;
}

}  // namespace rad::hierarchy_detail
