// The patch mesh: triangles (patches) with their surface, material, area,
// normal and radiosity. Backed by an OpenMesh triangle mesh with named
// properties; OpenMesh stays behind this interface.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mesh/geometry.h"

namespace rad::mesh {

struct PatchId {
  std::uint32_t index = 0;
  friend bool operator==(PatchId, PatchId) = default;
};
struct VertexId {
  std::uint32_t index = 0;
  friend bool operator==(VertexId, VertexId) = default;
};

struct PatchAttributes {
  std::uint32_t surface = 0;  // one surface: coplanar polygons of one material, meshed together
  Rgb reflectance;
  Rgb emission;
};

class PatchMesh {
 public:
  PatchMesh();
  ~PatchMesh();
  PatchMesh(PatchMesh&&) noexcept;
  PatchMesh& operator=(PatchMesh&&) noexcept;

  VertexId add_vertex(Vec3 position);
  // Counter-clockwise seen from the front. Where OpenMesh cannot add the face
  // to the manifold (a non-manifold configuration) the corners are
  // duplicated, so no patch is ever lost.
  PatchId add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes);

  std::size_t patch_count() const;
  std::size_t vertex_count() const;
  std::size_t surface_count() const;

  std::array<VertexId, 3> corners(PatchId patch) const;
  Vec3 position(VertexId vertex) const;
  std::array<Vec3, 3> triangle(PatchId patch) const;
  Vec3 normal(PatchId patch) const;  // unit geometric normal of the triangle
  double area(PatchId patch) const;
  Vec3 centroid(PatchId patch) const;
  std::uint32_t surface(PatchId patch) const;
  Rgb reflectance(PatchId patch) const;
  Rgb emission(PatchId patch) const;

  // Persistent per-patch radiosity ("f:radiosity") and per-vertex smooth
  // radiosity ("v:radiosity").
  Rgb radiosity(PatchId patch) const;
  void set_radiosity(PatchId patch, Rgb value);
  Rgb vertex_radiosity(VertexId vertex) const;
  void set_vertex_radiosity(VertexId vertex, Rgb value);

  // Patches that use the vertex (one ring).
  std::vector<PatchId> patches_around(VertexId vertex) const;
  // Edges with a patch on one side only (the outline of each surface).
  std::size_t boundary_edge_count() const;

  std::vector<std::string> surface_names;  // by surface id, for reports

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rad::mesh
