// Hierarchy: gathering over the links, push-pull between levels and the
// ambient step (the final gather: hierarchy/final_gather.cpp).
#include "radiosity/hierarchy/hierarchy.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/solver.h"

namespace rad::hierarchy_detail {

Rgb normalised_light(const Incoming& in) {
  // The mean radiosity the error D = F - 1 is taken out at: of the noisy
  // estimates by their variance (weights w_l = v_l / sum v), blended with
  // the mean of all sources (weights F_l / F) by alpha. A link's
  // coefficient F_l - D (alpha w_l + (1 - alpha) F_l / F) is >= 0 for all
  // l when D <= 0, and for D > 0 where (1 - D (1 - alpha) / F) >= D alpha
  // r / sum v, r the largest v_l / F_l: alpha <= (1 / F) / (D (r / sum v -
  // 1 / F)).
  const double d = in.factor - 1;
  double alpha = in.noise > 0 ? 1.0 : 0.0;
  if (d > 0 && in.noise > 0) {
    const double excess = in.noise_ratio / in.noise - 1 / in.factor;
    if (excess > 0) alpha = std::min(alpha, (1 / in.factor) / (d * excess));
  }
  const Rgb proportional = in.light * (1 / in.factor);
  // The noisy sources' mean at most the mean of all: the variances are
  // themselves estimates, and a link whose few rays all but missed a
  // source far brighter than the leaf's surroundings (a ceiling square at
  // 60 times the walls, seen through a 1 cm gap over a lamp) claimed the
  // error's share at that source's radiosity. Each leaf of the room
  // around such a lamp gathered D of it too (its walls and floor 36-62%
  // bright; within 1% with the cap).
  Rgb noisy = in.noise > 0 ? in.noisy_light * (1 / in.noise) : proportional;
  // (Where capped, the proportional weights: coefficients F_l (1 - D / F),
  // never negative.)
  for (int c = 0; c < 3; ++c) noisy[c] = std::min(noisy[c], proportional[c]);
  Rgb out;
  for (int c = 0; c < 3; ++c)
    out[c] = std::max(0.0, in.light[c] - d * (alpha * noisy[c] + (1 - alpha) * proportional[c]));
  return out;
}

Rgb Hierarchy::leaf_light(const Element& leaf, const Incoming& in) {
  if (leaf.enclosed && normalisable(in)) return normalised_light(in);
  Rgb light = in.light;
  for (int c = 0; c < 3; ++c) {
    const double f = gathered_factor(leaf.rho[c], in.factor);
    if (f < in.factor) light[c] *= f / in.factor;
  }
  return light;
}

double Hierarchy::sweep() {
  // Receivers: the elements, then the (planar) clusters, grouped by
  // group_by_receiver.
  const std::vector<std::size_t>& start = receiver_start_;
  const std::size_t n = elements_.size();
  // The factors and their noise are fixed between refinements
  // (group_by_receiver); the noisy light only matters where normalised.
  parallel::for_each_index(n + clusters_.size(), 64, [&](std::size_t i) {
    const ReceiverFactors& f = receiver_factors_[i];
    Incoming g{.factor = f.factor, .noise = f.noise, .noise_ratio = f.noise_ratio};
    if (i >= n || elements_[i].enclosed) {
      for (std::size_t k = start[i]; k < start[i + 1]; ++k) {
        const Incoming c = carried(links_[k]);
        g.light = g.light + c.light;
        g.noisy_light = g.noisy_light + c.noisy_light;
      }
    } else {
      for (std::size_t k = start[i]; k < start[i + 1]; ++k) g.light = g.light + transfer(links_[k]);
    }
    if (i < n)
      elements_[i].gathered = g;
    else
      clusters_[i - n].gathered = g;
  });
  std::optional<parallel::TraceSpan> step(std::in_place, "sweep: push-pull");
  const std::vector<Incoming> top_down = cluster_light_of_top_elements();
  resize_overwritten(previous_, n);
  parallel::for_each_index(n, 4096, [&](std::size_t e) { previous_[e] = elements_[e].radiosity; });
  // Each top element's tree apart (it writes only its own elements), its
  // change and power added afterwards in cluster order where there are
  // clusters: a fixed order on any thread count.
  scratch_.top_change.resize(top_count_);
  scratch_.top_power.resize(top_count_);
  std::vector<double>& top_change = scratch_.top_change;
  std::vector<double>& top_power = scratch_.top_power;
  parallel::for_each_index(top_count_, top_grain(), [&](std::size_t k) {
    const std::uint32_t e = order_.empty() ? static_cast<std::uint32_t>(k) : order_[k];
    top_change[k] = top_power[k] = 0;
    push_pull(e, top_down.empty() ? Incoming{} : top_down[e], top_change[k], top_power[k]);
  });
  double change = 0, power = 0;
  for (std::uint32_t k = 0; k < top_count_; ++k) change += top_change[k], power += top_power[k];
  step.emplace("sweep: ambient step");
  ambient_step();
  step.emplace("sweep: brightest");
  update_brightest();
  return emitted_ > 0 ? change / std::max(power, emitted_) : 0;
}

void Hierarchy::ambient_step() {
  // Per leaf: the change (the residual of the radiosity before the sweep),
  // and what a radiosity of 1 everywhere would gather, K 1 = rho times
  // the total factor (1 where normalised).
  const std::vector<std::uint32_t> leaf = leaves();
  normalised_leaves_ = 0;
  normalised_deviation_ = 0;
  scratch_.resize_leaves(leaf.size());
  OverwrittenVector<double>& areas = scratch_.areas;
  OverwrittenVector<Rgb>& residual = scratch_.residual;
  OverwrittenVector<Rgb>& constant_residual = scratch_.constant_residual;
  OverwrittenVector<Rgb>& gathered_one = scratch_.gathered_one;
  OverwrittenVector<std::uint8_t>& normalised = scratch_.normalised;
  parallel::for_each_index(leaf.size(), 1024, [&](std::size_t k) {
    const Element& L = elements_[leaf[k]];
    normalised[k] = L.enclosed && normalisable({.factor = L.total_factor, .noise = L.factor_noise});
    areas[k] = L.area;
    for (int c = 0; c < 3; ++c) {
      residual[k][c] = L.radiosity[c] - previous_[leaf[k]][c];
      gathered_one[k][c] =
          L.rho[c] * (normalised[k] ? 1.0 : gathered_factor(L.rho[c], L.total_factor));
      constant_residual[k][c] = 1 - gathered_one[k][c];
    }
  });
  // Their count and largest deviation by chunks, in parallel (a count and
  // a maximum do not depend on the order), not one pass on one thread over
  // the leaves' elements, 336 bytes apart.
  constexpr std::size_t kGrain = 4096;
  const auto partial = parallel::per_chunk<std::pair<std::size_t, double>>(
      leaf.size(), kGrain, [&](std::size_t begin, std::size_t end) {
        std::pair<std::size_t, double> part{0, 0.0};
        for (std::size_t k = begin; k < end; ++k) {
          if (!normalised[k]) continue;
          ++part.first;
          part.second = std::max(part.second, std::fabs(elements_[leaf[k]].total_factor - 1));
        }
        return part;
      });
  for (const auto& [count, deviation] : partial) {
    normalised_leaves_ += count;
    normalised_deviation_ = std::max(normalised_deviation_, deviation);
  }
  // The radiosity before the sweep moves by c, the swept one by c K 1.
  const Rgb c = ambient_correction(areas, residual, constant_residual);
  // Never below the leaf's emission (B = E + rho H, H >= 0): where c < 0
  // a dark leaf's step took it below zero, and the final gather carried
  // that negative light on to what it reaches (office2.mgf: 3,000 faces
  // down to -2.5e-3).
  parallel::for_each_index(leaf.size(), 1024, [&](std::size_t k) {
    Element& L = elements_[leaf[k]];
    for (int ch = 0; ch < 3; ++ch)
      L.radiosity[ch] = std::max(L.emission[ch], L.radiosity[ch] + c[ch] * gathered_one[k][ch]);
  });
  average_parents();
}

std::size_t Hierarchy::top_grain() const {
  // Top elements per chunk of the loops over their trees: about 4,096
  // chunks. At 4 each, office3.mgf's 294,334 made 73,000 chunks a loop,
  // two loops a sweep, and their scheduling was most of what its sweeps'
  // trace counted as serial; a few fine top elements still share a chunk
  // with big trees apart (the Cornell box's 413: 4 each).
  return std::clamp<std::size_t>(top_count_ / 4096, 4, 256);
}

Rgb Hierarchy::average_subtree(std::uint32_t e) {
  Element& el = elements_[e];
  if (el.first_child < 0) return el.radiosity;
  Rgb mean;
  for (int q = 0; q < 4; ++q)
    mean = mean + average_subtree(static_cast<std::uint32_t>(el.first_child + q)) * 0.25;
  elements_[e].radiosity = mean;
  return mean;
}

void Hierarchy::average_parents() {
  // Each top element's tree apart, children before their parent: the same
  // sums as one pass over all elements from the last (children are made
  // after their parent).
  parallel::for_each_index(top_count_, top_grain(),
                           [&](std::size_t k) { average_subtree(static_cast<std::uint32_t>(k)); });
}

std::vector<Incoming> Hierarchy::cluster_light_of_top_elements() const {
  if (!options_.cluster_receivers || clusters_.empty()) return {};
  std::vector<Incoming> down(clusters_.size());
  for (std::size_t c = 0; c < clusters_.size(); ++c) {
    down[c] = clusters_[c].gathered;
    if (clusters_[c].parent >= 0) down[c] += down[static_cast<std::size_t>(clusters_[c].parent)];
  }
  std::vector<Incoming> top_down(top_count_);
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    if (clusters_[c].first_child < 0)
      for (std::uint32_t k = clusters_[c].begin; k < clusters_[c].end; ++k)
        top_down[order_[k]] = down[c];
  return top_down;
}

double Hierarchy::reflected_max(const Element& R, const Element& S) {
  double m = 0;
  for (int c = 0; c < 3; ++c) m = std::max(m, R.rho[c] * S.radiosity[c]);
  return m;
}

Rgb Hierarchy::reflected(const Element& L, const Incoming& in) {
  const Rgb light = leaf_light(L, in);
  Rgb out;
  for (int c = 0; c < 3; ++c) out[c] = L.emission[c] + L.rho[c] * light[c];
  return out;
}

std::vector<std::uint32_t> Hierarchy::leaves() const {
  // In element order: counted by chunks in parallel, each chunk filling
  // its part (every sweep lists them: office3.mgf's 0.2 M, serially, were
  // a tenth of its sweeps' serial time).
  constexpr std::size_t kGrain = 8192;
  const std::size_t n = elements_.size();
  const std::vector<std::size_t> before =
      parallel::chunk_offsets(n, kGrain, [&](std::size_t begin, std::size_t end) {
        std::size_t count = 0;
        for (std::size_t i = begin; i < end; ++i) count += elements_[i].first_child < 0;
        return count;
      });
  std::vector<std::uint32_t> out(before.back());
  parallel::for_chunks(n, kGrain, [&](std::size_t begin, std::size_t end) {
    std::size_t at = before[begin / kGrain];
    for (std::size_t i = begin; i < end; ++i)
      if (elements_[i].first_child < 0) out[at++] = static_cast<std::uint32_t>(i);
  });
  return out;
}

Rgb Hierarchy::push_pull(std::uint32_t e, const Incoming& down, double& change, double& power) {
  Element& el = elements_[e];
  Incoming here = down;
  here += el.gathered;
  el.total_factor = here.factor;
  el.factor_noise = here.noise;
  el.incoming = here.factor > 0 ? here.light * (1 / here.factor) : Rgb{};
  Rgb up;
  if (el.first_child < 0) {
    up = reflected(el, here);
  } else {
    for (int c = 0; c < 4; ++c) {
      const Rgb child =
          push_pull(static_cast<std::uint32_t>(elements_[e].first_child + c), here, change, power);
      up = up + child * 0.25;  // children have equal areas
    }
  }
  Element& after = elements_[e];
  if (after.first_child < 0) {
    change += after.area * std::fabs(up.max() - after.radiosity.max());
    power += after.area * up.max();
  }
  after.radiosity = up;
  return up;
}

}  // namespace rad::hierarchy_detail
