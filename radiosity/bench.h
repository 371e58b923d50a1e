// `radiosity bench`: error against an independent reference versus time,
// for a sweep of methods and resolutions, and thread scaling per stage.
// Computes and writes files; printing is the CLI's job.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "mesh/scene.h"
#include "radiosity/reference.h"
#include "radiosity/scene_solver.h"

namespace rad {

struct BenchCase {
  std::string method;  // curve name in the plot
  std::string label;   // this point of the curve
  SceneSolveOptions options;
};

// Error of one shading (luminance) at the reference points, relative to
// the mean reference luminance: RMS over the points and the largest; the
// median absolute error relative to the median reference, which a few
// points cannot set (on corridor.mgf three ceiling points beside its
// lamps, 14-50 times the mean, set the RMS and the mean itself); and the
// local RMS error, of |value - reference| / max(reference, mean): relative
// to the point's own radiosity where that is above the mean, so that a
// lamp's hot spot counts as much as any other point 10% off, not as 14-50
// of them.
struct PointErrors {
  double rms = 0, max = 0, median = 0, rms_local = 0;
  std::map<std::string, double> surface_rms;
  std::vector<double> values;  // per point (NaN where no patch was found)
};

struct BenchResult {
  std::string method, label;
  std::size_t patches = 0, links = 0, form_factor_bytes = 0;
  std::uint64_t rays = 0;
  long long iterations = 0;
  double residual = 0;
  std::map<std::string, double> stage_seconds;
  double seconds = 0;  // mesh + form factors + solve
  // What users see: the smooth vertex radiosity interpolated across the
  // patch at each point (the PLY's vertex colours, the rendered image);
  // and the patch's own value.
  PointErrors smooth, flat;
  std::vector<std::string> point_surfaces;  // of the patch each point was matched to
};

struct SweepOptions {
  bool quick = false;  // fewer points per curve
  // The hierarchical + adaptive curve's oracle tolerance (0: the solver's
  // default), for scenes whose default takes more memory than a pass may.
  double adaptive_epsilon = 0;
};

// The default sweep for a scene: mesh sizes for each form-factor method and
// the solvers at the default size.
std::vector<BenchCase> default_sweep(const mesh::Scene& scene, const SweepOptions& options = {});

// Area-weighted deterministic points (with normals) on the scene's polygons.
std::vector<SurfacePoint> bench_points(const mesh::Scene& scene, int count, std::uint64_t seed);

// For each point the patch of the point's side closest to it (-1: none).
std::vector<std::int64_t> patches_at(const mesh::PatchMesh& solved,
                                     const std::vector<SurfacePoint>& points);

// What a point's local error is relative to (BenchResult::rms_local_error):
// its reference radiosity where that is above the mean, else the mean.
double local_error_scale(double mean, double reference);

// Error of a solved mesh at reference points (each matched to the patch of
// its surface that contains it, patches_at), smooth and flat.
void measure_error(const mesh::PatchMesh& solved, const std::vector<SurfacePoint>& points,
                   const std::vector<ReferenceEstimate>& reference, BenchResult& result);

BenchResult run_case(const mesh::Scene& scene, const BenchCase& c,
                     const std::vector<SurfacePoint>& points,
                     const std::vector<ReferenceEstimate>& reference);

void write_results_csv(const std::vector<BenchResult>& results, const std::string& path);

// Per point: position, the reference luminance and its standard error, and
// each case's patch luminance there (a column per case): where the error is.
void write_points_csv(const std::vector<SurfacePoint>& points,
                      const std::vector<ReferenceEstimate>& reference,
                      const std::vector<BenchResult>& results, const std::string& path);
// Log-log error (RMS relative) against time, one curve per method.
void write_error_plot_svg(const std::vector<BenchResult>& results, const std::string& title,
                          double noise_floor, const std::string& path);

// Raw Embree occlusion-ray throughput (rays per second) on random segments
// between points of the scene's patches, with the current thread count.
double raw_occlusion_throughput(const mesh::PatchMesh& mesh, std::uint64_t rays);

}  // namespace rad
