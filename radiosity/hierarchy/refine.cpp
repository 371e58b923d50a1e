// Hierarchy: construction, the initial links, and the refinement oracle
// (Hanrahan, Salzman & Aupperle 1991, BF refinement) that splits them.
#include "radiosity/hierarchy/hierarchy.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <optional>
#include <string>
#include <utility>

#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/coverage.h"
#include "radiosity/form_factor.h"
#include "radiosity/leaf_mesh.h"

namespace rad::hierarchy_detail {

Hierarchy::Hierarchy(const PatchSet& top, const RayCaster& rays, const HierarchicalOptions& o)
    : rays_(rays), options_(o) {
  const std::vector<std::uint8_t> enclosed = o.normalize_enclosed
                                                 ? enclosed_patches(top, rays, {.seed = o.seed})
                                                 : std::vector<std::uint8_t>(top.size(), 0);
  // The elements numbered in patch order, then made in parallel (pushed
  // back on one thread, office3.mgf's 100,000 were most of the 35-43 ms
  // of serial time before its clusters); the sums in element order.
  element_of_patch_.assign(top.size(), kNoElement);
  std::uint32_t count = 0;
  for (std::size_t i = 0; i < top.size(); ++i) {
    // A flat top element has no normal and divides by its zero area.
    const Vec3 n = top.normals[i];
    if (top.areas[i] > 0 && std::isfinite(n.x + n.y + n.z)) element_of_patch_[i] = count++;
  }
  grow_elements(count);  // every element assigned below
  parallel::for_each_index(top.size(), 1024, [&](std::size_t i) {
    if (element_of_patch_[i] == kNoElement) return;
    Element e;
    e.triangle = top.triangles[i];
    e.normal = top.normals[i];
    e.centroid = top.centroids[i];
    e.area = top.areas[i];
    e.surface = top.surface[i];
    e.rho = top.reflectance[i];
    e.emission = top.emission[i];
    e.radiosity = e.emission;
    e.enclosed = enclosed[i];
    e.discontinuities = top.discontinuities[i];
    elements_[element_of_patch_[i]] = e;
  });
  Rgb mean_emission;
  for (const Element& e : elements_) {
    total_area_ += e.area;
    emitted_ += e.area * e.emission.max();
    mean_emission = mean_emission + e.emission * e.area;
  }
  top_count_ = elements_.size();
  const Rgb incoming = mean_emission * (total_area_ > 0 ? 1 / total_area_ : 0);
  parallel::for_each_index(elements_.size(), 4096,
                           [&](std::size_t e) { elements_[e].incoming = incoming; });
}

void Hierarchy::link_top_level() {
  if (options_.clusters && top_count_ > 1) {
    order_.resize(top_count_);
    for (std::uint32_t i = 0; i < top_count_; ++i) order_[i] = i;
    // Emitters and reflectors in separate subtrees under the root: a
    // cluster's members are sampled by area, and a small lamp among walls
    // would seldom be drawn. (While clusters still sent their area-mean
    // radiosity, that mixing made the Cornell floor 14% too dark.)
    const auto emitters_end =
        std::stable_partition(order_.begin(), order_.end(),
                              [&](std::uint32_t i) { return elements_[i].emission.max() > 0; });
    const auto n = static_cast<std::uint32_t>(top_count_),
               split = static_cast<std::uint32_t>(emitters_end - order_.begin());
    clusters_.assign(split > 0 && split < n
                         ? 1 + cluster_tree_size(split) + cluster_tree_size(n - split)
                         : cluster_tree_size(n),
                     Cluster{});
    build_clusters(split);
    plan_cluster_tasks();
    update_brightest();
    place_.resize(top_count_);
    for (std::uint32_t k = 0; k < top_count_; ++k) place_[order_[k]] = k;
    area_prefix_.assign(top_count_ + 1, 0.0);
    for (std::size_t k = 0; k < top_count_; ++k)
      area_prefix_[k + 1] = area_prefix_[k] + elements_[order_[k]].area;
    links_ = {{kClusterBit, kClusterBit, 0.0f, {1, 1}, {}, kNoSamples}};
    return;
  }
  PairList pairs;
  for (std::uint32_t i = 0; i < top_count_; ++i)
    for (std::uint32_t j = 0; j < top_count_; ++j)
      if (i != j && facing(i, j)) pairs.push_back({i, j});
  links_ = make_links(pairs);
}

std::size_t Hierarchy::refine() {
  HugeVector<Link> current;
  std::size_t refined = 0;
  bool first_round = true;
  SplitMarks split, first_split;
  PairList pairs;
  LinkRounds kept_later;
  while (first_round || !current.empty()) {
    HugeVector<Link>& deciding = first_round ? links_ : current;
    std::optional<parallel::TraceSpan> step(std::in_place, "refine: the oracle");
    resize_overwritten(split, deciding.size());  // each entry assigned below
    // A refined link's samples die with it (an exact count in double).
    live_samples_ -=
        static_cast<std::size_t>(parallel::ordered_sum(deciding.size(), 256, [&](std::size_t k) {
          split[k] = static_cast<std::int8_t>(choose_split(deciding[k]));
          return split[k] > 0 && has_samples(deciding[k]) ? deciding[k].seen.open : 0.0;
        }));
    // The new elements first, in link order (their ids do not depend on
    // the thread count); then each chunk of links its pairs, in parallel,
    // joined in chunk order: the same pairs in the same order as one pass.
    step.emplace("refine: elements split");
    subdivide_receivers(deciding, split);  // the kept smooth links' receivers
    split_ends(deciding, split);
    step.emplace("refine: pairs");
    // A 64th of the round a chunk, 256 to kPairChunk links: a late round's
    // few thousand links made one or two chunks of 4,096 (issue 17), and
    // chunks of 1,024 in the large rounds left office2.mgf's peak 11 MB
    // higher (their pair lists below malloc's mapping threshold, kept by
    // the heap once freed).
    const std::size_t pair_chunk = std::clamp<std::size_t>(deciding.size() / 64, 256, kPairChunk);
    const std::size_t chunks = (deciding.size() + pair_chunk - 1) / pair_chunk;
    std::vector<std::vector<LinkPair>> chunk_pairs(chunks);
    parallel::for_each_index(chunks, 1, [&](std::size_t c) {
      const std::size_t end = std::min(deciding.size(), (c + 1) * pair_chunk);
      for (std::size_t k = c * pair_chunk; k < end; ++k)
        if (split[k] != 0) pairs_of_split(deciding[k], split[k], chunk_pairs[c]);
    });
    // Joined in chunk order, each chunk copied (and freed) in parallel:
    // appended one by one, a round's millions of pairs faulted their pages
    // in on one thread.
    std::vector<std::size_t> offset(chunks + 1, 0);
    for (std::size_t c = 0; c < chunks; ++c) offset[c + 1] = offset[c] + chunk_pairs[c].size();
    pairs.clear();
    pairs.resize(offset[chunks]);  // every entry copied below
    parallel::for_each_index(chunks, 1, [&](std::size_t c) {
      std::ranges::copy(chunk_pairs[c], pairs.begin() + static_cast<std::ptrdiff_t>(offset[c]));
      std::vector<LinkPair>().swap(chunk_pairs[c]);
    });
    step.emplace("refine: kept links");
    if (first_round) {
      // The refined links stay in links_ until the grouping leaves them
      // out (no serial compaction of the kept ones, office3.mgf's 13 M a
      // pass); their samples go now, as counted above.
      refined += static_cast<std::size_t>(parallel::ordered_sum(
          deciding.size(), 4096, [&](std::size_t k) { return split[k] != 0 ? 1.0 : 0.0; }));
      parallel::for_each_index(deciding.size(), 4096, [&](std::size_t k) {
        if (split[k] != 0 && has_samples(deciding[k])) deciding[k].samples = kNoSamples;
      });
      first_split.swap(split);
    } else {
      const std::size_t decided = deciding.size();
      keep_unsplit(deciding, split);
      refined += decided - deciding.size();
      kept_later.push_back(std::move(current));
    }
    first_round = false;
    check_link_budget(current.capacity(), pairs.size(), kept_later);
    step.emplace("refine: new links");
    current = make_links(pairs);
    step.emplace("refine: samples compacted");
    // Within the rounds too: on corridor.mgf the refined cluster links'
    // samples reached 10.2 M (695 MB, the solve's peak) before the end of
    // the pass kept 1.3 M of them.
    if (samples_.size() > kCompactSamplesFrom) compact_samples(kept_later, current);
  }
  // The rounds' scratch goes before the grouping, the refinement's peak
  // (office3.mgf: 33 MB of pairs and 13 MB of split marks).
  const parallel::TraceSpan step("refine: grouped by receiver");
  PairList().swap(pairs);
  SplitMarks().swap(split);
  group_by_receiver(kept_later, first_split);
  compact_samples(kept_later, current);
  return refined;
}

void Hierarchy::pairs_of_split(const Link& l, int split, std::vector<LinkPair>& out) const {
  if (split == 3) {  // a cluster's self-link: every ordered pair of its children
    const std::vector<std::uint32_t> children = children_of(l.receiver);
    for (std::uint32_t a : children)
      for (std::uint32_t b : children)
        if (a != b ? pair_may_exchange(a, b) : is_cluster(a)) out.push_back({a, b});
    return;
  }
  for (std::uint32_t child : children_of(split_end(l, split))) {
    const std::uint32_t r = split == 1 ? child : l.receiver, s = split == 1 ? l.source : child;
    if (pair_may_exchange(r, s)) out.push_back({r, s});
  }
}

void Hierarchy::draw_carried_visibility() {
  // Each link's draw is a function of its ends alone; consecutive links
  // share packets (PackedVisibility).
  constexpr std::size_t kGrain = 256;
  std::vector<std::uint64_t> rays((links_.size() + kGrain - 1) / kGrain, 0);
  parallel::for_chunks(links_.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    PackedVisibility packed(rays_);
    for (std::size_t k = begin; k < end; ++k) {
      Link& l = links_[k];
      if (is_cluster_link(l) || l.carried.drawn()) continue;
      SampleStream rng(options_.seed ^ kCarriedStream, l.receiver, l.source + 1);
      const Element& R = elements_[l.receiver];
      const Element& S = elements_[l.source];
      packed.add_weighted(R.triangle, R.normal, S.triangle, S.normal, options_.visibility_rays, rng,
                          &l.carried);
      rays[begin / kGrain] += l.carried.rays;
    }
  });
  rays_cast_ += std::accumulate(rays.begin(), rays.end(), std::uint64_t{0});
  sum_receiver_factors();  // what the links now carry
}

void Hierarchy::sum_receiver_factors() {
  const std::size_t receivers = receiver_start_.size() - 1;
  resize_overwritten(receiver_factors_, receivers);  // each entry assigned below
  parallel::for_each_index(receivers, 64, [&](std::size_t i) {
    double factor = 0, noise = 0, noise_ratio = 0;
    for (std::size_t k = receiver_start_[i]; k < receiver_start_[i + 1]; ++k) {
      const Incoming c = carried(links_[k]);
      factor += c.factor;
      noise += c.noise;
      noise_ratio = std::max(noise_ratio, c.noise_ratio);
    }
    receiver_factors_[i] = {.factor = factor, .noise = noise, .noise_ratio = noise_ratio};
  });
}

double Hierarchy::source_weight(const Element& R, double brightest, double darkest) {
  if (!R.enclosed) return brightest;
  // Over the channels and over the sources' range [darkest, brightest].
  double w = 0;
  for (int c = 0; c < 3; ++c)
    w = std::max(w, std::max(brightest - R.incoming[c], R.incoming[c] - darkest));
  return std::min(brightest, std::max(0.0, w));
}

double Hierarchy::source_weight(const Element& R, const Element& S) {
  if (!R.enclosed) return brightness(S);
  double w = 0;
  for (int c = 0; c < 3; ++c) {
    const double b = std::max(S.radiosity[c], S.emission[c]);
    w = std::max(w, std::min(b, std::fabs(b - R.incoming[c])));
  }
  return w;
}

void Hierarchy::emphasize(std::uint32_t leaf, float factor) {
  const float f = std::min(kMaxFocus, elements_[leaf].focus * factor);
  for (std::int32_t e = static_cast<std::int32_t>(leaf); e >= 0; e = elements_[e].parent)
    elements_[e].focus = std::max(elements_[e].focus, f);
}

bool Hierarchy::facing(std::uint32_t a, std::uint32_t b) const {
  const double tol = length_tolerance();
  const Element& p = elements_[a];
  const Element& q = elements_[b];
  return partly_in_front(p.normal, p.triangle[0], q.triangle, tol) &&
         partly_in_front(q.normal, q.triangle[0], p.triangle, tol);
}

std::vector<std::uint32_t> Hierarchy::children_of(std::uint32_t node) const {
  std::vector<std::uint32_t> out;
  if (!is_cluster(node)) {
    for (int c = 0; c < 4; ++c)
      out.push_back(static_cast<std::uint32_t>(elements_[node].first_child + c));
    return out;
  }
  const Cluster& c = clusters_[node & ~kClusterBit];
  if (c.first_child >= 0) {
    out.push_back(static_cast<std::uint32_t>(c.first_child) | kClusterBit);
    out.push_back(static_cast<std::uint32_t>(c.second_child) | kClusterBit);
  } else {
    for (std::uint32_t k = c.begin; k < c.end; ++k) out.push_back(order_[k]);
  }
  return out;
}

bool Hierarchy::pair_may_exchange(std::uint32_t r, std::uint32_t s) const {
  if (is_cluster(r) && is_cluster(s)) {
    const Cluster& a = clusters_[r & ~kClusterBit];
    const Cluster& b = clusters_[s & ~kClusterBit];
    // Two pieces of one plane see nothing of each other.
    return !(a.planar && b.planar && same_normal(a.normal, b.normal) &&
             std::fabs(a.offset - b.offset) < length_tolerance());
  }
  if (is_cluster(r) || is_cluster(s)) {
    // An element and a cluster in its plane see nothing of each other
    // (their link's factor came out 0, and near ones were opened down to
    // the elements all the same: the Cornell box's floor leaves each kept
    // such a link to the floor beside them). Others are culled by the
    // link's factor.
    const Cluster& c = clusters_[(is_cluster(r) ? r : s) & ~kClusterBit];
    const Element& e = elements_[is_cluster(r) ? s : r];
    return !(c.planar && std::fabs(dot(c.normal, e.normal)) > 1 - 1e-9 &&
             std::fabs(dot(c.normal, e.centroid) - c.offset) < length_tolerance());
  }
  return r != s && facing(r, s);
}

int Hierarchy::choose_split(Link& l) const {
  if (is_cluster(l.receiver) || is_cluster(l.source)) return choose_cluster_split(l);
  const Element& R = elements_[l.receiver];
  const Element& S = elements_[l.source];
  const double source = source_weight(R, S);
  const double unoccluded = R.area * l.form_factor * source;
  double transported = unoccluded * l.seen.fraction();
  bool partial = l.seen.partial();
  // A link whose few rays all hit may still be partly visible (a
  // penumbra the rays missed): it would carry nothing and never be
  // refined, and its receiver's leaves would all be dark (the Cornell
  // box's red wall behind the tall block came out 20% too dark). Where it
  // could carry ten times the threshold it is tested again with more
  // rays (hidden_check_rays) and refined if any gets through.
  const double epsilon = options_.epsilon / R.focus;
  if (l.seen.open == 0 && l.samples != kConfirmedHidden &&
      unoccluded > kHiddenCheckPower * epsilon * emitted_) {
    SampleStream rng(options_.seed ^ kHiddenCheckStream, l.receiver, l.source + 1);
    const int n = hidden_check_rays(unoccluded / (epsilon * emitted_));
    const double v = visible_rays(R, S, n, rng).fraction();
    recheck_rays_ += static_cast<std::uint64_t>(n);
    if (v > 0)
      partial = true, transported = unoccluded * v;
    else
      l.samples = kConfirmedHidden;  // not looked at again in later passes
  }
  const double threshold = epsilon * emitted_ * (partial ? 0.1 : 1.0);
  // BFA: the power the link carries bounds the error of the total. It
  // does not bound what a coarse link hands each leaf under its receiver
  // (the receiver's mean factor): near creases single leaves err by 25% in
  // the furnace, and a per-link test on the factor's variation made that
  // worse, as many links just under any per-link threshold add up.
  if (!(transported > threshold)) return 0;
  if (!partial)
    if (const std::optional<int> kept = smooth_link_split(l, R, S, transported, threshold))
      return *kept;
  return larger_end(R.area, S.area, smallest_area(R));
}

int Hierarchy::choose_cluster_split(const Link& l) const {
  if (l.receiver == l.source) return 3;
  const bool receiver_cluster = is_cluster(l.receiver), source_cluster = is_cluster(l.source);
  if (receiver_cluster &&
      !(options_.cluster_receivers && clusters_[l.receiver & ~kClusterBit].planar))
    return 1;
  const double rr = radius_of(l.receiver), rs = radius_of(l.source);
  // The end to open: a cluster (elements are split only between elements).
  const int open = !source_cluster ? 1 : (!receiver_cluster || rs >= rr ? 2 : 1);
  const double distance = length(center_of(l.source) - center_of(l.receiver));
  double brightest, power;
  if (source_cluster) {
    const Cluster& c = clusters_[l.source & ~kClusterBit];
    brightest = receiver_cluster ? c.brightest
                                 : source_weight(elements_[l.receiver], c.brightest, c.darkest);
    power = c.power;
  } else {
    const Element& e = elements_[l.source];
    brightest = brightness(e);
    power = brightest * e.area;
  }
  // Partly hidden links to a cluster receiver spread their shadow evenly
  // over its members: refine them ten times further, as between elements.
  const bool partial = receiver_cluster && l.seen.partial();
  const double focus = receiver_cluster ? 1.0 : elements_[l.receiver].focus;
  const double threshold = options_.epsilon / focus * emitted_ * (partial ? 0.1 : 1.0);
  const double area_r = area_of(l.receiver);
  // Near pairs (the sampled factor noisy, the kernel's 1/r^2 unbounded)
  // open unless the source is too dim to matter at any distance: R gets
  // at most A_R B_max, and at most all that leaves S, P_S (reciprocity,
  // A_R F_RS = sum A_k F_kR <= sum A_k); the estimate is clamped alike.
  // (Reflectors are dark in the first pass; their near links stay until
  // a later pass decides them with their radiosity.) Corridor.mgf at the
  // default epsilon: 7.0 M -> 5.4 M links, 10.3 s -> 6.9 s, the floor and
  // walls unchanged; adaptive Cornell meshes: the same error over seeds.
  // An element's near source cluster is gathered again by each of its
  // leaves and output points with rays of their own (near_cluster_light),
  // so the link's level sets only the sweeps' estimate of what the
  // receiver reflects on: it may carry kNearClusterSlack thresholds.
  // A cluster receiver keeps a link only where nothing is in its shaft:
  // its members' few samples would spread one visibility over all of them
  // (a floor point under a block's corner came out lit, docs/performance.md).
  auto keep_if_shaft_clear = [&] {
    return receiver_cluster && !shaft_is_clear(l.receiver, l.source) ? 1 : 0;
  };
  if (near_pair(distance, rr, rs))
    return std::min(area_r * brightest, power) >
                   threshold * (receiver_cluster ? 1.0 : kNearClusterSlack)
               ? open
               : keep_if_shaft_clear();
  // A bound, not the sampled estimate: deciding on the estimate keeps
  // the links whose few samples came out low and refines the high ones,
  // a bias toward dark (measured: furnace 1% low). The kernel is at
  // most 1 / (pi d^2) with d the gap between the bounding spheres, so
  // F_RS B_S is at most B_max (F <= 1) and at most the source's power
  // P_S = sum A_k B_k over pi gap^2: a cluster holding one bright spot
  // (corridor.mgf's ceiling above its lamps) is bounded by its power,
  // not by its area at the spot's radiosity (corridor.mgf at the default
  // epsilon: 8.5 M links -> 7.0 M, the same floor).
  const double gap = distance - rr - rs;
  const double transported = area_r * std::min(brightest, power / (std::numbers::pi * gap * gap));
  return transported > threshold ? open : keep_if_shaft_clear();
}

void Hierarchy::make_children(std::uint32_t e, std::size_t first) {
  const Element& parent = elements_[e];
  const std::array<Quarter, 4> children = quartered(parent.triangle, parent.discontinuities);
  for (std::size_t k = 0; k < children.size(); ++k) {
    const auto& tri = children[k].triangle;
    Element& c = elements_[first + k];
    c = parent;
    c.triangle = tri;
    c.discontinuities = children[k].discontinuities;
    c.centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
    c.area = parent.area / 4;
    c.parent = static_cast<std::int32_t>(e);
    c.first_child = -1;
    c.gathered = {};
  }
  elements_[e].first_child = static_cast<std::int32_t>(first);
}

void Hierarchy::grow_elements(std::size_t size) {
  // By doubling, as push_back grew it one element at a time: the capacity
  // (the report's elements_bytes) as before, not resize's size + max(size,
  // n). The old elements copied in parallel, the new block's pages first
  // touched there: reserve's copy on one thread was most of office3.mgf's
  // 89 ms of serial time in the refinement's splits (issue 17).
  std::size_t capacity = std::max<std::size_t>(elements_.capacity(), 1);
  while (capacity < size) capacity *= 2;
  if (capacity > elements_.capacity()) {
    HugeVector<Element> grown;
    grown.reserve(capacity);
    grown.resize(elements_.size());  // every element assigned below
    // Chunks of 128 elements (40 KB): the fresh block's page faults spread
    // over many chunks (in chunks of 1,024, the Cornell box's early rounds
    // copied in one or two chunks of up to 0.8 ms, issue 17).
    parallel::for_each_index(elements_.size(), 128,
                             [&](std::size_t e) { grown[e] = elements_[e]; });
    elements_.swap(grown);
  }
  elements_.resize(size);
}

void Hierarchy::split_ends(const HugeVector<Link>& links, const SplitMarks& split) {
  // Children for each split element end that has none, as one pass in
  // link order would number them (the element ids do not depend on the
  // thread count), in parallel: each element split at the first link that
  // splits it (an atomic minimum of the link index), those links listed in
  // order (flagged_indices), the children made in chunks of 64 of them.
  // (Chunks of 1,024 links: the Cornell box's 277 loops of a late round's
  // few links ran in a chunk or two of 4,096; its early rounds' children,
  // made by the links' chunks, in one or two, issue 17.)
  constexpr std::size_t kGrain = 1024;
  const std::size_t n = links.size();
  auto end_split = [&](std::size_t k) -> std::int64_t {
    if (split[k] != 1 && split[k] != 2) return -1;
    const std::uint32_t end = split_end(links[k], split[k]);
    return is_cluster(end) || elements_[end].first_child >= 0 ? std::int64_t{-1}
                                                              : std::int64_t{end};
  };
  std::vector<std::atomic<std::uint32_t>> first_link(elements_.size());
  parallel::for_each_index(first_link.size(), 4096, [&](std::size_t e) {
    first_link[e].store(std::numeric_limits<std::uint32_t>::max(), std::memory_order_relaxed);
  });
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin; k < end; ++k) {
      const std::int64_t e = end_split(k);
      if (e < 0) continue;
      std::atomic<std::uint32_t>& at = first_link[static_cast<std::size_t>(e)];
      std::uint32_t seen = at.load(std::memory_order_relaxed);
      while (k < seen && !at.compare_exchange_weak(seen, static_cast<std::uint32_t>(k),
                                                   std::memory_order_relaxed)) {
      }
    }
  });
  OverwrittenVector<std::uint8_t> splits_first(n);  // each entry assigned below
  parallel::for_each_index(n, kGrain, [&](std::size_t k) {
    const std::int64_t e = end_split(k);
    splits_first[k] =
        e >= 0 && first_link[static_cast<std::size_t>(e)].load(std::memory_order_relaxed) == k;
  });
  const std::vector<std::uint32_t> splitting = parallel::flagged_indices(splits_first, kGrain);
  const std::size_t base = elements_.size();
  grow_elements(base + 4 * splitting.size());  // every child assigned below
  parallel::for_each_index(splitting.size(), 64, [&](std::size_t i) {
    const std::uint32_t k = splitting[i];
    make_children(split_end(links[k], split[k]), base + 4 * i);
  });
}

}  // namespace rad::hierarchy_detail
