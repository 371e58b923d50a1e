#include "radiosity/leaf_mesh.h"

#include <cmath>
#include <tuple>
#include <utility>

#include "parallel/threading.h"
#include "radiosity/snapped_index.h"

namespace rad {

std::array<Quarter, 4> quartered(const std::array<Vec3, 3>& t, std::uint8_t d) {
  const Vec3 m01 = (t[0] + t[1]) * 0.5, m12 = (t[1] + t[2]) * 0.5, m20 = (t[2] + t[0]) * 0.5;
  // The children's edges on the parent's edges: t0-m01 and m20-t0 of the
  // first, m01-t1 and t1-m12 of the second, m12-t2 and t2-m20 of the
  // third; the middle child's are all inside.
  return {{{{t[0], m01, m20}, static_cast<std::uint8_t>(d & 5)},
           {{m01, t[1], m12}, static_cast<std::uint8_t>(d & 3)},
           {{m20, m12, t[2]}, static_cast<std::uint8_t>(d & 6)},
           {{m12, m20, m01}, 0}}};
}

std::array<long long, 3> snapped(Vec3 local, double scale) {
  const double grid = 1e-9 * scale;
  return {std::llround(local.x / grid), std::llround(local.y / grid), std::llround(local.z / grid)};
}

std::size_t SnappedKeyHash::operator()(const SnappedKey& k) const {
  // splitmix64's finaliser over the four words, each folded in.
  std::uint64_t h = k.first;
  for (long long c : k.second) {
    h ^= static_cast<std::uint64_t>(c) + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
    h ^= h >> 30;
    h *= 0xbf58476d1ce4e5b9ull;
    h ^= h >> 27;
    h *= 0x94d049bb133111ebull;
    h ^= h >> 31;
  }
  return static_cast<std::size_t>(h);
}

namespace {

using VertexIds = ShardedSnappedIndex;

// A leaf's outline: its corners and, on each of its edges, the corners of
// finer neighbours there, which lie at the edge's dyadic points (the
// neighbours halved it): found by looking up midpoints recursively.
struct Outline {
  std::vector<mesh::VertexId> vertex;
  std::vector<std::uint8_t> on_edge;  // per point: the leaf edge that starts there
  std::vector<std::size_t> start;     // leaf k's points: [start[k], start[k + 1])
};

class OutlineFinder {
 public:
  OutlineFinder(const VertexIds& ids, double scale) : ids_(ids), scale_(scale) {}
  void add(const Leaf& e, Outline& out) const {
    for (int k = 0; k < 3; ++k) {
      push({*ids_.find(key(e.surface, e.triangle[k]))}, k, out);  // every corner is in
      edge_points(e.surface, e.triangle[k], e.triangle[(k + 1) % 3], k, out);
    }
    out.start.push_back(out.vertex.size());
  }

 private:
  SnappedKey key(std::uint32_t surface, Vec3 local) const {
    return {surface, snapped(local, scale_)};
  }
  static void push(mesh::VertexId v, int edge, Outline& out) {
    out.vertex.push_back(v);
    out.on_edge.push_back(static_cast<std::uint8_t>(edge));
  }
  void edge_points(std::uint32_t surface, Vec3 a, Vec3 b, int edge, Outline& out) const {
    const Vec3 m = (a + b) * 0.5;
    const SnappedKey mid = key(surface, m);
    // An edge shorter than the key's grid has its midpoint at an end's
    // key (office2.mgf: the recursion never ended).
    if (mid == key(surface, a) || mid == key(surface, b)) return;
    const std::uint32_t* it = ids_.find(mid);
    if (!it) return;
    edge_points(surface, a, m, edge, out);
    push({*it}, edge, out);
    edge_points(surface, m, b, edge, out);
  }
  const VertexIds& ids_;
  double scale_;
};

}  // namespace

mesh::PatchSoup conforming_leaf_soup(std::span<const Leaf> leaves, Vec3 origin, double scale,
                                     std::vector<std::string> surface_names,
                                     std::vector<std::uint32_t>* leaf_of_patch) {
  mesh::PatchSoup out;
  out.surface_names = std::move(surface_names);
  if (leaf_of_patch) leaf_of_patch->clear();
  // The corners' vertices first, numbered in the order met (added to the
  // mesh once its size is known), in parallel (ShardedSnappedIndex).
  VertexIds vertex_ids;
  const std::vector<std::uint32_t> first_corner =
      vertex_ids
          .number(3 * leaves.size(),
                  [&](std::size_t k) {
                    const Leaf& e = leaves[k / 3];
                    return SnappedKey{e.surface, snapped(e.triangle[k % 3], scale)};
                  })
          .first;
  // The outlines only look the corners up (a centroid, added below, lies
  // inside its leaf, on no other leaf's edge): by fixed chunks of leaves in
  // parallel.
  constexpr std::size_t kGrain = 1024;
  std::vector<Outline> outlines((leaves.size() + kGrain - 1) / kGrain);
  const OutlineFinder finder(vertex_ids, scale);
  parallel::for_chunks(leaves.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    Outline& part = outlines[begin / kGrain];
    part.start.assign(1, 0);
    for (std::size_t k = begin; k < end; ++k) finder.add(leaves[k], part);
  });
  // A leaf with more than its corners on its outline is a fan around its
  // centroid, a patch per outline point. The fans' centres numbered in leaf
  // order after the corners (a centre on a key already met takes its
  // vertex); then each leaf's patches counted, numbered and written in
  // parallel.
  auto outline_of = [&](std::size_t index) {
    const Outline& part = outlines[index / kGrain];
    const std::size_t first = part.start[index % kGrain];
    return std::tuple{part.vertex.data() + first, part.on_edge.data() + first,
                      part.start[index % kGrain + 1] - first};
  };
  std::vector<std::uint8_t> is_fan(leaves.size());
  parallel::for_each_index(leaves.size(), 4096, [&](std::size_t index) {
    is_fan[index] = std::get<2>(outline_of(index)) != 3 ? 1 : 0;
  });
  const std::vector<std::uint32_t> fan_leaf = parallel::flagged_indices(is_fan, kGrain);
  const ShardedSnappedIndex::Numbered centres =
      vertex_ids.number(fan_leaf.size(), [&](std::size_t k) {
        const Leaf& e = leaves[fan_leaf[k]];
        return SnappedKey{e.surface, snapped(e.centroid, scale)};
      });
  // The corners', then the centres' vertices, each set in parallel (added
  // one by one on one thread, with the arrays' growth, they were 1-2 ms of
  // the Cornell box's serial output, issue 17).
  const std::size_t corner_count = first_corner.size();
  out.resize(corner_count + centres.first.size(), 0);
  auto vertex_position = [&](std::size_t v) {
    if (v >= corner_count) return leaves[fan_leaf[centres.first[v - corner_count]]].centroid;
    const std::uint32_t k = first_corner[v];
    return leaves[k / 3].triangle[k % 3];
  };
  parallel::for_each_index(out.vertex_count(), 4096, [&](std::size_t v) {
    out.set_vertex({static_cast<std::uint32_t>(v)}, vertex_position(v) + origin);
  });
  std::vector<mesh::VertexId> center(leaves.size());
  parallel::for_each_index(fan_leaf.size(), 4096,
                           [&](std::size_t k) { center[fan_leaf[k]] = {centres.number[k]}; });
  // Leaf `index`'s k-th patch's corners and marks (a fan's spokes are
  // inside its leaf). Corners that share a vertex key (a sliver thinner
  // than the grid) make no patch: OpenMesh would refuse a face with a
  // repeated vertex.
  auto each_patch = [&](std::size_t index, auto&& take) {
    const auto [outline, on_edge, count] = outline_of(index);
    const Leaf& e = leaves[index];
    auto add = [&](mesh::VertexId a, mesh::VertexId b, mesh::VertexId c, std::uint8_t marks) {
      if (!(a == b || b == c || c == a)) take(std::array{a, b, c}, marks);
    };
    if (count == 3) return add(outline[0], outline[1], outline[2], e.discontinuities);
    for (std::size_t k = 0; k < count; ++k)
      add(outline[k], outline[(k + 1) % count], center[index],
          static_cast<std::uint8_t>((e.discontinuities >> on_edge[k]) & 1));
  };
  const std::vector<std::size_t> before =
      parallel::chunk_offsets(leaves.size(), kGrain, [&](std::size_t begin, std::size_t end) {
        std::size_t n = 0;
        for (std::size_t index = begin; index < end; ++index)
          each_patch(index, [&](const auto&, std::uint8_t) { ++n; });
        return n;
      });
  out.resize_patches(before.back());
  if (leaf_of_patch) leaf_of_patch->resize(before.back());
  parallel::for_chunks(leaves.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    auto next = static_cast<std::uint32_t>(before[begin / kGrain]);
    for (std::size_t index = begin; index < end; ++index) {
      const Leaf& e = leaves[index];
      each_patch(index, [&](const std::array<mesh::VertexId, 3>& c, std::uint8_t marks) {
        const mesh::PatchId p{next++};
        out.set_patch(p, c, {e.surface, e.rho, e.emission}, marks);
        out.set_radiosity(p, e.radiosity);
        if (leaf_of_patch) (*leaf_of_patch)[p.index] = static_cast<std::uint32_t>(index);
      });
    }
  });
  return out;
}

mesh::PatchMesh conforming_leaf_mesh(std::span<const Leaf> leaves, Vec3 origin, double scale,
                                     std::vector<std::string> surface_names,
                                     std::vector<std::uint32_t>* leaf_of_patch) {
  return conforming_leaf_soup(leaves, origin, scale, std::move(surface_names), leaf_of_patch)
      .to_patch_mesh();
}

}  // namespace rad
