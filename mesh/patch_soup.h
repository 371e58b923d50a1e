// Patches as an indexed triangle list: what PatchMesh holds, in plain
// arrays, without the half-edge structure. The hierarchical solver's
// output rounds build, read and discard a mesh per round; OpenMesh adds
// faces one at a time (the Cornell box's four output meshes were 0.12 s
// of its solve, all on one thread), so the rounds work on this and only
// the last one becomes a PatchMesh (to_patch_mesh).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "mesh/geometry.h"
#include "mesh/patch_mesh.h"
#include "parallel/buckets.h"
#include "parallel/huge_pages.h"

namespace rad::mesh {

class PatchSoup {
 public:
  VertexId add_vertex(Vec3 position);
  // As PatchMesh::add_patch, corners kept in the order given.
  PatchId add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes,
                    std::uint8_t discontinuities = 0);
  void reserve(std::size_t vertices, std::size_t patches);
  // Room made for exactly these counts, then each vertex and patch set by
  // index (from any thread, each index by one): the new ones hold nothing
  // until set (their pages are first touched there).
  void resize(std::size_t vertices, std::size_t patches);
  void resize_patches(std::size_t patches);  // the vertices kept
  // A vertex set by index: its radiosity 0 until set_vertex_radiosity.
  void set_vertex(VertexId v, Vec3 position) {
    positions_[v.index] = position;
    vertex_radiosity_[v.index] = {};
  }
  void set_patch(PatchId p, const std::array<VertexId, 3>& corners,
                 const PatchAttributes& attributes, std::uint8_t discontinuities = 0);

  std::size_t patch_count() const { return corners_.size(); }
  std::size_t vertex_count() const { return positions_.size(); }

  std::array<VertexId, 3> corners(PatchId p) const;
  Vec3 position(VertexId v) const { return positions_[v.index]; }
  std::array<Vec3, 3> triangle(PatchId p) const;
  Vec3 centroid(PatchId p) const;
  double area(PatchId p) const;
  const PatchAttributes& attributes(PatchId p) const { return attributes_[p.index]; }
  std::uint8_t discontinuities(PatchId p) const { return discontinuities_[p.index]; }

  Rgb radiosity(PatchId p) const { return radiosity_[p.index]; }
  void set_radiosity(PatchId p, Rgb value) { radiosity_[p.index] = value; }
  Rgb vertex_radiosity(VertexId v) const { return vertex_radiosity_[v.index]; }
  void set_vertex_radiosity(VertexId v, Rgb value) { vertex_radiosity_[v.index] = value; }

  // The patches that use each vertex, in patch order: built once the
  // patches are all added, then read (from any thread).
  void index_rings();
  std::vector<PatchId> patches_around(VertexId v) const;

  // The same patches into OpenMesh, in order (PatchMesh::add_patch, which
  // may copy the corners of a face it cannot add), radiosity included.
  PatchMesh to_patch_mesh() const;
  // A PatchMesh's patches, its vertices as they are.
  static PatchSoup from(const PatchMesh& mesh);

  std::vector<std::string> surface_names;  // by surface id, for reports

 private:
  // On huge pages (from 2 MB): each round's soups are fresh arrays, and
  // each 4 KB page's first touch was a page fault (zeroing them on one
  // thread: 20 ms a round for the adaptive Cornell box's 100 k patches).
  OverwrittenVector<Vec3> positions_;
  OverwrittenVector<Rgb> vertex_radiosity_;
  OverwrittenVector<std::array<std::uint32_t, 3>> corners_;
  OverwrittenVector<PatchAttributes> attributes_;
  OverwrittenVector<std::uint8_t> discontinuities_;
  OverwrittenVector<Rgb> radiosity_;
  parallel::Buckets rings_;  // each vertex's patches (index_rings)
};

// PatchMesh's split_at_discontinuities (patch_mesh.h) on a soup; its
// rings are indexed first.
PatchSoup split_at_discontinuities(PatchSoup mesh);

}  // namespace rad::mesh
