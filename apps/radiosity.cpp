// The `radiosity` command line: parses options into structs and calls the
// libraries. The only place that prints.
#include <sys/resource.h>

#include <fmt/core.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "apps/progress_bar.h"
#include "mesh/atomic_file.h"
#include "mesh/cornell.h"
#include "mesh/input_error.h"
#include "mesh/ply_io.h"
#include "mesh/scene.h"
#include "parallel/threading.h"
#include "radiosity/bench.h"
#include "radiosity/image_io.h"
#include "radiosity/reference.h"
#include "radiosity/render.h"
#include "radiosity/scene_solver.h"
#include "radiosity/shading.h"

namespace {

using namespace rad;

struct CameraArgs {
  std::vector<double> values;  // eye(3) target(3) up(3) fov
  std::optional<mesh::CameraSpec> spec() const {
    if (values.empty()) return std::nullopt;
    if (values.size() != 10)
      throw InputError("--camera",
                       "expects 10 numbers: eye x y z, target x y z, up x y z, vertical fov");
    return mesh::CameraSpec{{values[0], values[1], values[2]},
                            {values[3], values[4], values[5]},
                            {values[6], values[7], values[8]},
                            values[9]};
  }
};

struct OutputArgs {
  std::string ply, off, image, report;
  bool ascii = false;
  bool quiet = false;
  int width = 512, height = 512;
  std::string shading = "smooth";
  double exposure = 0;  // 0: automatic
  CameraArgs camera;
};

struct SolveArgs {
  std::string scene;
  double max_edge = 0;
  std::string solver = "gauss-seidel";
  double tolerance = 1e-4;
  int samples = 4;
  std::string form_factors = "raytrace";
  double epsilon = HierarchicalOptions{}.epsilon;
  double min_area = HierarchicalOptions{}.min_area;
  int hemicube_resolution = 64;
  std::size_t block_size = SolveOptions{}.block_size;
  int threads = 0;
  std::uint64_t seed = 1;
  bool adaptive = false;
  double variation = AdaptiveOptions{}.variation;
  std::size_t max_patches = AdaptiveOptions{}.max_patches;
  int max_passes = AdaptiveOptions{}.max_passes;
  double min_edge = 0;
  OutputArgs out;
};

struct ReferenceArgs {
  std::string scene, points, output;
  int samples = 4096;
  std::uint64_t seed = 1;
  int threads = 0;
  bool quiet = false;
};

struct BenchArgs {
  std::string scene, out, points;
  std::vector<std::string> methods;  // empty: every curve of the sweep
  int point_count = 64;
  int reference_samples = 16384;
  bool quick = false;
  bool scaling = false;
  int threads = 0;
};

struct RenderArgs {
  std::string ply;
  OutputArgs out;
};

long long peak_memory_bytes() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<long long>(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

void check_extension(const std::string& path, std::initializer_list<const char*> allowed,
                     const char* option) {
  if (path.empty()) return;
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* a : allowed)
    if (ext == a) return;
  std::string list;
  for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
  throw InputError(path, std::string(option) + " expects a file ending in " + list);
}

void check_outputs(const OutputArgs& o) {
  check_extension(o.ply, {".ply"}, "-o");
  check_extension(o.off, {".off"}, "--off");
  check_extension(o.image, {".png", ".exr"}, "--image");
  check_extension(o.report, {".json"}, "--report");
  parse_shading(o.shading);
  o.camera.spec();
  if (o.width < 1 || o.height < 1 || o.width > 16384 || o.height > 16384)
    throw InputError("--size", "image size must be between 1 and 16384 pixels");
}

void write_report(const std::string& path, const nlohmann::json& report) {
  mesh::AtomicFile file(path);
  file.stream(std::ios::out) << report.dump(2) << '\n';
  file.commit();
}

// Writes whatever outputs were asked for; fills the timings.
void write_outputs(mesh::PatchMesh& patches, const OutputArgs& o,
                   std::optional<mesh::CameraSpec> camera, double exposure, app::ProgressBar& bar,
                   nlohmann::json& report) {
  Stopwatch clock;
  if (!o.image.empty()) {
    const mesh::CameraSpec cam = o.camera.spec().value_or(camera.value_or(frame_camera(patches)));
    std::uint64_t rays = 0;
    const Image image =
        render_image(patches, cam,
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
  const mesh::ExportOptions export_options{.ascii = o.ascii, .exposure = exposure};
  if (!o.ply.empty()) mesh::write_ply(patches, o.ply, export_options);
  if (!o.off.empty()) mesh::write_off(patches, o.off, export_options);
  if (!o.ply.empty() || !o.off.empty()) report["stages"]["write"] = clock.seconds();
}

int run_solve(const SolveArgs& args) {
  check_outputs(args.out);
  const SolverKind solver = parse_solver(args.solver);
  parse_form_factor_method(args.form_factors);
  if (args.hemicube_resolution < 2 || args.hemicube_resolution > 4096)
    throw InputError("--hemicube-res", "must be between 2 and 4096");
  if (!(args.tolerance > 0)) throw InputError("--tolerance", "must be positive");
  if (args.samples < 1 || args.samples > 1024)
    throw InputError("--samples", "must be between 1 and 1024");
  if (args.max_edge < 0) throw InputError("--max-edge", "must be positive");
  if (args.block_size < 1 || args.block_size > 65536)
    throw InputError("--block-size", "must be between 1 and 65536");
  if (!(args.epsilon > 0) || !(args.min_area > 0) || args.min_area >= 1)
    throw InputError("--epsilon",
                     "--epsilon and --min-area must be positive (and --min-area below 1)");
  if (args.adaptive) {
    if (solver == SolverKind::Hierarchical)
      throw InputError("--adaptive",
                       "adaptive meshing runs with the full-row solvers (the hierarchical solver "
                       "refines its own elements)");
    if (!(args.variation > 0)) throw InputError("--variation", "must be positive");
    if (args.max_patches < 1 || args.max_patches > SceneSolveOptions{}.max_full_patches)
      throw InputError("--max-patches", fmt::format("must be between 1 and {}",
                                                    SceneSolveOptions{}.max_full_patches));
    if (args.max_passes < 1 || args.max_passes > 20)
      throw InputError("--max-passes", "must be between 1 and 20");
    if (args.min_edge < 0) throw InputError("--min-edge", "must be positive");
  }
  parallel::ThreadLimit threads(args.threads);
  app::ProgressBar bar(!args.out.quiet);
  nlohmann::json report;
  Stopwatch total, clock;

  mesh::Scene scene = mesh::load_scene(args.scene);
  report["stages"]["load"] = clock.seconds();
  for (const std::string& w : scene.warnings) fmt::print(stderr, "radiosity: warning: {}\n", w);

  SceneSolution solution = [&] {
    SceneSolution s = solve_scene(
        scene,
        {.mesh = {.max_edge = args.max_edge},
         .form_factors = {.method = parse_form_factor_method(args.form_factors),
                          .hemicube_resolution = args.hemicube_resolution,
                          .samples = args.samples,
                          .seed = args.seed},
         .solve = {.solver = solver, .tolerance = args.tolerance, .block_size = args.block_size},
         .hierarchical = {.epsilon = args.epsilon, .min_area = args.min_area},
         .adaptive = {.enabled = args.adaptive,
                      .variation = args.variation,
                      .max_patches = args.max_patches,
                      .max_passes = args.max_passes,
                      .start_edge = args.max_edge,
                      .min_edge = args.min_edge}},
        [&](std::string_view stage, double f) { bar.update(stage, f); });
    bar.clear();
    return s;
  }();
  for (const auto& [stage, seconds] : solution.stage_seconds) report["stages"][stage] = seconds;
  for (const std::string& w : solution.mesh_stats.warnings)
    fmt::print(stderr, "radiosity: warning: {}: {}\n", args.scene, w);
  mesh::PatchMesh& patches = solution.mesh;
  const double exposure = args.out.exposure > 0 ? args.out.exposure : auto_exposure(patches);
  std::optional<mesh::CameraSpec> camera;
  if (args.scene == "cornell") camera = mesh::cornell_camera();
  write_outputs(patches, args.out, camera, exposure, bar, report);

  report["scene"] = args.scene;
  report["patches"] = solution.mesh.patch_count();
  report["surfaces"] = solution.mesh_stats.surfaces;
  report["vertices"] = solution.mesh.vertex_count();
  report["max_edge"] = solution.mesh_stats.max_edge;
  report["min_angle_degrees"] = solution.mesh_stats.min_angle_degrees;
  report["links"] = solution.links;
  report["form_factor_bytes"] = solution.form_factor_bytes;
  report["rays"] = solution.rays;
  report["solver"] = solver_name(solver);
  report["form_factor_method"] = args.form_factors;
  report["iterations"] = solution.solve.iterations;
  report["residual"] = solution.solve.residual;
  report["converged"] = solution.solve.converged;
  report["threads"] = parallel::active_threads();
  report["seed"] = args.seed;
  report["exposure"] = exposure;
  report["total_seconds"] = total.seconds();
  report["peak_memory_bytes"] = peak_memory_bytes();
  for (const AdaptivePass& pass : solution.adaptive_passes)
    report["adaptive_passes"].push_back({{"patches", pass.patches},
                                         {"marked", pass.marked},
                                         {"max_variation", pass.max_variation},
                                         {"min_angle_degrees", pass.min_angle_degrees},
                                         {"seconds", pass.seconds}});
  if (!args.out.report.empty()) write_report(args.out.report, report);

  if (!args.out.quiet) {
    for (std::size_t k = 0; k < solution.adaptive_passes.size(); ++k) {
      const AdaptivePass& pass = solution.adaptive_passes[k];
      fmt::print(
          "pass {}: {:>6} patches, {:>5} marked, max variation {:.3f}, min angle {:.1f} deg, "
          "{:.2f}s\n",
          k + 1, pass.patches, pass.marked, pass.max_variation, pass.min_angle_degrees,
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
    fmt::print("{}: {} patches on {} surfaces (max edge {:.4g}, min angle {:.1f} deg)\n",
               args.scene, solution.mesh.patch_count(), solution.mesh_stats.surfaces,
               solution.mesh_stats.max_edge, solution.mesh_stats.min_angle_degrees);
    fmt::print("form factors: {} entries ({:.1f} MB), {} rays\n", solution.links,
               solution.form_factor_bytes / 1e6, solution.rays);
    fmt::print("{}: {} iterations, residual {:.3g}{}\n", solver_name(solver),
               solution.solve.iterations, solution.solve.residual,
               solution.solve.converged ? "" : " (NOT converged)");
    fmt::print(
        "time: load {:.2f}s, mesh {:.2f}s, form factors {:.2f}s, solve {:.2f}s, render {:.2f}s, "
        "write {:.2f}s; total {:.2f}s on {} threads, peak memory {:.0f} MB\n",
        stage("load"), stage("mesh"), stage("form_factors"), stage("solve"), stage("render"),
        stage("write"), total.seconds(), parallel::active_threads(), peak_memory_bytes() / 1e6);
    for (const std::string* path :
         {&args.out.ply, &args.out.off, &args.out.image, &args.out.report})
      if (!path->empty()) fmt::print("wrote {}\n", *path);
  }
  return solution.solve.converged ? 0 : 1;
}

int run_render(const RenderArgs& args) {
  check_outputs(args.out);
  if (args.out.image.empty())
    throw InputError("-o", "render needs an output image (-o image.png|image.exr)");
  app::ProgressBar bar(!args.out.quiet);
  nlohmann::json report;
  Stopwatch clock;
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
  report["patches"] = contents.mesh.patch_count();
  report["peak_memory_bytes"] = peak_memory_bytes();
  if (!args.out.report.empty()) write_report(args.out.report, report);
  if (!args.out.quiet)
    fmt::print("rendered {} patches to {}\n", contents.mesh.patch_count(), args.out.image);
  return 0;
}

int run_reference(const ReferenceArgs& args) {
  check_extension(args.output, {".csv"}, "-o");
  if (args.samples < 1) throw InputError("--samples", "must be positive");
  parallel::ThreadLimit threads(args.threads);
  app::ProgressBar bar(!args.quiet);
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

// The reference for a scene is computed once and cached in the output folder.
std::vector<ReferenceEstimate> cached_reference(const mesh::Scene& scene, const BenchArgs& args,
                                                const std::vector<SurfacePoint>& points,
                                                double& noise) {
  const std::string key_path = args.out + "/reference_key.txt",
                    csv_path = args.out + "/reference.csv";
  std::string key = fmt::format("scene={} points={} count={} samples={}\n", args.scene,
                                args.points.empty() ? "auto" : args.points, points.size(),
                                args.reference_samples);
  std::vector<ReferenceEstimate> reference;
  std::ifstream key_in(key_path);
  std::string old_key((std::istreambuf_iterator<char>(key_in)), std::istreambuf_iterator<char>());
  if (old_key == key && std::filesystem::exists(csv_path)) reference = read_reference_csv(csv_path);
  if (reference.size() != points.size()) {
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
  return reference;
}

int run_bench(const BenchArgs& args) {
  std::filesystem::create_directories(args.out);
  parallel::ThreadLimit threads(args.threads);
  const mesh::Scene scene = mesh::load_scene(args.scene);
  for (const std::string& w : scene.warnings) fmt::print(stderr, "radiosity: warning: {}\n", w);
  if (args.scaling) {
    const int max_threads = args.threads > 0 ? args.threads : parallel::hardware_threads();
    const SceneSolveOptions options{.solve = {.solver = SolverKind::BlockGaussSeidel}};
    const auto rows = run_scaling(scene, options, max_threads);
    write_scaling_csv(rows, args.out + "/scaling.csv");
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
    const SceneSolution s = solve_scene(scene, options);
    const double ff_rate = s.rays / s.stage_seconds.at("form_factors");
    const double raw = raw_occlusion_throughput(s.mesh, 20'000'000);
    fmt::print(
        "form-factor rays: {:.1f} M/s; raw Embree occlusion on facing-pair segments: {:.1f} M/s; "
        "ratio {:.2f} "
        "({} threads)\n",
        ff_rate / 1e6, raw / 1e6, ff_rate / raw, parallel::active_threads());
    fmt::print("wrote {}/scaling.csv\n", args.out);
    return 0;
  }
  const std::vector<SurfacePoint> points =
      args.points.empty() ? bench_points(scene, args.point_count, 1) : read_points(args.points);
  double noise = 0;
  const auto reference = cached_reference(scene, args, points, noise);
  std::vector<BenchResult> results;
  fmt::print("{:<28} {:>9} {:>8} {:>11} {:>10} {:>8} {:>9} {:>9}\n", "method", "label", "patches",
             "links", "rays", "time s", "rms err", "max err");
  for (const BenchCase& c : default_sweep(scene, args.quick)) {
    if (!args.methods.empty() &&
        std::find(args.methods.begin(), args.methods.end(), c.method) == args.methods.end())
      continue;
    results.push_back(run_case(scene, c, points, reference));
    const BenchResult& r = results.back();
    fmt::print("{:<28} {:>9} {:>8} {:>11} {:>10} {:>8.2f} {:>9.4f} {:>9.4f}\n", r.method, r.label,
               r.patches, r.links, r.rays, r.seconds, r.rms_error, r.max_error);
  }
  write_results_csv(results, args.out + "/results.csv");
  write_error_plot_svg(results, "error against time: " + args.scene, noise,
                       args.out + "/error_time.svg");
  fmt::print(
      "reference noise (RMS relative standard error): {:.4f}\nwrote {}/results.csv and "
      "{}/error_time.svg\n",
      noise, args.out, args.out);
  return 0;
}

void add_output_options(CLI::App* cmd, OutputArgs& o, bool image_is_main) {
  if (image_is_main) {
    cmd->add_option("-o,--output", o.image,
                    "Output image (.png: 8-bit sRGB after exposure; .exr: linear float)")
        ->required();
  } else {
    cmd->add_option("-o,--output", o.ply, "Solved mesh as PLY (per-vertex colour and radiosity)");
    cmd->add_option("--off", o.off, "Solved mesh as COFF (vertex colours)");
    cmd->add_option("--image", o.image, "Render an image: .png (sRGB) or .exr (linear)");
    cmd->add_flag("--ascii", o.ascii, "Write ASCII PLY instead of binary");
    cmd->add_option("--report", o.report, "Write a JSON report (counts, stage seconds, memory)");
  }
  cmd->add_option(
         "--camera", o.camera.values,
         "Camera: eye x y z, target x y z, up x y z, vertical fov in degrees (default: the "
         "published Cornell camera for 'cornell', else framed automatically)")
      ->expected(10);
  cmd->add_option("--shading", o.shading, "smooth (vertex averaging) or flat")
      ->capture_default_str();
  cmd->add_option("--width", o.width, "Image width in pixels")->capture_default_str();
  cmd->add_option("--height", o.height, "Image height in pixels")->capture_default_str();
  cmd->add_option(
      "--exposure", o.exposure,
      "Display scale: colour = sRGB(clamp(exposure * radiosity)); default maps the 99th "
      "percentile of lit-patch luminance to white");
  cmd->add_flag("-q,--quiet", o.quiet, "No progress bars, no summary");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"radiosity: diffuse global illumination by the radiosity method"};
  app.require_subcommand(1);
  SolveArgs solve;
  RenderArgs render;
  auto* solve_cmd =
      app.add_subcommand("solve", "Mesh a scene, compute form factors, solve, write results");
  solve_cmd->add_option("scene", solve.scene, "'cornell' (built-in Cornell box) or an OBJ file")
      ->required();
  solve_cmd->add_option("--max-edge", solve.max_edge,
                        "Longest patch edge (default: scene diagonal / 20)");
  solve_cmd
      ->add_option("--solver", solve.solver,
                   "gauss-seidel, block-gauss-seidel (parallel), jacobi, southwell, direct (dense, "
                   "small n) or hierarchical")
      ->capture_default_str();
  solve_cmd
      ->add_option("--tolerance", solve.tolerance,
                   "Relative residual (unbalanced / emitted power) to stop at")
      ->capture_default_str();
  solve_cmd
      ->add_option("--samples", solve.samples,
                   "Form-factor sample points per patch (each with a shadow ray)")
      ->capture_default_str();
  solve_cmd
      ->add_option(
          "--form-factors", solve.form_factors,
          "raytrace (jittered, analytic near pairs), analytic (Lambert + quadrature) or hemicube")
      ->capture_default_str();
  solve_cmd
      ->add_option(
          "--epsilon", solve.epsilon,
          "Hierarchical: refine links transporting more than this fraction of the emitted power")
      ->capture_default_str();
  solve_cmd
      ->add_option("--min-area", solve.min_area,
                   "Hierarchical: smallest element, as a fraction of the scene's surface area")
      ->capture_default_str();
  solve_cmd
      ->add_option("--hemicube-res", solve.hemicube_resolution,
                   "Hemicube pixels along the top face")
      ->capture_default_str();
  solve_cmd
      ->add_option("--block-size", solve.block_size,
                   "Block Gauss-Seidel: patches per block (rows of a block run in parallel)")
      ->capture_default_str();
  solve_cmd->add_option("--threads", solve.threads,
                        "Worker threads (default: all cores); results do not depend on it");
  solve_cmd->add_option("--seed", solve.seed, "Seed of the jittered sampling")
      ->capture_default_str();
  auto add_adaptive_options = [](CLI::App* cmd, SolveArgs& a) {
    cmd->add_option("--variation", a.variation,
                    "Adaptive: refine patches whose luminance differs from a neighbour's by more "
                    "than this fraction of the mean")
        ->capture_default_str();
    cmd->add_option("--max-patches", a.max_patches, "Adaptive: patch budget")
        ->capture_default_str();
    cmd->add_option("--max-passes", a.max_passes, "Adaptive: mesh-solve passes at most")
        ->capture_default_str();
    cmd->add_option("--min-edge", a.min_edge,
                    "Adaptive: smallest target edge (default: start edge / 32)");
  };
  solve_cmd->add_flag("--adaptive", solve.adaptive,
                      "Refine the mesh where the lighting varies (--max-edge is the start)");
  add_adaptive_options(solve_cmd, solve);
  add_output_options(solve_cmd, solve.out, false);

  SolveArgs adaptive_mesh;
  adaptive_mesh.adaptive = true;
  auto* mesh_cmd = app.add_subcommand(
      "mesh", "Adaptive meshing: mesh, solve, refine where the lighting varies, repeat");
  mesh_cmd->add_option("scene", adaptive_mesh.scene, "'cornell', an OBJ or an MGF file")
      ->required();
  mesh_cmd
      ->add_option("-o,--output", adaptive_mesh.out.ply,
                   "Refined mesh as PLY (per face: surface id, area, radiosity)")
      ->required();
  mesh_cmd->add_option("--max-edge", adaptive_mesh.max_edge,
                       "Edge of the first pass (default: scene diagonal / 10)");
  add_adaptive_options(mesh_cmd, adaptive_mesh);
  mesh_cmd->add_option("--threads", adaptive_mesh.threads, "Worker threads (default: all cores)");
  mesh_cmd->add_option("--seed", adaptive_mesh.seed, "Seed of the jittered sampling")
      ->capture_default_str();
  mesh_cmd->add_option("--off", adaptive_mesh.out.off, "Also as COFF (vertex colours)");
  mesh_cmd->add_flag("--ascii", adaptive_mesh.out.ascii, "Write ASCII PLY instead of binary");
  mesh_cmd->add_option("--report", adaptive_mesh.out.report, "JSON report with the passes");
  mesh_cmd->add_flag("-q,--quiet", adaptive_mesh.out.quiet, "No progress bars, no summary");

  auto* render_cmd =
      app.add_subcommand("render", "Render an already solved PLY again, without solving");
  render_cmd->add_option("ply", render.ply, "A PLY written by 'radiosity solve'")->required();
  add_output_options(render_cmd, render.out, true);

  ReferenceArgs reference;
  auto* reference_cmd = app.add_subcommand(
      "reference",
      "Unbiased path-traced radiosity at given surface points, with standard errors (a check)");
  reference_cmd->add_option("scene", reference.scene, "'cornell' or an OBJ file")->required();
  reference_cmd
      ->add_option("--points", reference.points,
                   "Points, one per line: x y z [nx ny nz]; # comments")
      ->required();
  reference_cmd->add_option("-o,--output", reference.output, "CSV of estimates and standard errors")
      ->required();
  reference_cmd->add_option("--samples", reference.samples, "Paths per point")
      ->capture_default_str();
  reference_cmd->add_option("--seed", reference.seed, "Seed")->capture_default_str();
  reference_cmd->add_option("--threads", reference.threads,
                            "Worker threads (results do not depend on it)");
  reference_cmd->add_flag("-q,--quiet", reference.quiet, "No progress bar, no summary");

  BenchArgs bench;
  auto* bench_cmd = app.add_subcommand(
      "bench", "Error against an independent reference versus time; thread scaling");
  bench_cmd->add_option("scene", bench.scene, "'cornell' or an OBJ file")->required();
  bench_cmd
      ->add_option("--out", bench.out,
                   "Folder for results.csv, error_time.svg, the cached reference")
      ->required();
  bench_cmd->add_option("--reference", bench.points,
                        "Reference points file (default: area-weighted points)");
  bench_cmd->add_option("--points", bench.point_count, "Number of automatic reference points")
      ->capture_default_str();
  bench_cmd->add_option("--reference-samples", bench.reference_samples, "Paths per reference point")
      ->capture_default_str();
  bench_cmd->add_flag("--quick", bench.quick, "A short sweep");
  bench_cmd
      ->add_option("--methods", bench.methods,
                   "Only these curves (raytrace, analytic, hemicube-64, hierarchical, adaptive, "
                   "raytrace+<solver>)")
      ->delimiter(',');
  bench_cmd->add_flag("--scaling", bench.scaling,
                      "Time each stage with 1, 2, 4, ... threads instead");
  bench_cmd->add_option("--threads", bench.threads, "Most threads to use (default: all cores)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    return app.exit(CLI::CallForHelp());
  } catch (const CLI::CallForAllHelp&) {
    return app.exit(CLI::CallForAllHelp());
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    fmt::print(stderr, "radiosity: error: {} (see 'radiosity --help')\n", e.what());
    return 2;
  }
  try {
    if (*solve_cmd) return run_solve(solve);
    if (*mesh_cmd) return run_solve(adaptive_mesh);
    if (*render_cmd) return run_render(render);
    if (*reference_cmd) return run_reference(reference);
    if (*bench_cmd) return run_bench(bench);
  } catch (const InputError& e) {
    fmt::print(stderr, "radiosity: error: {}\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    fmt::print(stderr, "radiosity: error: internal: {}\n", e.what());
    return 3;
  }
  return 0;
}
