// The whole solve of one scene: mesh, form factors, solve, smooth shading.
// Timing per stage and counts are returned for the summary and reports.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "mesh/mesher.h"
#include "mesh/patch_mesh.h"
#include "mesh/scene.h"
#include "radiosity/adaptive.h"
#include "radiosity/form_factor.h"
#include "radiosity/hierarchical.h"
#include "radiosity/progress.h"
#include "radiosity/solver.h"

namespace rad {

struct SceneSolveOptions {
  mesh::MeshOptions mesh;
  FormFactorOptions form_factors;
  SolveOptions solve;
  HierarchicalOptions hierarchical;  // used when solve.solver is Hierarchical
  AdaptiveOptions adaptive;          // mesh, solve, refine, repeat (full-row solvers)
  // Full-matrix solvers refuse meshes larger than this (about 5 GB of rows).
  std::size_t max_full_patches = 40000;
  // The hierarchical solver's top elements are refused before meshing
  // beyond this (a lower bound on the count is checked: meshes come out
  // about 2.2 times above it): office3's 294,000 take 8 GB solved today.
  std::size_t max_top_patches = 2'000'000;
};

struct SceneSolution {
  mesh::PatchMesh mesh;  // with patch and vertex radiosity
  // Adaptive with the hierarchical solver: the last pass's meshed top
  // elements (`mesh` holds its leaves); empty otherwise.
  mesh::PatchMesh top_mesh;
  mesh::MeshStats mesh_stats;
  std::size_t links = 0;  // stored form-factor entries
  std::uint64_t rays = 0;
  std::size_t form_factor_bytes = 0;  // or the links' and elements' bytes (hierarchical)
  std::size_t bvh_bytes = 0;          // Embree's over the patches (or top elements)
  HierarchicalStats hierarchical;
  SolveResult solve;
  std::map<std::string, double> stage_seconds;  // "mesh", "form_factors", "solve"
  std::vector<AdaptivePass> adaptive_passes;    // one per pass when adaptive
  // Receivers found enclosed (coverage.h) whose factors were normalised to
  // 1 (full-row patches, or leaves), and the largest |sum of factors - 1|
  // among them before.
  std::size_t normalised = 0;
  double normalised_deviation = 0;
};

SceneSolution solve_scene(const mesh::Scene& scene, const SceneSolveOptions& options,
                          const ProgressFn& progress = {});

// Stopwatch for stage timings (steady clock, seconds).
class Stopwatch {
 public:
  Stopwatch();
  double seconds() const;
  void restart();

 private:
  std::int64_t start_ns_;
};

}  // namespace rad
