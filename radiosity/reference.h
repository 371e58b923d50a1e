// An independent reference: unbiased Monte Carlo estimates of the radiosity
// at given surface points, by path tracing the same diffuse scene (Embree
// rays, next-event estimation toward the emitters combined with cosine
// sampling by multiple importance sampling, Russian roulette). It
// shares the scene loader and ray casting with the solver, nothing of the
// patch discretisation, form factors or solvers: the scene's polygons are
// only split into their outline's triangles (no refinement) for the rays.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "mesh/geometry.h"
#include "mesh/scene.h"
#include "radiosity/progress.h"

namespace rad {

struct SurfacePoint {
  Vec3 position;
  Vec3 normal;  // zero when the file gave none
  int line = 0;
};

// Reads `x y z` or `x y z nx ny nz` per line; blank lines and # comments
// allowed. Throws InputError naming the file and line.
std::vector<SurfacePoint> read_points(const std::string& path);

struct ReferenceOptions {
  int samples = 4096;  // paths per point
  std::uint64_t seed = 1;
  // Points farther than this fraction of the scene diagonal from every
  // surface are an error.
  double snap_tolerance = 1e-3;
  std::string points_file;  // for error messages
};

struct ReferenceEstimate {
  Vec3 position;  // snapped onto the surface
  Rgb radiosity;
  Rgb standard_error;
};

// Throws InputError for points off every surface (naming the line).
std::vector<ReferenceEstimate> estimate_radiosity(const mesh::Scene& scene,
                                                  const std::vector<SurfacePoint>& points,
                                                  const ReferenceOptions& options,
                                                  const ProgressFn& progress = {});

// CSV: x,y,z,radiosity_r,radiosity_g,radiosity_b,stderr_r,stderr_g,stderr_b.
void write_reference_csv(const std::vector<ReferenceEstimate>& estimates, const std::string& path);
std::vector<ReferenceEstimate> read_reference_csv(const std::string& path);

}  // namespace rad
