#include "mesh/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <tuple>
#include <unordered_set>

#include "mesh/cornell.h"
#include "mesh/gltf/loader.h"
#include "mesh/input_error.h"
#include "mesh/mgf_loader.h"
#include "mesh/obj_loader.h"

namespace rad::mesh {

Box3 Scene::bounds() const {
  Box3 box;
  for (const Polygon& polygon : polygons)
    for (Vec3 v : polygon.vertices) box.extend(v);
  return box;
}

Vec3 newell_vector(const std::vector<Vec3>& vertices) {
  // Newell's method, relative to the first vertex so that a polygon far from
  // the origin loses no precision.
  Vec3 n{};
  if (vertices.empty()) return n;
  const Vec3 o = vertices[0];
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    const Vec3 a = vertices[i] - o;
    const Vec3 b = vertices[(i + 1) % vertices.size()] - o;
    n += cross(a, b);
  }
  return n;
}

double polygon_area(const std::vector<Vec3>& vertices) {
  return 0.5 * length(newell_vector(vertices));
}

namespace {

// Reflectances up to this far above 1 are a classic scene's rounding (office1's
// `rd 1` in a colour of chromaticity 1/3, 1/3 converts to 1.000005):
// clamped to kClampedReflectance with a warning. Beyond, an error.
constexpr double kRoundingAboveOne = 1e-3, kClampedReflectance = 0.999;
// Emission beyond this would overflow float in the outputs; below the
// smallest this is written as 0 (a warning).
constexpr double kMaxEmission = 1e30, kMinEmission = 1e-30;

void check_material(Material& m, std::vector<std::string>& warnings) {
  double clamped = 0;
  for (int k = 0; k < 3; ++k) {
    double& rho = m.reflectance[k];
    if (rho >= 1.0 && rho <= 1.0 + kRoundingAboveOne) {
      clamped = std::max(clamped, rho);
      rho = kClampedReflectance;
    }
  }
  if (clamped > 0) {
    char value[32];
    std::snprintf(value, sizeof value, "%.7g", clamped);
    warnings.push_back(file_and_line(m.source_file, m.source_line) + ": material '" + m.name +
                       "': reflectance " + value + " clamped to " +
                       std::to_string(kClampedReflectance).substr(0, 5) +
                       " (a reflectance of 1 never converges)");
  }
  if (m.emission.max() > 0 && m.emission.max() < kMinEmission)
    warnings.push_back(file_and_line(m.source_file, m.source_line) + ": material '" + m.name +
                       "': emission below 1e-30 is written as 0 (single precision)");
  for (int k = 0; k < 3; ++k) {
    const double rho = m.reflectance[k];
    if (!std::isfinite(rho) || rho < 0.0 || rho >= 1.0) {
      throw InputError(m.source_file, m.source_line,
                       "material '" + m.name + "': reflectance " + std::to_string(rho) +
                           " outside [0, 1) (a reflectance of 1 or more never converges)");
    }
    const double e = m.emission[k];
    if (!std::isfinite(e) || e < 0.0) {
      throw InputError(m.source_file, m.source_line,
                       "material '" + m.name + "': emission " + std::to_string(e) +
                           " must be finite and non-negative");
    }
    // The outputs are single precision: B <= E / (1 - rho) <= 1000 E must
    // stay below 3.4e38.
    if (e > kMaxEmission) {
      char value[32];
      std::snprintf(value, sizeof value, "%.3g", e);
      throw InputError(m.source_file, m.source_line,
                       "material '" + m.name + "': emission " + value +
                           " would overflow the outputs' single precision (at most 1e30)");
    }
  }
}

// A polygon whose width (about area / length) is below this fraction of its
// length is a sliver: at the coordinates' precision its sides are one line,
// and Delaunay refinement of it would make length / width triangles or none.
constexpr double kMinWidthPerLength = 1e-6;

// The squared length of a polygon: its bounding box's diagonal (within
// sqrt(3) of its longest chord, and linear in the corners).
double squared_length_of(const std::vector<Vec3>& corners) {
  Box3 box;
  for (Vec3 v : corners) box.extend(v);
  return box.diagonal() * box.diagonal();
}

// Polygons dropped for one reason, counted so that a million of them make
// one warning, naming the first.
struct DroppedPolygons {
  std::size_t count = 0;
  int first_line = 0;

  void add(int line) {
    if (count++ == 0) first_line = line;
  }
  void warn(Scene& scene, const std::string& why) const {
    if (count == 0) return;
    std::string message = file_and_line(scene.source, first_line);
    message += ": " + std::to_string(count);
    message += count == 1 ? " polygon " : " polygons ";
    message += why;
    message += count == 1 ? " dropped" : " dropped (the first here)";
    scene.warnings.push_back(std::move(message));
  }
};

// A polygon's corners from its smallest one on, in its own order: the same
// for every rotation of the list, different for the reversed (other-side)
// polygon that a two-sided surface makes.
std::vector<double> canonical_corners(const std::vector<Vec3>& corners) {
  auto less = [](Vec3 a, Vec3 b) { return std::tie(a.x, a.y, a.z) < std::tie(b.x, b.y, b.z); };
  const std::size_t start =
      std::min_element(corners.begin(), corners.end(), less) - corners.begin();
  std::vector<double> key;
  key.reserve(3 * corners.size());
  for (std::size_t i = 0; i < corners.size(); ++i) {
    const Vec3 v = corners[(start + i) % corners.size()];
    key.insert(key.end(), {v.x, v.y, v.z});
  }
  return key;
}

struct CornerHash {
  std::size_t operator()(const std::vector<double>& key) const {
    std::size_t h = key.size();
    for (const double x : key) h = h * 1000003u ^ std::hash<double>{}(x);
    return h;
  }
};

}  // namespace

void validate_scene(Scene& scene) {
  for (Material& m : scene.materials) check_material(m, scene.warnings);
  std::vector<Polygon> kept;
  kept.reserve(scene.polygons.size());
  Box3 box;
  for (Polygon& polygon : scene.polygons) {
    for (Vec3 v : polygon.vertices) {
      if (!representable_coordinate(v.x) || !representable_coordinate(v.y) ||
          !representable_coordinate(v.z)) {
        throw InputError(scene.source, polygon.source_line,
                         "vertex coordinate is not finite or exceeds 1e12 in magnitude");
      }
    }
    if (polygon.material >= scene.materials.size()) {
      throw InputError(scene.source, polygon.source_line, "polygon refers to an unknown material");
    }
    for (Vec3 v : polygon.vertices) box.extend(v);
  }
  const double scale = std::max(box.diagonal(), 1e-300);
  DroppedPolygons degenerate, sliver, duplicate;
  std::unordered_set<std::vector<double>, CornerHash> seen;
  for (Polygon& polygon : scene.polygons) {
    const double area = polygon.vertices.size() >= 3 ? polygon_area(polygon.vertices) : 0.0;
    // Degenerate relative to the scene: below (1e-7 of the diagonal)^2.
    if (!(area > 1e-14 * scale * scale)) {
      degenerate.add(polygon.source_line);
      continue;
    }
    if (!(area > kMinWidthPerLength * squared_length_of(polygon.vertices))) {
      sliver.add(polygon.source_line);
      continue;
    }
    if (!seen.insert(canonical_corners(polygon.vertices)).second) {
      duplicate.add(polygon.source_line);
      continue;
    }
    kept.push_back(std::move(polygon));
  }
  scene.polygons = std::move(kept);
  degenerate.warn(scene, "degenerate (zero area)");
  sliver.warn(scene, "too thin (width under 1e-6 of the length, no mesh resolves it)");
  duplicate.warn(scene, "duplicating an earlier one (same corners, same side)");
  if (scene.polygons.empty())
    throw InputError(scene.source,
                     "scene has no polygon with an area (degenerate or too thin ones are dropped)");
  bool emits = false;
  for (const Polygon& polygon : scene.polygons)
    emits = emits || scene.materials[polygon.material].emission.max() > 0.0;
  if (!emits)
    scene.warnings.push_back(scene.source + ": no emitter in the scene; it solves to zero");
}

void shift_back_copies(Scene& scene, const std::vector<std::size_t>& back_copies) {
  const double shift = 2e-6 * scene.bounds().diagonal();
  for (std::size_t index : back_copies) {
    Polygon& p = scene.polygons[index];
    const Vec3 n = normalize(newell_vector(p.vertices));
    for (Vec3& v : p.vertices) v += n * shift;  // towards its own front: behind the original
  }
}

void add_back_copy(Scene& scene, Polygon front, std::uint32_t material,
                   std::vector<std::size_t>& back_copies) {
  std::reverse(front.vertices.begin(), front.vertices.end());
  front.material = material;
  scene.polygons.push_back(std::move(front));
  back_copies.push_back(scene.polygons.size() - 1);
}

Scene load_scene(const std::string& spec) {
  Scene scene;
  if (spec == "cornell") {
    scene = cornell_box();
  } else {
    const std::string ext = lowercase_extension(spec);
    if (ext == ".obj") {
      scene = load_obj(spec);
    } else if (ext == ".mgf") {
      scene = load_mgf(spec);
    } else if (ext == ".gltf" || ext == ".glb") {
      scene = load_gltf(spec);
    } else {
      throw InputError(spec, "unknown scene format '" + ext +
                                 "' (expected .obj, .mgf, .gltf, .glb or 'cornell')");
    }
  }
  validate_scene(scene);
  return scene;
}

}  // namespace rad::mesh
