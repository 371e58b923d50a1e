// The patch mesh: triangles (patches) with their surface, material, area,
// normal and radiosity, in arrays; OpenMesh's half-edges over them where a
// face is added that OpenMesh might refuse, or a vertex's ring is asked
// for. OpenMesh stays behind this interface.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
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
  // Vertices added as add_vertex would add each in turn (the same ids),
  // set in parallel; returns the first one's id.
  VertexId add_vertices(std::span<const Vec3> positions);
  // Counter-clockwise seen from the front. Where OpenMesh cannot add the face
  // to the manifold (a non-manifold configuration) the corners are
  // duplicated, so no patch is ever lost. `discontinuities`: bit 0 for the
  // edge a-b, 1 for b-c, 2 for c-a (see discontinuities()).
  PatchId add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes,
                    std::uint8_t discontinuities = 0);

  // Patches added as add_patch would add each in turn (the same ids, the
  // same copies of corners), their properties set in parallel; returns the
  // first one's id.
  PatchId add_patches(std::span<const std::array<VertexId, 3>> corners,
                      std::span<const PatchAttributes> attributes,
                      std::span<const std::uint8_t> discontinuities);

  // Room for this many vertices and patches (and the edges of a
  // triangle mesh of them) without regrowing the arrays.
  void reserve(std::size_t vertices, std::size_t patches);

  std::size_t patch_count() const;
  // The bytes of its arrays (half-edge structure and properties), computed
  // from the counts: for the report's memory accounting.
  std::size_t memory_bytes() const;
  std::size_t vertex_count() const;
  std::size_t surface_count() const;

  std::array<VertexId, 3> corners(PatchId patch) const;
  Vec3 position(VertexId vertex) const;
  // The vertices' bounding box (empty: lo above hi where there are none).
  Box3 bounds() const;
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

  // The patch's edges where the radiosity jumps by construction (a contact
  // edge: another surface touches this one there, lit on one side and
  // hidden on the other): bit k for the edge from corners()[k] to
  // corners()[k + 1]. Smooth shading must not average across them.
  std::uint8_t discontinuities(PatchId patch) const;

  // Patches that use the vertex (one ring).
  std::vector<PatchId> patches_around(VertexId vertex) const;
  // Edges with a patch on one side only (the outline of each surface).
  std::size_t boundary_edge_count() const;

  std::vector<std::string> surface_names;  // by surface id, for reports

 private:
  // add_patch's two steps: the face (or one on copies of its corners),
  // and its properties.
  PatchId add_face(VertexId a, VertexId b, VertexId c);
  void set_patch_properties(PatchId p, const PatchAttributes& attributes,
                            std::uint8_t discontinuities);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The same patches (same ids, attributes and radiosity), with each vertex
// on a discontinuity edge split into one per side: the patches around a
// vertex are grouped by the edges at the vertex that are not
// discontinuities, and each group gets its own copy. (A contact edge's
// end inside a surface cuts the ring once and stays one vertex.) A vertex
// where the discontinuity edges turn (a corner of a block's footprint)
// gets a copy per patch: a shadow fans out from the block's corner, and
// the radiosity there depends on the direction it is approached from.
// Vertex radiosity is left unset.
PatchMesh split_at_discontinuities(const PatchMesh& mesh);

}  // namespace rad::mesh
