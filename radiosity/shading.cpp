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
