#include "radiosity/shading.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "parallel/sort.h"
#include "parallel/threading.h"

namespace rad {

void average_vertex_radiosity(mesh::PatchMesh& mesh) {
  // Each vertex reads its own ring and writes only itself: parallel, and
  // the same for any thread count.
  parallel::for_each_index(mesh.vertex_count(), 512, [&](std::size_t index) {
    const mesh::VertexId v{static_cast<std::uint32_t>(index)};
    Rgb sum;
    double area = 0;
    for (mesh::PatchId p : mesh.patches_around(v)) {
      sum = sum + mesh.radiosity(p) * mesh.area(p);
      area += mesh.area(p);
    }
    mesh.set_vertex_radiosity(v, area > 0 ? sum * (1.0 / area) : Rgb{});
  });
}

// How far the interpolant's mean over a vertex's fan may miss the fan's
// patch values (as a fraction of their area-weighted sum) before the
// vertex is limited. Under it the vertex values describe the field as
// well as the means do, and a linear field's corner (whose patches' means
// need not reach it) is kept: the analytic fall-off's worst vertex
// (Hierarchical.VertexRadiosityIsGatheredAtTheVertex) 2.5% of the mean
// as without the limit, 9.0% with every vertex limited. office2.mgf's
// smooth local RMS over seeds 1-4: 1.79% without the limit, 1.71% with
// every vertex limited, 1.73% at 0.05, 1.79% at 0.1.
namespace {
constexpr double kFanMiss = 0.05;
}  // namespace

void limit_vertex_radiosity(mesh::PatchSoup& mesh) {
  // Each vertex reads its patches and its ring's values from a copy, and
  // writes only itself.
  std::vector<double> gathered(mesh.vertex_count());
  parallel::for_each_index(gathered.size(), 4096, [&](std::size_t v) {
    gathered[v] = mesh.vertex_radiosity({static_cast<std::uint32_t>(v)}).luminance();
  });
  parallel::for_each_index(mesh.vertex_count(), 1024, [&](std::size_t index) {
    const mesh::VertexId v{static_cast<std::uint32_t>(index)};
    Rgb fan;  // the patches' radiosity times area, summed
    double lo = INFINITY, hi = -INFINITY, miss = 0, area_sum = 0;
    for (mesh::PatchId p : mesh.patches_around(v)) {
      const double mean = mesh.radiosity(p).luminance(), area = mesh.area(p);
      lo = std::min(lo, mean);
      hi = std::max(hi, mean);
      double corners = 0;
      for (mesh::VertexId c : mesh.corners(p)) corners += gathered[c.index];
      miss += area * (corners / 3 - mean);
      fan = fan + mesh.radiosity(p) * area;
      area_sum += area;
    }
    if (!(hi >= lo)) return;  // no patches
    // (fan's luminance: the patches' luminance times area, summed.)
    if (!(std::fabs(miss) > kFanMiss * fan.luminance())) return;
    const Rgb b = mesh.vertex_radiosity(v);
    const double value = b.luminance();
    const double limited = std::max(0.0, std::clamp(value, lo - (hi - lo), hi + (hi - lo)));
    if (limited == value) return;
    if (value > limited) {
      mesh.set_vertex_radiosity(v, b * (limited / value));
      return;
    }
    // Raised: towards the fan's mean colour m, (1 - t) b + t m with the
    // limit's luminance (m's is at least lo, so t <= 1). Scaled instead, a
    // near-black gather's colour, which is noise, came out saturated:
    // office3.mgf's wall vertices under the carpet's edge, gathered at
    // 1e-4 in the carpet's red, were raised a million-fold into red specks
    // along the wall's foot.
    const Rgb m = area_sum > 0 ? fan * (1 / area_sum) : Rgb{};
    const double t = m.luminance() > limited ? (limited - value) / (m.luminance() - value) : 1.0;
    mesh.set_vertex_radiosity(v, b * (1 - t) + m * t);
  });
}

double auto_exposure(const mesh::PatchMesh& mesh) {
  std::vector<std::pair<double, double>> lum_area;
  double total = 0;
  for (std::uint32_t p = 0; p < mesh.patch_count(); ++p) {
    if (mesh.emission({p}).max() > 0) continue;
    const double a = mesh.area({p});
    lum_area.push_back({mesh.radiosity({p}).luminance(), a});
    total += a;
  }
  if (lum_area.empty() || total <= 0) return 1.0;
  parallel::sort(lum_area);
  // 1 where the scene is too dark for a finite (or single-precision) scale.
  auto scale = [](double lum) {
    const double e = lum > 0 ? 1.0 / lum : 1.0;
    return std::isfinite(e) && e < 1e30 ? e : 1.0;
  };
  double acc = 0;
  for (const auto& [lum, a] : lum_area) {
    acc += a;
    if (acc >= 0.99 * total) return scale(lum);
  }
  return scale(lum_area.back().first);
}

}  // namespace rad
