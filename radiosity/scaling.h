// Thread scaling per stage, measured and predicted (issue 17): each stage
// of a solve and a render timed with 1, 2, 4, ... threads, and, from a
// task trace of the same solve on one thread, each stage's time on 1 to 64
// workers by greedy scheduling of its recorded chunks (parallel/schedule.h).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "mesh/scene.h"
#include "radiosity/scene_solver.h"

namespace rad {

struct ScalingRow {
  int threads = 0;
  std::map<std::string, double> stage_seconds;  // mesh, form_factors, solve, render
  bool identical = true;                        // same radiosity as with 1 thread, bitwise
};
// Times each stage of a solve and a 512 x 512 render with 1, 2, 4, ... up
// to max_threads threads (and max_threads itself).
std::vector<ScalingRow> run_scaling(const mesh::Scene& scene, const SceneSolveOptions& options,
                                    int max_threads);

struct ScalingPrediction {
  std::vector<int> workers;                            // 1, 2, 4, ..., 64
  std::map<std::string, std::vector<double>> seconds;  // per stage and "total", per workers
  std::map<std::string, double> parallelism;           // work / span per stage
};
// The same solve and render traced on one thread, and each stage's
// predicted time on each of `workers`.
ScalingPrediction predict_scaling(const mesh::Scene& scene, const SceneSolveOptions& options,
                                  const std::vector<int>& workers = {1, 2, 4, 8, 16, 32, 64});

// One row per (threads, stage): `measured` rows with speedup, efficiency
// and bitwise identity against 1 thread; `predicted` rows with the
// prediction and, where that thread count was measured, the measured time.
void write_scaling_csv(const std::vector<ScalingRow>& rows, const ScalingPrediction& prediction,
                       const std::string& path);
// Time against workers, log-log: a line per stage predicted, dots measured.
void write_scaling_svg(const std::vector<ScalingRow>& rows, const ScalingPrediction& prediction,
                       const std::string& title, const std::string& path);

}  // namespace rad
