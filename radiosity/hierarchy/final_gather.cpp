// Hierarchy: the final gather, once the sweeps have converged: each leaf
// (and each output vertex) gathers again over its own and its ancestors'
// links, ancestors' far links through linear interpolants, the emitters'
// light with the leaf's own rays.
#include "radiosity/hierarchy/hierarchy.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <optional>

#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/form_factor.h"

namespace rad::hierarchy_detail {

namespace {
// Leaves or points a chunk of the final gather's loops.
constexpr std::size_t kGatherGrain = 16;
}  // namespace

bool Hierarchy::partly_visible(const Link& l) {
  return !is_cluster(l.source) && l.seen.partial();
}

bool Hierarchy::direct_open(const Link& l) const {
  return !is_cluster_link(l) && !partly_visible(l) && factor(l) > 0 &&
         elements_[l.source].emission.max() > 0;
}

bool Hierarchy::direct_hidden(const Link& l) const {
  return !is_cluster_link(l) && !partly_visible(l) && !(factor(l) > 0) &&
         elements_[l.source].emission.max() > 0;
}

double Hierarchy::factor_from_point(Vec3 x, Vec3 normal, const Element& S) {
  const Vec3 d = S.centroid - x;
  const double r2 = dot(d, d);
  return r2 > 16 * S.area ? std::max(0.0, dot(normal, d)) * std::max(0.0, -dot(S.normal, d)) *
                                S.area / (std::numbers::pi * r2 * r2)
                          : point_triangle_form_factor(x, normal, S.triangle);
}

void Hierarchy::mark_spread_sources() {
  // The test source_radiosity would make at every call, once a pass: the
  // Cornell box's final gather made it 27 M times, each reading four
  // children (336 bytes apart) for the 6 M that spread.
  spread_.assign(elements_.size(), 0);
  if (!options_.source_children) return;
  parallel::for_each_index(elements_.size(), 1024, [&](std::size_t e) {
    const std::int32_t first = elements_[e].first_child;
    if (first < 0) return;
    double lo = INFINITY, hi = 0;
    for (int c = 0; c < 4; ++c) {
      const double v = elements_[static_cast<std::size_t>(first + c)].radiosity.max();
      lo = std::min(lo, v), hi = std::max(hi, v);
    }
    spread_[e] = hi - lo > kSourceSpread * hi ? 1 : 0;
  });
}

Rgb Hierarchy::source_radiosity(std::uint32_t source, Vec3 x, Vec3 normal, int levels) const {
  // The mean of B over S weighted by the factor from x, from S's children:
  // F B_S is right only where B is even over S or F is.
  const Element& S = elements_[source];
  if (levels <= 0 || !spread_[source]) return S.radiosity;
  Rgb light;
  double factor = 0;
  for (int c = 0; c < 4; ++c) {
    const auto child = static_cast<std::uint32_t>(S.first_child + c);
    // Only the children's relative weights matter (factor_from_point).
    const double u = factor_from_point(x, normal, elements_[child]);
    light = light + source_radiosity(child, x, normal, levels - 1) * u;
    factor += u;
  }
  return factor > 0 ? light * (1 / factor) : S.radiosity;
}

Incoming Hierarchy::scaled(const Incoming& in, double s) {
  // Each contribution's F B and F times s, its variance times s^2.
  Incoming out;
  out.light = in.light * s;
  out.noisy_light = in.noisy_light * (s * s);
  out.factor = in.factor * s;
  out.noise = in.noise * (s * s);
  out.noise_ratio = in.noise_ratio * s;
  return out;
}

Incoming Hierarchy::interpolated(const std::array<Incoming, 3>& q, const std::array<double, 3>& w) {
  auto at = [&](auto field) {
    return std::max(0.0, w[0] * field(q[0]) + w[1] * field(q[1]) + w[2] * field(q[2]));
  };
  Incoming here;
  for (int ch = 0; ch < 3; ++ch) {
    here.light[ch] = at([ch](const Incoming& c) { return c.light[ch]; });
    here.noisy_light[ch] = at([ch](const Incoming& c) { return c.noisy_light[ch]; });
  }
  here.factor = at([](const Incoming& c) { return c.factor; });
  here.noise = at([](const Incoming& c) { return c.noise; });
  here.noise_ratio = std::max({q[0].noise_ratio, q[1].noise_ratio, q[2].noise_ratio});
  return here;
}

Incoming Hierarchy::gather_direct(const Element& L, const GatherPoint* point,
                                  const DirectPool& pool, bool scale_unoccluded, SampleStream& rng,
                                  std::uint64_t& rays, GatherTape* tape,
                                  std::uint64_t pool_key) const {
  // Rays to term l drawn with probability w_l / sum w, w_l = u_l b_l (u_l
  // its unoccluded factor, b_l what the leaf reflects of its radiosity;
  // systematic sampling over the cumulative weights, an ancestor's links
  // by their mean factor). `scale_unoccluded` (the open links): sum_l u_l
  // V_l B_l = V sum_l u_l B_l, V the visible fraction of the rays, applied
  // to the pool's unoccluded light (an ancestor's far links in it through
  // their interpolants). Otherwise (hidden and partial sources, every u_l
  // the leaf's own) importance sampling of light and factor alike, sum_l
  // u_l V_l B_l ~ (sum w / n) sum_k V_k B_k / b_k and the same without
  // B_k: the pool's light per unit factor is then exactly that of the
  // sources its open rays reached. (The light's fraction applied to the
  // factor made a furnace's floor next to a block 0.3% dark where its
  // factors are normalised: a pool of bright and dark sources.)
  Incoming in;
  const std::vector<DirectTerm>& terms = pool.terms;
  double total = 0;
  for (const DirectTerm& t : terms) total += t.weight;
  if (!(total > 0)) return in;
  const int n = pool.rays;
  if (tape) {
    if (std::optional<Incoming> again = replayed_direct(pool, scale_unoccluded, *tape, pool_key))
      return *again;
  }
  Vec3 from[8], to[8];
  std::uint32_t term_of[8];
  double kernel[8];
  std::uint8_t open_ray[8];
  const StrataGrid grid(n);
  int open = 0;
  double open_kernel = 0, kernel_sum = 0;
  Rgb sampled_light;
  double sampled_factor = 0;
  std::vector<double> term_weight(tape ? terms.size() : 0, 0.0);  // per term, its rays' per_weight
  std::size_t term = 0;
  double below = 0;  // weight of the terms before `term`
  const double offset = rng.next();
  for (int base = 0; base < n; base += 8) {
    const int count = std::min(8, n - base);
    for (int q = 0; q < count; ++q) {
      const int k = base + q;
      const double at = (k + offset) / n * total;
      while (term + 1 < terms.size() && below + terms[term].weight <= at)
        below += terms[term++].weight;
      const Element& S = elements_[terms[term].source];
      const auto u = grid.sample(k, rng);
      const Vec3 x = point ? point->position : sample_triangle(L.triangle, u[0], u[1]);
      const Vec3 y = sample_triangle(S.triangle, rng.next(), rng.next());
      from[q] = x + L.normal * rays_.offset();
      to[q] = y + S.normal * rays_.offset();
      term_of[q] = static_cast<std::uint32_t>(term);
      // The kernel at the ray's ends over its mean over the pair, pi u / A_S
      // (WeightedVisibility): the occluded factor is int K V, not u times
      // the fraction of uniform rays.
      const double f = terms[term].factor;
      kernel[q] =
          f > 0 ? form_factor_kernel(x, L.normal, y, S.normal) * S.area / (std::numbers::pi * f)
                : 0.0;
    }
    rays_.open_segments(from, to, count, open_ray);
    for (int q = 0; q < count; ++q) {
      kernel_sum += kernel[q];
      const DirectTerm& t = terms[term_of[q]];
      if (!open_ray[q]) continue;
      ++open;
      open_kernel += kernel[q];
      if (!(t.weight > 0)) continue;
      const double per_weight = kernel[q] * t.factor / t.weight;  // K / (mean K b_l)
      sampled_light = sampled_light + elements_[t.source].radiosity * per_weight;
      sampled_factor += per_weight;
      if (tape) term_weight[term_of[q]] += per_weight;
    }
  }
  rays += static_cast<std::uint64_t>(n);
  // The open pool's visibility self-normalised: an ancestor's term's u is
  // its mean factor, not the leaf's, so its kernel's mean is not 1 here.
  const double v = kernel_sum > 0 ? open_kernel / kernel_sum : static_cast<double>(open) / n;
  if (scale_unoccluded) {
    if (tape) tape->record(pool_key, v);
    return scaled_direct(pool, v);
  }
  const double f = sampled_factor * total / n;
  if (tape) {
    tape->record(pool_key, f, total);
    std::size_t hit = 0;
    for (double w : term_weight) hit += w != 0 ? 1 : 0;
    tape->record(kTapeTerms, static_cast<double>(hit), v);
    for (std::size_t t = 0; t < terms.size(); ++t)
      if (term_weight[t] != 0) tape->record(kTapeTerm | t, term_weight[t]);
  }
  return sampled_direct(pool, sampled_light * (total / n), f, v);
}

Incoming Hierarchy::scaled_direct(const DirectPool& pool, double v) {
  Incoming in;
  const double f = pool.unoccluded.factor;
  in.add(pool.unoccluded.light * v, f * v, f * f * v * (1 - v) / pool.rays);
  return in;
}

Incoming Hierarchy::sampled_direct(const DirectPool& pool, const Rgb& light, double f, double v) {
  Incoming in;
  const double unoccluded = pool.unoccluded.factor;
  const double p = unoccluded > 0 ? std::clamp(f / unoccluded, 0.0, 1.0) : v;
  in.add(light, f, unoccluded * unoccluded * p * (1 - p) / pool.rays);
  return in;
}

std::optional<Incoming> Hierarchy::replayed_direct(const DirectPool& pool, bool scale_unoccluded,
                                                   GatherTape& tape, std::uint64_t pool_key) const {
  // The first pass's rays, with the sources' light now: the open pool's
  // visible fraction, or per term what its open rays weighed (their sum
  // is the pool's factor; the light, that times each source's radiosity).
  const TapeEntry* head = tape.replay(pool_key);
  if (!head) return std::nullopt;
  if (scale_unoccluded) return scaled_direct(pool, head->a);
  const TapeEntry* count = tape.replay(kTapeTerms);
  if (!count) return std::nullopt;
  Rgb light;
  for (std::size_t k = 0; k < static_cast<std::size_t>(count->a); ++k) {
    // The terms are the same (the pool's key names them).
    const TapeEntry* e = tape.replay_kind(kTapeTerm);
    if (!e || (e->key & ~kTapeKindMask) >= pool.terms.size()) return std::nullopt;
    light = light + elements_[pool.terms[e->key & ~kTapeKindMask].source].radiosity * e->a;
  }
  return sampled_direct(pool, light * (head->b / pool.rays), head->a, count->b);
}

bool Hierarchy::near_link(const Link& l) const {
  if (is_cluster_link(l)) return false;
  const Element& R = elements_[l.receiver];
  const Element& S = elements_[l.source];
  const double reach = kNearLink * (radius_of(l.receiver) + radius_of(l.source));
  const Vec3 d = S.centroid - R.centroid;
  return R.first_child >= 0 && dot(d, d) < reach * reach;
}

std::uint8_t Hierarchy::gather_kinds(const Link& l) const {
  return static_cast<std::uint8_t>(
      (direct_open(l) ? kGatherDirect : 0) | (direct_hidden(l) ? kGatherHidden : 0) |
      (near_link(l) ? kGatherNear : 0) | (near_cluster(l) ? kGatherNearCluster : 0));
}

bool Hierarchy::near_cluster(const Link& l) const {
  return !is_cluster(l.receiver) && is_cluster(l.source) && near_pair(l.receiver, l.source);
}

std::array<Vec3, 3> Hierarchy::inner_points(const std::array<Vec3, 3>& t) {
  const Vec3 c = (t[0] + t[1] + t[2]) / 3.0;
  return {c + (t[0] - c) * 0.5, c + (t[1] - c) * 0.5, c + (t[2] - c) * 0.5};
}

std::array<double, 3> Hierarchy::inner_weights(const std::array<Vec3, 3>& t, Vec3 normal, Vec3 x) {
  const double twice_area = dot(cross(t[1] - t[0], t[2] - t[0]), normal);
  const double l1 = dot(cross(x - t[0], t[2] - t[0]), normal) / twice_area;
  const double l2 = dot(cross(t[1] - t[0], x - t[0]), normal) / twice_area;
  const double l0 = 1 - l1 - l2;
  return {2 * l0 - 1.0 / 3, 2 * l1 - 1.0 / 3, 2 * l2 - 1.0 / 3};
}

bool Hierarchy::takes_inner_factors(std::size_t i) const {
  // corner_interpolants' two cases: an unoccluded emitter's link, and an
  // element's link that is neither gathered per leaf nor hidden.
  const Link& l = links_[i];
  if (near_[i] == kGatherDirect) return true;
  return !partly_visible(l) && near_[i] == 0 && !is_cluster(l.source) && carried(l).factor > 0;
}

std::uint64_t Hierarchy::corner_interpolants(Corners& corners) const {
  const std::size_t n = elements_.size();
  const std::vector<std::size_t>& start = receiver_start_;
  const bool kept = !corners.start.empty();
  if (!kept) {
    corners.row.assign(n, 0);
    std::uint32_t rows = 0;
    for (std::size_t e = 0; e < n; ++e)
      if (elements_[e].first_child >= 0) corners.row[e] = rows++;
    corners.all.resize(rows);
    corners.direct.resize(rows);
    // Room for the factors of the links that take them (office3.mgf: a
    // fifth of its inner elements' links; all of them took 25 MB).
    corners.start.assign(n + 1, 0);
    parallel::for_each_index(n, 64, [&](std::size_t e) {
      if (elements_[e].first_child < 0) return;
      for (std::size_t i = start[e]; i < start[e + 1]; ++i)
        corners.start[e + 1] += takes_inner_factors(i) ? 1 : 0;
    });
    for (std::size_t e = 0; e < n; ++e) corners.start[e + 1] += corners.start[e];
    corners.factors.resize(corners.start[n]);
  }
  // (Each entry written in the loop: zeroed on one thread, the Cornell
  // box's next passes faulted its fresh pages in there.)
  OverwrittenVector<std::uint64_t> evaluated(n);
  parallel::for_each_index(n, 16, [&](std::size_t e) {
    const Element& R = elements_[e];
    evaluated[e] = 0;
    if (R.first_child < 0) return;
    const std::array<Vec3, 3> q = inner_points(R.triangle);
    std::array<Incoming, 3>& g = corners.all[corners.row[e]];
    std::array<Incoming, 3>& direct = corners.direct[corners.row[e]];
    g = direct = {};
    std::size_t next_factors = corners.start[e];  // the links that take them, in order
    for (std::size_t i = start[e]; i < start[e + 1]; ++i) {
      const Link& l = links_[i];
      // The factor at each inner point, scaled so that their mean (the
      // interpolant's) is `total`.
      auto factors_at_inner_points = [&](const Element& S, double total) {
        std::array<double, 3>& f = corners.factors[next_factors++].at;
        if (kept) return f;
        for (int k = 0; k < 3; ++k) f[k] = point_triangle_form_factor(q[k], R.normal, S.triangle);
        const double mean = (f[0] + f[1] + f[2]) / 3;
        for (double& fk : f) fk = mean > 0 ? fk * total / mean : total;
        ++evaluated[e];
        return f;
      };
      if (near_[i] == kGatherDirect) {
        // Unoccluded: the leaves' own rays decide its visibility.
        const Element& S = elements_[l.source];
        const std::array<double, 3> f = factors_at_inner_points(S, l.form_factor);
        for (int k = 0; k < 3; ++k) direct[k].add(S.radiosity * f[k], f[k], 0);
        continue;
      }
      // Gathered per leaf: with its own rays, or its own factor.
      if (partly_visible(l) || near_[i] != 0) continue;
      const Incoming whole = carried(l);
      if (is_cluster(l.source)) {
        for (auto& gk : g) gk += whole;
        continue;
      }
      if (whole.factor <= 0) continue;  // hidden: transfers nothing
      const Element& S = elements_[l.source];
      // The interpolant's own uncertainty: about its spread over the
      // element (that of a uniform variable over it, spread^2 / 12).
      const std::array<double, 3> f = factors_at_inner_points(S, whole.factor);
      const double spread = std::ranges::max(f) - std::ranges::min(f);
      // (At the receiver's centroid: the interpolant's slope is the
      // factor's; at each inner point cost three times as much for the
      // same answer.)
      const Rgb b = source_radiosity(l.source, R.centroid, R.normal);
      for (int k = 0; k < 3; ++k) g[k].add(b * f[k], f[k], whole.noise + spread * spread / 12);
    }
  });
  return std::accumulate(evaluated.begin(), evaluated.end(), std::uint64_t{0});
}

void Hierarchy::add_faint(DirectPool& pool, const Link& l, const Element& leaf, const Element& S) {
  // Each of these links brings under kFinalGatherShare of the leaf's
  // light, but together they can bring much of it, and their visibility
  // and factor vary over a coarse receiver. Carried with the link's own
  // (rays from all over an ancestor, its mean factor), office2.mgf's
  // ceiling came out in dark and light leaves beside each lamp housing,
  // whose trough 4 cm under it hides the room's light from a band 30 cm
  // wide: 7.3% RMS of the open ceiling's radiosity along a line across
  // it, 3.4% with the leaf's own rays (hard_cases_test: the ceiling over
  // a hanging lamp); the Cornell box's floor 1.30 -> 0.96% smooth RMS (8
  // seeds, epsilon 4e-6). Weighted by the link's mean factor, on which
  // gather_direct's estimate does not depend (only its spread does).
  add_pool_term(pool, l.source, leaf, S, l.form_factor, true);
}

void Hierarchy::add_pool_term(DirectPool& pool, std::uint32_t source, const Element& leaf,
                              const Element& S, double u, bool unoccluded) {
  if (unoccluded) pool.unoccluded.add(S.radiosity * u, u, 0);
  pool.terms.push_back({source, u * reflected_max(leaf, S), u});
}

std::uint64_t Hierarchy::pool_key(const DirectPool& pool, std::uint64_t stream) {
  // Its stream and a hash of its terms' sources, in order.
  std::uint64_t h = mix64(pool.terms.size());
  for (const DirectTerm& t : pool.terms) h = mix64(h ^ t.source);
  return kTapePool | (stream << 48) | (h & ((1ULL << 48) - 1));
}

Incoming Hierarchy::gather_leaf(std::uint32_t leaf, std::uint64_t& rays, const GatherPoint* point,
                                std::uint32_t point_index, GatherTape* tape) const {
  const std::vector<std::size_t>& start = receiver_start_;
  const Element& L = elements_[leaf];
  const Vec3 at = point ? point->position : L.centroid;
  Incoming g;
  // An element source's factor at `at` (Lambert's formula), with the
  // link's visibility.
  auto gather_at_point = [&](const Link& l) {
    const Element& S = elements_[l.source];
    const double p = visible_fraction(l);
    if (p <= 0) return;  // hidden: transfers nothing
    const double u = point_triangle_form_factor(at, L.normal, S.triangle);
    g.add(source_radiosity(l.source, at, L.normal, 1) * (u * p), u * p,
          u * u * p * (1 - p) / std::max(1, visibility_sample_count(l)));
  };
  // Partly visible links of the leaf and its ancestors, with the leaf's
  // own stratified rays (from the point, where gathering at one): a
  // link's few rays spread one visibility over its receiver (jagged,
  // noisy penumbrae).
  // Apart, so that hidden and partial sources do not add the noise of
  // their rays to the open ones' (a furnace's floor under a block, which
  // sees none of the room, came out 3.9% bright with one pool).
  // A third pool, the faint partly visible links of other sources, takes
  // the leaf's (or point's) own visibility too (Hierarchy::add_faint).
  DirectPool open, doubtful, faint{.rays = kFaintRays};
  std::vector<NearSource> near_sources;  // near_cluster links' sources
  const double leaf_radius = radius_of(leaf);
  // The leaf's own links, all of them; an ancestor's, those not in its
  // interpolants (per_leaf_links_).
  auto gather_partial = [&](std::uint32_t e, bool own) {
    const std::size_t count =
        own ? start[e + 1] - start[e] : per_leaf_start_[e + 1] - per_leaf_start_[e];
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t i = own ? start[e] + k : per_leaf_links_[per_leaf_start_[e] + k];
      const Link& l = links_[i];
      if (near_[i] & kGatherNearCluster) {
        // Near the leaf itself, not only its ancestor: the leaf's own
        // estimate (none for one wholly behind its plane: it sends it
        // nothing); else the link's.
        const Cluster& c = clusters_[l.source & ~kClusterBit];
        const Vec3 d = c.center - L.centroid;
        if (!near_pair(length(d), leaf_radius, c.radius))
          g += carried(l);
        else if (!wholly_behind(L, c))
          near_sources.push_back({l.source, c.begin, c.end, c.power, c.area});
        continue;
      }
      const bool element_source = !is_cluster(l.source);
      // An emitter's link into the leaf's direct light, whose visibility
      // the leaf's (or point's) rays take: the open links' pool, or the
      // doubtful one's. An ancestor's far open one is in its direct
      // interpolant, and sampled by its mean.
      auto add_direct = [&](DirectPool& pool, bool interpolated) {
        const Element& S = elements_[l.source];
        const bool at_leaf = !interpolated && (point || !own);
        add_pool_term(
            pool, l.source, L, S,
            at_leaf ? point_triangle_form_factor(at, L.normal, S.triangle) : l.form_factor,
            !interpolated);
      };
      if (near_[i] & kGatherHidden) {
        // A coarse link whose few rays all hit does not hide its source
        // from every leaf under it: where a block's penumbra crosses a
        // coarse floor element such links took the lamp away from its lit
        // part (floor vertices 40-80 mm from the blocks 1.3% dark on
        // average, up to 29% at one).
        add_direct(doubtful, false);
        continue;
      }
      if (near_[i] & kGatherDirect) {
        add_direct(open, !own && !(near_[i] & kGatherNear));
        continue;
      }
      if (!partly_visible(l)) {
        // At a point the leaf's own links are evaluated there; a near
        // source's factor at the leaf itself (its centroid, or the point):
        // next to a crease it bends too sharply for the ancestor's
        // interpolant.
        if (own && !(point && element_source))
          g += carried(l);
        else if (own || near_[i] == kGatherNear)
          gather_at_point(l);
        continue;
      }
      const Element& S = elements_[l.source];
      // The link's own unoccluded factor (its receiver's mean) decides,
      // as the leaf's would cost a quadrature for every faint link.
      if (!(l.form_factor * reflected_max(L, S) > kFinalGatherShare * L.radiosity.max())) {
        // Too faint for rays of its own. An emitter's joins the doubtful
        // direct light (its few rays spread one visibility over the
        // receiver: at the floor next to a block's face they saw the part
        // of the lamp the face hides).
        if (S.emission.max() > 0) {
          add_direct(doubtful, false);
          continue;
        }
        add_faint(faint, l, L, S);
        continue;
      }
      double unoccluded, p;
      if (const TapeEntry* e = tape ? tape->replay(kTapePartial | i) : nullptr) {
        p = e->a, unoccluded = e->b;
      } else {
        unoccluded =
            point ? point_triangle_form_factor(at, L.normal, S.triangle) : unoccluded_factor(L, S);
        SampleStream rng =
            point ? SampleStream(options_.seed ^ kPointGatherStream, point_index, l.source + 1)
                  : SampleStream(options_.seed ^ kFinalGatherStream, leaf, l.source + 1);
        p = visible_rays(L, S, kFinalGatherRays, rng, point ? &point->position : nullptr)
                .fraction();
        rays += kFinalGatherRays;
        if (tape) tape->record(kTapePartial | i, p, unoccluded);
      }
      const double f = unoccluded * p;
      g.add(source_radiosity(l.source, at, L.normal, 1) * f, f,
            unoccluded * unoccluded * p * (1 - p) / kFinalGatherRays);
    }
  };
  gather_partial(leaf, true);
  std::uint32_t top = leaf;
  for (std::int32_t e = L.parent; e >= 0; e = elements_[e].parent) {
    top = static_cast<std::uint32_t>(e);
    gather_partial(top, false);
    const Element& A = elements_[top];
    const std::array<double, 3> w = inner_weights(A.triangle, A.normal, at);
    g += interpolated(corners_.all[corners_.row[top]], w);
    open.unoccluded += interpolated(corners_.direct[corners_.row[top]], w);
  }
  if (!top_down_.empty()) g += top_down_[top];
  if (behind_start_[leaf + 1] > behind_start_[leaf]) {
    g += behind_occluders(leaf, at, point, point_index, rays, tape);
    for (int ch = 0; ch < 3; ++ch) g.light[ch] = std::max(0.0, g.light[ch]);
    g.factor = std::max(0.0, g.factor);
  }
  // Seen from the leaf (or point) itself: the direct light and the near
  // clusters, with its own rays.
  Incoming seen;
  std::uint64_t stream = 0;
  for (const DirectPool* pool : {&open, &doubtful, &faint}) {
    ++stream;
    if (pool->terms.empty()) continue;
    SampleStream rng = point ? SampleStream(options_.seed ^ kDirectStream, point_index, stream)
                             : SampleStream(options_.seed ^ kDirectStream, leaf, stream - 1);
    seen += gather_direct(L, point, *pool, pool == &open, rng, rays, tape,
                          tape ? pool_key(*pool, stream) : 0);
  }
  if (near_sources.empty()) return g += seen;
  SampleStream rng = point ? SampleStream(options_.seed ^ kNearClusterPointStream, point_index)
                           : SampleStream(options_.seed ^ kNearClusterStream, leaf);
  seen += near_cluster_light(L, point, near_sources, rng, rays);
  return without_overlap(g, seen);
}

Incoming Hierarchy::without_overlap(const Incoming& links, const Incoming& seen) {
  // No receiver sees more than its hemisphere. The links' rays, from all
  // over their receivers (ancestors), did not see what the near clusters
  // hide from this leaf: where the two add up to well over 1, the links
  // overlap what it sees itself, and give up the excess. (The classroom's
  // ceiling 2 cm over a lamp housing gathered F = 1.4-1.9, 0.6-1.0 of it
  // from the housing, and came out twice as bright as its reference.)
  // Sums just over 1 are the coarse estimates' error at a crease, balanced
  // by neighbours under 1 (leaf_light): capped at 1, the re-meshed Cornell
  // box came out 0.4-0.9% darker (flat RMS).
  // What the leaf sees is an estimate of a dozen rays: the overlap is
  // taken at one standard deviation under it, so that its noise does not
  // cut the links (an office2.mgf floor leaf by a desk's foot saw 0.03 to
  // 0.43 at its points, and those at 0.43 came out 20% dark).
  const double seen_factor = std::max(0.0, seen.factor - std::sqrt(seen.noise));
  const double room = std::max(0.0, 1 - seen_factor);
  Incoming out = links;
  if (links.factor + seen_factor > 1 + kOverlapTolerance && links.factor > room)
    out = scaled(links, room / links.factor);
  return out += seen;
}

void Hierarchy::list_links_behind_occluders() {
  // By chunks of elements in parallel, each chunk's lists joined in
  // element order: a vector per element (office3.mgf: 0.6 M) and their
  // concatenation on one thread had been most of the final gather's setup.
  // Chunks of 256: in 1,024 the Cornell box's 46 chunks ran up to 2 ms.
  constexpr std::size_t kGrain = 256;
  const std::size_t n = elements_.size(), chunks = (n + kGrain - 1) / kGrain;
  std::vector<std::vector<std::uint32_t>> links(chunks);
  std::vector<std::vector<std::size_t>> ends(chunks);  // per element, its end in its chunk
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    const std::size_t c = begin / kGrain;
    for (std::size_t e = begin; e < end; ++e) {
      if (options_.occluders && elements_[e].first_child < 0) {
        const std::vector<std::uint32_t> behind =
            links_behind_occluders(static_cast<std::uint32_t>(e));
        links[c].insert(links[c].end(), behind.begin(), behind.end());
      }
      ends[c].push_back(links[c].size());
    }
  });
  std::vector<std::size_t> offset(chunks + 1, 0);
  for (std::size_t c = 0; c < chunks; ++c) offset[c + 1] = offset[c] + links[c].size();
  behind_links_.resize(offset[chunks]);
  behind_start_.resize(n + 1);
  behind_start_[0] = 0;
  parallel::for_each_index(chunks, 1, [&](std::size_t c) {
    std::ranges::copy(links[c], behind_links_.begin() + static_cast<std::ptrdiff_t>(offset[c]));
    for (std::size_t k = 0; k < ends[c].size(); ++k)
      behind_start_[c * kGrain + k + 1] = offset[c] + ends[c][k];
  });
}

std::uint64_t Hierarchy::begin_final_gather() {
  std::optional<parallel::TraceSpan> step(std::in_place, "final gather: cluster light");
  scratch_ = SweepScratch{};  // the sweeps are over: freed, not kept
  top_down_ = cluster_light_of_top_elements();
  step.emplace("final gather: links carrying nothing dropped");
  dropped_links_ += drop_links_carrying_nothing();
  step.emplace("final gather: link kinds");
  near_.assign(links_.size(), 0);
  parallel::for_each_index(links_.size(), 1024,
                           [&](std::size_t i) { near_[i] = gather_kinds(links_[i]); });
  // Each element's links gathered per leaf, counted and then listed per
  // element in parallel (in link order).
  step.emplace("final gather: per-leaf links");
  auto per_leaf = [&](std::size_t i) { return partly_visible(links_[i]) || near_[i] != 0; };
  per_leaf_start_.assign(elements_.size() + 1, 0);
  parallel::for_each_index(elements_.size(), 256, [&](std::size_t e) {
    for (std::size_t i = receiver_start_[e]; i < receiver_start_[e + 1]; ++i)
      per_leaf_start_[e + 1] += per_leaf(i) ? 1 : 0;
  });
  for (std::size_t e = 0; e < elements_.size(); ++e) per_leaf_start_[e + 1] += per_leaf_start_[e];
  per_leaf_links_.resize(per_leaf_start_.back());  // every entry assigned below
  parallel::for_each_index(elements_.size(), 256, [&](std::size_t e) {
    std::size_t at = per_leaf_start_[e];
    for (std::size_t i = receiver_start_[e]; i < receiver_start_[e + 1]; ++i)
      if (per_leaf(i)) per_leaf_links_[at++] = static_cast<std::uint32_t>(i);
  });
  step.emplace("final gather: links behind occluders");
  list_links_behind_occluders();
  step.emplace("final gather: interpolants");
  mark_spread_sources();
  return corner_interpolants(corners_);
}

OverwrittenVector<Rgb> Hierarchy::gather_leaves(const std::vector<std::uint32_t>& leaf,
                                                bool again) {
  // Each entry set in the loop, not zeroed on one thread first (issue 17).
  OverwrittenVector<Rgb> radiosity(leaf.size());
  OverwrittenVector<std::uint64_t> leaf_rays(leaf.size());
  OverwrittenVector<double> deviation(leaf.size());  // -1: not normalised
  // The first pass that another follows records its rays; the next ones
  // replay them.
  const bool replay = !tapes_.empty();
  if (!replay && again) tapes_.resize(leaf.size());
  const bool taped = replay || again;
  // Sixteen leaves a chunk (kGatherGrain): a leaf's gather runs from
  // microseconds to a millisecond, and 64 made chunks of up to 3.2 ms on
  // the Cornell box (issue 17).
  parallel::for_each_index(leaf.size(), kGatherGrain, [&](std::size_t k) {
    const Element& L = elements_[leaf[k]];
    leaf_rays[k] = 0;
    deviation[k] = -1;
    std::optional<GatherTape> tape;
    if (taped)
      tape.emplace(tapes_[k], replay ? GatherTape::Mode::kReplay : GatherTape::Mode::kRecord);
    const Incoming in = gather_leaf(leaf[k], leaf_rays[k], nullptr, 0, tape ? &*tape : nullptr);
    if (L.enclosed && normalisable(in)) deviation[k] = std::fabs(in.factor - 1);
    radiosity[k] = reflected(L, in);
  });
  normalised_leaves_ = 0;
  normalised_deviation_ = 0;
  for (std::size_t k = 0; k < leaf.size(); ++k) {
    rays_cast_ += leaf_rays[k];
    if (deviation[k] < 0) continue;
    ++normalised_leaves_;
    normalised_deviation_ = std::max(normalised_deviation_, deviation[k]);
  }
  return radiosity;
}

OverwrittenVector<Rgb> Hierarchy::gather_points(std::span<const GatherPoint> points,
                                                std::uint32_t first_index) {
  OverwrittenVector<Rgb> radiosity(points.size());
  OverwrittenVector<std::uint64_t> point_rays(points.size());
  parallel::for_each_index(points.size(), kGatherGrain, [&](std::size_t k) {
    const GatherPoint& p = points[k];
    point_rays[k] = 0;
    const Incoming in =
        gather_leaf(p.leaf, point_rays[k], &p, first_index + static_cast<std::uint32_t>(k));
    radiosity[k] = reflected(elements_[p.leaf], in);
  });
  rays_cast_ += std::accumulate(point_rays.begin(), point_rays.end(), std::uint64_t{0});
  return radiosity;
}

void Hierarchy::set_leaf_radiosity(const std::vector<std::uint32_t>& leaf,
                                   std::span<const Rgb> radiosity) {
  for (std::size_t k = 0; k < leaf.size(); ++k) elements_[leaf[k]].radiosity = radiosity[k];
}

void Hierarchy::end_leaf_passes() {
  // Each leaf's tape freed in parallel: one by one, the Cornell box's
  // 17,153 were a millisecond of serial time (issue 17).
  parallel::for_each_index(tapes_.size(), 256,
                           [&](std::size_t k) { std::vector<TapeEntry>().swap(tapes_[k]); });
  std::vector<std::vector<TapeEntry>>().swap(tapes_);
  // (Not `= {}`: that is the initializer-list assignment, which keeps the
  // capacity.)
  HugeVector<InnerFactors>().swap(corners_.factors);
  std::vector<std::size_t>().swap(corners_.start);
}

void Hierarchy::end_final_gather(const std::vector<std::uint32_t>& leaf,
                                 std::span<const Rgb> radiosity) {
  set_leaf_radiosity(leaf, radiosity);
  std::vector<std::uint8_t>().swap(near_);
  std::vector<std::uint8_t>().swap(spread_);
  OverwrittenVector<std::uint32_t>().swap(per_leaf_links_);
  std::vector<std::size_t>().swap(per_leaf_start_);
  corners_ = {};
  std::vector<std::size_t>().swap(behind_start_);
  std::vector<std::uint32_t>().swap(behind_links_);
  std::vector<Incoming>().swap(top_down_);
}

void Hierarchy::next_final_gather(const std::vector<std::uint32_t>& leaf,
                                  std::span<const Rgb> radiosity) {
  set_leaf_radiosity(leaf, radiosity);
  average_parents();
  mark_spread_sources();
  corner_interpolants(corners_);
}

}  // namespace rad::hierarchy_detail
