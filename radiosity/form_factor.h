// Form factors F_ij between patches (Buss, 3D Computer Graphics, ch. XI;
// Cohen & Wallace, Radiosity and Realistic Image Synthesis, ch. 4).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>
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

// The form factor's kernel between points x and y (unit normals nx, ny)
// without its 1 / pi: cos_x cos_y / r^2, 0 where either faces away.
inline double form_factor_kernel(Vec3 x, Vec3 nx, Vec3 y, Vec3 ny) {
  const Vec3 d = y - x;
  const double r2 = dot(d, d);
  return r2 > 0 ? std::max(0.0, dot(nx, d)) * std::max(0.0, -dot(ny, d)) / (r2 * r2) : 0.0;
}
// atan2(y, x) for y >= 0, in [0, pi], to about 1e-13 without libm (the
// angle an edge subtends in Lambert's formula: three per triangle, and
// libm's atan2 took a third of a Cornell box solve).
double edge_angle(double y, double x);

// Some corner of `other` lies strictly (by more than tolerance) in front of
// the plane through `point` with unit normal `normal`. Two patches can
// exchange light only if each is partly in front of the other.
bool partly_in_front(Vec3 normal, Vec3 point, const std::array<Vec3, 3>& other, double tolerance);

// Mean over the receiver triangle of point_triangle_form_factor, by the
// 6-point degree-4 rule of Dunavant (1985): the analytic method's F_ij
// without visibility.
double receiver_mean_form_factor(const std::array<Vec3, 3>& receiver, Vec3 receiver_normal,
                                 const std::array<Vec3, 3>& source);
// The same by the 3-point degree-2 rule (points at barycentrics 2/3, 1/6,
// 1/6; Strang & Fix 1973), for a source far from the receiver and wholly in
// front of it, where the point factor is smooth over the receiver: at
// distances over 8 of the receiver's radii its error was under 8e-4
// relative (median 3e-5; over 16 radii, 1e-4 and 4e-6) over random pairs
// against the 6-point rule on 64 sub-triangles, half the cost.
double receiver_mean_form_factor_far(const std::array<Vec3, 3>& receiver, Vec3 receiver_normal,
                                     const std::array<Vec3, 3>& source);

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

enum class FormFactorMethod {
  Raytrace,  // jittered samples, analytic inner integral for near pairs (default)
  Analytic,  // analytic inner integral for every pair, quadrature over the receiver
  Hemicube,  // the seed's hemicube at each patch centroid (item buffer by ray casting)
};
FormFactorMethod parse_form_factor_method(const std::string& name);  // throws InputError
std::string form_factor_method_name(FormFactorMethod method);

struct FormFactorOptions {
  FormFactorMethod method = FormFactorMethod::Raytrace;
  // Hemicube: pixels along the top face's side (the side faces are half as tall).
  int hemicube_resolution = 64;
  // Jittered, stratified sample points per receiver patch, shared by the
  // near and far pairs of its row (see near_distance).
  int samples = 4;
  // Pairs whose centroids are closer than near_distance * sqrt(A_i + A_j)
  // are "near". Far pairs use the point-to-point kernel cos cos A_j / (pi r^2)
  // at `samples` jittered pairs of points and one shadow ray: unbiased, with
  // a relative spread of about the patch size over the distance.
  double near_distance = 3.0;
  // Rows of enclosed receivers (coverage.h: no ray of their surface's
  // patches, `coverage_rays` each, escapes or meets a back face) are
  // scaled to sum to exactly 1.
  bool normalize_enclosed = true;
  int coverage_rays = 256;
  std::uint64_t seed = 1;
};

struct FormFactorStats {
  std::uint64_t rays = 0;
  std::size_t entries = 0;
  std::size_t clamped_rows = 0;   // rows whose sampled sum exceeded 1, scaled back to 1
  std::size_t enclosed_rows = 0;  // normalised to 1
  double enclosed_deviation = 0;  // largest |row sum - 1| of those before normalising
};

// F_ij = (1/A_i) int_{A_i} int_{A_j} cos phi_i cos phi_j V / (pi r^2) dA_j dA_i.
// Near pairs: the mean over jittered points x_k on patch i of the analytic
// point-to-triangle factor F(x_k -> j) times the visibility V(x_k, y_k) of a
// jittered point y_k on j (one Embree occlusion ray); the analytic inner
// integral removes the 1/r^2 singularity of the point-to-point formula for
// close and touching patches. Far pairs: the differential kernel averaged
// over jittered strata of both patches, times the visibility of one of
// those pairs: unbiased, and its spread is small at that distance. Rows
// run in parallel, each a function of (seed, i) only.
// Analytic: the receiver integral by a degree-4 symmetric quadrature (6
// points, Dunavant 1985) instead of jittered points, the inner integral by
// Lambert's formula for every pair, visibility by one ray per point. No
// randomness where nothing occludes: the analytic cases come out to 1e-5.
//
// Every method's rows of enclosed receivers are then normalised to 1, and
// rows over 1 elsewhere scaled back to 1.
//
// Hemicube (Cohen & Greenberg 1985; the seed's slides): five faces of a unit
// hemicube around the patch centroid, one ray per pixel finds the nearest
// patch (the z-buffer's item buffer), and each pixel adds its delta form
// factor 1/(pi (x^2+y^2+1)^2) (top) or z/(pi (y^2+z^2+1)^2) (sides) to that
// patch. It aliases small or distant patches and ignores the receiver's
// extent (proximity errors), as the literature says; docs/accuracy.md
// measures both.
FormFactorMatrix compute_form_factors(const PatchSet& patches, const RayCaster& rays,
                                      const FormFactorOptions& options, FormFactorStats* stats,
                                      const ProgressFn& progress = {});

}  // namespace rad
