#include "support/test_scenes.h"

#include <algorithm>

#include <map>

#include <set>

#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include "mesh/mesher.h"
#include "radiosity/ray_caster.h"

namespace rad::test {

std::uint32_t add_material(mesh::Scene& scene, Rgb reflectance, Rgb emission,
                           const std::string& name) {
  scene.materials.push_back({name, reflectance, emission, "test", 0});
  return static_cast<std::uint32_t>(scene.materials.size() - 1);
}

void add_polygon(mesh::Scene& scene, std::vector<Vec3> corners, std::uint32_t material,
                 const std::string& group) {
  mesh::Polygon p;
  p.vertices = std::move(corners);
  p.material = material;
  p.group = group;
  scene.polygons.push_back(std::move(p));
}

mesh::Scene parallel_squares(double gap) {
  mesh::Scene s;
  s.source = "parallel_squares";
  const auto m = add_material(s, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
  add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, m, "bottom");       // faces +z
  add_polygon(s, {{0, 0, gap}, {0, 1, gap}, {1, 1, gap}, {1, 0, gap}}, m, "top");  // faces -z
  return s;
}

mesh::Scene perpendicular_squares() {
  mesh::Scene s;
  s.source = "perpendicular_squares";
  const auto m = add_material(s, {{0.5, 0.5, 0.5}}, {{1, 1, 1}});
  add_polygon(s, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, m, "floor");  // z = 0, faces +z
  add_polygon(s, {{0, 0, 0}, {0, 0, 1}, {1, 0, 1}, {1, 0, 0}}, m, "wall");   // y = 0, faces +y
  return s;
}

mesh::Scene closed_cube(double a, Rgb reflectance, Rgb emission) {
  mesh::Scene s;
  s.source = "closed_cube";
  const auto m = add_material(s, reflectance, emission);
  // Inward-facing faces (counter-clockwise seen from inside).
  add_polygon(s, {{0, 0, 0}, {a, 0, 0}, {a, a, 0}, {0, a, 0}}, m, "z0");
  add_polygon(s, {{0, 0, a}, {0, a, a}, {a, a, a}, {a, 0, a}}, m, "z1");
  add_polygon(s, {{0, 0, 0}, {0, a, 0}, {0, a, a}, {0, 0, a}}, m, "x0");
  add_polygon(s, {{a, 0, 0}, {a, 0, a}, {a, a, a}, {a, a, 0}}, m, "x1");
  add_polygon(s, {{0, 0, 0}, {0, 0, a}, {a, 0, a}, {a, 0, 0}}, m, "y0");
  add_polygon(s, {{0, a, 0}, {a, a, 0}, {a, a, a}, {0, a, a}}, m, "y1");
  return s;
}

mesh::Scene open_box(double a, Rgb reflectance, Rgb emission) {
  mesh::Scene s = closed_cube(a, reflectance, emission);
  s.source = "open_box";
  s.polygons.erase(s.polygons.begin() + 1);  // z1, the top
  return s;
}

void add_block(mesh::Scene& s, Vec3 lo, Vec3 hi, std::uint32_t m, bool bottom,
               const std::string& group) {
  // Outward faces (counter-clockwise seen from outside).
  add_polygon(s, {{lo.x, lo.y, hi.z}, {hi.x, lo.y, hi.z}, {hi.x, hi.y, hi.z}, {lo.x, hi.y, hi.z}},
              m, group);
  if (bottom)
    add_polygon(s, {{lo.x, lo.y, lo.z}, {lo.x, hi.y, lo.z}, {hi.x, hi.y, lo.z}, {hi.x, lo.y, lo.z}},
                m, group);
  add_polygon(s, {{lo.x, lo.y, lo.z}, {hi.x, lo.y, lo.z}, {hi.x, lo.y, hi.z}, {lo.x, lo.y, hi.z}},
              m, group);
  add_polygon(s, {{lo.x, hi.y, lo.z}, {lo.x, hi.y, hi.z}, {hi.x, hi.y, hi.z}, {hi.x, hi.y, lo.z}},
              m, group);
  add_polygon(s, {{lo.x, lo.y, lo.z}, {lo.x, lo.y, hi.z}, {lo.x, hi.y, hi.z}, {lo.x, hi.y, lo.z}},
              m, group);
  add_polygon(s, {{hi.x, lo.y, lo.z}, {hi.x, hi.y, lo.z}, {hi.x, hi.y, hi.z}, {hi.x, lo.y, hi.z}},
              m, group);
}

Solved form_factors_of(const mesh::Scene& scene, double max_edge, FormFactorOptions options) {
  Solved s;
  s.mesh = mesh::mesh_scene(scene, {.max_edge = max_edge});
  s.patches = PatchSet::from_mesh(s.mesh);
  const RayCaster rays(s.patches);
  s.F = compute_form_factors(s.patches, rays, options, &s.stats);
  return s;
}

double point_to_corner_rectangle(double X, double Y) {
  const double a = std::sqrt(1 + X * X), b = std::sqrt(1 + Y * Y);
  return (X / a * std::atan(Y / a) + Y / b * std::atan(X / b)) / (2 * std::numbers::pi);
}

double surface_form_factor(const Solved& s, std::uint32_t a, std::uint32_t b) {
  double transfer = 0, area = 0;
  for (std::size_t i = 0; i < s.patches.size(); ++i) {
    if (s.patches.surface[i] != a) continue;
    area += s.patches.areas[i];
    for (std::size_t e = s.F.row_start[i]; e < s.F.row_start[i + 1]; ++e)
      if (s.patches.surface[s.F.column[e]] == b) transfer += s.patches.areas[i] * s.F.value[e];
  }
  return transfer / area;
}

std::map<std::string, Rgb> surface_means(const mesh::PatchMesh& m) {
  std::map<std::string, Rgb> sum;
  std::map<std::string, double> area;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const std::string& name = m.surface_names[m.surface({p})];
    sum[name] = sum[name] + m.radiosity({p}) * m.area({p});
    area[name] += m.area({p});
  }
  for (auto& [name, s] : sum) s = s * (1.0 / area[name]);
  return sum;
}

TempDir::TempDir() {
  std::random_device rd;
  path_ = (std::filesystem::temp_directory_path() / ("radiosity_test_" + std::to_string(rd())))
              .string();
  std::filesystem::create_directories(path_);
}
TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}
void TempDir::write(const std::string& name, const std::string& text) const {
  std::filesystem::create_directories(std::filesystem::path(file(name)).parent_path());
  std::ofstream(file(name)) << text;
}
std::size_t TempDir::entries() const {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(path_)) ++n;
  return n;
}

CommandResult run_cli(const std::string& arguments) {
  CommandResult result;
  const std::string command = std::string(RADIOSITY_BINARY) + " " + arguments + " 2>&1";
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return {-1, "popen failed"};
  std::array<char, 4096> buffer{};
  std::size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0)
    result.output.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

Conformity conformity(const mesh::PatchMesh& m) {
  Conformity result;
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> uses;
  std::map<std::uint32_t, std::set<std::uint32_t>> vertices_of_surface;
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const auto c = m.corners({p});
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = c[k].index, b = c[(k + 1) % 3].index;
      result.most_patches_per_edge =
          std::max(result.most_patches_per_edge, ++uses[{std::min(a, b), std::max(a, b)}]);
      vertices_of_surface[m.surface({p})].insert(a);
    }
  }
  for (std::uint32_t p = 0; p < m.patch_count(); ++p) {
    const auto c = m.corners({p});
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = m.position(c[k]), b = m.position(c[(k + 1) % 3]);
      const double len = length(b - a);
      for (std::uint32_t v : vertices_of_surface[m.surface({p})]) {
        if (v == c[k].index || v == c[(k + 1) % 3].index) continue;
        const Vec3 x = m.position({v});
        const double t = dot(x - a, b - a) / (len * len);
        if (t <= 1e-9 || t >= 1 - 1e-9) continue;
        if (length(a + (b - a) * t - x) < 1e-6 * len) ++result.t_junctions;
      }
    }
  }
  return result;
}

}  // namespace rad::test
