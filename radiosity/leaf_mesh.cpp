#include "radiosity/leaf_mesh.h"

#include <cmath>
#include <functional>
#include <unordered_map>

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

mesh::PatchMesh conforming_leaf_mesh(const std::vector<Leaf>& leaves, Vec3 origin, double scale,
                                     std::vector<std::string> surface_names,
                                     std::vector<std::uint32_t>* leaf_of_patch) {
  mesh::PatchMesh out;
  out.surface_names = std::move(surface_names);
  if (leaf_of_patch) leaf_of_patch->clear();
  using Key = SnappedKey;
  std::unordered_map<Key, mesh::VertexId, SnappedKeyHash> vertex_ids;
  vertex_ids.reserve(2 * leaves.size());
  auto key_of = [&](std::uint32_t surface, Vec3 local) {
    return Key{surface, snapped(local, scale)};
  };
  auto vertex_of = [&](std::uint32_t surface, Vec3 local) {
    auto [it, inserted] = vertex_ids.try_emplace(key_of(surface, local), mesh::VertexId{});
    if (inserted) it->second = out.add_vertex(local + origin);
    return it->second;
  };
  for (const Leaf& leaf : leaves)
    for (const Vec3& corner : leaf.triangle) vertex_of(leaf.surface, corner);
  // The finer neighbours' corners on an edge lie at its dyadic points (the
  // neighbours halved it): found by looking up midpoints recursively.
  std::function<void(std::uint32_t, Vec3, Vec3, std::vector<Vec3>&)> edge_points =
      [&](std::uint32_t surface, Vec3 a, Vec3 b, std::vector<Vec3>& points) {
        const Vec3 m = (a + b) * 0.5;
        const Key mid = key_of(surface, m);
        // An edge shorter than the key's grid has its midpoint at an end's
        // key (office2.mgf: the recursion never ended).
        if (mid == key_of(surface, a) || mid == key_of(surface, b) || !vertex_ids.contains(mid))
          return;
        edge_points(surface, a, m, points);
        points.push_back(m);
        edge_points(surface, m, b, points);
      };
  for (std::uint32_t index = 0; index < leaves.size(); ++index) {
    const Leaf& e = leaves[index];
    const mesh::PatchAttributes attributes{e.surface, e.rho, e.emission};
    // The outline's points, and for each the leaf edge that starts there.
    std::vector<Vec3> outline;
    std::vector<int> on_edge;
    for (int k = 0; k < 3; ++k) {
      outline.push_back(e.triangle[k]);
      edge_points(e.surface, e.triangle[k], e.triangle[(k + 1) % 3], outline);
      on_edge.resize(outline.size(), k);
    }
    // Corners that share a vertex key (a sliver thinner than the grid)
    // make no patch: OpenMesh refuses a face with a repeated vertex.
    auto add = [&](mesh::VertexId a, mesh::VertexId b, mesh::VertexId c, std::uint8_t marks) {
      if (a == b || b == c || c == a) return;
      out.set_radiosity(out.add_patch(a, b, c, attributes, marks), e.radiosity);
      if (leaf_of_patch) leaf_of_patch->push_back(index);
    };
    if (outline.size() == 3) {
      add(vertex_of(e.surface, e.triangle[0]), vertex_of(e.surface, e.triangle[1]),
          vertex_of(e.surface, e.triangle[2]), e.discontinuities);
      continue;
    }
    const mesh::VertexId center = vertex_of(e.surface, e.centroid);
    for (std::size_t k = 0; k < outline.size(); ++k)
      add(vertex_of(e.surface, outline[k]), vertex_of(e.surface, outline[(k + 1) % outline.size()]),
          center, static_cast<std::uint8_t>((e.discontinuities >> on_edge[k]) & 1));
  }
  return out;
}

}  // namespace rad
