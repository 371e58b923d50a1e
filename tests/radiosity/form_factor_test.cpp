#include "radiosity/form_factor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "parallel/threading.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

constexpr double kPi = std::numbers::pi;

double point_square(Vec3 x, Vec3 n, Vec3 c0, Vec3 c1, Vec3 c2, Vec3 c3) {
  return point_triangle_form_factor(x, n, {c0, c1, c2}) +
         point_triangle_form_factor(x, n, {c0, c2, c3});
}

// Lambert's formula's edge angles without libm: against std::atan2 over
// every quadrant of the upper half-plane and twelve decades of magnitude,
// the axes and the diagonals (where its reductions switch) included.
TEST(PointTriangle, EdgeAngleIsAtan2) {
  double worst = 0;
  auto check = [&](double y, double x) {
    worst = std::max(worst, std::fabs(edge_angle(y, x) - std::atan2(y, x)));
  };
  for (int i = 0; i < 200000; ++i) {
    const double u = (i * 0.6180339887498949) - std::floor(i * 0.6180339887498949);
    const double v = (i * 0.7548776662466927) - std::floor(i * 0.7548776662466927);
    const double r = std::pow(10.0, 12 * v - 6), t = kPi * u;
    check(r * std::sin(t), r * std::cos(t));
  }
  for (double r : {1e-9, 1.0, 1e9})
    for (double t : {0.0, kPi / 12, kPi / 4, kPi / 2, 3 * kPi / 4, 11 * kPi / 12, kPi})
      check(std::max(0.0, r * std::sin(t)), r * std::cos(t));
  check(0, 0);
  std::printf("[ measured ] edge angle: worst %.2e rad off atan2\n", worst);
  EXPECT_LT(worst, 1e-13);
}

TEST(PointTriangle, MatchesTheClosedFormForAParallelSquare) {
  // Square of side 2 centred 1 above the point, facing down.
  const double f =
      point_square({0, 0, 0}, {0, 0, 1}, {-1, -1, 1}, {-1, 1, 1}, {1, 1, 1}, {1, -1, 1});
  EXPECT_NEAR(f, 4 * test::point_to_corner_rectangle(1, 1), 1e-12);
  // Off-centre: the rectangle [0, 2] x [0, 3] with its corner above.
  const double g = point_square({0, 0, 0}, {0, 0, 1}, {0, 0, 1}, {0, 3, 1}, {2, 3, 1}, {2, 0, 1});
  EXPECT_NEAR(g, test::point_to_corner_rectangle(2, 3), 1e-12);
}

TEST(PointTriangle, MatchesTheDiskFormulaForAFinePolygon) {
  // Regular 2000-gon of radius R at height h approximates a disk:
  // F = R^2 / (R^2 + h^2). The polygon's area deficit is ~ (2 pi / N)^2 / 6.
  const int N = 2000;
  const double R = 1.0, h = 1.0;
  double f = 0;
  for (int k = 0; k < N; ++k) {
    const double a0 = 2 * kPi * k / N, a1 = 2 * kPi * (k + 1) / N;
    f += point_triangle_form_factor({0, 0, 0}, {0, 0, 1},
                                    {Vec3{0, 0, h}, Vec3{R * std::cos(a1), R * std::sin(a1), h},
                                     Vec3{R * std::cos(a0), R * std::sin(a0), h}});
  }
  EXPECT_NEAR(f, R * R / (R * R + h * h), 1e-5);
}

TEST(PointTriangle, ZeroWhenBehindOrFacingAway) {
  const std::array<Vec3, 3> t = {Vec3{-1, -1, 1}, Vec3{-1, 1, 1}, Vec3{1, 1, 1}};  // faces -z
  EXPECT_GT(point_triangle_form_factor({0, 0, 0}, {0, 0, 1}, t), 0);
  EXPECT_EQ(point_triangle_form_factor({0, 0, 0}, {0, 0, -1}, t), 0);  // receiver faces away
  EXPECT_EQ(point_triangle_form_factor({0, 0, 2}, {0, 0, -1}, t), 0);  // behind the triangle
  // Coplanar: zero.
  EXPECT_EQ(point_triangle_form_factor({5, 5, 1}, {0, 0, -1}, t), 0);
}

TEST(PointTriangle, ClipsToTheHemisphere) {
  // A vertical square straddling the receiver's tangent plane: only the part
  // above the plane counts, so it must equal its own top half.
  const double full =
      point_square({0, 0, 0}, {0, 0, 1}, {-0.5, 1, -1}, {0.5, 1, -1}, {0.5, 1, 1}, {-0.5, 1, 1});
  const double half =
      point_square({0, 0, 0}, {0, 0, 1}, {-0.5, 1, 0}, {0.5, 1, 0}, {0.5, 1, 1}, {-0.5, 1, 1});
  EXPECT_GT(half, 0);
  EXPECT_NEAR(full, half, 1e-12);
}

// The estimator's randomness is the placement of the outer sample points; the
// tolerance is derived from the spread over independent seeds (4 standard
// errors of the mean), on top of the fixed 1% bound.
void expect_surface_factor(const mesh::Scene& scene, double max_edge, double analytic) {
  const int seeds = 6;
  std::vector<double> estimates;
  for (int s = 1; s <= seeds; ++s) {
    const test::Solved solved = test::form_factors_of(
        scene, max_edge, {.samples = 4, .seed = static_cast<std::uint64_t>(s)});
    estimates.push_back(test::surface_form_factor(solved, 0, 1));
  }
  double mean = 0, var = 0;
  for (double e : estimates) mean += e / seeds;
  for (double e : estimates) var += (e - mean) * (e - mean) / (seeds - 1);
  const double standard_error = std::sqrt(var / seeds);
  std::printf(
      "[ measured ] seed 1: %.6f, mean of %d seeds: %.6f +- %.6f, analytic %.5f, error of seed 1: "
      "%.2e\n",
      estimates[0], seeds, mean, standard_error, analytic,
      std::fabs(estimates[0] - analytic) / analytic);
  EXPECT_NEAR(estimates[0], analytic, 0.01 * analytic);
  // The 1e-3 target, on the estimator (mean of the seeds): measured
  // 5e-5 (parallel) and 7e-4 (perpendicular).
  EXPECT_NEAR(mean, analytic, 1e-3 * analytic);
  EXPECT_NEAR(mean, analytic, 4 * standard_error + 2e-4 * analytic)
      << "standard error " << standard_error;
}

TEST(FormFactors, ParallelUnitSquaresOneApart) {
  expect_surface_factor(test::parallel_squares(1.0), 0.15, 0.19982);
}

TEST(FormFactors, PerpendicularUnitSquaresWithCommonEdge) {
  expect_surface_factor(test::perpendicular_squares(), 0.15, 0.20004);
}

// With the analytic method nothing is random where nothing occludes.
TEST(FormFactors, AnalyticMethodReachesOneInTenThousandOrBetter) {
  const FormFactorOptions analytic{.method = FormFactorMethod::Analytic};
  const double parallel = test::surface_form_factor(
      test::form_factors_of(test::parallel_squares(1.0), 0.25, analytic), 0, 1);
  const double perpendicular = test::surface_form_factor(
      test::form_factors_of(test::perpendicular_squares(), 0.1, analytic), 0, 1);
  std::printf(
      "[ measured ] analytic: parallel %.7f (error %.2e), perpendicular %.7f (error %.2e)\n",
      parallel, std::fabs(parallel - 0.199825) / 0.199825, perpendicular,
      std::fabs(perpendicular - 0.200044) / 0.200044);
  // Reference values to 6 digits: Howell's catalogue, C-11 and C-14.
  EXPECT_NEAR(parallel, 0.199825, 1e-5 * 0.199825);
  EXPECT_NEAR(perpendicular, 0.200044, 1e-5 * 0.200044);
}

// Coaxial unit disks one apart: F = (X - sqrt(X^2 - 4)) / 2 with X = 3,
// 0.381966. The disks are 256-gons, whose area falls short of the disk's by
// 1e-4, which bounds how close any method can come here.
// Polygon-to-polygon form factor by Stokes' theorem (Sparrow 1963; Cohen &
// Wallace eq. 4.13): F_12 = 1 / (2 pi A_1) * contour integrals of
// ln r dx1 . dx2 over both outlines, here by 8-point Gauss-Legendre per
// edge. Independent of any area quadrature; fine for separated polygons
// (ln r is smooth there). Sign: the contours as given; callers take |F|.
double contour_form_factor(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  static const double x[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                              -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                              0.7966664774136267,  0.9602898564975363};
  static const double w[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                              0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                              0.2223810344533745, 0.1012285362903763};
  double sum = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Vec3 a0 = a[i], a1 = a[(i + 1) % a.size()], da = a1 - a0;
    for (std::size_t j = 0; j < b.size(); ++j) {
      const Vec3 b0 = b[j], b1 = b[(j + 1) % b.size()], db = b1 - b0;
      double edge = 0;
      for (int p = 0; p < 8; ++p)
        for (int q = 0; q < 8; ++q) {
          const Vec3 pa = a0 + da * (0.5 * (x[p] + 1)), pb = b0 + db * (0.5 * (x[q] + 1));
          edge += w[p] * w[q] * std::log(length(pa - pb));
        }
      sum += 0.25 * edge * dot(da, db);
    }
  }
  double area = 0;  // of polygon a (planar, any orientation)
  Vec3 n{};
  for (std::size_t i = 0; i < a.size(); ++i) n += cross(a[i], a[(i + 1) % a.size()]);
  area = 0.5 * length(n);
  return std::fabs(sum / (2 * kPi * area));
}

TEST(FormFactors, ContourReferenceMatchesTheClosedForms) {
  const std::vector<Vec3> bottom = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  const std::vector<Vec3> top = {{0, 0, 1}, {0, 1, 1}, {1, 1, 1}, {1, 0, 1}};
  EXPECT_NEAR(contour_form_factor(bottom, top), 0.199825, 2e-6);
  std::vector<Vec3> disk_a, disk_b;
  for (int k = 0; k < 1024; ++k) {
    const double t = 2 * kPi * k / 1024;
    disk_a.push_back({std::cos(t), std::sin(t), 0});
    disk_b.push_back({std::cos(-t), std::sin(-t), 1});
  }
  // A 1024-gon's area is short of the disk's by 6.3e-6.
  EXPECT_NEAR(contour_form_factor(disk_a, disk_b), (3 - std::sqrt(5.0)) / 2, 1e-5);
}

TEST(FormFactors, CoaxialDisks) {
  mesh::Scene s;
  s.source = "disks";
  const auto m = test::add_material(s, {{0.5, 0.5, 0.5}}, {});
  std::vector<Vec3> bottom, top;
  for (int k = 0; k < 256; ++k) {
    const double a = 2 * kPi * k / 256;
    bottom.push_back({std::cos(a), std::sin(a), 0});
    top.push_back({std::cos(-a), std::sin(-a), 1});
  }
  test::add_polygon(s, bottom, m, "bottom");
  test::add_polygon(s, top, m, "top");
  const double exact = (3 - std::sqrt(5.0)) / 2;
  // The 256-gons the mesh represents, whose area falls short of the disks'
  // by 1e-4: their own factor, by contour integration.
  const double polygons = contour_form_factor(bottom, top);
  const double analytic = test::surface_form_factor(
      test::form_factors_of(s, 0.25, {.method = FormFactorMethod::Analytic}), 0, 1);
  const double sampled = test::surface_form_factor(test::form_factors_of(s, 0.25), 0, 1);
  std::printf(
      "[ measured ] disks: analytic %.7f (error %.1e against the 256-gons' %.7f), raytrace %.6f "
      "(error %.1e against the disks' %.6f)\n",
      analytic, std::fabs(analytic - polygons) / polygons, polygons, sampled,
      std::fabs(sampled - exact) / exact, exact);
  EXPECT_NEAR(analytic, polygons, 1e-5 * polygons);
  EXPECT_NEAR(analytic, exact, 1e-4 * exact);
  EXPECT_NEAR(sampled, exact, 1e-3 * exact);
}

TEST(FormFactors, HemicubeIsCloseButAliases) {
  const FormFactorOptions hemicube{.method = FormFactorMethod::Hemicube,
                                   .hemicube_resolution = 128,
                                   .normalize_enclosed = false};
  const test::Solved cube =
      test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {}), 0.25, hemicube);
  double worst = 0;
  for (std::size_t i = 0; i < cube.patches.size(); ++i)
    worst = std::max(worst, std::fabs(cube.F.row_sum(i) - 1));
  const double parallel = test::surface_form_factor(
      test::form_factors_of(test::parallel_squares(1.0), 0.2, hemicube), 0, 1);
  std::printf(
      "[ measured ] hemicube 128: worst row-sum error %.2e, parallel squares %.5f (error %.2e)\n",
      worst, parallel, std::fabs(parallel - 0.19982) / 0.19982);
  EXPECT_LT(worst, 0.01);  // the delta form factors sum to 1 up to pixelisation
  EXPECT_NEAR(parallel, 0.19982, 0.02 * 0.19982);
}

TEST(FormFactors, ReciprocityWithinSamplingError) {
  const test::Solved s = test::form_factors_of(test::perpendicular_squares(), 0.2);
  // Surface level: A_a F_ab = A_b F_ba (unit areas).
  EXPECT_NEAR(test::surface_form_factor(s, 0, 1), test::surface_form_factor(s, 1, 0), 0.005);
  // Entry level: A_i F_ij vs A_j F_ji, relative differences centred on zero.
  double sum_diff = 0, sum = 0;
  for (std::size_t i = 0; i < s.patches.size(); ++i)
    for (std::size_t e = s.F.row_start[i]; e < s.F.row_start[i + 1]; ++e) {
      const std::size_t j = s.F.column[e];
      double fji = 0;
      for (std::size_t q = s.F.row_start[j]; q < s.F.row_start[j + 1]; ++q)
        if (s.F.column[q] == i) fji = s.F.value[q];
      sum_diff += s.patches.areas[i] * s.F.value[e] - s.patches.areas[j] * fji;
      sum += s.patches.areas[i] * s.F.value[e];
    }
  EXPECT_LT(std::fabs(sum_diff) / sum, 0.005);
}

TEST(FormFactors, ClosedCubeRowsSumToOne) {
  // As estimated: within 1% (the far pairs' sampling noise).
  const test::Solved s = test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {}), 0.25,
                                               {.normalize_enclosed = false});
  for (std::size_t i = 0; i < s.patches.size(); ++i) EXPECT_NEAR(s.F.row_sum(i), 1.0, 0.01) << i;
  EXPECT_EQ(s.stats.enclosed_rows, 0u);
  // Every receiver enclosed (coverage.h), so normalised to 1 (to the
  // float entries' rounding), and the deviation before is reported.
  const test::Solved n = test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {}), 0.25);
  EXPECT_EQ(n.stats.enclosed_rows, n.patches.size());
  EXPECT_GT(n.stats.enclosed_deviation, 1e-5);
  EXPECT_LT(n.stats.enclosed_deviation, 0.01);
  for (std::size_t i = 0; i < n.patches.size(); ++i) EXPECT_NEAR(n.F.row_sum(i), 1.0, 1e-6) << i;
  // No patch sees itself or its own (coplanar) face.
  for (std::size_t i = 0; i < s.patches.size(); ++i)
    for (std::size_t e = s.F.row_start[i]; e < s.F.row_start[i + 1]; ++e)
      EXPECT_NE(s.patches.surface[s.F.column[e]], s.patches.surface[i]);
}

TEST(FormFactors, OccluderBlocksTransfer) {
  // A blocker between the parallel squares, larger than both: F drops to 0.
  mesh::Scene scene = test::parallel_squares(1.0);
  test::add_polygon(scene, {{-1, -1, 0.5}, {2, -1, 0.5}, {2, 2, 0.5}, {-1, 2, 0.5}}, 0, "blocker");
  const test::Solved s = test::form_factors_of(scene, 0.25);
  EXPECT_EQ(test::surface_form_factor(s, 0, 1), 0.0);
}

TEST(FormFactors, RowsDoNotDependOnThreadCount) {
  const mesh::Scene scene = test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {});
  FormFactorMatrix reference;
  {
    parallel::ThreadLimit one(1);
    reference = test::form_factors_of(scene, 0.3).F;
  }
  for (int threads : {2, 4}) {
    parallel::ThreadLimit limit(threads);
    const FormFactorMatrix F = test::form_factors_of(scene, 0.3).F;
    EXPECT_EQ(F.row_start, reference.row_start);
    EXPECT_EQ(F.column, reference.column);
    EXPECT_EQ(F.value, reference.value);
  }
}

}  // namespace
}  // namespace rad
