// Hierarchy: gathering over the links, push-pull between levels, and the
// final per-leaf gather.
#include "radiosity/hierarchy.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "parallel/threading.h"
#include "radiosity/form_factor.h"

namespace rad::hierarchy_detail {

double Hierarchy::sweep() {
  // Receivers: the elements, then the (planar) clusters, grouped by
  // group_by_receiver.
  const std::vector<std::size_t>& start = receiver_start_;
  const std::size_t n = elements_.size();
  parallel::for_each_index(n + clusters_.size(), 64, [&](std::size_t i) {
    Rgb g;
    for (std::size_t k = start[i]; k < start[i + 1]; ++k) g = g + transfer(links_[k]);
    if (i < n)
      elements_[i].gathered = g;
    else
      clusters_[i - n].gathered = g;
  });
  const std::vector<Rgb> top_down = cluster_light_of_top_elements();
  double change = 0, power = 0;
  // In cluster order where there are clusters, so that the sums of change
  // and power are added in a fixed order either way.
  for (std::uint32_t k = 0; k < top_count_; ++k) {
    const std::uint32_t e = order_.empty() ? k : order_[k];
    push_pull(e, top_down.empty() ? Rgb{} : top_down[e], change, power);
  }
  update_brightest();
  return emitted_ > 0 ? change / std::max(power, emitted_) : 0;
}

std::vector<Rgb> Hierarchy::cluster_light_of_top_elements() const {
  if (!options_.cluster_receivers || clusters_.empty()) return {};
  std::vector<Rgb> down(clusters_.size());
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    down[c] =
        clusters_[c].gathered +
        (clusters_[c].parent >= 0 ? down[static_cast<std::size_t>(clusters_[c].parent)] : Rgb{});
  std::vector<Rgb> top_down(top_count_);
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

bool Hierarchy::partly_visible(const Link& l) {
  return !is_cluster(l.source) && l.seen.partial();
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

std::uint64_t Hierarchy::final_gather() {
  const std::vector<Rgb> top_down = cluster_light_of_top_elements();
  const std::size_t n = elements_.size();
  const std::vector<std::size_t>& start = receiver_start_;
  std::vector<std::array<Rgb, 3>> corner(n);
  std::vector<std::uint64_t> evaluated(n, 0);
  parallel::for_each_index(n, 16, [&](std::size_t e) {
    const Element& R = elements_[e];
    if (R.first_child < 0) return;
    const std::array<Vec3, 3> q = inner_points(R.triangle);
    std::array<Rgb, 3> g{};
    for (std::size_t i = start[e]; i < start[e + 1]; ++i) {
      const Link& l = links_[i];
      if (partly_visible(l)) continue;  // gathered per leaf with its own rays
      if (is_cluster(l.source)) {
        const Rgb t = transfer(l);
        for (auto& gk : g) gk = gk + t;
        continue;
      }
      if (factor(l) <= 0) continue;  // hidden: transfers nothing
      const Element& S = elements_[l.source];
      std::array<double, 3> c;
      for (int k = 0; k < 3; ++k) c[k] = point_triangle_form_factor(q[k], R.normal, S.triangle);
      const double mean = (c[0] + c[1] + c[2]) / 3;
      ++evaluated[e];
      for (int k = 0; k < 3; ++k) {
        const double f = mean > 0 ? c[k] * factor(l) / mean : factor(l);
        for (int ch = 0; ch < 3; ++ch) g[k][ch] += f * S.radiosity[ch];
      }
    }
    corner[e] = g;
  });
  const std::vector<std::uint32_t> leaf = leaves();
  std::vector<Rgb> radiosity(leaf.size());
  std::vector<std::uint64_t> leaf_rays(leaf.size(), 0);
  parallel::for_each_index(leaf.size(), 64, [&](std::size_t k) {
    const Element& L = elements_[leaf[k]];
    Rgb g;
    std::uint64_t rays = 0;
    // Partly visible links of the leaf and its ancestors, with the leaf's
    // own stratified rays: a link's few rays spread one visibility over
    // its receiver (jagged, noisy penumbrae).
    auto gather_partial = [&](std::uint32_t e, bool own) {
      for (std::size_t i = start[e]; i < start[e + 1]; ++i) {
        const Link& l = links_[i];
        if (!partly_visible(l)) {
          if (own) g = g + transfer(l);
          continue;
        }
        const Element& S = elements_[l.source];
        // The link's own unoccluded factor (its receiver's mean) decides,
        // as the leaf's would cost a quadrature for every faint link.
        if (!(l.form_factor * reflected_max(L, S) > kFinalGatherShare * L.radiosity.max())) {
          g = g + transfer(l);  // too faint for its noise to show
          continue;
        }
        const double unoccluded = unoccluded_factor(L, S);
        SampleStream rng(options_.seed ^ kFinalGatherStream, leaf[k], l.source + 1);
        const double f = unoccluded * visible_rays(L, S, kFinalGatherRays, rng).fraction();
        rays += kFinalGatherRays;
        for (int ch = 0; ch < 3; ++ch) g[ch] += f * S.radiosity[ch];
      }
    };
    gather_partial(leaf[k], true);
    std::uint32_t top = leaf[k];
    for (std::int32_t e = L.parent; e >= 0; e = elements_[e].parent) {
      top = static_cast<std::uint32_t>(e);
      gather_partial(top, false);
      const Element& A = elements_[top];
      const std::array<double, 3> w = inner_weights(A.triangle, A.normal, L.centroid);
      for (int ch = 0; ch < 3; ++ch)
        g[ch] += std::max(
            0.0, w[0] * corner[top][0][ch] + w[1] * corner[top][1][ch] + w[2] * corner[top][2][ch]);
    }
    if (!top_down.empty()) g = g + top_down[top];
    for (int c = 0; c < 3; ++c) radiosity[k][c] = L.emission[c] + L.rho[c] * g[c];
    leaf_rays[k] = rays;
  });
  for (std::size_t k = 0; k < leaf.size(); ++k) {
    elements_[leaf[k]].radiosity = radiosity[k];
    rays_cast_ += leaf_rays[k];
  }
  return std::accumulate(evaluated.begin(), evaluated.end(), std::uint64_t{0});
}

std::vector<std::uint32_t> Hierarchy::leaves() const {
  std::vector<std::uint32_t> out;
  for (std::uint32_t i = 0; i < elements_.size(); ++i)
    if (elements_[i].first_child < 0) out.push_back(i);
  return out;
}

Rgb Hierarchy::push_pull(std::uint32_t e, Rgb down, double& change, double& power) {
  Element& el = elements_[e];
  const Rgb here = down + el.gathered;
  Rgb up;
  if (el.first_child < 0) {
    for (int c = 0; c < 3; ++c) up[c] = el.emission[c] + el.rho[c] * here[c];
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
