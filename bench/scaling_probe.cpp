// Per-stage thread scaling of a Cornell box solve and render, plus the raw
// Embree occlusion throughput beside the form-factor ray rate. Prints CSV.
// Usage: scaling_probe [max_threads] [max_edge]
#include <cstdio>
#include <cstdlib>

#include "mesh/cornell.h"
#include "parallel/threading.h"
#include "radiosity/bench.h"
#include "radiosity/scaling.h"

int main(int argc, char** argv) {
  using namespace rad;
  const int max_threads = argc > 1 ? std::atoi(argv[1]) : parallel::hardware_threads();
  const double max_edge = argc > 2 ? std::atof(argv[2]) : 0.0;
  const mesh::Scene scene = mesh::cornell_box();
  const SceneSolveOptions options{.mesh = {.max_edge = max_edge},
                                  .solve = {.solver = SolverKind::BlockGaussSeidel}};
  const auto rows = run_scaling(scene, options, max_threads);
  std::printf("threads,stage,seconds,speedup,efficiency,identical\n");
  for (const ScalingRow& row : rows)
    for (const auto& [stage, seconds] : row.stage_seconds) {
      const double speedup = rows.front().stage_seconds.at(stage) / seconds;
      std::printf("%d,%s,%.4f,%.3f,%.3f,%d\n", row.threads, stage.c_str(), seconds, speedup,
                  speedup / row.threads, row.identical ? 1 : 0);
    }
  for (int threads : {1, max_threads}) {
    const parallel::ThreadLimit limit(threads);
    const SceneSolution s = solve_scene(scene, options);
    const double ff_rate = s.rays / s.stage_seconds.at("form_factors");
    const double raw = raw_occlusion_throughput(s.mesh, 20'000'000);
    std::printf(
        "# %d threads: form-factor rays %.2f M/s, raw Embree occlusion %.2f M/s, ratio %.3f\n",
        threads, ff_rate / 1e6, raw / 1e6, ff_rate / raw);
  }
  return 0;
}
