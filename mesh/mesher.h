// Triangulation of a scene's polygons into patches (CGAL behind this header).
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "mesh/patch_mesh.h"
#include "mesh/patch_soup.h"
#include "mesh/scene.h"

namespace rad::mesh {

// Local target edge length at a point of a surface, for adaptive meshing.
// Returning <= 0 means "no limit beyond max_edge".
using SizeField = std::function<double(Vec3 point, std::uint32_t surface)>;

struct MeshOptions {
  // Longest patch edge; <= 0 picks default_max_edge(scene).
  double max_edge = 0;
  // CGAL's shape bound B = 1 / (4 sin^2 theta_min); 0.125 gives a minimum
  // angle of about 20.7 degrees (Shewchuk's bound for guaranteed termination).
  double shape_bound = 0.125;
  // Triangles whose longest edge is under this are left as they are,
  // whatever their angles (<= 0: every triangle meets the shape bound).
  double shape_min_edge = 0;
  // Optional finer local size (adaptive refinement); max_edge still applies.
  SizeField size_field;
  // Smallest size the size field asks for (bounds the refinement budget).
  double min_size = 0;
  // Mesh along the edges where other surfaces touch a surface (a block's
  // footprint on the floor), so no patch straddles lit and hidden parts.
  bool contact_edges = true;
  // A contact edge closer than this to another constraint (or meeting one
  // under 30 degrees) is left out: refinement would fill the gap with tiny
  // patches. <= 0: max_edge / 8. Coarse meshes that are refined later (the
  // hierarchical solver's top elements) pass the spacing of the patches
  // they stand for, or most small outlines (corridor.mgf's lamps) are lost.
  double contact_spacing = 0;
  // Refuse (InputError naming --max-edge) before meshing when the mesh would
  // have more patches than this; 0: no limit.
  std::size_t max_patches = 0;
};

// A lower bound on the patches of a mesh whose longest edge is `max_edge`:
// no triangle with edges up to max_edge covers more than sqrt(3)/4 max_edge^2.
double least_patch_count(const Scene& scene, double max_edge);

struct MeshStats {
  std::size_t surfaces = 0;
  std::size_t patches = 0;
  std::size_t vertices = 0;
  double max_edge = 0;
  double min_angle_degrees = 0;  // smallest patch angle (input corners sharper than the bound stay)
  // Constraints where other surfaces touch or hang just in front (pieces
  // inside surfaces).
  std::size_t contact_edges = 0;
  std::vector<std::string> warnings;  // surfaces whose refinement hit its budget
};

// The polygons' outline triangles alone: no Delaunay refinement, no patch
// size, no contact edges. The path-traced reference's geometry and the
// bench's sample points, which must stay on the same triangles (cached
// references are reused point by point).
PatchMesh mesh_outlines(const Scene& scene);

// The contact spacing for a mesh that is refined later (the hierarchical
// solver's top elements, the adaptive loop's passes): half that of the
// default full-row mesh where `max_edge` is coarser, so that small outlines
// the finer patches need (corridor.mgf's lamps, the classroom's lamp
// housings) are kept.
double refined_contact_spacing(const Scene& scene, double max_edge);

// A sensible default: the scene's bounding-box diagonal / 20 (about 48 mm and
// some 1,500 patches for the Cornell box).
double default_max_edge(const Scene& scene);

// Groups the polygons into surfaces (coplanar, same material, connected by
// shared edges), triangulates each surface in its plane with a constrained
// Delaunay triangulation of its outline, then Delaunay refinement (Ruppert /
// Shewchuk, CGAL Mesh_2) to the edge length and angle bound. Points added on
// nearly planar polygons are lifted onto the polygon by mean value
// interpolation of its vertices' heights, so every patch lies on its polygon.
PatchMesh mesh_scene(const Scene& scene, const MeshOptions& options, MeshStats* stats = nullptr);
// The same patches (in the same order, the same corners) as a soup: no
// half-edges, and none of the corner copies mesh_scene makes where OpenMesh
// refuses a face, so the vertices are each surface's own.
PatchSoup mesh_scene_soup(const Scene& scene, const MeshOptions& options,
                          MeshStats* stats = nullptr);

// For each polygon of the scene, its surface id in mesh_scene's output.
std::vector<std::uint32_t> polygon_surfaces(const Scene& scene);

}  // namespace rad::mesh
