// Hierarchy: occluders close to a leaf, behind which its ancestors' far
// links may be hidden from it though the ancestors' own rays saw their
// sources (the final gather's correction for them).
#include "radiosity/hierarchy/hierarchy.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <utility>

#include "radiosity/form_factor.h"

namespace rad::hierarchy_detail {

bool Hierarchy::occludes(const Link& l) const {
  if (is_cluster(l.source) || l.form_factor < kOccluderFactor) return false;
  const Element& R = elements_[l.receiver];
  const Element& S = elements_[l.source];
  const double reach = kNearLink * (radius_of(l.receiver) + radius_of(l.source));
  const Vec3 d = S.centroid - R.centroid;
  return dot(d, d) < reach * reach && !same_normal(R.normal, S.normal);
}

std::vector<std::uint32_t> Hierarchy::links_behind_occluders(std::uint32_t leaf) const {
  // The occluders' planes (normal towards the leaf, offset).
  constexpr int kMaxOccluders = 4;
  std::array<std::pair<Vec3, double>, kMaxOccluders> planes;
  int occluders = 0;
  for (std::size_t i = receiver_start_[leaf]; i < receiver_start_[leaf + 1]; ++i) {
    if (occluders == kMaxOccluders || !occludes(links_[i])) continue;
    const Element& S = elements_[links_[i].source];
    planes[occluders++] = {S.normal, dot(S.normal, S.centroid)};
  }
  std::vector<std::uint32_t> behind;
  if (occluders == 0) return behind;
  for (std::int32_t e = elements_[leaf].parent; e >= 0; e = elements_[e].parent) {
    for (std::size_t i = receiver_start_[e]; i < receiver_start_[e + 1]; ++i) {
      const Link& l = links_[i];
      if (partly_visible(l) || near_[i] != 0 || is_cluster(l.source) || !(factor(l) > 0)) continue;
      const Vec3 c = elements_[l.source].centroid;
      for (int k = 0; k < occluders; ++k)
        if (dot(planes[k].first, c) < planes[k].second - length_tolerance()) {
          behind.push_back(static_cast<std::uint32_t>(i));
          break;
        }
    }
  }
  return behind;
}

Incoming Hierarchy::behind_occluders(std::uint32_t leaf, Vec3 at, const GatherPoint* point,
                                     std::uint32_t point_index, std::uint64_t& rays,
                                     GatherTape* tape) const {
  const Element& L = elements_[leaf];
  Incoming in;
  SampleStream rng = point ? SampleStream(options_.seed ^ kOccludedPointStream, point_index)
                           : SampleStream(options_.seed ^ kOccludedStream, leaf);
  // One ray a link, in packets of eight (RayCaster::open_segments).
  Vec3 from[8], to[8];
  std::uint32_t link_of[8];
  double factor_of[8];
  std::uint8_t open[8];
  int count = 0;
  auto add = [&](std::uint32_t link, double u, double seen) {
    const Link& l = links_[link];
    const double p = visible_fraction(l);
    // (The ancestors' interpolants gave it about u p at the point.)
    in.add(elements_[l.source].radiosity * (u * (seen - p)), u * (seen - p), u * u * p * (1 - p));
  };
  auto flush = [&] {
    rays_.open_segments(from, to, count, open);
    rays += static_cast<std::uint64_t>(count);
    for (int q = 0; q < count; ++q) {
      const double seen = open[q] ? 1.0 : 0.0;
      add(link_of[q], factor_of[q], seen);
      if (tape) tape->record(kTapeBehind | link_of[q], factor_of[q], seen);
    }
    count = 0;
  };
  for (std::size_t k = behind_start_[leaf]; k < behind_start_[leaf + 1]; ++k) {
    const Element& S = elements_[links_[behind_links_[k]].source];
    // (An error in u is an error in the correction u (seen - p) only.)
    const double u = factor_from_point(at, L.normal, S);
    if (!(u > 0)) continue;
    // The first pass's ray (GatherTape), in the order its rays went out.
    if (const TapeEntry* e = tape ? tape->replay(kTapeBehind | behind_links_[k]) : nullptr) {
      add(behind_links_[k], e->a, e->b);
      continue;
    }
    const double a = rng.next(), b = rng.next();
    from[count] =
        (point ? point->position : sample_triangle(L.triangle, a, b)) + L.normal * rays_.offset();
    to[count] = sample_triangle(S.triangle, rng.next(), rng.next()) + S.normal * rays_.offset();
    link_of[count] = behind_links_[k];
    factor_of[count] = u;
    if (++count == 8) flush();
  }
  if (count > 0) flush();
  return in;
}

}  // namespace rad::hierarchy_detail
