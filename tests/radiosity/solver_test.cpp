#include "radiosity/solver.h"

#include <gtest/gtest.h>

#include <cmath>

#include "mesh/cornell.h"
#include "parallel/threading.h"
#include "radiosity/patch_set.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

// Largest |a - b| / b over patches and channels (b floored at 1e-3).
double worst_relative_difference(const std::vector<Rgb>& a, const std::vector<Rgb>& b) {
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, std::fabs(a[i][k] - b[i][k]) / std::max(b[i][k], 1e-3));
  return worst;
}

class Furnace : public ::testing::TestWithParam<SolverKind> {};

// Closed furnace (pbrt / Nori style): every surface emits E = 1 and reflects
// rho = 0.5 inside a closed cube, so B = E / (1 - rho) = 2 everywhere.
TEST_P(Furnace, ClosedCubeGivesEOverOneMinusRho) {
  const test::Solved s =
      test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}), 0.3);
  const SolveResult r =
      solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
                      {.solver = GetParam(), .tolerance = 1e-8});
  EXPECT_TRUE(r.converged);
  for (const Rgb& b : r.radiosity)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(b[k], 2.0, 0.01) << solver_name(GetParam());
}
INSTANTIATE_TEST_SUITE_P(AllSolvers, Furnace,
                         ::testing::Values(SolverKind::GaussSeidel, SolverKind::Jacobi,
                                           SolverKind::Southwell, SolverKind::Direct),
                         [](const auto& info) {
                           std::string n = solver_name(info.param);
                           n.erase(std::remove(n.begin(), n.end(), '-'), n.end());
                           return n;
                         });

TEST(Solvers, AgreeWithTheDirectSolveOnACornellBox) {
  const test::Solved s = test::form_factors_of(mesh::cornell_box(), 120);
  ASSERT_LT(s.patches.size(), 2000u);
  const SolveResult direct = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                             s.patches.emission, {.solver = SolverKind::Direct});
  for (SolverKind kind : {SolverKind::GaussSeidel, SolverKind::Jacobi, SolverKind::Southwell}) {
    const SolveResult r = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                          s.patches.emission, {.solver = kind, .tolerance = 1e-9});
    EXPECT_TRUE(r.converged) << solver_name(kind);
    EXPECT_LT(r.residual, 1e-9);
    EXPECT_LT(worst_relative_difference(r.radiosity, direct.radiosity), 1e-4) << solver_name(kind);
  }
}

// A warm start (the adaptive loop's carried-over solution) must reach the
// same answer as the dense solve, and a good one in fewer sweeps.
TEST(Solvers, WarmStartReachesTheDirectSolution) {
  const test::Solved s = test::form_factors_of(mesh::cornell_box(), 120);
  const SolveResult direct = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                             s.patches.emission, {.solver = SolverKind::Direct});
  std::vector<Rgb> rough = direct.radiosity;
  for (std::size_t i = 0; i < rough.size(); ++i) rough[i] = rough[i] * (i % 2 ? 0.7 : 1.4);
  for (SolverKind kind : {SolverKind::GaussSeidel, SolverKind::Jacobi, SolverKind::Southwell,
                          SolverKind::BlockGaussSeidel}) {
    const SolveOptions cold{.solver = kind, .tolerance = 1e-9};
    SolveOptions warm = cold;
    warm.initial = rough;
    const SolveResult r =
        solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission, warm);
    EXPECT_TRUE(r.converged) << solver_name(kind);
    EXPECT_LT(worst_relative_difference(r.radiosity, direct.radiosity), 1e-4) << solver_name(kind);
    if (kind == SolverKind::Southwell) continue;  // counts shots, not sweeps
    warm.initial = direct.radiosity;
    const SolveResult from_answer =
        solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission, warm);
    const SolveResult from_emission =
        solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission, cold);
    EXPECT_LT(from_answer.iterations, from_emission.iterations) << solver_name(kind);
  }
}

TEST(Solvers, GaussSeidelNeedsFewerSweepsThanJacobi) {
  const test::Solved s = test::form_factors_of(mesh::cornell_box(), 150);
  const auto run = [&](SolverKind kind) {
    return solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
                           {.solver = kind, .tolerance = 1e-6})
        .iterations;
  };
  EXPECT_LT(run(SolverKind::GaussSeidel), run(SolverKind::Jacobi));
}

TEST(Solvers, ResidualIsTheUnbalancedPowerFraction) {
  const test::Solved s =
      test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}), 0.5);
  // B = E leaves rho F E = 0.5 unbalanced per unit emitted (rows sum to 1).
  EXPECT_NEAR(relative_residual(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
                                s.patches.emission),
              0.5, 0.005);
}

TEST(Solvers, RefuseReflectanceOfOne) {
  test::Solved s =
      test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {{1, 1, 1}}), 0.5);
  s.patches.reflectance[0][1] = 1.0;
  EXPECT_THROW(solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission, {}),
               std::logic_error);
}

TEST(Solvers, NoEmitterSolvesToZero) {
  const test::Solved s = test::form_factors_of(test::closed_cube(1.0, {{0.5, 0.5, 0.5}}, {}), 0.5);
  for (SolverKind kind :
       {SolverKind::GaussSeidel, SolverKind::Jacobi, SolverKind::Southwell, SolverKind::Direct}) {
    const SolveResult r = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                          s.patches.emission, {.solver = kind});
    EXPECT_TRUE(r.converged);
    for (const Rgb& b : r.radiosity) EXPECT_EQ(b.max(), 0.0);
  }
}

TEST(Solvers, UnknownNameIsAnInputError) {
  EXPECT_ANY_THROW(parse_solver("conjugate"));
}

}  // namespace
}  // namespace rad

namespace rad {
namespace {

TEST(BlockGaussSeidel, AgreesWithSerialGaussSeidelAndDirect) {
  const test::Solved s = test::form_factors_of(mesh::cornell_box(), 110);
  const auto keys = spatial_keys(s.patches);
  const SolveResult direct = solve_radiosity(s.F, s.patches.areas, s.patches.reflectance,
                                             s.patches.emission, {.solver = SolverKind::Direct});
  const SolveResult serial =
      solve_radiosity(s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
                      {.solver = SolverKind::GaussSeidel, .tolerance = 1e-9});
  for (int repeat = 0; repeat < 3; ++repeat) {
    for (int threads : {1, 2, 8}) {
      parallel::ThreadLimit limit(threads);
      const SolveResult blocked = solve_radiosity(
          s.F, s.patches.areas, s.patches.reflectance, s.patches.emission,
          {.solver = SolverKind::BlockGaussSeidel, .tolerance = 1e-9, .block_keys = keys});
      EXPECT_TRUE(blocked.converged);
      // Converges in no more than ~1.5x the serial sweeps.
      EXPECT_LE(blocked.iterations, (serial.iterations * 3 + 1) / 2);
      for (std::size_t i = 0; i < direct.radiosity.size(); ++i)
        for (int k = 0; k < 3; ++k)
          EXPECT_NEAR(blocked.radiosity[i][k], direct.radiosity[i][k],
                      1e-4 * std::max(direct.radiosity[i][k], 1e-3));
    }
  }
}

}  // namespace
}  // namespace rad
