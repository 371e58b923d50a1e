#include "radiosity/solver.h"

#include <Eigen/Dense>

#include <cmath>
#include <stdexcept>

#include "mesh/input_error.h"
#include "parallel/block_partition.h"
#include "parallel/threading.h"

namespace rad {

SolverKind parse_solver(const std::string& name) {
  if (name == "gauss-seidel") return SolverKind::GaussSeidel;
  if (name == "block-gauss-seidel") return SolverKind::BlockGaussSeidel;
  if (name == "jacobi") return SolverKind::Jacobi;
  if (name == "southwell") return SolverKind::Southwell;
  if (name == "direct") return SolverKind::Direct;
  if (name == "hierarchical") return SolverKind::Hierarchical;
  throw InputError(
      "--solver",
      "unknown solver '" + name +
          "' (gauss-seidel, block-gauss-seidel, jacobi, southwell, direct, hierarchical)");
}

std::string solver_name(SolverKind kind) {
  switch (kind) {
    case SolverKind::GaussSeidel:
      return "gauss-seidel";
    case SolverKind::BlockGaussSeidel:
      return "block-gauss-seidel";
    case SolverKind::Jacobi:
      return "jacobi";
    case SolverKind::Southwell:
      return "southwell";
    case SolverKind::Direct:
      return "direct";
    case SolverKind::Hierarchical:
      return "hierarchical";
  }
  return "?";
}

namespace {

struct System {
  const FormFactorMatrix& F;
  const std::vector<double>& A;
  const std::vector<Rgb>& rho;
  const std::vector<Rgb>& E;
  double emitted_power = 0;  // sum_i A_i E_i over channels

  // Per patch: K 1 = rho_i sum_j F_ij, what a constant 1 gathers, and
  // d = 1 - K 1, its residual (ambient_correction).
  std::vector<Rgb> gathered_one, constant_residual;

  System(const FormFactorMatrix& F_, const std::vector<double>& A_, const std::vector<Rgb>& rho_,
         const std::vector<Rgb>& E_)
      : F(F_), A(A_), rho(rho_), E(E_), gathered_one(A_.size()), constant_residual(A_.size()) {
    for (std::size_t i = 0; i < A.size(); ++i) {
      emitted_power += A[i] * E[i].sum();
      const double row = F.row_sum(i);
      for (int k = 0; k < 3; ++k) {
        gathered_one[i][k] = rho[i][k] * row;
        constant_residual[i][k] = 1 - gathered_one[i][k];
      }
    }
  }

  // E + K B - B per patch, in parallel.
  std::vector<Rgb> residuals(const std::vector<Rgb>& B) const {
    std::vector<Rgb> r(B.size());
    parallel::for_each_index(B.size(), 256, [&](std::size_t i) {
      const Rgb u = update(i, B);
      for (int k = 0; k < 3; ++k) r[i][k] = u[k] - B[i][k];
    });
    return r;
  }

  // B + c for the ambient c of its residual r; returns the relative
  // residual of the result, r - c d (exact: no further gather).
  double ambient_step(std::vector<Rgb>& B, std::vector<Rgb>& r) const {
    const Rgb c = ambient_correction(A, r, constant_residual);
    double unbalanced = 0;
    for (std::size_t i = 0; i < B.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        B[i][k] += c[k];
        r[i][k] -= c[k] * constant_residual[i][k];
      }
      unbalanced += power_difference(i, r[i], Rgb{});
    }
    return emitted_power > 0 ? unbalanced / emitted_power : 0.0;
  }

  // Power of the difference between two radiosities of patch i (all
  // channels): the unit of every residual and change below.
  double power_difference(std::size_t i, const Rgb& a, const Rgb& b) const {
    return A[i] * (std::fabs(a[0] - b[0]) + std::fabs(a[1] - b[1]) + std::fabs(a[2] - b[2]));
  }

  Rgb gather(std::size_t i, const std::vector<Rgb>& B) const {
    Rgb g;
    for (std::size_t e = F.row_start[i]; e < F.row_start[i + 1]; ++e) {
      const Rgb& b = B[F.column[e]];
      const double f = F.value[e];
      g[0] += f * b[0];
      g[1] += f * b[1];
      g[2] += f * b[2];
    }
    return g;
  }
  Rgb update(std::size_t i, const std::vector<Rgb>& B) const {
    const Rgb g = gather(i, B);
    return {{E[i][0] + rho[i][0] * g[0], E[i][1] + rho[i][1] * g[1], E[i][2] + rho[i][2] * g[2]}};
  }
  double residual(const std::vector<Rgb>& B) const {
    if (emitted_power <= 0) return 0.0;
    const double unbalanced = parallel::ordered_sum(
        B.size(), 256, [&](std::size_t i) { return power_difference(i, update(i, B), B[i]); });
    return unbalanced / emitted_power;
  }
};

// The iterations start from the caller's guess (a warm start, for example
// the previous adaptive pass carried over) or from the emission, the first
// term of the Neumann series.
std::vector<Rgb> initial_guess(const System& s, const SolveOptions& o) {
  return o.initial.size() == s.E.size() ? o.initial : s.E;
}

// After a Gauss-Seidel sweep: the true residual (a parallel gather, about
// a sweep's cost on two cores), the ambient step, and the test on the
// corrected residual. Returns true when converged. (The sweep's change
// alone was the cheaper proxy before the ambient step; without the step,
// the furnace at rho = 0.999 took 4,951 sweeps, with it 3.)
bool converged_after_ambient_step(const System& s, const SolveOptions& o, SolveResult& r) {
  std::vector<Rgb> residual = s.residuals(r.radiosity);
  r.residual = s.ambient_step(r.radiosity, residual);
  r.converged = r.residual < o.tolerance;
  return r.converged;
}

SolveResult gauss_seidel(const System& s, const SolveOptions& o) {
  const std::size_t n = s.A.size();
  SolveResult r;
  r.radiosity = initial_guess(s, o);
  std::vector<Rgb>& B = r.radiosity;
  while (r.iterations < o.max_iterations) {
    for (std::size_t i = 0; i < n; ++i) B[i] = s.update(i, B);
    ++r.iterations;
    if (converged_after_ambient_step(s, o, r)) return r;
  }
  r.residual = s.residual(B);
  return r;
}

// Block Gauss-Seidel, transposed from the textbook layout: the blocks are
// swept in order (Gauss-Seidel between blocks) and the rows of one block are
// updated in parallel from the values at the block's start (Jacobi inside a
// block). A block holds spatially adjacent patches (Morton order), mostly
// coplanar ones that do not see each other (F = 0), so the lag inside a block
// costs little: on the Cornell box, blocks of 32 need 1.15x the sweeps of
// serial Gauss-Seidel, where Jacobi between blocks needed 1.3-1.6x
// (docs/performance.md).
// Each row is written by one task from values fixed before the block, so the
// result does not depend on the thread count.
SolveResult block_gauss_seidel(const System& s, const SolveOptions& o) {
  const std::size_t n = s.A.size();
  std::vector<std::uint64_t> keys = o.block_keys;
  if (keys.size() != n) {
    keys.resize(n);
    for (std::size_t i = 0; i < n; ++i) keys[i] = i;
  }
  const parallel::BlockPartition blocks(keys, o.block_size);
  SolveResult r;
  r.radiosity = initial_guess(s, o);
  std::vector<Rgb>& B = r.radiosity;
  std::vector<Rgb> updated(o.block_size);
  while (r.iterations < o.max_iterations) {
    for (std::size_t b = 0; b < blocks.block_count(); ++b) {
      const std::uint32_t* rows = blocks.block_begin(b);
      const std::size_t count = static_cast<std::size_t>(blocks.block_end(b) - rows);
      parallel::for_each_index(count, 8, [&](std::size_t k) { updated[k] = s.update(rows[k], B); });
      for (std::size_t k = 0; k < count; ++k) B[rows[k]] = updated[k];
    }
    ++r.iterations;
    if (converged_after_ambient_step(s, o, r)) return r;
  }
  r.residual = s.residual(B);
  return r;
}

SolveResult jacobi(const System& s, const SolveOptions& o) {
  const std::size_t n = s.A.size();
  SolveResult r;
  r.radiosity = initial_guess(s, o);
  std::vector<Rgb> next(n);
  std::vector<Rgb> residual(n);
  while (r.iterations < o.max_iterations) {
    parallel::for_each_index(n, 256, [&](std::size_t i) { next[i] = s.update(i, r.radiosity); });
    // next - B is exactly the residual of B. The ambient step moves B by c,
    // which moves next = E + K B by c K 1: no further gather.
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) residual[i][k] = next[i][k] - r.radiosity[i][k];
    std::vector<Rgb>& B = r.radiosity;
    B.swap(next);
    const Rgb c = ambient_correction(s.A, residual, s.constant_residual);
    double unbalanced = 0;
    for (std::size_t i = 0; i < n; ++i) {
      unbalanced += s.power_difference(i, residual[i], Rgb{});
      for (int k = 0; k < 3; ++k) B[i][k] += c[k] * s.gathered_one[i][k];
    }
    ++r.iterations;
    if (s.emitted_power <= 0 || unbalanced / s.emitted_power < o.tolerance) break;
  }
  r.residual = s.residual(r.radiosity);
  r.converged = r.residual < o.tolerance;
  return r;
}

// Southwell / progressive refinement (Cohen et al. 1988): shoot the patch
// with the most unshot power A_j |dB_j|; with the transposed matrix,
// B_i += rho_i F_ij dB_j for every i that sees j. The residual is R F times
// the unshot radiosity, so with rows summing to at most 1 the unshot power
// bounds the residual's: the stopping test is safe.
SolveResult southwell(const System& s, const SolveOptions& o) {
  const std::size_t n = s.A.size();
  const FormFactorMatrix columns = s.F.transposed();
  SolveResult r;
  // Invariant: residual(B) = R F unshot. From the emission, B = unshot = E.
  // From a warm start B0 with residual r0 = E + R F B0 - B0: B = B0 + r0 and
  // unshot = r0 (signed), since then E + R F B - B = R F r0.
  r.radiosity = s.E;
  std::vector<Rgb> unshot = s.E;
  if (o.initial.size() == n) {
    for (std::size_t i = 0; i < n; ++i) {
      const Rgb u = s.update(i, o.initial);
      for (int k = 0; k < 3; ++k) unshot[i][k] = u[k] - o.initial[i][k];
      r.radiosity[i] = u;
    }
  }
  const long long max_shots = static_cast<long long>(o.max_iterations) *
                              static_cast<long long>(std::max<std::size_t>(n, 1));
  auto power = [&](std::size_t i) { return s.power_difference(i, unshot[i], Rgb{}); };
  std::vector<double> patch_power(n);
  double unshot_power = 0;
  for (std::size_t i = 0; i < n; ++i) unshot_power += patch_power[i] = power(i);
  while (s.emitted_power > 0 && unshot_power / s.emitted_power >= o.tolerance &&
         r.iterations < max_shots) {
    const std::size_t j = static_cast<std::size_t>(
        std::max_element(patch_power.begin(), patch_power.end()) - patch_power.begin());
    const Rgb shot = unshot[j];
    unshot[j] = {};
    patch_power[j] = 0;
    for (std::size_t e = columns.row_start[j]; e < columns.row_start[j + 1]; ++e) {
      const std::size_t i = columns.column[e];
      const double f = columns.value[e];
      for (int k = 0; k < 3; ++k) {
        const double d = s.rho[i][k] * f * shot[k];
        r.radiosity[i][k] += d;
        unshot[i][k] += d;
      }
      patch_power[i] = power(i);
    }
    ++r.iterations;
    // Every n shots, the ambient step on the unshot radiosity: B + c K 1
    // has the residual R F (unshot - c d), so the invariant holds with the
    // unshot radiosity less c d.
    if (r.iterations % static_cast<long long>(n) == 0) {
      const Rgb c = ambient_correction(s.A, unshot, s.constant_residual);
      for (std::size_t i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) {
          r.radiosity[i][k] += c[k] * s.gathered_one[i][k];
          unshot[i][k] -= c[k] * s.constant_residual[i][k];
        }
        patch_power[i] = power(i);
      }
    }
    // Re-summed, not updated incrementally: no drift; the O(n) is the same
    // as the search for the next shooter.
    unshot_power = 0;
    for (double p : patch_power) unshot_power += p;
  }
  r.residual = s.residual(r.radiosity);
  r.converged = r.residual < o.tolerance;
  return r;
}

// Dense LU of (I - R F) per channel, for small reference systems only.
SolveResult direct(const System& s, const SolveOptions& o) {
  const std::size_t n = s.A.size();
  if (n > o.direct_limit)
    throw InputError("--solver", "the direct solver is a dense reference for at most " +
                                     std::to_string(o.direct_limit) + " patches; this mesh has " +
                                     std::to_string(n));
  SolveResult r;
  r.radiosity.resize(n);
  for (int k = 0; k < 3; ++k) {
    Eigen::MatrixXd M =
        Eigen::MatrixXd::Identity(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
    Eigen::VectorXd e(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      e[static_cast<Eigen::Index>(i)] = s.E[i][k];
      for (std::size_t q = s.F.row_start[i]; q < s.F.row_start[i + 1]; ++q)
        M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(s.F.column[q])) -=
            s.rho[i][k] * s.F.value[q];
    }
    const Eigen::VectorXd b = M.partialPivLu().solve(e);
    for (std::size_t i = 0; i < n; ++i) r.radiosity[i][k] = b[static_cast<Eigen::Index>(i)];
  }
  r.iterations = 1;
  r.residual = s.residual(r.radiosity);
  r.converged = true;
  return r;
}

}  // namespace

Rgb ambient_correction(std::span<const double> areas, std::span<const Rgb> residual,
                       std::span<const Rgb> constant_residual) {
  // The three channels in one pass, by fixed chunks of patches in
  // parallel whose partial sums are added in chunk order: the same sums on
  // any thread count (up to 4,096 patches, one chunk: the serial loop's).
  // On one thread, office3.mgf's 0.1 M leaves took 0.09 s of its sweeps'
  // serial time (issue 17).
  constexpr std::size_t kGrain = 4096;
  const std::vector<std::array<double, 6>> partial = parallel::per_chunk<std::array<double, 6>>(
      areas.size(), kGrain, [&](std::size_t begin, std::size_t end) {
        std::array<double, 6> sums{};
        for (std::size_t i = begin; i < end; ++i)
          for (int k = 0; k < 3; ++k) {
            sums[k] += areas[i] * residual[i][k] * constant_residual[i][k];
            sums[3 + k] += areas[i] * constant_residual[i][k] * constant_residual[i][k];
          }
        return sums;
      });
  std::array<double, 3> rd{}, dd{};
  for (const std::array<double, 6>& sums : partial)
    for (int k = 0; k < 3; ++k) rd[k] += sums[k], dd[k] += sums[3 + k];
  Rgb c;
  for (int k = 0; k < 3; ++k) c[k] = dd[k] > 0 ? rd[k] / dd[k] : 0.0;
  return c;
}

void check_finite(const std::vector<Rgb>& B, const char* solver) {
  for (std::size_t i = 0; i < B.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(B[i][k]))
        throw std::logic_error(std::string(solver) + ": radiosity of patch " + std::to_string(i) +
                               " channel " + std::to_string(k) + " is " + std::to_string(B[i][k]));
}

void check_bounded(const std::vector<Rgb>& B, double bound, const char* solver) {
  for (std::size_t i = 0; i < B.size(); ++i)
    if (B[i].max() > bound)
      throw std::logic_error(std::string(solver) + ": radiosity of patch " + std::to_string(i) +
                             " is " + std::to_string(B[i].max()) + ", above the bound " +
                             std::to_string(bound) + " (the solve diverged)");
}

double relative_residual(const FormFactorMatrix& F, const std::vector<double>& areas,
                         const std::vector<Rgb>& reflectance, const std::vector<Rgb>& emission,
                         const std::vector<Rgb>& radiosity) {
  return System(F, areas, reflectance, emission).residual(radiosity);
}

SolveResult solve_radiosity(const FormFactorMatrix& F, const std::vector<double>& areas,
                            const std::vector<Rgb>& reflectance, const std::vector<Rgb>& emission,
                            const SolveOptions& options, const ProgressFn& progress) {
  for (std::size_t i = 0; i < reflectance.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (!(reflectance[i][k] >= 0.0 && reflectance[i][k] < 1.0))
        throw std::logic_error("solve_radiosity: reflectance " + std::to_string(reflectance[i][k]) +
                               " of patch " + std::to_string(i) + " outside [0, 1)");
  const System s(F, areas, reflectance, emission);
  ProgressCounter counter(progress, "solve", 1);
  SolveResult r;
  switch (options.solver) {
    case SolverKind::GaussSeidel:
      r = gauss_seidel(s, options);
      break;
    case SolverKind::BlockGaussSeidel:
      r = block_gauss_seidel(s, options);
      break;
    case SolverKind::Jacobi:
      r = jacobi(s, options);
      break;
    case SolverKind::Southwell:
      r = southwell(s, options);
      break;
    case SolverKind::Direct:
      r = direct(s, options);
      break;
    case SolverKind::Hierarchical:
      throw std::logic_error(
          "solve_radiosity: the hierarchical solver works on the scene (solve_scene)");
  }
  counter.finish();
  check_finite(r.radiosity, solver_name(options.solver).c_str());
  return r;
}

}  // namespace rad
