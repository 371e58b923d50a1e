#include "apps/commands.h"

#include <sys/resource.h>
#include <unistd.h>

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <ranges>

#include "apps/progress_bar.h"
#include "mesh/atomic_file.h"
#include "mesh/gltf/writer.h"
#include "mesh/input_error.h"
#include "mesh/ply_io.h"
#include "mesh/scene.h"
#include "parallel/schedule.h"
#include "parallel/threading.h"
#include "parallel/trace.h"
#include "radiosity/bench.h"
#include "radiosity/image_io.h"
#include "radiosity/reference.h"
#include "radiosity/render.h"
#include "radiosity/scaling.h"
#include "radiosity/shading.h"
#include "radiosity/stage_memory.h"

namespace rad::app {

std::optional<mesh::CameraSpec> CameraArgs::spec() const {
  if (values.empty()) return std::nullopt;
  if (values.size() != 10)
    throw InputError("--camera",
                     "expects 10 numbers: eye x y z, target x y z, up x y z, vertical fov");
  for (std::size_t k = 0; k < 9; ++k)
    if (!representable_coordinate(values[k]))
      throw InputError("--camera", "eye, target and up must be finite and within 1e12");
  const mesh::CameraSpec c{{values[0], values[1], values[2]},
                           {values[3], values[4], values[5]},
                           {values[6], values[7], values[8]},
                           values[9]};
  if (!(c.vertical_fov_degrees > 0.01 && c.vertical_fov_degrees < 179.99))
    throw InputError("--camera", "the vertical field of view must be between 0 and 180 degrees");
  const Vec3 view = c.target - c.eye;
  if (!(length(view) > 1e-9 * std::max({1.0, length(c.eye), length(c.target)})))
    throw InputError("--camera", "the target must differ from the eye");
  if (!(length(cross(normalize(view), normalize(c.up))) > 1e-6))
    throw InputError("--camera", "the up vector must be nonzero and off the line of sight");
  return c;
}

namespace {

// Top elements the adaptive hierarchical solve may mesh (about 1 GB of
// elements before any subdivision).
constexpr std::size_t kMaxHierarchicalPatches = 5'000'000;

// The run's peak: the stages' peaks (StageMemory resets the high-water
// mark that getrusage reads too) and what getrusage saw since.
long long peak_memory_bytes(const std::map<std::string, std::size_t>& stage_peaks = {}) {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  long long peak = static_cast<long long>(usage.ru_maxrss) * 1024;  // Linux reports KiB
  for (const auto& [stage, bytes] : stage_peaks)
    peak = std::max(peak, static_cast<long long>(bytes));
  return peak;
}

bool is_gltf(const std::string& path) {
  const std::string ext = lowercase_extension(path);
  return ext == ".glb" || ext == ".gltf";
}

void check_extension(const std::string& path, std::initializer_list<const char*> allowed,
                     const char* option) {
  if (path.empty()) return;
  const std::string ext = lowercase_extension(path);
  for (const char* a : allowed)
    if (ext == a) return;
  std::string list;
  for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
  throw InputError(path, std::string(option) + " expects a file ending in " + list);
}

// Every output is checked before the first is written, so that a bad one
// (a missing folder, an input's own path) stops the run with nothing left
// behind: its folder exists and is writable, it is not a folder, it is
// none of the inputs, and no two outputs are one file.
void check_paths(const std::vector<std::pair<std::string, const char*>>& outputs,
                 const std::vector<std::string>& inputs) {
  namespace fs = std::filesystem;
  std::vector<fs::path> seen;
  auto same = [](const fs::path& a, const fs::path& b) {
    std::error_code error;
    return fs::weakly_canonical(a, error) == fs::weakly_canonical(b, error) ||
           (fs::exists(a) && fs::exists(b) && fs::equivalent(a, b, error));
  };
  for (const auto& [path, option] : outputs) {
    if (path.empty()) continue;
    const fs::path p(path);
    const fs::path folder = p.has_parent_path() ? p.parent_path() : fs::path(".");
    std::error_code error;
    if (!fs::is_directory(folder, error))
      throw InputError(path,
                       std::string(option) + ": the folder " + folder.string() + " does not exist");
    if (access(folder.c_str(), W_OK) != 0)
      throw InputError(path, std::string(option) + ": the folder is not writable");
    if (fs::is_directory(p, error)) throw InputError(path, std::string(option) + ": is a folder");
    for (const std::string& input : inputs)
      if (!input.empty() && input != "cornell" && same(p, input))
        throw InputError(path, std::string(option) + ": would overwrite an input");
    for (const fs::path& other : seen)
      if (same(p, other)) throw InputError(path, std::string(option) + ": named twice as output");
    seen.push_back(p);
  }
}

void check_outputs(const OutputArgs& o, const std::vector<std::string>& inputs) {
  check_extension(o.ply, {".ply", ".glb", ".gltf"}, "-o");
  check_extension(o.off, {".off"}, "--off");
  check_extension(o.image, {".png", ".exr"}, "--image");
  check_extension(o.report, {".json"}, "--report");
  check_extension(o.trace, {".json"}, "--trace");
  check_paths({{o.ply, "-o"},
               {o.off, "--off"},
               {o.image, "--image"},
               {o.report, "--report"},
               {o.trace, "--trace"}},
              inputs);
  parse_shading(o.shading);
  o.camera.spec();
  if (o.width < 1 || o.height < 1 || o.width > 16384 || o.height > 16384)
    throw InputError("--size", "image size must be between 1 and 16384 pixels");
  if (!(o.exposure >= 0) || !std::isfinite(o.exposure))
    throw InputError("--exposure", "must be a finite positive number");
}

// 0: all cores. More than this is a typing error, not a machine (each
// thread costs a stack and TBB's scratch: 2^31 of them took 8 GB).
constexpr int kMaxThreads = 1024;
void check_threads(int threads) {
  if (threads < 0 || threads > kMaxThreads)
    throw InputError("--threads",
                     fmt::format("must be between 1 and {} (0: all cores)", kMaxThreads));
}

// What the run's large structures hold, in bytes (issue 15: the peak must
// stay within twice their sum).
struct MemoryAccount {
  std::size_t mesh = 0;      // the solved mesh (leaves, or patches)
  std::size_t links = 0;     // hierarchical links, or full form-factor rows
  std::size_t samples = 0;   // hierarchical cluster links' member samples
  std::size_t elements = 0;  // hierarchical elements (clusters apart)
  std::size_t clusters = 0;
  std::size_t bvh = 0;  // Embree's
  std::size_t total() const { return mesh + links + samples + elements + clusters + bvh; }
};

MemoryAccount account_memory(const SceneSolution& s, SolverKind solver) {
  MemoryAccount m{.mesh = s.mesh.memory_bytes(), .bvh = s.bvh_bytes};
  if (solver == SolverKind::Hierarchical) {
    const HierarchicalStats& h = s.hierarchical;
    m.links = h.memory.links;
    m.samples = h.memory.samples;
    m.elements = h.memory.elements;
    m.clusters = h.memory.clusters;
  } else {
    m.links = s.form_factor_bytes;
  }
  return m;
}

nlohmann::json memory_report(const MemoryAccount& m,
                             const std::map<std::string, std::size_t>& stage_peaks) {
  nlohmann::json out = {{"mesh_bytes", m.mesh},
                        {"links_bytes", m.links},
                        {"link_samples_bytes", m.samples},
                        {"elements_bytes", m.elements},
                        {"clusters_bytes", m.clusters},
                        {"bvh_bytes", m.bvh},
                        {"accounted_bytes", m.total()},
                        {"stage_peak_bytes", nlohmann::json::object()}};
  for (const auto& [stage, bytes] : stage_peaks) out["stage_peak_bytes"][stage] = bytes;
  out["stage_peaks_reset"] = StageMemory::process().resettable();
  return out;
}

void print_memory(const MemoryAccount& m, const std::map<std::string, std::size_t>& stage_peaks,
                  SolverKind solver) {
  std::string stages;
  for (const char* name : {"load", "mesh", "form_factors", "solve", "render", "write"}) {
    const auto it = stage_peaks.find(name);
    if (it == stage_peaks.end()) continue;
    const bool links = solver == SolverKind::Hierarchical && it->first == "form_factors";
    stages += fmt::format("{}{} {:.0f}", stages.empty() ? "" : ", ",
                          links                         ? "links"
                          : it->first == "form_factors" ? "form factors"
                                                        : name,
                          it->second / 1e6);
  }
  fmt::print(
      "memory: peak by stage {} MB; held: mesh {:.1f}, links {:.1f} (their samples {:.1f}), "
      "elements {:.1f}, clusters {:.1f}, BVH {:.1f} MB\n",
      stages, m.mesh / 1e6, m.links / 1e6, m.samples / 1e6, m.elements / 1e6, m.clusters / 1e6,
      m.bvh / 1e6);
}

void write_report(const std::string& path, const nlohmann::json& report) {
  mesh::AtomicFile file(path);
  file.stream(std::ios::out) << report.dump(2) << '\n';
  file.commit();
}

// Chrome's trace-event format ("X" complete events, microseconds): each
// stage on thread 0, each chunk on its worker + 1, named by its stage.
nlohmann::json trace_events(const parallel::TraceLog& log) {
  nlohmann::json events = nlohmann::json::array();
  // Stages and their steps on thread 0 (the steps nested in their stage's
  // span), each worker's chunks on its own.
  for (const parallel::TraceEvent& e : log.events) {
    const bool step = e.worker == parallel::kSpanWorker;
    nlohmann::json event = {{"name", step ? log.names[e.name] : log.stages[e.stage]},
                            {"cat", step                                 ? "step"
                                    : e.worker == parallel::kStageWorker ? "stage"
                                                                         : "chunk"},
                            {"ph", "X"},
                            {"ts", static_cast<double>(e.begin_ns) * 1e-3},
                            {"dur", static_cast<double>(e.end_ns - e.begin_ns) * 1e-3},
                            {"pid", 1},
                            {"tid", e.worker < 0 ? 0 : e.worker + 1}};
    if (step) event["args"] = {{"stage", log.stages[e.stage]}};
    if (e.loop != 0) event["args"] = {{"loop", e.loop}};
    events.push_back(std::move(event));
  }
  return {{"traceEvents", events}, {"displayTimeUnit", "ms"}};
}

// Work, span, parallelism and predicted seconds on 1-64 workers per stage
// (parallel/schedule.h).
nlohmann::json trace_profile(const parallel::TraceLog& log) {
  const std::vector<int> workers = {1, 2, 4, 8, 16, 32, 64};
  nlohmann::json out = nlohmann::json::array();
  for (const parallel::StageProfile& p : parallel::profile(log, workers)) {
    nlohmann::json serial_steps = nlohmann::json::array();
    for (const auto& [step, seconds] : p.serial_steps)
      serial_steps.push_back({{"step", step.empty() ? "(no step)" : step}, {"seconds", seconds}});
    nlohmann::json predicted;
    for (std::size_t k = 0; k < workers.size(); ++k)
      predicted[std::to_string(workers[k])] = p.predicted[k];
    out.push_back({{"stage", p.stage},
                   {"wall_seconds", p.wall},
                   {"serial_seconds", p.serial},
                   {"serial_steps", serial_steps},
                   {"work_seconds", p.work},
                   {"span_seconds", p.span},
                   {"parallelism", p.parallelism()},
                   {"predicted_seconds", predicted}});
  }
  return out;
}

void write_trace(const std::string& path, const parallel::TraceLog& log, nlohmann::json& report) {
  nlohmann::json trace = trace_events(log);
  report["trace"] = trace_profile(log);
  trace["otherData"] = {{"profile", report["trace"]}};
  mesh::AtomicFile file(path);
  file.stream(std::ios::out) << trace.dump() << '\n';
  file.commit();
}

// Writes whatever outputs were asked for; fills the timings.
void write_outputs(mesh::PatchMesh& patches, const OutputArgs& o,
                   std::optional<mesh::CameraSpec> camera, double exposure, ProgressBar& bar,
                   nlohmann::json& report) {
  Stopwatch clock;
  if (!o.image.empty()) {
    StageMemory::process().enter("render");
    const parallel::TraceSpan step("image rendered, written");
    // Framed automatically only where no camera was given (it casts rays).
    const std::optional<mesh::CameraSpec> given = o.camera.spec() ? o.camera.spec() : camera;
    std::uint64_t rays = 0;
    const Image image =
        render_framed(patches, given,
                      {.width = o.width,
                       .height = o.height,
                       .shading = parse_shading(o.shading),
                       .exposure = exposure},
                      &rays, [&](std::string_view s, double f) { bar.update(s, f); });
    bar.clear();
    write_image(image, o.image, exposure);
    report["stages"]["render"] = clock.seconds();
    report["render_rays"] = rays;
  }
  clock.restart();
  if (!o.ply.empty() || !o.off.empty()) StageMemory::process().enter("write");
  const parallel::TraceSpan step("outputs written");
  const mesh::ExportOptions export_options{.ascii = o.ascii, .exposure = exposure};
  if (is_gltf(o.ply)) {
    mesh::write_gltf(patches, o.ply, export_options);
  } else if (!o.ply.empty()) {
    mesh::write_ply(patches, o.ply, export_options);
  }
  if (!o.off.empty()) mesh::write_off(patches, o.off, export_options);
  if (!o.ply.empty() || !o.off.empty()) report["stages"]["write"] = clock.seconds();
}

// The reference for a scene is computed once and cached in the output folder.
std::vector<ReferenceEstimate> cached_reference(const mesh::Scene& scene, const BenchArgs& args,
                                                const std::vector<SurfacePoint>& points,
                                                double& noise, double& local_noise) {
  const std::string key_path = args.out + "/reference_key.txt",
                    csv_path = args.out + "/reference.csv";
  std::string key = fmt::format("scene={} points={} count={} samples={}\n", args.scene,
                                args.points.empty() ? "auto" : args.points, points.size(),
                                args.reference_samples);
  std::vector<ReferenceEstimate> reference;
  std::ifstream key_in(key_path);
  std::string old_key((std::istreambuf_iterator<char>(key_in)), std::istreambuf_iterator<char>());
  if (old_key == key && std::filesystem::exists(csv_path)) reference = read_reference_csv(csv_path);
  // The cached estimates must be at these points (the automatic points
  // follow the scene's outline triangulation, which a mesher change moves).
  const double tolerance = 1e-4 * scene.bounds().diagonal();
  bool same_points = reference.size() == points.size();
  for (std::size_t k = 0; same_points && k < points.size(); ++k)
    same_points = length(reference[k].position - points[k].position) <= tolerance;
  if (!same_points) {
    fmt::print("computing the reference: {} points x {} paths ...\n", points.size(),
               args.reference_samples);
    reference = estimate_radiosity(scene, points,
                                   {.samples = args.reference_samples, .points_file = args.points});
    write_reference_csv(reference, csv_path);
    mesh::AtomicFile key_file(key_path);
    key_file.stream(std::ios::out) << key;
    key_file.commit();
  }
  // The reference's own noise on the bench's scale: RMS standard error
  // relative to the mean luminance, the floor under any measured error.
  double sum_sq = 0, mean = 0;
  const int counted = static_cast<int>(reference.size());
  for (const auto& r : reference) {
    mean += r.radiosity.luminance() / counted;
    const double se = r.standard_error.luminance();
    sum_sq += se * se;
  }
  sum_sq /= mean > 0 ? mean * mean : 1;
  noise = counted ? std::sqrt(sum_sq / counted) : 0;
  // And on the scale of the local error (standard error over the larger of
  // the point's radiosity and the mean).
  double local_sq = 0;
  for (const auto& r : reference) {
    const double scale = local_error_scale(mean, r.radiosity.luminance());
    if (scale > 0) local_sq += std::pow(r.standard_error.luminance() / scale, 2);
  }
  local_noise = counted ? std::sqrt(local_sq / counted) : 0;
  return reference;
}

}  // namespace

int run_solve(const SolveArgs& args) {
  check_outputs(args.out, {args.scene});
  const SolverKind solver = parse_solver(args.solver);
  parse_form_factor_method(args.form_factors);
  if (args.hemicube_resolution < 2 || args.hemicube_resolution > 4096)
    throw InputError("--hemicube-res", "must be between 2 and 4096");
  if (!(args.tolerance > 0 && args.tolerance < 1))
    throw InputError("--tolerance", "must be between 0 and 1");
  if (args.samples < 1 || args.samples > 1024)
    throw InputError("--samples", "must be between 1 and 1024");
  if (!(args.max_edge >= 0) || !std::isfinite(args.max_edge))
    throw InputError("--max-edge", "must be a finite positive length");
  if (args.block_size < 1 || args.block_size > 65536)
    throw InputError("--block-size", "must be between 1 and 65536");
  if (!(args.epsilon > 0 && args.epsilon < 1) || !(args.min_area > 0) || !(args.min_area < 1))
    throw InputError("--epsilon",
                     "--epsilon and --min-area must be positive (and --min-area below 1)");
  // A negative count reads as a huge unsigned one: past 2^32 links (80 GB)
  // no budget would hold anything.
  if (args.max_links > (std::size_t{1} << 32))
    throw InputError("--max-links", "must be between 0 (no budget) and 4294967296");
  if (args.adaptive) {
    if (!(args.variation > 0) || !std::isfinite(args.variation))
      throw InputError("--variation", "must be a finite positive fraction");
    // Full rows are quadratic in the patches; the hierarchical solver's
    // top elements are bounded by memory only.
    const std::size_t budget = solver == SolverKind::Hierarchical
                                   ? kMaxHierarchicalPatches
                                   : SceneSolveOptions{}.max_full_patches;
    if (args.max_patches < 1 || args.max_patches > budget)
      throw InputError("--max-patches", fmt::format("must be between 1 and {}", budget));
    if (args.max_passes < 1 || args.max_passes > 20)
      throw InputError("--max-passes", "must be between 1 and 20");
    if (!(args.min_edge >= 0) || !std::isfinite(args.min_edge))
      throw InputError("--min-edge", "must be a finite positive length");
    if (!(args.leaf_growth >= 1) || args.leaf_growth > 64)
      throw InputError("--leaf-growth", "must be between 1 and 64");
  }
  // The hierarchical solver's --adaptive: its variation passes, not the
  // re-meshing loop.
  const bool variation_passes = args.adaptive && solver == SolverKind::Hierarchical && !args.remesh;
  if (variation_passes)
    for (const std::string& name : args.unused_adaptive_options)
      fmt::print(stderr,
                 "radiosity: warning: {} is for full rows and --remesh; the hierarchical "
                 "variation passes are bounded by --leaf-growth\n",
                 name);
  check_threads(args.threads);
  parallel::ThreadLimit threads(args.threads);
  ProgressBar bar(!args.out.quiet);
  nlohmann::json report;
  Stopwatch total, clock;

  if (!args.out.trace.empty()) parallel::start_trace();
  StageMemory::process().enter("load");
  mesh::Scene scene = mesh::load_scene(args.scene);
  report["stages"]["load"] = clock.seconds();
  for (const std::string& w : scene.warnings) fmt::print(stderr, "radiosity: warning: {}\n", w);

  SceneSolution solution = [&] {
    SceneSolution s = solve_scene(
        scene,
        {.mesh = {.max_edge = args.max_edge, .contact_edges = args.contact_edges},
         .form_factors = {.method = parse_form_factor_method(args.form_factors),
                          .hemicube_resolution = args.hemicube_resolution,
                          .samples = args.samples,
                          .seed = args.seed},
         .solve = {.solver = solver, .tolerance = args.tolerance, .block_size = args.block_size},
         .hierarchical = {.epsilon = args.epsilon,
                          .kernel_spread_weight =
                              args.smooth_links ? HierarchicalOptions{}.kernel_spread_weight : 0.0,
                          .min_area = args.min_area,
                          .top_edge = args.max_edge,
                          .max_links = args.max_links,
                          .cluster_receivers = args.cluster_receivers,
                          .final_gather = args.final_gather},
         .adaptive = {.enabled = args.adaptive,
                      .variation = args.variation,
                      .max_patches = args.max_patches,
                      .max_growth_over_start = variation_passes ? args.leaf_growth : 0.0,
                      .max_passes = args.max_passes,
                      .remesh_hierarchical = args.remesh,
                      .start_edge = args.max_edge,
                      .min_edge = args.min_edge}},
        [&](std::string_view stage, double f) { bar.update(stage, f); });
    bar.clear();
    return s;
  }();
  for (const auto& [stage, seconds] : solution.stage_seconds) report["stages"][stage] = seconds;
  for (const std::string& w : solution.mesh_stats.warnings)
    fmt::print(stderr, "radiosity: warning: {}: {}\n", args.scene, w);
  if (solver == SolverKind::Hierarchical && solution.hierarchical.link_budget)
    fmt::print(stderr,
               "radiosity: warning: {}: refined to --epsilon {:.2g}, not {:.2g}: finer would pass "
               "--max-links {} ({} links now)\n",
               args.scene, solution.hierarchical.epsilon, args.epsilon, args.max_links,
               solution.hierarchical.links);
  mesh::PatchMesh& patches = solution.mesh;
  const double exposure = [&] {
    const parallel::TraceSpan step("exposure");
    return args.out.exposure > 0 ? args.out.exposure : auto_exposure(patches);
  }();
  std::optional<mesh::CameraSpec> camera;
  if (args.scene == "cornell") camera = mesh::cornell_camera();
  write_outputs(patches, args.out, camera, exposure, bar, report);
  const std::map<std::string, std::size_t> stage_peaks = StageMemory::process().finish();
  const MemoryAccount memory = account_memory(solution, solver);
  report["memory"] = memory_report(memory, stage_peaks);

  report["scene"] = args.scene;
  report["patches"] = solution.mesh.patch_count();
  report["surfaces"] = solution.mesh_stats.surfaces;
  report["vertices"] = solution.mesh.vertex_count();
  report["max_edge"] = solution.mesh_stats.max_edge;
  report["min_angle_degrees"] = solution.mesh_stats.min_angle_degrees;
  report["contact_edges"] = solution.mesh_stats.contact_edges;
  report["links"] = solution.links;
  report["form_factor_bytes"] = solution.form_factor_bytes;
  report["rays"] = solution.rays;
  report["solver"] = solver_name(solver);
  report["form_factor_method"] = args.form_factors;
  report["iterations"] = solution.solve.iterations;
  report["residual"] = solution.solve.residual;
  report["converged"] = solution.solve.converged;
  report["normalised"] = {{"receivers", solution.normalised},
                          {"largest_deviation", solution.normalised_deviation}};
  report["threads"] = parallel::active_threads();
  report["seed"] = args.seed;
  report["exposure"] = exposure;
  report["total_seconds"] = total.seconds();
  report["peak_memory_bytes"] = peak_memory_bytes(stage_peaks);
  if (solver == SolverKind::Hierarchical) {
    const HierarchicalStats& h = solution.hierarchical;
    report["hierarchical"] = {{"top_elements", h.top_elements},
                              {"clusters", h.clusters},
                              {"elements", h.elements},
                              {"leaves", h.leaves},
                              {"links", h.links},
                              {"cluster_receiver_links", h.cluster_receiver_links},
                              {"links_carrying_nothing_dropped", h.dropped_links},
                              {"links_carried_thresholds", h.census.carried_thresholds},
                              {"links_under_an_eighth", h.census.under_an_eighth},
                              {"passes", h.passes},
                              {"epsilon", h.epsilon},
                              {"link_budget_reached", h.link_budget},
                              {"final_gather_links", h.gathered_links},
                              {"final_gather_seconds", h.gather_seconds},
                              {"output_patches", h.output_patches},
                              {"output_splits", h.output_splits},
                              {"gather_points", h.gather_points},
                              {"link_bytes", h.link_bytes},
                              {"element_bytes", h.element_bytes}};
  }
  for (const AdaptivePass& pass : solution.adaptive_passes)
    report["adaptive_passes"].push_back({{"patches", pass.patches},
                                         {"leaves", pass.leaves},
                                         {"marked", pass.marked},
                                         {"max_variation", pass.max_variation},
                                         {"min_angle_degrees", pass.min_angle_degrees},
                                         {"seconds", pass.seconds}});
  if (!args.out.trace.empty()) write_trace(args.out.trace, parallel::stop_trace(), report);
  if (!args.out.report.empty()) write_report(args.out.report, report);

  if (!args.out.quiet) {
    for (std::size_t k = 0; k < solution.adaptive_passes.size(); ++k) {
      const AdaptivePass& pass = solution.adaptive_passes[k];
      // Variation passes refine the leaves over fixed top elements.
      const std::string what =
          variation_passes ? fmt::format("{:>7} leaves", pass.leaves)
                           : fmt::format("{:>6} patches", pass.patches) +
                                 (pass.leaves > 0 ? fmt::format(" ({} leaves)", pass.leaves) : "");
      fmt::print("pass {}: {}, {:>5} marked, max variation {:.3f}, min angle {:.1f} deg, {:.2f}s\n",
                 k + 1, what, pass.marked, pass.max_variation, pass.min_angle_degrees,
                 pass.seconds);
    }
    if (!solution.adaptive_passes.empty() &&
        solution.adaptive_passes.back().max_variation > args.variation)
      fmt::print(
          "adaptive: stopped at the patch budget or pass limit before every patch was "
          "within --variation {}\n",
          args.variation);
    const auto& st = report["stages"];
    auto stage = [&](const char* name) { return st.contains(name) ? st[name].get<double>() : 0.0; };
    if (solver == SolverKind::Hierarchical && !(args.adaptive && args.remesh))
      fmt::print(
          "{}: {} patches on {} surfaces (the leaves, as conforming triangles; {} contact edges)\n",
          args.scene, solution.mesh.patch_count(), solution.mesh_stats.surfaces,
          solution.mesh_stats.contact_edges);
    else
      fmt::print(
          "{}: {} patches on {} surfaces (max edge {:.4g}, min angle {:.1f} deg, {} contact "
          "edges)\n",
          args.scene, solution.mesh.patch_count(), solution.mesh_stats.surfaces,
          solution.mesh_stats.max_edge, solution.mesh_stats.min_angle_degrees,
          solution.mesh_stats.contact_edges);
    if (solver == SolverKind::Hierarchical) {
      const HierarchicalStats& h = solution.hierarchical;
      fmt::print(
          "hierarchy: {} top elements, {} clusters, {} leaves, {} links ({:.1f} per leaf; {} that "
          "carried nothing dropped), epsilon {:.2g}{}\n",
          h.top_elements, h.clusters, h.leaves, h.links,
          h.leaves ? static_cast<double>(h.links) / static_cast<double>(h.leaves) : 0.0,
          h.dropped_links, h.epsilon, h.link_budget ? " (held by --max-links)" : "");
      if (h.links > 0 && h.leaves > 0)
        fmt::print(
            "links carry {:.3g} thresholds (epsilon x emitted power; {:.1f} per leaf); {:.0f}% of "
            "them carry under an eighth of one\n",
            h.census.carried_thresholds,
            h.census.carried_thresholds / static_cast<double>(h.leaves),
            100.0 * static_cast<double>(h.census.under_an_eighth) / static_cast<double>(h.links));
      fmt::print("links and elements: {:.1f} MB, {} rays (final gather included)\n",
                 solution.form_factor_bytes / 1e6, solution.rays);
    } else
      fmt::print("form factors: {} entries ({:.1f} MB), {} rays\n", solution.links,
                 solution.form_factor_bytes / 1e6, solution.rays);
    fmt::print("{}: {} iterations, residual {:.3g}{}\n", solver_name(solver),
               solution.solve.iterations, solution.solve.residual,
               solution.solve.converged ? "" : " (NOT converged)");
    if (solution.normalised > 0)
      fmt::print("enclosed: {} {} normalised to a total form factor of 1 (off by up to {:.2g})\n",
                 solution.normalised, solver == SolverKind::Hierarchical ? "leaves" : "rows",
                 solution.normalised_deviation);
    // The hierarchical solver's transport stage makes its links (the
    // report keeps the stage's one name, "form_factors").
    fmt::print(
        "time: load {:.2f}s, mesh {:.2f}s, {} {:.2f}s, solve {:.2f}s, render {:.2f}s, "
        "write {:.2f}s; total {:.2f}s on {} threads, peak memory {:.0f} MB\n",
        stage("load"), stage("mesh"), solver == SolverKind::Hierarchical ? "links" : "form factors",
        stage("form_factors"), stage("solve"), stage("render"), stage("write"), total.seconds(),
        parallel::active_threads(), peak_memory_bytes(stage_peaks) / 1e6);
    print_memory(memory, stage_peaks, solver);
    for (const std::string* path :
         {&args.out.ply, &args.out.off, &args.out.image, &args.out.report, &args.out.trace})
      if (!path->empty()) fmt::print("wrote {}\n", *path);
  }
  return solution.solve.converged ? 0 : 1;
}

int run_render(const RenderArgs& args) {
  check_outputs(args.out, {args.ply});
  if (args.out.image.empty())
    throw InputError("-o", "render needs an output image (-o image.png|image.exr)");
  ProgressBar bar(!args.out.quiet);
  nlohmann::json report;
  Stopwatch clock;
  StageMemory::process().enter("load");
  mesh::PlyContents contents = mesh::read_ply(args.ply);
  report["stages"]["load"] = clock.seconds();
  if (!contents.has_radiosity)
    fmt::print(stderr, "radiosity: warning: {}: no radiosity properties; the image will be black\n",
               args.ply);
  const double exposure =
      args.out.exposure > 0
          ? args.out.exposure
          : (contents.exposure > 0 ? contents.exposure : auto_exposure(contents.mesh));
  write_outputs(contents.mesh, args.out, std::nullopt, exposure, bar, report);
  const std::map<std::string, std::size_t> stage_peaks = StageMemory::process().finish();
  report["memory"] = memory_report({.mesh = contents.mesh.memory_bytes()}, stage_peaks);
  report["patches"] = contents.mesh.patch_count();
  report["peak_memory_bytes"] = peak_memory_bytes(stage_peaks);
  if (!args.out.report.empty()) write_report(args.out.report, report);
  if (!args.out.quiet)
    fmt::print("rendered {} patches to {}\n", contents.mesh.patch_count(), args.out.image);
  return 0;
}

int run_reference(const ReferenceArgs& args) {
  check_extension(args.output, {".csv"}, "-o");
  check_paths({{args.output, "-o"}}, {args.scene, args.points});
  // 2^24 paths a point: about a minute a point on the classic scenes.
  if (args.samples < 1 || args.samples > (1 << 24))
    throw InputError("--samples", "must be between 1 and 16777216");
  check_threads(args.threads);
  parallel::ThreadLimit threads(args.threads);
  ProgressBar bar(!args.quiet);
  Stopwatch clock;
  const mesh::Scene scene = mesh::load_scene(args.scene);
  for (const std::string& w : scene.warnings) fmt::print(stderr, "radiosity: warning: {}\n", w);
  const auto points = read_points(args.points);
  const auto estimates = estimate_radiosity(
      scene, points, {.samples = args.samples, .seed = args.seed, .points_file = args.points},
      [&](std::string_view s, double f) { bar.update(s, f); });
  bar.clear();
  write_reference_csv(estimates, args.output);
  if (!args.quiet) {
    double worst = 0;
    for (const auto& e : estimates)
      for (int c = 0; c < 3; ++c)
        if (e.radiosity[c] > 0) worst = std::max(worst, e.standard_error[c] / e.radiosity[c]);
    fmt::print(
        "reference: {} points, {} paths each, largest relative standard error {:.2g}, {:.2f}s on "
        "{} threads\n",
        estimates.size(), args.samples, worst, clock.seconds(), parallel::active_threads());
    fmt::print("wrote {}\n", args.output);
  }
  return 0;
}

int run_bench(const BenchArgs& args) {
  if (!(args.adaptive_epsilon >= 0 && args.adaptive_epsilon < 1))
    throw InputError("--adaptive-epsilon", "must be between 0 and 1");
  check_threads(args.threads);
  if (args.point_count < 1 || args.point_count > 1'000'000)
    throw InputError("--points", "must be between 1 and 1000000");
  if (args.reference_samples < 1 || args.reference_samples > (1 << 24))
    throw InputError("--reference-samples", "must be between 1 and 16777216");
  std::filesystem::create_directories(args.out);
  parallel::ThreadLimit threads(args.threads);
  const mesh::Scene scene = mesh::load_scene(args.scene);
  for (const std::string& w : scene.warnings) fmt::print(stderr, "radiosity: warning: {}\n", w);
  if (args.scaling) {
    const int max_threads = args.threads > 0 ? args.threads : parallel::hardware_threads();
    // What a user gets: the default solver.
    const SceneSolveOptions options{.solve = {.solver = SolverKind::Hierarchical}};
    const auto rows = run_scaling(scene, options, max_threads);
    const ScalingPrediction prediction = predict_scaling(scene, options);
    write_scaling_csv(rows, prediction, args.out + "/scaling.csv");
    write_scaling_svg(rows, prediction, "thread scaling: " + args.scene, args.out + "/scaling.svg");
    fmt::print("{:>7} {:>22} {:>22} {:>22} {:>22} {:>9}\n", "threads", "mesh s (speedup,eff)",
               "form_factors", "solve", "render", "identical");
    for (const auto& row : rows) {
      fmt::print("{:>7}", row.threads);
      for (const char* stage : {"mesh", "form_factors", "solve", "render"}) {
        const double s = row.stage_seconds.at(stage), base = rows.front().stage_seconds.at(stage);
        fmt::print(" {:>8.3f} ({:>4.2f}x {:>4.0f}%)", s, base / s, 100 * base / s / row.threads);
      }
      fmt::print(" {:>9}\n", row.identical ? "yes" : "NO");
    }
    fmt::print("predicted from a 1-thread trace (seconds; parallelism = work / span):\n{:>7}",
               "workers");
    for (const int p : prediction.workers) fmt::print(" {:>7}", p);
    fmt::print(" {:>11}\n", "parallelism");
    for (const auto& [stage, seconds] : prediction.seconds) {
      fmt::print("{:>7}", stage.substr(0, 7));
      for (const double s : seconds) fmt::print(" {:>7.3f}", s);
      if (prediction.parallelism.count(stage))
        fmt::print(" {:>11.1f}", prediction.parallelism.at(stage));
      fmt::print("\n");
    }
    const SceneSolution s = solve_scene(scene, options);
    const double ff_rate = s.rays / s.stage_seconds.at("form_factors");
    const double raw = raw_occlusion_throughput(s.mesh, 20'000'000);
    fmt::print(
        "form-factor rays: {:.1f} M/s; raw Embree occlusion on facing-pair segments: {:.1f} M/s; "
        "ratio {:.2f} "
        "({} threads)\n",
        ff_rate / 1e6, raw / 1e6, ff_rate / raw, parallel::active_threads());
    fmt::print("wrote {0}/scaling.csv and {0}/scaling.svg\n", args.out);
    return 0;
  }
  const std::vector<SurfacePoint> points =
      args.points.empty() ? bench_points(scene, args.point_count, 1) : read_points(args.points);
  double noise = 0, local_noise = 0;
  const auto reference = cached_reference(scene, args, points, noise, local_noise);
  std::vector<BenchResult> results;
  // Errors of the smooth shading (what the PLY and the image show), then
  // of the patch values.
  fmt::print("{:<28} {:>9} {:>8} {:>11} {:>10} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}\n", "method",
             "label", "patches", "links", "rays", "time s", "rms err", "max err", "local",
             "flat rms", "flat loc");
  for (const BenchCase& c :
       default_sweep(scene, {.quick = args.quick, .adaptive_epsilon = args.adaptive_epsilon})) {
    if (!args.methods.empty() &&
        std::find(args.methods.begin(), args.methods.end(), c.method) == args.methods.end())
      continue;
    // A case beyond what the solver allows (the link budget, full rows'
    // patch limit) is reported and left out; the rest of the curve stands.
    try {
      results.push_back(run_case(scene, c, points, reference));
    } catch (const InputError& e) {
      fmt::print(stderr, "radiosity: bench: {} {} left out: {}\n", c.method, c.label, e.what());
      continue;
    }
    const BenchResult& r = results.back();
    fmt::print(
        "{:<28} {:>9} {:>8} {:>11} {:>10} {:>8.2f} {:>9.4f} {:>9.4f} {:>9.4f} {:>9.4f} {:>9.4f}\n",
        r.method, r.label, r.patches, r.links, r.rays, r.seconds, r.smooth.rms, r.smooth.max,
        r.smooth.rms_local, r.flat.rms, r.flat.rms_local);
  }
  write_results_csv(results, args.out + "/results.csv");
  write_points_csv(points, reference, results, args.out + "/points.csv");
  write_error_plot_svg(results, "error against time: " + args.scene, noise,
                       args.out + "/error_time.svg");
  fmt::print(
      "reference noise (RMS relative standard error): {:.4f}, local {:.4f}\nwrote "
      "{}/results.csv, {}/points.csv and {}/error_time.svg\n",
      noise, local_noise, args.out, args.out, args.out);
  return 0;
}

}  // namespace rad::app
