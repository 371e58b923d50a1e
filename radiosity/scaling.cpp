#include "radiosity/scaling.h"

#include <cstring>
#include <fstream>

#include "mesh/atomic_file.h"
#include "mesh/cornell.h"
#include "parallel/schedule.h"
#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/render.h"
#include "radiosity/svg_plot.h"

namespace rad {

namespace {

// The stages a scaling study times, and their sum.
const char* const kStages[] = {"mesh", "form_factors", "solve", "render"};

// A solve and its render, the render timed as its own stage.
SceneSolution solve_and_render(const mesh::Scene& scene, const SceneSolveOptions& options) {
  SceneSolution s = solve_scene(scene, options);
  parallel::trace_stage("render");
  Stopwatch clock;
  // As the CLI renders: the camera framed with the render's own rays.
  const std::optional<mesh::CameraSpec> camera =
      scene.source == "cornell" ? std::optional(mesh::cornell_camera()) : std::nullopt;
  render_framed(s.mesh, camera, {.width = 512, .height = 512});
  s.stage_seconds["render"] = clock.seconds();
  return s;
}

}  // namespace

std::vector<ScalingRow> run_scaling(const mesh::Scene& scene, const SceneSolveOptions& options,
                                    int max_threads) {
  std::vector<int> counts;
  for (int t = 1; t < max_threads; t *= 2) counts.push_back(t);
  counts.push_back(max_threads);
  std::vector<ScalingRow> rows;
  std::vector<Rgb> reference;
  for (int threads : counts) {
    const parallel::ThreadLimit limit(threads);
    SceneSolution s = solve_and_render(scene, options);
    ScalingRow row;
    row.threads = threads;
    row.stage_seconds = s.stage_seconds;
    if (reference.empty()) reference = s.solve.radiosity;
    row.identical = reference.size() == s.solve.radiosity.size() &&
                    std::memcmp(reference.data(), s.solve.radiosity.data(),
                                reference.size() * sizeof(Rgb)) == 0;
    rows.push_back(row);
  }
  return rows;
}

ScalingPrediction predict_scaling(const mesh::Scene& scene, const SceneSolveOptions& options,
                                  const std::vector<int>& workers) {
  const parallel::ThreadLimit limit(1);
  parallel::start_trace();
  parallel::trace_stage("mesh");
  solve_and_render(scene, options);
  const parallel::TraceLog log = parallel::stop_trace();
  ScalingPrediction out{.workers = workers};
  std::vector<double> total(workers.size(), 0.0);
  for (const parallel::StageProfile& p : parallel::profile(log, workers)) {
    if (std::find(std::begin(kStages), std::end(kStages), p.stage) == std::end(kStages)) continue;
    out.seconds[p.stage] = p.predicted;
    out.parallelism[p.stage] = p.parallelism();
    for (std::size_t k = 0; k < workers.size(); ++k) total[k] += p.predicted[k];
  }
  out.seconds["total"] = total;
  return out;
}

namespace {
double total_of(const ScalingRow& row) {
  double sum = 0;
  for (const char* stage : kStages)
    if (row.stage_seconds.count(stage)) sum += row.stage_seconds.at(stage);
  return sum;
}
double measured(const ScalingRow& row, const std::string& stage) {
  if (stage == "total") return total_of(row);
  return row.stage_seconds.count(stage) ? row.stage_seconds.at(stage) : 0.0;
}
}  // namespace

void write_scaling_csv(const std::vector<ScalingRow>& rows, const ScalingPrediction& prediction,
                       const std::string& path) {
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  out << "kind,threads,stage,seconds,speedup,efficiency,identical,measured_seconds\n";
  std::vector<std::string> stages(std::begin(kStages), std::end(kStages));
  stages.push_back("total");
  for (const ScalingRow& row : rows)
    for (const std::string& stage : stages) {
      const double seconds = measured(row, stage), base = measured(rows.front(), stage);
      const double speedup = seconds > 0 ? base / seconds : 0;
      out << "measured," << row.threads << ',' << stage << ',' << seconds << ',' << speedup << ','
          << speedup / (row.threads / static_cast<double>(rows.front().threads)) << ','
          << (row.identical ? 1 : 0) << ",\n";
    }
  for (const auto& [stage, seconds] : prediction.seconds)
    for (std::size_t k = 0; k < prediction.workers.size(); ++k) {
      const int p = prediction.workers[k];
      const double speedup = seconds[k] > 0 ? seconds.front() / seconds[k] : 0;
      out << "predicted," << p << ',' << stage << ',' << seconds[k] << ',' << speedup << ','
          << speedup / p << ",,";
      for (const ScalingRow& row : rows)
        if (row.threads == p) out << measured(row, stage);
      out << '\n';
    }
  file.commit();
}

void write_scaling_svg(const std::vector<ScalingRow>& rows, const ScalingPrediction& prediction,
                       const std::string& title, const std::string& path) {
  double lo = INFINITY, hi = 0;
  for (const auto& [stage, seconds] : prediction.seconds)
    for (double s : seconds)
      if (s > 0) lo = std::min(lo, s), hi = std::max(hi, s);
  for (const ScalingRow& row : rows)
    for (const auto& [stage, s] : row.stage_seconds)
      if (s > 0) lo = std::min(lo, s), hi = std::max(hi, s);
  if (!(hi > 0)) lo = 0.01, hi = 1;
  const LogLogPlot plot(1, prediction.workers.empty() ? 64 : prediction.workers.back(), lo, hi);
  mesh::AtomicFile file(path);
  std::ofstream& out = file.stream(std::ios::out);
  plot.begin(out, title, "workers (lines: predicted from a 1-thread trace; dots: measured)",
             "seconds");
  std::size_t index = 0;
  for (const std::string stage : {"total", "mesh", "form_factors", "solve", "render"}) {
    if (!prediction.seconds.count(stage)) continue;
    std::vector<std::pair<double, double>> line, dots;
    for (std::size_t k = 0; k < prediction.workers.size(); ++k)
      if (prediction.seconds.at(stage)[k] > 0)
        line.push_back({prediction.workers[k], prediction.seconds.at(stage)[k]});
    for (const ScalingRow& row : rows)
      if (measured(row, stage) > 0) dots.push_back({row.threads, measured(row, stage)});
    plot.series(out, index, stage, line);
    plot.series(out, index, "", dots, false);
    ++index;
  }
  out << "</svg>\n";
  file.commit();
}

}  // namespace rad
