#include "radiosity/adaptive.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>

#include "parallel/threading.h"

namespace rad {

SurfaceLocator::SurfaceLocator(const mesh::PatchMesh& mesh) {
  std::vector<std::vector<std::array<Vec3, 3>>> triangles(mesh.surface_count());
  patches_.resize(mesh.surface_count());
  for (std::uint32_t p = 0; p < mesh.patch_count(); ++p) {
    const std::uint32_t s = mesh.surface({p});
    if (s >= triangles.size()) triangles.resize(s + 1), patches_.resize(s + 1);
    triangles[s].push_back(mesh.triangle({p}));
    patches_[s].push_back(p);
  }
  for (auto& t : triangles) locators_.emplace_back(std::move(t));
}

std::int64_t SurfaceLocator::patch_near(Vec3 point, std::uint32_t surface) const {
  if (surface >= locators_.size()) return -1;
  const auto hit = locators_[surface].nearest(point);
  return hit.triangle < 0 ? -1 : patches_[surface][static_cast<std::size_t>(hit.triangle)];
}

namespace {

template <class Mesh>
std::vector<double> variation_of(const Mesh& mesh) {
  const std::size_t n = mesh.patch_count();
  double mean = 0, area = 0;
  for (std::uint32_t p = 0; p < n; ++p) {
    const double a = mesh.area({p});
    mean += mesh.radiosity({p}).luminance() * a;
    area += a;
  }
  mean = area > 0 ? mean / area : 0;
  std::vector<double> variation(n, 0.0);
  if (!(mean > 0)) return variation;
  // Each patch's from its own rings (read only): in parallel.
  parallel::for_each_index(n, 1024, [&](std::size_t index) {
    const mesh::PatchId p{static_cast<std::uint32_t>(index)};
    const double own = mesh.radiosity(p).luminance();
    double v = 0;
    for (mesh::VertexId corner : mesh.corners(p))
      for (mesh::PatchId q : mesh.patches_around(corner))
        v = std::max(v, std::fabs(mesh.radiosity(q).luminance() - own));
    variation[index] = v / mean;
  });
  return variation;
}

}  // namespace

std::vector<double> lighting_variation(const mesh::PatchMesh& mesh) {
  return variation_of(mesh);
}

std::vector<double> lighting_variation(const mesh::PatchSoup& mesh) {
  return variation_of(mesh);
}

RefinementPlan plan_refinement(const mesh::PatchMesh& solved, const std::vector<double>& target,
                               const AdaptiveOptions& options, double min_edge, std::size_t meshed,
                               const std::vector<double>& edges) {
  RefinementPlan plan;
  plan.kept = plan.halved = target;  // halving() below sets the plan's target from these
  // Where the meshed patch is less than half its target (a polygon smaller
  // than the target) halving the target would change nothing: halve its
  // edge. Elsewhere halve the target (halving every meshed edge instead
  // spent the Cornell box's budget on fewer patches: 4.6% RMS against 3.6%
  // in adaptive_test).
  for (std::size_t p = 0; p < edges.size() && p < target.size(); ++p)
    if (edges[p] > 0 && edges[p] < 0.5 * target[p]) plan.halved[p] = edges[p];
  for (double& h : plan.halved) h *= 0.5;
  const std::vector<double> variation = lighting_variation(solved);
  for (double v : variation) plan.max_variation = std::max(plan.max_variation, v);
  // Worst first by variation. (Ordering by the patch's share of the L2
  // error, area * variation^2, was tried: 1.4% instead of 1.0% RMS at 6,000
  // patches on the Cornell box, since shadow edges then stay coarse.)
  std::vector<std::uint32_t> candidates = worst_first(
      variation, options.variation, [&](std::uint32_t p) { return plan.halved[p] >= min_edge; });
  // The budget counts meshed patches; where the solved mesh is finer (the
  // hierarchical solver's leaves), a halved solved patch covers a
  // proportionally smaller part of a meshed one.
  const double solved_count = static_cast<double>(solved.patch_count());
  const double meshed_count = meshed > 0 ? static_cast<double>(meshed) : solved_count;
  const double limit =
      std::min(static_cast<double>(options.max_patches), options.max_growth * meshed_count);
  const double room = std::max(0.0, limit - meshed_count) * solved_count / meshed_count;
  plan.ranked = std::move(candidates);
  return plan.halving(std::min(plan.ranked.size(), static_cast<std::size_t>(room / 3)));
}

std::vector<std::uint32_t> worst_first(const std::vector<double>& variation, double threshold,
                                       const std::function<bool(std::uint32_t)>& eligible) {
  std::vector<std::uint32_t> out;
  for (std::uint32_t k = 0; k < variation.size(); ++k)
    if (variation[k] > threshold && (!eligible || eligible(k))) out.push_back(k);
  std::stable_sort(out.begin(), out.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return variation[a] > variation[b]; });
  return out;
}

RefinementPlan RefinementPlan::halving(std::size_t k) const {
  RefinementPlan plan = *this;
  plan.target = kept;
  plan.marked = std::min(k, ranked.size());
  for (std::size_t i = 0; i < plan.marked; ++i) plan.target[ranked[i]] = halved[ranked[i]];
  return plan;
}

std::vector<double> meshed_edges(const mesh::PatchMesh& solved, const mesh::PatchMesh* meshed) {
  auto longest_edge = [](const std::array<Vec3, 3>& t) {
    double longest = 0;
    for (int i = 0; i < 3; ++i) longest = std::max(longest, length(t[(i + 1) % 3] - t[i]));
    return longest;
  };
  std::vector<double> edges(solved.patch_count(), 0.0);
  if (!meshed) {
    for (std::uint32_t p = 0; p < edges.size(); ++p) edges[p] = longest_edge(solved.triangle({p}));
    return edges;
  }
  const SurfaceLocator near_meshed(*meshed);
  for (std::uint32_t p = 0; p < edges.size(); ++p) {
    const std::int64_t q = near_meshed.patch_near(solved.centroid({p}), solved.surface({p}));
    if (q >= 0) edges[p] = longest_edge(meshed->triangle({static_cast<std::uint32_t>(q)}));
  }
  return edges;
}

mesh::SizeField size_field(std::shared_ptr<const SurfaceLocator> locator,
                           std::vector<double> target) {
  auto targets = std::make_shared<const std::vector<double>>(std::move(target));
  return [locator, targets](Vec3 point, std::uint32_t surface) {
    const std::int64_t p = locator->patch_near(point, surface);
    return p < 0 ? 0.0 : (*targets)[static_cast<std::size_t>(p)];
  };
}

std::vector<Rgb> carry_radiosity(const mesh::PatchMesh& from, const SurfaceLocator& locator,
                                 const mesh::PatchMesh& to) {
  std::vector<Rgb> carried(to.patch_count());
  for (std::uint32_t p = 0; p < to.patch_count(); ++p) {
    const std::int64_t q = locator.patch_near(to.centroid({p}), to.surface({p}));
    carried[p] = q < 0 ? to.emission({p}) : from.radiosity({static_cast<std::uint32_t>(q)});
  }
  return carried;
}

}  // namespace rad
