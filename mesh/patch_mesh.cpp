#include "mesh/patch_mesh.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include <algorithm>
#include <atomic>
#include <limits>
#include <mutex>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>

#include "mesh/patch_soup.h"
#include "parallel/buckets.h"
#include "parallel/huge_pages.h"
#include "parallel/threading.h"

namespace rad::mesh {

namespace {
struct DoubleTraits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;
  using Normal = OpenMesh::Vec3d;
};
using TriMesh = OpenMesh::TriMesh_ArrayKernelT<DoubleTraits>;

TriMesh::VertexHandle vh(VertexId v) {
  return TriMesh::VertexHandle(static_cast<int>(v.index));
}

bool all_true(const std::vector<std::uint8_t>& parts) {
  return std::ranges::all_of(parts, [](std::uint8_t ok) { return ok != 0; });
}

// A corner as a wedge at its vertex v: the face's edge in (p -> v) and its
// edge out (v -> x).
struct Wedge {
  std::uint32_t p, x;
};

// Do a vertex's wedges, sorted by p, distinct, make paths of faces only
// (each face's edge out the next one's edge in: the face across v -> x
// has x -> v), or one cycle? OpenMesh takes a face that joins two paths at
// the vertex (it moves one path to another gap), but a face that closes a
// cycle while other faces meet at the vertex, or one that comes after it,
// is refused. (The Cornell box's output has three vertices of two paths
// each: a surface that touches itself at a point.)
bool paths_or_one_cycle(std::span<const Wedge> wedge) {
  constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  const std::size_t k = wedge.size();
  if (k == 0) return true;  // a vertex no face uses
  thread_local std::vector<std::uint32_t> next;
  thread_local std::vector<std::uint8_t> has_previous;
  next.assign(k, kNone);
  has_previous.assign(k, 0);
  std::size_t joins = 0;
  for (std::size_t i = 0; i < k; ++i) {
    const std::uint32_t x = wedge[i].x;
    const auto it = std::lower_bound(wedge.begin(), wedge.end(), x,
                                     [](const Wedge& a, std::uint32_t p) { return a.p < p; });
    if (it == wedge.end() || it->p != x) continue;
    next[i] = static_cast<std::uint32_t>(it - wedge.begin());
    has_previous[next[i]] = 1;
    ++joins;
  }
  std::size_t walked = 0;
  if (joins == k) {  // cycles only: one, through every face
    walked = 1;
    for (std::uint32_t i = next[0]; i != 0; i = next[i])
      if (++walked > k) return false;  // edges out twice (found at their far ends)
    return walked == k;
  }
  // Paths: every face on one of the walks from their first faces.
  for (std::size_t start = 0; start < k; ++start) {
    if (has_previous[start]) continue;
    for (std::uint32_t i = static_cast<std::uint32_t>(start); i != kNone; i = next[i])
      if (++walked > k) return false;
  }
  return walked == k;
}

// Whether OpenMesh adds every one of these faces to a mesh of `vertices`
// vertices and no faces, face by face in this order, refusing none: where
// each face's corners are distinct vertices of the mesh, each directed
// edge is in one face only and each vertex's faces make paths or one
// cycle (paths_or_one_cycle). Then PolyConnectivity::add_face never meets
// a complex vertex (one whose faces are all round it already: only the
// last face of a lone cycle closes it) or a complex edge (a half-edge that
// has a face), and where it re-links a path at a vertex, the gap it moves
// it to is the far side of the path it joins.
bool adds_every_face(std::span<const std::array<VertexId, 3>> corners, std::size_t vertices) {
  constexpr std::size_t kGrain = 4096;
  const std::size_t n = corners.size();
  const bool distinct =
      all_true(parallel::per_chunk<std::uint8_t>(n, kGrain, [&](std::size_t b, std::size_t e) {
        for (std::size_t f = b; f < e; ++f)
          for (int k = 0; k < 3; ++k)
            if (corners[f][k].index >= vertices || corners[f][k] == corners[f][(k + 1) % 3])
              return std::uint8_t{0};
        return std::uint8_t{1};
      }));
  if (!distinct) return false;
  // Each vertex's corners (3 f + k), then its wedges sorted by their edges
  // in: the same directed edge p -> v twice is two equal neighbours.
  const parallel::Buckets at = parallel::bucket_by(
      3 * n, vertices, [&](std::size_t c) { return corners[c / 3][c % 3].index; });
  return all_true(
      parallel::per_chunk<std::uint8_t>(vertices, kGrain, [&](std::size_t b, std::size_t e) {
        thread_local std::vector<Wedge> wedge;
        for (std::size_t v = b; v < e; ++v) {
          wedge.clear();
          for (std::size_t j = at.start[v]; j < at.start[v + 1]; ++j) {
            const auto& c = corners[at.items[j] / 3];
            const std::uint32_t k = at.items[j] % 3;
            wedge.push_back({c[(k + 2) % 3].index, c[(k + 1) % 3].index});
          }
          std::ranges::sort(wedge, [](const Wedge& x, const Wedge& y) { return x.p < y.p; });
          const bool twice = std::ranges::adjacent_find(wedge, [](const Wedge& x, const Wedge& y) {
                               return x.p == y.p;
                             }) != wedge.end();
          if (twice || !paths_or_one_cycle(wedge)) return std::uint8_t{0};
        }
        return std::uint8_t{1};
      }));
}
}  // namespace

// The mesh's own arrays, and OpenMesh's half-edges over the same vertices
// and faces only once something needs them: to add a face OpenMesh might
// refuse (add_patch), or to go round a vertex (patches_around). A batch
// that adds_every_face accepts goes into the arrays alone: the solver's
// output of 38,773 patches took 7 ms of the Cornell box's serial time in
// OpenMesh (issue 17), and nothing read those half-edges.
//
// The arrays' new entries are each assigned before they are read (by
// add_vertices and add_patches' parallel loops, or add_patch), not zeroed
// on one thread: office3.mgf's output of 146,609 patches spent 39 ms of
// serial time zeroing and faulting in its patches' 18 MB.
struct PatchMesh::Impl {
  OverwrittenVector<Vec3> position;
  OverwrittenVector<Rgb> vertex_radiosity;
  OverwrittenVector<std::array<VertexId, 3>> corners;
  OverwrittenVector<PatchAttributes> attributes;
  OverwrittenVector<Rgb> radiosity;
  OverwrittenVector<Vec3> normal;
  OverwrittenVector<double> area;
  OverwrittenVector<std::uint8_t> discontinuities;
  std::uint32_t max_surface = 0;

  bool has_half_edges() const { return built.load(std::memory_order_acquire); }
  // Built once, under the mutex (patches_around runs in parallel loops),
  // from the same faces in the same order: OpenMesh took each of them
  // before or adds_every_face said it would, so the half-edges are those
  // that adding them one by one makes. Kept up to date from then on.
  TriMesh& half_edges() const {
    if (!has_half_edges()) {
      const std::lock_guard<std::mutex> lock(mutex);
      if (!built.load(std::memory_order_relaxed)) {
        mesh.reserve(position.size(), position.size() + corners.size(), corners.size());
        mesh.resize(position.size(), 0, 0);
        for (const auto& c : corners)
          if (!mesh.add_face(vh(c[0]), vh(c[1]), vh(c[2])).is_valid())
            throw std::logic_error("PatchMesh: OpenMesh refused face " +
                                   std::to_string(mesh.n_faces()) + " of " +
                                   std::to_string(corners.size()) + " it had taken");
        built.store(true, std::memory_order_release);
      }
    }
    return mesh;
  }
  // f on each per-patch array.
  template <class F>
  void each_patch_array(F f) {
    f(corners), f(attributes), f(radiosity), f(normal), f(area), f(discontinuities);
  }
  void resize_patches(std::size_t n) {
    each_patch_array([n](auto& a) { a.resize(n); });
  }

 private:
  mutable TriMesh mesh;
  mutable std::mutex mutex;
  mutable std::atomic<bool> built{false};
};

PatchMesh::PatchMesh() : impl_(std::make_unique<Impl>()) {
  // OpenMesh reports a face it cannot add ("complex edge") on its own error
  // stream; add_patch keeps such a face with copies of its corners.
  static const bool quiet = (omerr().disable(), true);
  (void)quiet;
}
PatchMesh::~PatchMesh() = default;
PatchMesh::PatchMesh(PatchMesh&&) noexcept = default;
PatchMesh& PatchMesh::operator=(PatchMesh&&) noexcept = default;

VertexId PatchMesh::add_vertex(Vec3 position) {
  return add_vertices({&position, 1});
}

VertexId PatchMesh::add_vertices(std::span<const Vec3> positions) {
  Impl& m = *impl_;
  const auto first = static_cast<std::uint32_t>(m.position.size());
  m.position.resize(first + positions.size());
  m.vertex_radiosity.resize(m.position.size());
  auto set = [&](std::size_t k) {
    m.position[first + k] = positions[k];
    m.vertex_radiosity[first + k] = {};
  };
  if (positions.size() < 4096) {  // (add_vertex: no loop to trace)
    for (std::size_t k = 0; k < positions.size(); ++k) set(k);
  } else {
    parallel::for_each_index(positions.size(), 4096, set);
  }
  if (m.has_half_edges()) {
    TriMesh& h = m.half_edges();
    h.resize(m.position.size(), h.n_edges(), h.n_faces());
  }
  return {first};
}

PatchId PatchMesh::add_face(VertexId a, VertexId b, VertexId c) {
  Impl& m = *impl_;
  TriMesh& h = m.half_edges();
  std::array<VertexId, 3> corners{a, b, c};
  if (!h.add_face(vh(a), vh(b), vh(c)).is_valid()) {
    // Complex edge or vertex for the half-edge structure: keep the patch
    // with its own copies of the corners.
    const std::array<Vec3, 3> copies{position(a), position(b), position(c)};
    const VertexId first = add_vertices(copies);
    corners = {first, {first.index + 1}, {first.index + 2}};
    h.add_face(vh(corners[0]), vh(corners[1]), vh(corners[2]));
  }
  const auto p = static_cast<std::uint32_t>(m.corners.size());
  m.resize_patches(p + 1);
  m.corners[p] = corners;
  return {p};
}

void PatchMesh::set_patch_properties(PatchId p, const PatchAttributes& attributes,
                                     std::uint8_t discontinuities) {
  Impl& m = *impl_;
  const auto t = triangle(p);
  const Vec3 n = cross(t[1] - t[0], t[2] - t[0]);
  m.discontinuities[p.index] = discontinuities & 7;
  m.attributes[p.index] = attributes;
  m.radiosity[p.index] = attributes.emission;
  m.area[p.index] = 0.5 * length(n);
  m.normal[p.index] = normalize(n);
}

PatchId PatchMesh::add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes,
                             std::uint8_t discontinuities) {
  const PatchId p = add_face(a, b, c);
  set_patch_properties(p, attributes, discontinuities);
  impl_->max_surface = std::max(impl_->max_surface, attributes.surface);
  return p;
}

PatchId PatchMesh::add_patches(std::span<const std::array<VertexId, 3>> corners,
                               std::span<const PatchAttributes> attributes,
                               std::span<const std::uint8_t> discontinuities) {
  Impl& m = *impl_;
  const auto first_patch = static_cast<std::uint32_t>(patch_count());
  // As add_patch would add them: none refused (the arrays alone), or
  // OpenMesh's connectivity on one thread, in order.
  const bool all_taken =
      first_patch == 0 && !m.has_half_edges() && adds_every_face(corners, vertex_count());
  if (all_taken)
    m.resize_patches(corners.size());
  else
    for (const auto& c : corners) add_face(c[0], c[1], c[2]);
  // Each patch (its corners, where all were taken, and its properties) by
  // one task, in parallel.
  parallel::for_each_index(corners.size(), 1024, [&](std::size_t k) {
    const PatchId p{first_patch + static_cast<std::uint32_t>(k)};
    if (all_taken) m.corners[p.index] = corners[k];
    set_patch_properties(p, attributes[k], discontinuities[k]);
  });
  for (const PatchAttributes& a : attributes) m.max_surface = std::max(m.max_surface, a.surface);
  return {first_patch};
}

void PatchMesh::reserve(std::size_t vertices, std::size_t patches) {
  Impl& m = *impl_;
  m.position.reserve(vertices);
  m.vertex_radiosity.reserve(vertices);
  m.each_patch_array([patches](auto& a) { a.reserve(patches); });
}

std::size_t PatchMesh::patch_count() const {
  return impl_->corners.size();
}
std::size_t PatchMesh::memory_bytes() const {
  const Impl& m = *impl_;
  const std::size_t vertex = sizeof(Vec3) + sizeof(Rgb);
  const std::size_t patch = sizeof(std::array<VertexId, 3>) + sizeof(PatchAttributes) +
                            sizeof(Rgb) + sizeof(Vec3) + sizeof(double) + sizeof(std::uint8_t);
  std::size_t bytes = m.position.size() * vertex + m.corners.size() * patch;
  if (m.has_half_edges()) {
    // OpenMesh's array kernel: a vertex holds its point and a half-edge, a
    // half-edge its face, vertex, next and previous (TriMesh), an edge two
    // half-edges, a face one.
    const TriMesh& h = m.half_edges();
    bytes +=
        h.n_vertices() * (sizeof(OpenMesh::Vec3d) + 4) + h.n_edges() * 2 * 16 + h.n_faces() * 4;
  }
  return bytes;
}
std::size_t PatchMesh::vertex_count() const {
  return impl_->position.size();
}
std::size_t PatchMesh::surface_count() const {
  return patch_count() > 0 ? impl_->max_surface + 1 : 0;
}

std::array<VertexId, 3> PatchMesh::corners(PatchId patch) const {
  return impl_->corners[patch.index];
}
Vec3 PatchMesh::position(VertexId vertex) const {
  return impl_->position[vertex.index];
}

Box3 PatchMesh::bounds() const {
  // By chunks in parallel: min and max are exact in any order.
  Box3 box;
  for (const Box3& part :
       parallel::per_chunk<Box3>(vertex_count(), 4096, [&](std::size_t begin, std::size_t end) {
         Box3 b;
         for (std::size_t v = begin; v < end; ++v)
           b.extend(position({static_cast<std::uint32_t>(v)}));
         return b;
       })) {
    box.extend(part.lo);  // every chunk holds a vertex
    box.extend(part.hi);
  }
  return box;
}
std::array<Vec3, 3> PatchMesh::triangle(PatchId patch) const {
  const auto& c = impl_->corners[patch.index];
  return {position(c[0]), position(c[1]), position(c[2])};
}
Vec3 PatchMesh::normal(PatchId p) const {
  return impl_->normal[p.index];
}
double PatchMesh::area(PatchId p) const {
  return impl_->area[p.index];
}
Vec3 PatchMesh::centroid(PatchId p) const {
  const auto t = triangle(p);
  return (t[0] + t[1] + t[2]) / 3.0;
}
std::uint32_t PatchMesh::surface(PatchId p) const {
  return impl_->attributes[p.index].surface;
}
Rgb PatchMesh::reflectance(PatchId p) const {
  return impl_->attributes[p.index].reflectance;
}
Rgb PatchMesh::emission(PatchId p) const {
  return impl_->attributes[p.index].emission;
}
Rgb PatchMesh::radiosity(PatchId p) const {
  return impl_->radiosity[p.index];
}
void PatchMesh::set_radiosity(PatchId p, Rgb value) {
  impl_->radiosity[p.index] = value;
}
Rgb PatchMesh::vertex_radiosity(VertexId v) const {
  return impl_->vertex_radiosity[v.index];
}
void PatchMesh::set_vertex_radiosity(VertexId v, Rgb value) {
  impl_->vertex_radiosity[v.index] = value;
}

std::uint8_t PatchMesh::discontinuities(PatchId p) const {
  return impl_->discontinuities[p.index];
}

std::vector<PatchId> PatchMesh::patches_around(VertexId vertex) const {
  std::vector<PatchId> out;
  for (auto f : impl_->half_edges().vf_range(vh(vertex)))
    out.push_back({static_cast<std::uint32_t>(f.idx())});
  return out;
}

std::size_t PatchMesh::boundary_edge_count() const {
  const TriMesh& h = impl_->half_edges();
  std::size_t count = 0;
  for (auto e : h.edges())
    if (h.is_boundary(e)) ++count;
  return count;
}

PatchMesh split_at_discontinuities(const PatchMesh& in) {
  return split_at_discontinuities(PatchSoup::from(in)).to_patch_mesh();
}

}  // namespace rad::mesh
