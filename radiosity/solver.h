// Solvers for the radiosity system B = E + R F B (Buss ch. XI; Cohen &
// Wallace ch. 5), all three channels at once.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mesh/geometry.h"
#include "radiosity/form_factor.h"
#include "radiosity/progress.h"

namespace rad {

// Hierarchical is handled by solve_scene (hierarchical.h), not by
// solve_radiosity, which needs the full matrix.
enum class SolverKind { GaussSeidel, BlockGaussSeidel, Jacobi, Southwell, Direct, Hierarchical };
SolverKind parse_solver(const std::string& name);  // throws InputError on unknown names
std::string solver_name(SolverKind kind);

struct SolveOptions {
  SolverKind solver = SolverKind::GaussSeidel;
  // Stop when the relative residual falls below this (see SolveResult).
  double tolerance = 1e-4;
  // Iteration cap: sweeps for Jacobi and Gauss-Seidel, shots / n for Southwell.
  int max_iterations = 100000;
  // Largest system the dense reference solver accepts.
  std::size_t direct_limit = 6000;
  // Block Gauss-Seidel: patches in spatially coherent blocks (Morton order of
  // their centroids, see block_keys), Gauss-Seidel inside a block, Jacobi
  // between blocks, blocks in parallel. Without keys, patch order is used.
  std::vector<std::uint64_t> block_keys;
  std::size_t block_size = 32;
  // Starting radiosity per patch for the iterative solvers (empty: the
  // emission). Any start converges; a good one saves sweeps.
  std::vector<Rgb> initial;
};

struct SolveResult {
  std::vector<Rgb> radiosity;
  // Sweeps (Jacobi, Gauss-Seidel), shots (Southwell), 1 (direct).
  long long iterations = 0;
  // Relative residual: sum_i A_i |E_i + rho_i sum_j F_ij B_j - B_i| over
  // sum_i A_i E_i, summed over channels, i.e. the fraction of the emitted
  // power not yet balanced. The error of B is bounded by residual / (1 - rho_max).
  double residual = 0;
  bool converged = false;
};

// reflectance and emission per patch, areas for the residual's weights.
// Never returns NaN or Inf (throws std::logic_error with the values instead).
SolveResult solve_radiosity(const FormFactorMatrix& form_factors, const std::vector<double>& areas,
                            const std::vector<Rgb>& reflectance, const std::vector<Rgb>& emission,
                            const SolveOptions& options, const ProgressFn& progress = {});

// The ambient step (the ambient term of Cohen, Chen, Wallace & Greenberg
// 1988, used as a one-dimensional coarse-grid correction): where B has the
// residual r = E + K B - B (K = R F), B + c has the residual r - c d with
// d = (I - K) 1, the residual of the constant 1 (d_i = 1 - rho_i sum_j
// F_ij). Returns c per channel minimising sum_i A_i (r_i - c d_i)^2, so the
// step never increases that norm. In an enclosure the error's constant
// mode shrinks only by rho per Jacobi sweep (1 / (1 - rho) sweeps: 10^4 at
// rho = 0.999); this removes it at once.
Rgb ambient_correction(std::span<const double> areas, std::span<const Rgb> residual,
                       std::span<const Rgb> constant_residual);

// The invariant every solver checks before it returns: no NaN or Inf in B
// (throws std::logic_error naming the solver, the patch, the channel and
// the value).
void check_finite(const std::vector<Rgb>& B, const char* solver);
// The same for values above `bound` (a solve that diverged).
void check_bounded(const std::vector<Rgb>& B, double bound, const char* solver);

// The residual as defined in SolveResult, for any radiosity vector.
double relative_residual(const FormFactorMatrix& form_factors, const std::vector<double>& areas,
                         const std::vector<Rgb>& reflectance, const std::vector<Rgb>& emission,
                         const std::vector<Rgb>& radiosity);

}  // namespace rad
