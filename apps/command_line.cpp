// The `radiosity` command line: parses options into the structs of
// apps/commands.h and runs the subcommand.
#include "apps/command_line.h"

#include <fmt/core.h>
#include <CLI/CLI.hpp>

#include <algorithm>

#include "apps/commands.h"
#include "mesh/input_error.h"

namespace {

using namespace rad;
using namespace rad::app;

void add_output_options(CLI::App* cmd, OutputArgs& o, bool image_is_main) {
  if (image_is_main) {
    cmd->add_option("-o,--output", o.image,
                    "Output image (.png: 8-bit sRGB after exposure; .exr: linear float)")
        ->required();
  } else {
    cmd->add_option("-o,--output", o.ply,
                    "Solved mesh: .ply (per-vertex colour and radiosity), or .glb / .gltf "
                    "(glTF 2.0: COLOR_0 and _RADIOSITY per vertex, unlit)");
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

namespace rad::app {

int run_command_line(int argc, const char* const* argv) {
  CLI::App app{"radiosity: diffuse global illumination by the radiosity method"};
  app.require_subcommand(1);
  SolveArgs solve;
  RenderArgs render;
  auto* solve_cmd =
      app.add_subcommand("solve", "Mesh a scene, compute form factors, solve, write results");
  solve_cmd
      ->add_option("scene", solve.scene,
                   "'cornell' (built-in Cornell box), or an OBJ, MGF or glTF (.gltf, .glb) file")
      ->required();
  solve_cmd->add_option("--max-edge", solve.max_edge,
                        "Longest patch edge (default: scene diagonal / 20; hierarchical: of "
                        "the top elements, diagonal / 6)");
  solve_cmd->add_flag("!--no-contact-edges", solve.contact_edges,
                      "Mesh without the edges where surfaces touch (a block's footprint on the "
                      "floor); patches may then straddle lit and hidden parts");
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
  auto add_hierarchical_options = [](CLI::App* cmd, SolveArgs& a) {
    cmd->add_option(
           "--epsilon", a.epsilon,
           "Hierarchical: refine links transporting more than this fraction of the emitted power")
        ->capture_default_str();
    cmd->add_option("--min-area", a.min_area,
                    "Hierarchical: smallest element, as a fraction of the scene's surface area")
        ->capture_default_str();
    cmd->add_option("--max-links", a.max_links,
                    "Hierarchical: link budget; where the next step of epsilon (4x) is "
                    "predicted to pass it, the refinement ends at the epsilon reached or half "
                    "a step finer, with a warning (0: none)")
        ->capture_default_str();
    cmd->add_flag("--cluster-receivers", a.cluster_receivers,
                  "Hierarchical: planar clusters receive from far sources where nothing lies in "
                  "the link's shaft (no shadow on part of a cluster is lost)");
    cmd->add_flag("!--no-smooth-links", a.smooth_links,
                  "Hierarchical: refine by BF alone (split every link over the threshold, also "
                  "where its kernel hardly varies over its ends)");
    cmd->add_flag("!--no-final-gather", a.final_gather,
                  "Hierarchical: leave out the last per-leaf gather over the ancestors' links "
                  "(leaves then show the level their links ended at)");
  };
  add_hierarchical_options(solve_cmd, solve);
  solve_cmd
      ->add_option("--hemicube-res", solve.hemicube_resolution,
                   "Hemicube pixels along the top face")
      ->capture_default_str();
  solve_cmd
      ->add_option("--block-size", solve.block_size,
                   "Block Gauss-Seidel: patches per block (rows of a block run in parallel)")
      ->capture_default_str();
  solve_cmd->add_option("--trace", solve.out.trace,
                        "Record every parallel loop's chunks (start, end, worker) and the named "
                        "serial steps between them, per stage, as a Chrome trace (.json: "
                        "Perfetto, chrome://tracing); with --report, each stage's work, span and "
                        "serial time by step");
  solve_cmd->add_option("--threads", solve.threads,
                        "Worker threads (default: all cores); results do not depend on it");
  solve_cmd->add_option("--seed", solve.seed, "Seed of the jittered sampling")
      ->capture_default_str();
  auto add_adaptive_options = [](CLI::App* cmd, SolveArgs& a) {
    cmd->add_option("--variation", a.variation,
                    "Adaptive: refine patches whose luminance differs from a neighbour's by more "
                    "than this fraction of the mean")
        ->capture_default_str();
    cmd->add_option("--max-patches", a.max_patches,
                    "Adaptive: patch budget (full rows, and --remesh's top elements)")
        ->capture_default_str();
    cmd->add_option("--leaf-growth", a.leaf_growth,
                    "Adaptive, hierarchical: leaves at most this many times the uniform solve's")
        ->capture_default_str();
    cmd->add_flag("--remesh", a.remesh,
                  "Adaptive, hierarchical: re-mesh the top elements each pass (a new hierarchy "
                  "per pass) instead of refining the hierarchy's own leaves");
    cmd->add_option("--max-passes", a.max_passes, "Adaptive: mesh-solve passes at most")
        ->capture_default_str();
    cmd->add_option("--min-edge", a.min_edge,
                    "Adaptive: smallest target edge (default: start edge / 32)");
  };
  solve_cmd->add_flag("--adaptive", solve.adaptive,
                      "Refine where the lighting varies: full rows re-mesh (--max-edge is the "
                      "start); hierarchical refines its leaves' links (variation passes)");
  add_adaptive_options(solve_cmd, solve);
  add_output_options(solve_cmd, solve.out, false);

  SolveArgs adaptive_mesh;
  adaptive_mesh.adaptive = true;
  adaptive_mesh.solver = "gauss-seidel";  // the mesh's own patches, solved with full rows
  adaptive_mesh.remesh = true;            // a meshing command: the top elements are its mesh
  auto* mesh_cmd = app.add_subcommand(
      "mesh", "Adaptive meshing: mesh, solve, refine where the lighting varies, repeat");
  mesh_cmd->add_option("scene", adaptive_mesh.scene, "'cornell', or an OBJ, MGF or glTF file")
      ->required();
  mesh_cmd
      ->add_option("-o,--output", adaptive_mesh.out.ply,
                   "Refined mesh: .ply (per face: surface id, area, radiosity), .glb or .gltf")
      ->required();
  mesh_cmd->add_option("--max-edge", adaptive_mesh.max_edge,
                       "Edge of the first pass (default: scene diagonal / 10)");
  add_adaptive_options(mesh_cmd, adaptive_mesh);
  mesh_cmd->add_flag("!--no-contact-edges", adaptive_mesh.contact_edges,
                     "Mesh without the edges where surfaces touch");
  mesh_cmd
      ->add_option("--solver", adaptive_mesh.solver,
                   "Solver of each pass: gauss-seidel (full rows) or hierarchical (the mesh is "
                   "its top elements, the output its leaves)")
      ->capture_default_str();
  add_hierarchical_options(mesh_cmd, adaptive_mesh);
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
  reference_cmd->add_option("scene", reference.scene, "'cornell', or an OBJ, MGF or glTF file")
      ->required();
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
  bench_cmd->add_option("scene", bench.scene, "'cornell', or an OBJ, MGF or glTF file")->required();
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
                   "hierarchical-adaptive, hierarchical-remesh, hierarchical-receivers, "
                   "raytrace+<solver>)")
      ->delimiter(',');
  bench_cmd->add_flag("--scaling", bench.scaling,
                      "Time each stage with 1, 2, 4, ... threads instead");
  bench_cmd->add_option("--threads", bench.threads, "Most threads to use (default: all cores)");
  bench_cmd->add_option("--adaptive-epsilon", bench.adaptive_epsilon,
                        "Oracle tolerance of the hierarchical-adaptive curve (default: the "
                        "solver's, 4e-6)");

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
  // A file option given an empty name would silently write nothing.
  for (CLI::App* cmd : {solve_cmd, mesh_cmd, render_cmd, reference_cmd, bench_cmd}) {
    if (!*cmd) continue;
    for (const CLI::Option* option : cmd->get_options())
      if (option->count() > 0 && option->get_items_expected_max() >= 1 &&
          std::ranges::any_of(option->results(), [](const std::string& r) { return r.empty(); })) {
        fmt::print(stderr, "radiosity: error: {}: needs a value, not an empty one\n",
                   option->get_name());
        return 2;
      }
  }
  // The hierarchical variation passes have no patch budget or edge: say
  // so rather than ignore what the user asked for.
  for (const char* name : {"--max-patches", "--min-edge"})
    if (solve_cmd->count(name) > 0) solve.unused_adaptive_options.push_back(name);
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

}  // namespace rad::app
