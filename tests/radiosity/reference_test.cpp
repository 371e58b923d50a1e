#include "radiosity/reference.h"

#include <gtest/gtest.h>

#include <cmath>

#include "mesh/input_error.h"
#include "radiosity/form_factor.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

// |estimate - exact| within 4.5 standard errors (a 1-in-150,000 false alarm
// per channel for a Gaussian), plus a floor for a zero-variance estimate.
void expect_within_error(const ReferenceEstimate& e, Rgb exact) {
  for (int c = 0; c < 3; ++c)
    EXPECT_NEAR(e.radiosity[c], exact[c], 4.5 * e.standard_error[c] + 1e-9 * exact[c])
        << "channel " << c << ", standard error " << e.standard_error[c];
}

TEST(Reference, ClosedFurnaceGivesEOverOneMinusRho) {
  const mesh::Scene cube = test::closed_cube(1.0, {{0.5, 0.3, 0.7}}, {{1, 1, 1}});
  const std::vector<SurfacePoint> points = {
      {{0.5, 0.5, 0.0}, {}, 1}, {{0.0, 0.3, 0.97}, {}, 2}, {{1.0, 0.01, 0.01}, {-1, 0, 0}, 3}};
  const auto estimates = estimate_radiosity(cube, points, {.samples = 8192});
  ASSERT_EQ(estimates.size(), 3u);
  for (const auto& e : estimates) {
    expect_within_error(e, {{2.0, 1 / 0.7, 1 / 0.3}});
    EXPECT_GT(e.standard_error[0], 0.0);
    EXPECT_LT(e.standard_error[2], 0.02 * (1 / 0.3));
  }
}

TEST(Reference, PointUnderASquareEmitterMatchesLambert) {
  // A unit-square emitter (rho = 0) one unit above a large floor (rho = 0.6):
  // at floor points B = rho E F(point -> square), with F by Lambert's formula
  // (form_factor_test checks that one against closed forms).
  mesh::Scene s;
  s.source = "lamp";
  const auto floor = test::add_material(s, {{0.6, 0.6, 0.6}}, {});
  const auto lamp = test::add_material(s, {{0, 0, 0}}, {{10, 5, 2}});
  test::add_polygon(s, {{-5, -5, 0}, {5, -5, 0}, {5, 5, 0}, {-5, 5, 0}}, floor);
  test::add_polygon(s, {{0, 0, 1}, {0, 1, 1}, {1, 1, 1}, {1, 0, 1}}, lamp);
  const std::vector<SurfacePoint> points = {{{0.5, 0.5, 0}, {}, 1}, {{2.0, -1.0, 0}, {}, 2}};
  const auto estimates = estimate_radiosity(s, points, {.samples = 4096});
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Vec3 x = points[k].position;
    const double F =
        point_triangle_form_factor(x, {0, 0, 1}, {Vec3{0, 0, 1}, Vec3{0, 1, 1}, Vec3{1, 1, 1}}) +
        point_triangle_form_factor(x, {0, 0, 1}, {Vec3{0, 0, 1}, Vec3{1, 1, 1}, Vec3{1, 0, 1}});
    expect_within_error(estimates[k], {{0.6 * 10 * F, 0.6 * 5 * F, 0.6 * 2 * F}});
  }
}

TEST(Reference, DeterministicForASeed) {
  const mesh::Scene cube = test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
  const std::vector<SurfacePoint> points = {{{0.5, 0.5, 0.0}, {}, 1}};
  const auto a = estimate_radiosity(cube, points, {.samples = 600, .seed = 7});
  const auto b = estimate_radiosity(cube, points, {.samples = 600, .seed = 7});
  const auto c = estimate_radiosity(cube, points, {.samples = 600, .seed = 8});
  EXPECT_EQ(a[0].radiosity[0], b[0].radiosity[0]);
  EXPECT_NE(a[0].radiosity[0], c[0].radiosity[0]);
}

TEST(Reference, PointsOffEverySurfaceAreErrorsNamingTheLine) {
  test::TempDir dir;
  dir.write("p.txt", "# comment\n0.5 0.5 0\n\n0.5 0.5 0.5  # inside the cube, far from walls\n");
  const auto points = read_points(dir.file("p.txt"));
  ASSERT_EQ(points.size(), 2u);
  EXPECT_EQ(points[1].line, 4);
  try {
    estimate_radiosity(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}), points,
                       {.samples = 4, .points_file = dir.file("p.txt")});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 4) << e.what();
  }
  dir.write("bad.txt", "1 2\n");
  EXPECT_THROW(read_points(dir.file("bad.txt")), InputError);
  dir.write("nan.txt", "1 2 nan\n");
  EXPECT_THROW(read_points(dir.file("nan.txt")), InputError);
}

TEST(Reference, CsvRoundTrip) {
  test::TempDir dir;
  std::vector<ReferenceEstimate> e(2);
  e[1].position = {1, 2, 3};
  e[1].radiosity = {{0.5, 0.25, 0.125}};
  e[1].standard_error = {{0.01, 0.02, 0.03}};
  write_reference_csv(e, dir.file("r.csv"));
  const auto back = read_reference_csv(dir.file("r.csv"));
  ASSERT_EQ(back.size(), 2u);
  EXPECT_DOUBLE_EQ(back[1].radiosity[1], 0.25);
  EXPECT_DOUBLE_EQ(back[1].standard_error[2], 0.03);
}

}  // namespace
}  // namespace rad
