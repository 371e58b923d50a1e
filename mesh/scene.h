// A scene as read from its file: planar (or nearly planar) polygons with
// diffuse materials. Nothing here is meshed yet.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "mesh/geometry.h"

namespace rad::mesh {

struct Material {
  std::string name;
  Rgb reflectance;  // diffuse reflectance rho per channel, in [0, 1)
  Rgb emission;     // emitted radiosity E (exitance), >= 0
  std::string source_file;
  int source_line = 0;  // where the material is defined, for error messages
};

struct Polygon {
  std::vector<Vec3> vertices;  // counter-clockwise seen from the lit (front) side
  std::uint32_t material = 0;
  std::string group;  // name of the object or group in the source
  int source_line = 0;
};

struct Scene {
  std::string source;  // file name, or "cornell"
  std::vector<Material> materials;
  std::vector<Polygon> polygons;
  std::vector<std::string> warnings;  // collected for the CLI to print

  Box3 bounds() const;
};

// Newell's area vector of a polygon: its direction is the best-fit normal,
// its length twice the area of the polygon projected onto that plane.
Vec3 newell_vector(const std::vector<Vec3>& vertices);
double polygon_area(const std::vector<Vec3>& vertices);

// The most polygons a scene file may make (arrays, instances and two-sided
// copies included): a small file must not expand past memory.
inline constexpr std::size_t kMaxScenePolygons = 2'000'000;

// A two-sided surface is two polygons, the back a reversed copy of the
// front. Moves each back copy (indices into scene.polygons) a hair behind
// its front, 2e-6 of the scene's diagonal, under the 1e-5 that rays start
// off their surface: coincident copies would let a ray hit either one.
void shift_back_copies(Scene& scene, const std::vector<std::size_t>& back_copies);
// Appends the back of `front` (its corners reversed, with `material`) and
// records its index for shift_back_copies.
void add_back_copy(Scene& scene, Polygon front, std::uint32_t material,
                   std::vector<std::size_t>& back_copies);

// Checks a freshly loaded scene: finite and representable coordinates,
// reflectance in [0, 1) (up to 1e-3 above 1, a classic scene's rounding, is
// clamped to 0.999 with a warning), non-negative finite emission. Drops degenerate
// (zero-area) polygons with a warning. Throws InputError on anything else,
// including a scene left with no polygon. Warns when nothing emits.
void validate_scene(Scene& scene);

// "cornell" gives the built-in Cornell box; anything else is read as a file
// (.obj, or .mgf where supported).
Scene load_scene(const std::string& spec);

}  // namespace rad::mesh
