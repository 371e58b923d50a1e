// Form factors F_ij between patches (Buss, 3D Computer Graphics, ch. XI;
// Cohen & Wallace, Radiosity and Realistic Image Synthesis, ch. 4).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "mesh/geometry.h"
#include "radiosity/patch_set.h"
#include "radiosity/progress.h"
#include "radiosity/ray_caster.h"

namespace rad {

// Unoccluded form factor from a differential area at x (unit normal n) to a
// triangle, by Lambert's contour formula F = 1/(2 pi) sum_k beta_k (n . g_k)
// (Cohen & Wallace eq. 4.23), after clipping the triangle to the hemisphere
// above x. Zero when the triangle faces away from x. Exact, and bounded as x
// approaches the triangle, so it stays accurate for touching patches.
double point_triangle_form_factor(Vec3 x, Vec3 n, const std::array<Vec3, 3>& triangle);

// Sparse rows: row i holds F_ij for every patch j that receiver i sees.
struct FormFactorMatrix {
  std::vector<std::size_t> row_start;  // size n + 1
  std::vector<std::uint32_t> column;
  std::vector<float> value;

  std::size_t rows() const { return row_start.empty() ? 0 : row_start.size() - 1; }
  std::size_t entries() const { return value.size(); }
  double row_sum(std::size_t i) const;
  std::size_t memory_bytes() const;
  // Column-major copy (row j lists the i with F_ij != 0), for shooting.
  FormFactorMatrix transposed() const;
};

struct FormFactorOptions {
  // Sample points per receiver patch (stratified, jittered). Near pairs use
  // all of them, each with the exact point-to-triangle factor and a
  // visibility ray; far pairs use one of them (see near_distance).
  int samples = 4;
  // Pairs whose centroids are closer than near_distance * sqrt(A_i + A_j)
  // are "near". Far pairs use one jittered point on each patch and the
  // point-to-point kernel cos cos A_j / (pi r^2): unbiased, with a relative
  // spread of about the patch size over the distance (< 1/near_distance).
  double near_distance = 3.0;
  std::uint64_t seed = 1;
};

struct FormFactorStats {
  std::uint64_t rays = 0;
  std::size_t entries = 0;
};

// F_ij = (1/A_i) int_{A_i} int_{A_j} cos phi_i cos phi_j V / (pi r^2) dA_j dA_i.
// Near pairs: the mean over jittered points x_k on patch i of the analytic
// point-to-triangle factor F(x_k -> j) times the visibility V(x_k, y_k) of a
// jittered point y_k on j (one Embree occlusion ray); the analytic inner
// integral removes the 1/r^2 singularity of the point-to-point formula for
// close and touching patches. Far pairs: one point x (a stratum of i picked
// by j), one point y on j, the differential kernel times V(x, y), an
// unbiased one-sample estimate whose spread is small at that distance. Rows
// run in parallel, each a function of (seed, i) only.
FormFactorMatrix compute_form_factors(const PatchSet& patches, const RayCaster& rays,
                                      const FormFactorOptions& options, FormFactorStats* stats,
                                      const ProgressFn& progress = {});

}  // namespace rad
