// The `radiosity` subcommands: their options as structs (filled by the
// command line in apps/command_line.cpp) and the functions that run them. The
// only code that prints, besides main's error messages.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mesh/cornell.h"
#include "mesh/input_error.h"
#include "radiosity/scene_solver.h"

namespace rad::app {

struct CameraArgs {
  std::vector<double> values;  // eye(3) target(3) up(3) fov
  // Checked before anything reaches Embree (whose assertions abort on
  // rays from non-finite or 1e300 origins): coordinates within 1e12, a
  // field of view strictly between 0 and 180 degrees, a target apart from
  // the eye and an up vector off the line of sight.
  std::optional<mesh::CameraSpec> spec() const;
};

struct OutputArgs {
  std::string ply, off, image, report;
  std::string trace;  // Chrome trace-event JSON of the parallel loops (solve)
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
  bool contact_edges = true;
  std::string solver = "hierarchical";
  double tolerance = 1e-4;
  int samples = 4;
  std::string form_factors = "raytrace";
  double epsilon = HierarchicalOptions{}.epsilon;
  double min_area = HierarchicalOptions{}.min_area;
  std::size_t max_links = HierarchicalOptions{}.max_links;
  bool cluster_receivers = false;
  bool smooth_links = true;
  bool final_gather = true;
  int hemicube_resolution = 64;
  std::size_t block_size = SolveOptions{}.block_size;
  int threads = 0;
  std::uint64_t seed = 1;
  bool adaptive = false;
  double variation = AdaptiveOptions{}.variation;
  std::size_t max_patches = AdaptiveOptions{}.max_patches;
  int max_passes = AdaptiveOptions{}.max_passes;
  double min_edge = 0;
  double leaf_growth = HierarchicalOptions{}.max_leaf_growth;
  bool remesh = false;
  // Options given on the command line that the chosen loop does not use.
  std::vector<std::string> unused_adaptive_options;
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
  double adaptive_epsilon = 0;  // 0: the hierarchical default
};

struct RenderArgs {
  std::string ply;
  OutputArgs out;
};

// Each returns the process exit code; input errors are thrown (InputError).
int run_solve(const SolveArgs& args);  // also `mesh` (adaptive set)
int run_render(const RenderArgs& args);
int run_reference(const ReferenceArgs& args);
int run_bench(const BenchArgs& args);

}  // namespace rad::app
