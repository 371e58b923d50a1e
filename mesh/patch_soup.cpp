#include "mesh/patch_soup.h"

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>

#include "parallel/buckets.h"
#include "parallel/huge_pages.h"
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

void PatchSoup::resize(std::size_t vertices, std::size_t patches) {
  positions_.resize(vertices);
  vertex_radiosity_.resize(vertices);
  resize_patches(patches);
}

void PatchSoup::resize_patches(std::size_t patches) {
  corners_.resize(patches);
  attributes_.resize(patches);
  discontinuities_.resize(patches);
  radiosity_.resize(patches);
}

void PatchSoup::set_patch(PatchId p, const std::array<VertexId, 3>& corners,
                          const PatchAttributes& attributes, std::uint8_t discontinuities) {
  corners_[p.index] = {corners[0].index, corners[1].index, corners[2].index};
  attributes_[p.index] = attributes;
  discontinuities_[p.index] = discontinuities & 7;
  radiosity_[p.index] = attributes.emission;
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

double PatchSoup::area(PatchId p) const {
  return triangle_area(triangle(p));
}

void PatchSoup::index_rings() {
  // The patch corners (3 p + q) by vertex, each ring in patch order.
  rings_ = parallel::bucket_by(3 * corners_.size(), positions_.size(),
                               [&](std::size_t k) { return corners_[k / 3][k % 3]; });
  parallel::for_each_index(rings_.items.size(), 4096, [&](std::size_t k) { rings_.items[k] /= 3; });
}

std::vector<PatchId> PatchSoup::patches_around(VertexId v) const {
  std::vector<PatchId> out;
  out.reserve(rings_.size(v.index));
  for (std::size_t k = rings_.start[v.index]; k < rings_.start[v.index + 1]; ++k)
    out.push_back({rings_.items[k]});
  return out;
}

PatchMesh PatchSoup::to_patch_mesh() const {
  PatchMesh out;
  out.surface_names = surface_names;
  out.reserve(positions_.size(), corners_.size());
  out.add_vertices(positions_);
  OverwrittenVector<std::array<VertexId, 3>> corners(corners_.size());  // each set below
  parallel::for_each_index(corners_.size(), 4096, [&](std::size_t p) {
    corners[p] = this->corners({static_cast<std::uint32_t>(p)});
  });
  out.add_patches(corners, attributes_, discontinuities_);
  // A face OpenMesh could not add got copies of its three corners, in
  // order (PatchMesh::add_patch): their smooth radiosity is the originals'.
  std::vector<std::uint32_t> original(out.vertex_count() - positions_.size());
  for (std::uint32_t p = 0, at = 0; at < original.size(); ++p) {
    const auto c = out.corners({p});
    if (c[0].index < positions_.size() && c[1].index < positions_.size() &&
        c[2].index < positions_.size())
      continue;
    for (std::uint32_t k = 0; k < 3; ++k) original[at + k] = corners_[p][k];
    at += 3;
  }
  parallel::for_each_index(out.vertex_count(), 4096, [&](std::size_t v) {
    const std::size_t from = v < positions_.size() ? v : original[v - positions_.size()];
    out.set_vertex_radiosity({static_cast<std::uint32_t>(v)}, vertex_radiosity_[from]);
  });
  parallel::for_each_index(corners_.size(), 4096, [&](std::size_t p) {
    out.set_radiosity({static_cast<std::uint32_t>(p)}, radiosity_[p]);
  });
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
void check_copies(std::size_t numbered, std::size_t counted) {
  if (numbered != counted)
    throw std::logic_error("split_at_discontinuities: " + std::to_string(numbered) +
                           " copies numbered, " + std::to_string(counted) + " counted");
}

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
std::pair<std::size_t, std::size_t> group_ring(
    const PatchSoup& in, VertexId v, OverwrittenVector<std::array<std::uint32_t, 3>>& group) {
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
  // vertex's ring on its own (in parallel: every slot has one writer). The
  // arrays here are each assigned in parallel before they are read, not
  // zeroed on one thread: their first touch, on one thread, was 2-3 ms of
  // the Cornell box's serial output (issue 17).
  OverwrittenVector<std::array<std::uint32_t, 3>> group(patches);
  // Vertex v's copies: one per group of its ring, at ring_start[v] + group.
  OverwrittenVector<std::size_t> ring_start(in.vertex_count() + 1), groups(in.vertex_count());
  ring_start[0] = 0;
  parallel::for_each_index(in.vertex_count(), 256, [&](std::size_t v) {
    std::tie(ring_start[v + 1], groups[v]) = group_ring(in, {static_cast<std::uint32_t>(v)}, group);
  });
  std::size_t copies_made = 0;
  for (std::size_t v = 0; v < in.vertex_count(); ++v) {
    ring_start[v + 1] += ring_start[v];
    copies_made += groups[v];
  }
  // The copies numbered in order of first use by the patches in order (as
  // one pass adding them would): each used slot's first corner (3 p + q)
  // from its vertex's ring, which lists the patches in order; then the
  // first corners' ranks among all corners. Every step in parallel.
  constexpr std::uint32_t kNone = 0xffffffffu;
  const std::size_t corners = 3 * patches;
  OverwrittenVector<std::uint32_t> first(ring_start.back());
  OverwrittenVector<std::uint8_t> starts(corners);
  parallel::for_each_index(first.size(), 4096, [&](std::size_t k) { first[k] = kNone; });
  parallel::for_each_index(corners, 4096, [&](std::size_t k) { starts[k] = 0; });
  parallel::for_each_index(in.vertex_count(), 256, [&](std::size_t v) {
    for (const PatchId p : in.patches_around({static_cast<std::uint32_t>(v)})) {
      const auto c = in.corners(p);
      for (std::uint32_t q = 0; q < 3; ++q) {
        if (c[q].index != v) continue;
        std::uint32_t& f = first[ring_start[v] + group[p.index][q]];
        if (f == kNone) f = 3 * p.index + q, starts[f] = 1;
      }
    }
  });
  constexpr std::size_t kGrain = 4096;
  const std::vector<std::size_t> before = parallel::flag_offsets(starts, kGrain);
  check_copies(before.back(), copies_made);
  OverwrittenVector<std::uint32_t> id(corners);  // a copy's number, at its first corner (only)
  parallel::for_chunks(corners, kGrain, [&](std::size_t begin, std::size_t end) {
    auto next = static_cast<std::uint32_t>(before[begin / kGrain]);
    for (std::size_t k = begin; k < end; ++k)
      if (starts[k]) id[k] = next++;
  });
  PatchSoup out;
  out.surface_names = std::move(in.surface_names);
  out.resize(copies_made, patches);
  parallel::for_each_index(patches, 1024, [&](std::size_t p) {
    const auto c = in.corners({static_cast<std::uint32_t>(p)});
    std::array<VertexId, 3> v;
    for (std::size_t q = 0; q < 3; ++q) {
      v[q] = {id[first[ring_start[c[q].index] + group[p][q]]]};
      if (starts[3 * p + q]) out.set_vertex(v[q], in.position(c[q]));
    }
    const PatchId to{static_cast<std::uint32_t>(p)};
    out.set_patch(to, v, in.attributes(to), in.discontinuities(to));
    out.set_radiosity(to, in.radiosity(to));
  });
  return out;
}

}  // namespace rad::mesh
