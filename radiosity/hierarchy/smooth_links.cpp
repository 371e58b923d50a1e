// Hierarchy: the error-based test beside BF refinement. BF refinement
// (Hanrahan, Salzman & Aupperle 1991) splits a link while the power it
// carries, P = A_R F B_S, is over the threshold: P bounds the link's
// error only because the error can be no larger than what it carries.
// Where the kernel hardly varies over the link's ends (facing walls far
// apart, the lamp seen from across the room), the constant transfer errs
// by about P times the kernel's relative variation (Lischinski, Tampieri
// & Greenberg 1994; Holzschuch & Sillion 1998 bound it the same way), and
// the final gather takes such a link to each leaf under its receiver
// through linear interpolants, which follow the fall-off. Such links are
// kept, once enough rays show nothing in the way; their receivers are
// subdivided as BF would have, so the output keeps its resolution.
#include <algorithm>
#include <cmath>
#include <vector>

#include "parallel/threading.h"
#include "radiosity/hierarchy/hierarchy.h"

namespace rad::hierarchy_detail {

double Hierarchy::kernel_spread(const Element& X, const Element& Y) {
  const double centre = factor_from_point(X.centroid, X.normal, Y);
  double lo = centre, hi = centre;
  for (const Vec3& corner : X.triangle) {
    const double f = factor_from_point(corner, X.normal, Y);
    lo = std::min(lo, f), hi = std::max(hi, f);
  }
  return centre > 0 ? (hi - lo) / centre : INFINITY;
}

int Hierarchy::receiver_levels(const Element& R, const Element& S, double transported,
                               double threshold, double min_area) {
  double r = R.area, s = S.area;
  int levels = 0;
  while (transported > threshold && levels < kMaxSmoothLevels) {
    const int end = larger_end(r, s, min_area);  // as choose_split picks it
    if (end == 0) break;
    if (end == 1)
      r /= 4, ++levels;
    else
      s /= 4;
    transported /= 4;
  }
  return levels;
}

std::optional<int> Hierarchy::smooth_link_split(Link& l, const Element& R, const Element& S,
                                                double transported, double threshold) const {
  const double weight = options_.kernel_spread_weight;
  // Only links whose rays all came out open; the second look below must
  // bound the visible fraction to a threshold's worth (rule of three),
  // which 196 rays do up to 65 thresholds.
  if (!(weight > 0) || !l.seen.drawn() || l.seen.open != l.seen.rays) return std::nullopt;
  const double power = transported / threshold;
  if (3 * power > hidden_check_rays(power)) return std::nullopt;
  const double spread = std::max(kernel_spread(R, S), kernel_spread(S, R));
  if (!(transported * std::min(1.0, weight * spread) <= threshold)) return std::nullopt;
  // Nothing in the way, to a threshold: a link whose few rays all passed
  // may still cross a shadow. The verdict is kept in the link's own rays
  // (all open still), so that later passes look again only where a
  // larger power needs more rays.
  const int n = hidden_check_rays(power);
  if (l.seen.rays < n) {
    SampleStream rng(options_.seed ^ kSmoothCheckStream, l.receiver, l.source + 1);
    const Visibility seen = visible_rays(R, S, n, rng);
    recheck_rays_ += static_cast<std::uint64_t>(n);
    if (seen.open != seen.rays) {
      // A shadow: refined as partly visible, unless too faint even so.
      if (transported * seen.fraction() > 0.1 * threshold) return std::nullopt;
      return 0;
    }
    l.seen = seen;
  }
  return -receiver_levels(R, S, transported, threshold, smallest_area(R));
}

void Hierarchy::subdivide_receivers(const HugeVector<Link>& links, SplitMarks& split) {
  // Each receiver's deepest wish, from per-chunk lists in link order.
  constexpr std::size_t kGrain = 4096;
  using Wishes = std::vector<std::pair<std::uint32_t, int>>;
  const std::vector<Wishes> asked =
      parallel::per_chunk<Wishes>(links.size(), kGrain, [&](std::size_t begin, std::size_t end) {
        Wishes chunk;
        for (std::size_t k = begin; k < end; ++k)
          if (split[k] < 0) {
            chunk.push_back({links[k].receiver, -split[k]});
            split[k] = 0;
          }
        return chunk;
      });
  if (std::ranges::all_of(asked, [](const auto& chunk) { return chunk.empty(); })) return;
  std::vector<std::int8_t> wanted(elements_.size(), 0);
  for (const auto& chunk : asked)
    for (const auto& [e, levels] : chunk)
      wanted[e] = static_cast<std::int8_t>(std::max<int>(wanted[e], levels));
  // Level by level, at most kMaxSmoothLevels: the elements in element
  // order, then each one's children in turn, the children numbered as one
  // pass down that list would number them (ids independent of the thread
  // count), made in parallel. Within a level no element comes twice.
  std::vector<std::pair<std::uint32_t, int>> level;
  for (std::size_t e = 0; e < wanted.size(); ++e)
    if (wanted[e] > 0) level.push_back({static_cast<std::uint32_t>(e), wanted[e]});
  // Chunks of 64 elements: each element's children take about a
  // microsecond, and chunks of 1,024 made a level of one or two chunks of
  // 0.6-0.9 ms in the Cornell box's early rounds (issue 17).
  constexpr std::size_t kLevelGrain = 64;
  while (!level.empty()) {
    const std::vector<std::size_t> before =
        parallel::chunk_offsets(level.size(), kLevelGrain, [&](std::size_t begin, std::size_t end) {
          std::size_t count = 0;
          for (std::size_t k = begin; k < end; ++k)
            count += elements_[level[k].first].first_child < 0 ? 1 : 0;
          return count;
        });
    const std::size_t first = elements_.size();
    grow_elements(first + 4 * before.back());
    parallel::for_chunks(level.size(), kLevelGrain, [&](std::size_t begin, std::size_t end) {
      std::size_t at = first + 4 * before[begin / kLevelGrain];
      for (std::size_t k = begin; k < end; ++k)
        if (elements_[level[k].first].first_child < 0) {
          make_children(level[k].first, at);
          at += 4;
        }
    });
    std::vector<std::pair<std::uint32_t, int>> next;
    for (const auto& [e, levels] : level)
      if (levels > 1)
        for (int c = 0; c < 4; ++c)
          next.push_back({static_cast<std::uint32_t>(elements_[e].first_child + c), levels - 1});
    level.swap(next);
  }
}

}  // namespace rad::hierarchy_detail
