// Small scenes with known answers, built in code, and helpers shared by tests.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "mesh/patch_mesh.h"
#include "mesh/scene.h"
#include "radiosity/form_factor.h"
#include "radiosity/patch_set.h"

namespace rad::test {

// Adds a material and returns its index.
std::uint32_t add_material(mesh::Scene& scene, Rgb reflectance, Rgb emission,
                           const std::string& name = "m");
// Adds a polygon with the given corners (counter-clockwise from the front).
void add_polygon(mesh::Scene& scene, std::vector<Vec3> corners, std::uint32_t material,
                 const std::string& group = "");

// Unit squares facing each other, one unit apart (F = 0.19982).
mesh::Scene parallel_squares(double gap = 1.0);
// Unit squares at a right angle with a common edge (F = 0.20004).
mesh::Scene perpendicular_squares();
// Closed cube of side `size`, each face a separate polygon facing inward,
// all with the given reflectance and emission.
mesh::Scene closed_cube(double size, Rgb reflectance, Rgb emission);
// The same without its top face (z = size): an open box.
mesh::Scene open_box(double size, Rgb reflectance, Rgb emission);
// Adds the axis-aligned box [lo, hi] as six quads facing outward (a
// block), with `material`; without its bottom face (z = lo.z) where asked.
void add_block(mesh::Scene& scene, Vec3 lo, Vec3 hi, std::uint32_t material, bool bottom = true,
               const std::string& group = "block");

struct Solved {
  mesh::PatchMesh mesh;
  PatchSet patches;
  FormFactorMatrix F;
  FormFactorStats stats;
};
Solved form_factors_of(const mesh::Scene& scene, double max_edge, FormFactorOptions options = {});

// Point (normal +z) to a parallel X x Y rectangle at height 1 with one
// corner straight above it: Cohen & Wallace, table 4.1 / Howell C-11.
double point_to_corner_rectangle(double X, double Y);

// Area-weighted form factor from surface a to surface b: sum_{i in a, j in b} A_i F_ij / A_a.
double surface_form_factor(const Solved& s, std::uint32_t a, std::uint32_t b);

// Area-weighted mean radiosity of each surface, by surface name.
std::map<std::string, Rgb> surface_means(const mesh::PatchMesh& mesh);

// Conformity of a patch mesh within each surface: how many patches share
// the busiest edge, and how many (vertex, edge) pairs of one surface have
// the vertex strictly inside the edge (T-junctions).
struct Conformity {
  int most_patches_per_edge = 0;
  std::size_t t_junctions = 0;
};
Conformity conformity(const mesh::PatchMesh& mesh);

// A fresh empty folder under the system temp dir, removed by the destructor.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }
  // Writes a file, making the folders in `name` ("d/x") first.
  void write(const std::string& name, const std::string& text) const;
  // Number of entries in the folder (to check that nothing was left behind).
  std::size_t entries() const;

 private:
  std::string path_;
};

struct CommandResult {
  int exit_code = 0;
  std::string output;  // stdout and stderr together
};
// Runs the radiosity binary with the given arguments (shell words).
CommandResult run_cli(const std::string& arguments);

}  // namespace rad::test
