// The shaft between two boxes (Haines & Wallace 1994), and the cluster
// receivers' test that nothing lies in a link's shaft.
#include "radiosity/hierarchy/shaft.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "radiosity/hierarchy/hierarchy.h"

namespace rad::hierarchy_detail {

namespace {

// Which box bounds the union on axis k's side (hi or lo): 0 box a,
// 1 box b, -1 both (equal faces, where no edge plane is needed).
int bounding_box(const Box3& a, const Box3& b, int k, bool hi) {
  const double fa = hi ? a.hi[k] : a.lo[k], fb = hi ? b.hi[k] : b.lo[k];
  if (fa == fb) return -1;
  return (hi ? fa > fb : fa < fb) ? 0 : 1;
}

}  // namespace

Shaft::Shaft(const Box3& a, const Box3& b, double tolerance) : tolerance_(tolerance) {
  for (int k = 0; k < 3; ++k) {
    Vec3 n{};
    n[k] = 1;
    add(n, std::max(a.hi[k], b.hi[k]));
    n[k] = -1;
    add(n, -std::min(a.lo[k], b.lo[k]));
  }
  // Where face (i, si) of the union is one box's and the adjacent face
  // (j, sj) the other's, the plane through the two boxes' edges on those
  // faces (both parallel to the third axis) bounds their hull there.
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      for (int side = 0; side < 4; ++side) {
        const bool hi_i = (side & 1) != 0, hi_j = (side & 2) != 0;
        const int on_i = bounding_box(a, b, i, hi_i), on_j = bounding_box(a, b, j, hi_j);
        if (on_i < 0 || on_j < 0 || on_i == on_j) continue;
        const double ai = hi_i ? a.hi[i] : a.lo[i], aj = hi_j ? a.hi[j] : a.lo[j];
        const double bi = hi_i ? b.hi[i] : b.lo[i], bj = hi_j ? b.hi[j] : b.lo[j];
        // Normal to the edge-to-edge direction in the (i, j) plane, turned
        // outward (toward the two sides).
        double ni = bj - aj, nj = -(bi - ai);
        if (ni * (hi_i ? 1 : -1) + nj * (hi_j ? 1 : -1) < 0) ni = -ni, nj = -nj;
        const double norm = std::hypot(ni, nj);
        if (!(norm > 0)) continue;
        Vec3 n{};
        n[i] = ni / norm;
        n[j] = nj / norm;
        add(n, n[i] * ai + n[j] * aj);
      }
}

void Shaft::add(Vec3 normal, double bound) {
  planes_[static_cast<std::size_t>(count_++)] = {normal, bound + tolerance_};
}

void Shaft::keep_front_of(Vec3 normal, double offset) {
  // Outside: dot(normal, x) <= offset + tolerance, i.e. dot(-normal, x) >=
  // -offset - tolerance; stored as the half-space it keeps the rest of.
  planes_[static_cast<std::size_t>(count_++)] = {normal * -1.0, -offset - 2 * tolerance_};
}

bool Shaft::excludes(const Box3& box) const {
  for (int k = 0; k < count_; ++k) {
    const Plane& p = planes_[static_cast<std::size_t>(k)];
    double nearest = 0;  // the box's least dot(normal, x), at its corner that way
    for (int c = 0; c < 3; ++c) nearest += p.normal[c] * (p.normal[c] > 0 ? box.lo[c] : box.hi[c]);
    if (nearest > p.bound) return true;
  }
  return false;
}

bool Shaft::excludes(const std::array<Vec3, 3>& triangle) const {
  for (int k = 0; k < count_; ++k) {
    const Plane& p = planes_[static_cast<std::size_t>(k)];
    if (dot(p.normal, triangle[0]) > p.bound && dot(p.normal, triangle[1]) > p.bound &&
        dot(p.normal, triangle[2]) > p.bound)
      return true;
  }
  return false;
}

bool Hierarchy::shaft_is_clear(std::uint32_t receiver, std::uint32_t source) const {
  // The receiver a planar cluster; the source a cluster or an element.
  const Cluster& r = clusters_[receiver & ~kClusterBit];
  Box3 source_box;
  std::uint32_t source_begin, source_end;  // its top elements in order_
  if (is_cluster(source)) {
    const Cluster& s = clusters_[source & ~kClusterBit];
    source_box = s.bounds;
    source_begin = s.begin, source_end = s.end;
  } else {
    for (const Vec3& v : elements_[source].triangle) source_box.extend(v);
    std::int32_t top = static_cast<std::int32_t>(source);
    while (elements_[static_cast<std::size_t>(top)].parent >= 0)
      top = elements_[static_cast<std::size_t>(top)].parent;
    source_begin = place_[static_cast<std::size_t>(top)], source_end = source_begin + 1;
  }
  Shaft shaft(r.bounds, source_box, length_tolerance());
  // Nothing in the receiver's plane or behind it, or behind a planar
  // source, is between the two.
  shaft.keep_front_of(r.normal, r.offset);
  if (!is_cluster(source)) {
    const Element& s = elements_[source];
    shaft.keep_front_of(s.normal, dot(s.normal, s.triangle[0]));
  } else if (const Cluster& s = clusters_[source & ~kClusterBit]; s.planar) {
    shaft.keep_front_of(s.normal, s.offset);
  }
  auto inside = [](std::uint32_t b, std::uint32_t e, std::uint32_t begin, std::uint32_t end) {
    return begin <= b && e <= end;
  };
  // Depth first from the root; the ends' own members are not in the way
  // (a source's members shadowing each other are its samples' business).
  // The stack is the thread's own, kept between calls: one allocated per
  // call was 1.8 M allocations at the Cornell box's 20 mm top edge.
  thread_local std::vector<std::uint32_t> stack;
  stack.assign(1, 0);
  while (!stack.empty()) {
    const Cluster& c = clusters_[stack.back()];
    stack.pop_back();
    if (inside(c.begin, c.end, source_begin, source_end) || inside(c.begin, c.end, r.begin, r.end))
      continue;
    if (shaft.excludes(c.bounds)) continue;
    if (c.first_child >= 0) {
      stack.push_back(static_cast<std::uint32_t>(c.second_child));
      stack.push_back(static_cast<std::uint32_t>(c.first_child));
      continue;
    }
    for (std::uint32_t k = c.begin; k < c.end; ++k) {
      if (inside(k, k + 1, source_begin, source_end) || inside(k, k + 1, r.begin, r.end)) continue;
      if (!shaft.excludes(elements_[order_[k]].triangle)) return false;
    }
  }
  return true;
}

}  // namespace rad::hierarchy_detail
