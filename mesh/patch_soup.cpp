#include "mesh/patch_soup.h"

#include <algorithm>
#include <tuple>
#include <utility>

#include "parallel/threading.h"

namespace rad::mesh {

VertexId PatchSoup::add_vertex(Vec3 position) {
  positions_.push_back(position);
  vertex_radiosity_.push_back({});
  return {static_cast<std::uint32_t>(positions_.size() - 1)};
}

PatchId PatchSoup::add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes,
                             std::uint8_t discontinuities) {
  corners_.push_back({a.index, b.index, c.index});
  attributes_.push_back(attributes);
  discontinuities_.push_back(discontinuities & 7);
  radiosity_.push_back(attributes.emission);  // as PatchMesh: the emission until solved
  return {static_cast<std::uint32_t>(corners_.size() - 1)};
}

void PatchSoup::reserve(std::size_t vertices, std::size_t patches) {
  positions_.reserve(vertices);
  vertex_radiosity_.reserve(vertices);
  corners_.reserve(patches);
  attributes_.reserve(patches);
  discontinuities_.reserve(patches);
  radiosity_.reserve(patches);
}

std::array<VertexId, 3> PatchSoup::corners(PatchId p) const {
  const auto& c = corners_[p.index];
  return {VertexId{c[0]}, VertexId{c[1]}, VertexId{c[2]}};
}

std::array<Vec3, 3> PatchSoup::triangle(PatchId p) const {
  const auto& c = corners_[p.index];
  return {positions_[c[0]], positions_[c[1]], positions_[c[2]]};
}

Vec3 PatchSoup::centroid(PatchId p) const {
  const auto t = triangle(p);
  return (t[0] + t[1] + t[2]) / 3.0;
}

void PatchSoup::index_rings() {
  // A counting sort of the patch corners by vertex.
  ring_start_.assign(positions_.size() + 1, 0);
  for (const auto& c : corners_)
    for (std::uint32_t v : c) ++ring_start_[v + 1];
  for (std::size_t v = 0; v < positions_.size(); ++v) ring_start_[v + 1] += ring_start_[v];
  ring_.resize(ring_start_.back());
  std::vector<std::uint32_t> fill(ring_start_.begin(), ring_start_.end() - 1);
  for (std::uint32_t p = 0; p < corners_.size(); ++p)
    for (std::uint32_t v : corners_[p]) ring_[fill[v]++] = p;
}

std::vector<PatchId> PatchSoup::patches_around(VertexId v) const {
  std::vector<PatchId> out;
  out.reserve(ring_start_[v.index + 1] - ring_start_[v.index]);
  for (std::size_t k = ring_start_[v.index]; k < ring_start_[v.index + 1]; ++k)
    out.push_back({ring_[k]});
  return out;
}

PatchMesh PatchSoup::to_patch_mesh() const {
  PatchMesh out;
  out.surface_names = surface_names;
  out.reserve(positions_.size(), corners_.size());
  for (std::size_t v = 0; v < positions_.size(); ++v) {
    const VertexId id = out.add_vertex(positions_[v]);
    out.set_vertex_radiosity(id, vertex_radiosity_[v]);
  }
  for (std::uint32_t p = 0; p < corners_.size(); ++p) {
    const auto given = corners({p});
    const std::size_t before = out.vertex_count();
    const PatchId id =
        out.add_patch(given[0], given[1], given[2], attributes_[p], discontinuities_[p]);
    out.set_radiosity(id, radiosity_[p]);
    // A face OpenMesh could not add gets copies of its three corners, in
    // order (PatchMesh::add_patch): their smooth radiosity is the originals'.
    if (out.vertex_count() > before)
      for (std::uint32_t k = 0; k < 3; ++k)
        out.set_vertex_radiosity({static_cast<std::uint32_t>(before + k)},
                                 vertex_radiosity_[given[k].index]);
  }
  return out;
}

PatchSoup PatchSoup::from(const PatchMesh& mesh) {
  PatchSoup out;
  out.surface_names = mesh.surface_names;
  out.reserve(mesh.vertex_count(), mesh.patch_count());
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    out.add_vertex(mesh.position({v}));
    out.set_vertex_radiosity({v}, mesh.vertex_radiosity({v}));
  }
  for (std::uint32_t p = 0; p < mesh.patch_count(); ++p) {
    const auto c = mesh.corners({p});
    out.add_patch(c[0], c[1], c[2], {mesh.surface({p}), mesh.reflectance({p}), mesh.emission({p})},
                  mesh.discontinuities({p}));
    out.set_radiosity({p}, mesh.radiosity({p}));
  }
  return out;
}

namespace {
// Do discontinuity edges at v leave it in two directions that are not one
// line (a corner of a block's footprint, or of a lamp's outline)?
bool outline_corner(const PatchSoup& in, VertexId v, const std::vector<PatchId>& ring) {
  std::vector<Vec3> directions;
  const Vec3 x = in.position(v);
  for (PatchId p : ring) {
    const auto c = in.corners(p);
    const std::uint8_t bits = in.discontinuities(p);
    for (int k = 0; k < 3; ++k) {
      if (!((bits >> k) & 1)) continue;
      const VertexId a = c[k], b = c[(k + 1) % 3];
      if (a != v && b != v) continue;
      const Vec3 d = in.position(a == v ? b : a) - x;
      const double l = length(d);
      if (l > 0) directions.push_back(d / l);
    }
  }
  constexpr double kSinAngle = 0.087;  // 5 degrees
  for (std::size_t i = 0; i < directions.size(); ++i)
    for (std::size_t j = i + 1; j < directions.size(); ++j)
      if (length(cross(directions[i], directions[j])) > kSinAngle) return true;
  return false;
}

// Which of its ring's groups each patch corner at v joins (the patches
// around v grouped by the edges at v that are not discontinuities; a
// patch of its own at an outline corner), writing only v's corners' slots
// of `group`; returns the ring's size and its number of groups.
std::pair<std::size_t, std::size_t> group_ring(const PatchSoup& in, VertexId v,
                                               std::vector<std::array<std::uint32_t, 3>>& group) {
  const std::vector<PatchId> ring = in.patches_around(v);
  std::vector<std::uint32_t> parent(ring.size());
  for (std::uint32_t k = 0; k < ring.size(); ++k) parent[k] = k;
  auto find = [&](std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  // Two patches of the ring joined by an edge v-w that neither marks.
  auto edge_flags = [&](PatchId p, VertexId w, bool& has, bool& cut) {
    const auto c = in.corners(p);
    const std::uint8_t bits = in.discontinuities(p);
    for (int k = 0; k < 3; ++k) {
      const VertexId a = c[k], b = c[(k + 1) % 3];
      if ((a == v && b == w) || (b == v && a == w)) {
        has = true;
        cut = cut || ((bits >> k) & 1);
      }
    }
  };
  for (std::uint32_t i = 0; i < ring.size(); ++i)
    for (VertexId w : in.corners(ring[i])) {
      if (w == v) continue;
      for (std::uint32_t j = i + 1; j < ring.size(); ++j) {
        bool has_i = false, has_j = false, cut = false;
        edge_flags(ring[i], w, has_i, cut);
        edge_flags(ring[j], w, has_j, cut);
        if (has_i && has_j && !cut) parent[find(i)] = find(j);
      }
    }
  const bool corner = outline_corner(in, v, ring);
  std::size_t groups = 0;
  for (std::uint32_t k = 0; k < ring.size(); ++k) {
    const auto c = in.corners(ring[k]);
    for (int q = 0; q < 3; ++q)
      if (c[q] == v) group[ring[k].index][q] = corner ? k : find(k);
    groups += corner || find(k) == k;
  }
  return {ring.size(), groups};
}
}  // namespace

PatchSoup split_at_discontinuities(PatchSoup in) {
  in.index_rings();
  const std::size_t patches = in.patch_count();
  // Per patch corner, the group of patches it shares its vertex with; each
  // vertex's ring on its own (in parallel: every slot has one writer).
  std::vector<std::array<std::uint32_t, 3>> group(patches);
  // Vertex v's copies: one per group of its ring, at ring_start[v] + group.
  std::vector<std::size_t> ring_start(in.vertex_count() + 1, 0), groups(in.vertex_count(), 0);
  parallel::for_each_index(in.vertex_count(), 256, [&](std::size_t v) {
    std::tie(ring_start[v + 1], groups[v]) = group_ring(in, {static_cast<std::uint32_t>(v)}, group);
  });
  std::size_t copies_made = 0;
  for (std::size_t v = 0; v < in.vertex_count(); ++v) {
    ring_start[v + 1] += ring_start[v];
    copies_made += groups[v];
  }
  PatchSoup out;
  out.surface_names = std::move(in.surface_names);
  out.reserve(copies_made, patches);
  constexpr std::uint32_t kNone = 0xffffffffu;
  std::vector<std::uint32_t> copies(ring_start.back(), kNone);
  for (std::uint32_t p = 0; p < patches; ++p) {
    const auto c = in.corners({p});
    std::array<VertexId, 3> v;
    for (int q = 0; q < 3; ++q) {
      std::uint32_t& copy = copies[ring_start[c[q].index] + group[p][q]];
      if (copy == kNone) copy = out.add_vertex(in.position(c[q])).index;
      v[q] = {copy};
    }
    const PatchId id = out.add_patch(v[0], v[1], v[2], in.attributes({p}), in.discontinuities({p}));
    out.set_radiosity(id, in.radiosity({p}));
  }
  return out;
}

}  // namespace rad::mesh
