// Hierarchy: the clusters above the top elements (Smits 1994, Sillion
// 1995), and each link's form factor, visibility and transfer.
#include "radiosity/hierarchy/hierarchy.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <numeric>

#include "parallel/threading.h"
#include "radiosity/form_factor.h"

namespace rad::hierarchy_detail {

std::uint32_t Hierarchy::cluster_tree_size(std::uint32_t size) {
  return size <= 4 ? 1 : 1 + cluster_tree_size(size / 2) + cluster_tree_size(size - size / 2);
}

std::optional<std::array<Hierarchy::ClusterRange, 2>> Hierarchy::make_cluster(
    const ClusterRange& range) {
  const auto [index, begin, end, split] = range;
  Box3 box, centroids;
  double area = 0;
  for (std::uint32_t k = begin; k < end; ++k) {
    const Element& e = elements_[order_[k]];
    for (const Vec3& v : e.triangle) box.extend(v);
    centroids.extend(e.centroid);
    area += e.area;
  }
  Cluster c;
  c.bounds = box;
  c.center = box.center();
  c.radius = 0.5 * box.diagonal();
  c.area = area;
  c.begin = begin;
  c.end = end;
  const Element& first = elements_[order_[begin]];
  c.normal = first.normal;
  c.offset = dot(first.normal, first.centroid);
  c.planar = true;
  for (std::uint32_t k = begin; k < end && c.planar; ++k) {
    const Element& e = elements_[order_[k]];
    c.planar = same_normal(e.normal, c.normal);
    for (const Vec3& v : e.triangle)
      c.planar = c.planar && std::fabs(dot(c.normal, v) - c.offset) < length_tolerance();
  }
  c.parent = clusters_[index].parent;
  std::uint32_t middle = split;
  if (!(split > begin && split < end)) {
    if (end - begin <= 4) {  // a leaf cluster: its children are the elements
      clusters_[index] = c;
      return std::nullopt;
    }
    const Vec3 extent = centroids.hi - centroids.lo;
    const int axis =
        extent.x >= extent.y && extent.x >= extent.z ? 0 : (extent.y >= extent.z ? 1 : 2);
    middle = begin + (end - begin) / 2;
    // Ties broken by index: the tree is a function of the input alone.
    std::nth_element(order_.begin() + begin, order_.begin() + middle, order_.begin() + end,
                     [&](std::uint32_t a, std::uint32_t b) {
                       const double ca = elements_[a].centroid[axis],
                                    cb = elements_[b].centroid[axis];
                       return ca != cb ? ca < cb : a < b;
                     });
  }
  // Depth first: the left half's clusters, then the right half's.
  const std::uint32_t left = index + 1, right = left + cluster_tree_size(middle - begin);
  c.first_child = static_cast<std::int32_t>(left);
  c.second_child = static_cast<std::int32_t>(right);
  clusters_[index] = c;
  clusters_[left].parent = clusters_[right].parent = static_cast<std::int32_t>(index);
  return std::array<ClusterRange, 2>{{{left, begin, middle, 0}, {right, middle, end, 0}}};
}

void Hierarchy::build_clusters(std::uint32_t split) {
  // Level by level, each level's clusters in parallel (disjoint ranges of
  // order_ and of clusters_), never a loop inside another's chunk: the
  // halves built in nested loops made the trace count their work twice
  // and the top-level links' step look 215 ms long at any worker count
  // (office3.mgf, issue 17). Each level's chunks take about kGrainElements
  // elements, so the small clusters near the leaves are not a chunk each.
  constexpr std::size_t kGrainElements = 4096;
  std::vector<ClusterRange> level = {{0, 0, static_cast<std::uint32_t>(order_.size()), split}};
  while (!level.empty()) {
    std::vector<std::optional<std::array<ClusterRange, 2>>> halves(level.size());
    const std::size_t per_cluster = std::max<std::size_t>(1, order_.size() / level.size());
    parallel::for_each_index(level.size(), std::max<std::size_t>(1, kGrainElements / per_cluster),
                             [&](std::size_t k) { halves[k] = make_cluster(level[k]); });
    std::vector<ClusterRange> next;
    for (const auto& h : halves)
      if (h) next.insert(next.end(), h->begin(), h->end());
    level.swap(next);
  }
}

double Hierarchy::area_of(std::uint32_t node) const {
  return is_cluster(node) ? clusters_[node & ~kClusterBit].area : elements_[node].area;
}

Vec3 Hierarchy::center_of(std::uint32_t node) const {
  return is_cluster(node) ? clusters_[node & ~kClusterBit].center : elements_[node].centroid;
}

double Hierarchy::radius_of(std::uint32_t node) const {
  if (is_cluster(node)) return clusters_[node & ~kClusterBit].radius;
  return element_radius(elements_[node]);
}

double Hierarchy::element_radius(const Element& e) {
  double r = 0;
  for (const Vec3& v : e.triangle) r = std::max(r, length(v - e.centroid));
  return r;
}

std::uint32_t Hierarchy::member_at(std::uint32_t node, double t) const {
  if (!is_cluster(node)) return node;
  const Cluster& c = clusters_[node & ~kClusterBit];
  const double u = area_prefix_[c.begin] + t * (area_prefix_[c.end] - area_prefix_[c.begin]);
  const auto k =
      std::upper_bound(area_prefix_.begin() + c.begin + 1, area_prefix_.begin() + c.end, u) -
      area_prefix_.begin() - 1;
  return order_[static_cast<std::size_t>(k)];
}

Vec3 Hierarchy::surface_point(std::uint32_t node, SampleStream& rng, Vec3& normal,
                              std::uint32_t& element, int stratum, int strata,
                              std::array<double, 2>* barycentrics) const {
  element = is_cluster(node) ? member_at(node, (stratum + rng.next()) / strata) : node;
  const Element& e = elements_[element];
  normal = e.normal;
  const double a = rng.next(), b = rng.next();
  if (barycentrics) *barycentrics = triangle_sample_barycentrics(a, b);
  return sample_triangle(e.triangle, a, b);
}

int Hierarchy::cluster_link_rays(bool to_cluster) const {
  return to_cluster ? kMaxClusterSamples
                    : std::clamp(options_.visibility_rays, 1, kMaxClusterSamples);
}

HugeVector<Link> Hierarchy::make_links(const PairList& pairs) {
  HugeVector<Link> links(pairs.size());
  // Member samples only for the pairs from a source cluster, in pair order.
  // (Counted by chunks in parallel, then each chunk numbers its own from
  // its count's offset: the same slots as one pass in pair order.)
  constexpr std::size_t kGrain = 4096;
  const std::size_t n = pairs.size();
  std::vector<std::size_t> to_in((n + kGrain - 1) / kGrain, 0);  // cluster receivers per chunk
  const std::vector<std::size_t> from_before =
      parallel::chunk_offsets(n, kGrain, [&](std::size_t begin, std::size_t end) {
        std::size_t from = 0;
        for (std::size_t k = begin; k < end; ++k) {
          from += is_cluster(pairs[k].second) ? 1 : 0;
          to_in[begin / kGrain] += is_cluster(pairs[k].first) ? 1 : 0;
        }
        return from;
      });
  const std::size_t to_clusters = std::accumulate(to_in.begin(), to_in.end(), std::size_t{0});
  const std::size_t from_clusters = from_before.back();
  // A pair's slot among the drawn samples, or kNoSamples.
  OverwrittenVector<std::uint32_t> slot(n);  // every entry assigned below
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t next = from_before[begin / kGrain];
    for (std::size_t k = begin; k < end; ++k)
      slot[k] = is_cluster(pairs[k].second) ? static_cast<std::uint32_t>(next++) : kNoSamples;
  });
  // Drawn into a slot each, then packed at the end of samples_ in pair
  // order (append_samples).
  HugeVector<MemberSamples> drawn(from_clusters);
  parallel::for_chunks(pairs.size(), 64, [&](std::size_t begin, std::size_t end) {
    PackedVisibility packed(rays_);  // the element links' rays
    // The cluster links', several links' in a batch of packets, each link
    // finished once they are traced.
    constexpr int kBatch = 32;
    std::array<PendingClusterLink, kBatch> pending;
    std::array<Vec3, kBatch + kMaxClusterSamples> from, to;
    std::array<std::uint8_t, kBatch + kMaxClusterSamples> clear;
    int links_pending = 0, rays_pending = 0;
    auto trace = [&] {
      rays_.open_segments(from.data(), to.data(), rays_pending, clear.data());
      for (int q = 0; q < links_pending; ++q)
        finish_cluster_link(pending[q], clear.data() + pending[q].first);
      links_pending = rays_pending = 0;
    };
    for (std::size_t k = begin; k < end; ++k) {
      const auto [r, s] = pairs[k];
      if (!is_cluster(r) && !is_cluster(s)) {
        make_element_link(r, s, packed, links[k]);
        continue;
      }
      PendingClusterLink& p = pending[static_cast<std::size_t>(links_pending++)];
      p.members = slot[k] != kNoSamples ? &drawn[slot[k]] : nullptr;
      if (p.members) *p.members = MemberSamples{};
      p.out = &links[k];
      p.first = rays_pending;
      draw_cluster_link(r, s, from.data() + rays_pending, to.data() + rays_pending, p);
      rays_pending += p.facing;
      if (rays_pending >= kBatch || links_pending == kBatch) trace();
    }
    if (links_pending > 0) trace();
  });
  append_samples(links, slot, drawn);
  const std::uint64_t rays = static_cast<std::uint64_t>(cluster_link_rays(false)),
                      receiver_rays = static_cast<std::uint64_t>(cluster_link_rays(true));
  rays_cast_ += (pairs.size() - to_clusters) * rays + to_clusters * receiver_rays;
  return links;
}

void Hierarchy::draw_cluster_link(std::uint32_t r, std::uint32_t s, Vec3* from, Vec3* to,
                                  PendingClusterLink& p) const {
  SampleStream rng(options_.seed, r, static_cast<std::uint64_t>(s) + 1);
  const int n = cluster_link_rays(is_cluster(r));
  p.r = r, p.s = s, p.n = n;
  // The members first (the source's strata in another order, 5 being
  // prime to 4 and 8, shifted at random: pairing_offset), their elements
  // fetched ahead: a large scene's members are scattered over its
  // elements (office3.mgf: the cluster links' points were a seventh of its
  // time; fetching ahead took 2% off its links stage).
  std::array<std::uint32_t, kMaxClusterSamples> member_r, member_s;
  std::array<std::array<double, 2>, kMaxClusterSamples> at_r, at_s;
  const int shift = pairing_offset(n, rng);
  for (int k = 0; k < n; ++k) {
    member_r[k] = is_cluster(r) ? member_at(r, (k + rng.next()) / n) : r;
    at_r[k] = {rng.next(), rng.next()};
    member_s[k] = is_cluster(s) ? member_at(s, ((5 * k + 3 + shift) % n + rng.next()) / n) : s;
    at_s[k] = {rng.next(), rng.next()};
    for (const std::uint32_t m : {member_r[k], member_s[k]}) {
      const char* e = reinterpret_cast<const char*>(&elements_[m]);
      __builtin_prefetch(e);
      __builtin_prefetch(e + offsetof(Element, normal));
    }
  }
  p.facing = 0;
  for (int k = 0; k < n; ++k) {
    const Element& er = elements_[member_r[k]];
    const Element& es = elements_[member_s[k]];
    const Vec3 na = er.normal, nb = es.normal;
    const std::uint32_t member = member_s[k];
    const Vec3 a = sample_triangle(er.triangle, at_r[k][0], at_r[k][1]);
    const Vec3 b = sample_triangle(es.triangle, at_s[k][0], at_s[k][1]);
    const Vec3 d = b - a;
    const double r2 = dot(d, d);
    if (!(r2 > 0)) continue;
    const double inv = 1 / std::sqrt(r2);
    const double cos_a = dot(na, d) * inv, cos_b = -dot(nb, d) * inv;
    if (cos_a <= 0 || cos_b <= 0) continue;
    from[p.facing] = a + na * rays_.offset();
    to[p.facing] = b + nb * rays_.offset();
    p.terms[p.facing] = cos_a * cos_b / (std::numbers::pi * r2);
    p.sampled[p.facing] = member;
    ++p.facing;
  }
}

void Hierarchy::finish_cluster_link(const PendingClusterLink& p, const std::uint8_t* clear) const {
  double sum = 0;
  int open = 0;
  MemberSamples* members = p.members;
  for (int k = 0; k < p.facing; ++k) {
    if (!clear[k]) continue;
    ++open;
    sum += p.terms[k];
    if (members)
      members->at[members->count++] = {p.sampled[k],
                                       static_cast<float>(area_of(p.s) * p.terms[k] / p.n)};
  }
  // At most 1 and at most A_S / A_R (reciprocity): scale the member
  // weights alike.
  const double f = area_of(p.s) * sum / p.n, f_max = std::min(1.0, area_of(p.s) / area_of(p.r)),
               scale = f > f_max ? f_max / f : 1.0;
  if (members)
    for (int k = 0; k < members->count; ++k) members->at[k].weight *= static_cast<float>(scale);
  *p.out = {p.r,
            p.s,
            static_cast<float>(f * scale),
            {static_cast<std::uint8_t>(open), static_cast<std::uint8_t>(p.facing)}};
}

Rgb Hierarchy::transfer(const Link& l) const {
  Rgb t;
  if (is_cluster(l.source) && l.samples == kNoSamples) return t;
  if (!is_cluster(l.source)) {
    const Rgb& b = elements_[l.source].radiosity;
    const double f = factor(l);
    for (int c = 0; c < 3; ++c) t[c] = f * b[c];
    return t;
  }
  for (int k = 0; k < l.seen.open; ++k) {
    const MemberSample& m = samples_[l.samples + k];
    const Rgb& b = elements_[m.member].radiosity;
    for (int c = 0; c < 3; ++c) t[c] += m.weight * b[c];
  }
  return t;
}

Incoming Hierarchy::carried(const Link& l) const {
  Incoming in;
  if (is_cluster(l.source)) {
    if (l.samples == kNoSamples) return in;
    // F = mean of n samples X_j (X = n w at a sample that saw the
    // receiver, 0 elsewhere); its variance, sum_j (X_j - F)^2 / (n (n - 1)).
    const double n = cluster_link_rays(is_cluster(l.receiver));
    const int count = l.seen.open;
    double f = 0;
    for (int k = 0; k < count; ++k) f += samples_[l.samples + k].weight;
    double spread = (n - count) * f * f;
    for (int k = 0; k < count; ++k) {
      const double w = samples_[l.samples + k].weight;
      spread += (n * w - f) * (n * w - f);
    }
    in.add(transfer(l), f, n > 1 ? spread / (n * (n - 1)) : f * f);
    return in;
  }
  const double f = factor(l);
  double variance;
  if (is_cluster(l.receiver)) {
    variance = f * f / cluster_link_rays(true);  // sampled with the visibility
  } else {
    const double p = visible_fraction(l), u = l.form_factor;
    const int rays = visibility_sample_count(l);
    variance = rays > 0 ? u * u * p * (1 - p) / rays : 0.0;
  }
  in.add(elements_[l.source].radiosity * f, f, variance);
  return in;
}

double Hierarchy::unoccluded_factor(const Element& R, const Element& S) {
  // Over the smaller end (reciprocity), by the cheaper rule where the other
  // is far from it (its nearest possible point over kFarRule of its radii
  // away) and wholly in front of it, and it in front of the other.
  const bool source_smaller = S.area < R.area;
  const Element& small = source_smaller ? S : R;
  const Element& large = source_smaller ? R : S;
  const double reach = length(large.centroid - small.centroid) - element_radius(large);
  auto in_front = [](const Element& of, const Element& other) {
    for (const Vec3& v : other.triangle)
      if (!(dot(of.normal, v - of.centroid) > 0)) return false;
    return true;
  };
  const bool far =
      reach > kFarRule * element_radius(small) && in_front(small, large) && in_front(large, small);
  const double f = far ? receiver_mean_form_factor_far(small.triangle, small.normal, large.triangle)
                       : receiver_mean_form_factor(small.triangle, small.normal, large.triangle);
  return source_smaller ? S.area / R.area * f : f;
}

void Hierarchy::make_element_link(std::uint32_t r, std::uint32_t s, PackedVisibility& packed,
                                  Link& out) const {
  const Element& R = elements_[r];
  const Element& S = elements_[s];
  out = {r, s, static_cast<float>(unoccluded_factor(R, S)), {}};
  // Its rays go out with the next links' (`packed` counts them into out.seen).
  SampleStream rng(options_.seed, r, s + 1);
  packed.add(R.triangle, R.normal, S.triangle, S.normal, options_.visibility_rays, rng, &out.seen);
}

Visibility Hierarchy::visible_rays(const Element& R, const Element& S, int n, SampleStream& rng,
                                   const Vec3* from_point) const {
  Visibility v;
  PackedVisibility packed(rays_);
  packed.add(R.triangle, R.normal, S.triangle, S.normal, n, rng, &v, from_point);
  packed.flush();
  return v;
}

template <class Record>
void PackedVisibility::draw(const std::array<Vec3, 3>& R, Vec3 r_normal,
                            const std::array<Vec3, 3>& S, Vec3 s_normal, int n, SampleStream& rng,
                            const Vec3* from_point, Record record) {
  const StrataGrid grid(n);
  // The ends' strata paired in another order (5 is prime to the square
  // counts used), shifted at random (pairing_offset). A fixed pairing read
  // 0.035 too open past a plate between two facing triangles over 1,000
  // links of 64 rays (Hierarchical.CarriedVisibilityIsWeightedByTheKernel).
  const int shift = pairing_offset(n, rng);
  for (int k = 0; k < n; ++k) {
    const auto u = grid.sample(k, rng), w = grid.sample((5 * k + 3 + shift) % n, rng);
    const Vec3 x = from_point ? *from_point : sample_triangle(R, u[0], u[1]);
    const Vec3 y = sample_triangle(S, w[0], w[1]);
    from_[count_] = x + r_normal * rays_.offset();
    to_[count_] = y + s_normal * rays_.offset();
    record(x, y);
    if (++count_ == 8) flush();
  }
}

void PackedVisibility::add(const std::array<Vec3, 3>& R, Vec3 r_normal,
                           const std::array<Vec3, 3>& S, Vec3 s_normal, int n, SampleStream& rng,
                           Visibility* out, const Vec3* from_point) {
  n = std::clamp(n, 1, 255);
  *out = {0, static_cast<std::uint8_t>(n)};
  draw(R, r_normal, S, s_normal, n, rng, from_point, [&](Vec3, Vec3) {
    owner_[count_] = out;
    pending_of_[count_] = -1;
  });
}

void PackedVisibility::add_weighted(const std::array<Vec3, 3>& R, Vec3 r_normal,
                                    const std::array<Vec3, 3>& S, Vec3 s_normal, int n,
                                    SampleStream& rng, WeightedVisibility* out) {
  n = std::clamp(n, 1, 255);
  *out = {0, static_cast<std::uint8_t>(n)};
  pending_[pending_count_++] = {.out = out, .left = n};
  draw(R, r_normal, S, s_normal, n, rng, nullptr, [&](Vec3 x, Vec3 y) {
    // This link is the last pending one (a flush keeps it, moved first).
    weight_[count_] = form_factor_kernel(x, r_normal, y, s_normal);
    pending_of_[count_] = pending_count_ - 1;
  });
}

void PackedVisibility::flush() {
  if (count_ == 0) return;
  std::uint8_t open[8];
  rays_.open_segments(from_, to_, count_, open);
  for (int q = 0; q < count_; ++q) {
    if (pending_of_[q] < 0) {
      owner_[q]->open += open[q];
      continue;
    }
    Pending& p = pending_[static_cast<std::size_t>(pending_of_[q])];
    p.weight += weight_[q];
    if (open[q]) p.open_weight += weight_[q], ++p.open;
    --p.left;
  }
  count_ = 0;
  finish_pending();
}

void PackedVisibility::finish_pending() {
  // Rays go out in the order their links were added: the finished links
  // are the first ones.
  int kept = 0;
  for (int i = 0; i < pending_count_; ++i) {
    const Pending& p = pending_[static_cast<std::size_t>(i)];
    if (p.left > 0) {
      pending_[static_cast<std::size_t>(kept++)] = p;
      continue;
    }
    // Where no ray's ends face each other the kernel says nothing: the
    // plain fraction.
    const double f =
        p.weight > 0 ? p.open_weight / p.weight : static_cast<double>(p.open) / p.out->rays;
    p.out->level = static_cast<std::uint8_t>(std::lround(255 * std::clamp(f, 0.0, 1.0)));
  }
  pending_count_ = kept;
}

void Hierarchy::update_cluster_brightness(std::size_t i) {
  Cluster& c = clusters_[i];
  c.brightest = c.power = 0;
  c.darkest = INFINITY;
  if (c.first_child >= 0) {
    for (std::int32_t child : {c.first_child, c.second_child}) {
      const Cluster& sub = clusters_[static_cast<std::size_t>(child)];
      c.brightest = std::max(c.brightest, sub.brightest);
      c.darkest = std::min(c.darkest, sub.darkest);
      c.power += sub.power;
    }
    return;
  }
  for (std::uint32_t k = c.begin; k < c.end; ++k) {
    const Element& e = elements_[order_[k]];
    const double b = brightness(e);
    c.brightest = std::max(c.brightest, b);
    for (int ch = 0; ch < 3; ++ch)
      c.darkest = std::min(c.darkest, std::max(e.radiosity[ch], e.emission[ch]));
    c.power += e.area * b;
  }
}

void Hierarchy::update_brightest() {
  // Each subtree of cluster_tasks_ in one task, from its last cluster
  // back (children come after their parent), then the clusters above
  // them the same way: each cluster from its members or its two
  // children, the same sums as one pass from the last cluster. One loop a
  // sweep: a loop per height (17 on office3.mgf) and the tree's top on one
  // thread were 44-83 ms of its sweeps' serial time.
  const ClusterTasks& t = cluster_tasks_;
  parallel::for_each_index(t.roots.size(), 1, [&](std::size_t k) {
    const std::uint32_t root = t.roots[k];
    for (std::size_t i = t.subtree_end[root]; i-- > root;) update_cluster_brightness(i);
  });
  for (std::size_t k = t.above.size(); k-- > 0;) update_cluster_brightness(t.above[k]);
}

void Hierarchy::plan_cluster_tasks() {
  // Each cluster's subtree is clusters_[i, subtree_end[i]) (depth first:
  // the second child's subtree comes last).
  ClusterTasks& t = cluster_tasks_;
  t = {};
  const std::size_t n = clusters_.size();
  t.subtree_end.assign(n, 0);
  for (std::size_t i = n; i-- > 0;) {
    const Cluster& c = clusters_[i];
    t.subtree_end[i] = c.first_child < 0 ? static_cast<std::uint32_t>(i + 1)
                                         : t.subtree_end[static_cast<std::size_t>(c.second_child)];
  }
  // Tasks of at most `limit` clusters (2,048 to 4,096 of them on a large
  // scene): the largest subtrees within it; the clusters above them apart.
  const std::size_t limit = std::max<std::size_t>(64, n / 2048);
  for (std::size_t i = 0; i < n;) {
    if (t.subtree_end[i] - i <= limit) {
      t.roots.push_back(static_cast<std::uint32_t>(i));
      i = t.subtree_end[i];
    } else {
      t.above.push_back(static_cast<std::uint32_t>(i));
      ++i;
    }
  }
}

}  // namespace rad::hierarchy_detail
