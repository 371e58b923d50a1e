#include "mesh/patch_mesh.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include <algorithm>
#include <utility>

#include "mesh/patch_soup.h"
#include "parallel/threading.h"

namespace rad::mesh {

namespace {
struct DoubleTraits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;
  using Normal = OpenMesh::Vec3d;
};
using TriMesh = OpenMesh::TriMesh_ArrayKernelT<DoubleTraits>;

OpenMesh::Vec3d to_om(Vec3 v) {
  return {v.x, v.y, v.z};
}
Vec3 from_om(const OpenMesh::Vec3d& v) {
  return {v[0], v[1], v[2]};
}
Rgb rgb_from_om(const OpenMesh::Vec3d& v) {
  return {{v[0], v[1], v[2]}};
}
OpenMesh::Vec3d rgb_to_om(Rgb c) {
  return {c[0], c[1], c[2]};
}
}  // namespace

struct PatchMesh::Impl {
  TriMesh mesh;
  OpenMesh::FPropHandleT<std::uint32_t> surface;
  OpenMesh::FPropHandleT<OpenMesh::Vec3d> reflectance, emission, radiosity, normal;
  OpenMesh::FPropHandleT<double> area;
  OpenMesh::FPropHandleT<std::uint8_t> discontinuities;
  OpenMesh::VPropHandleT<OpenMesh::Vec3d> vertex_radiosity;
  std::uint32_t max_surface = 0;
  bool any_patch = false;

  Impl() {
    mesh.add_property(surface, "f:surface");
    mesh.add_property(reflectance, "f:reflectance");
    mesh.add_property(emission, "f:emission");
    mesh.add_property(radiosity, "f:radiosity");
    mesh.add_property(normal, "f:normal");
    mesh.add_property(area, "f:area");
    mesh.add_property(discontinuities, "f:discontinuities");
    mesh.add_property(vertex_radiosity, "v:radiosity");
    mesh.property(surface).set_persistent(true);
    mesh.property(radiosity).set_persistent(true);
    mesh.property(vertex_radiosity).set_persistent(true);
  }
  static TriMesh::FaceHandle fh(PatchId p) {
    return TriMesh::FaceHandle(static_cast<int>(p.index));
  }
  static TriMesh::VertexHandle vh(VertexId v) {
    return TriMesh::VertexHandle(static_cast<int>(v.index));
  }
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
  auto v = impl_->mesh.add_vertex(to_om(position));
  impl_->mesh.property(impl_->vertex_radiosity, v) = {0, 0, 0};
  return {static_cast<std::uint32_t>(v.idx())};
}

VertexId PatchMesh::add_vertices(std::span<const Vec3> positions) {
  // OpenMesh's arrays grown once (what new_vertex does for each), then
  // each vertex's point and radiosity set by one task: one at a time they
  // were 26 ms of the office3.mgf output's 93-99 ms serial build.
  TriMesh& m = impl_->mesh;
  const auto first = static_cast<std::uint32_t>(m.n_vertices());
  m.resize(first + positions.size(), m.n_edges(), m.n_faces());
  parallel::for_each_index(positions.size(), 4096, [&](std::size_t k) {
    const auto v = Impl::vh({first + static_cast<std::uint32_t>(k)});
    m.set_point(v, to_om(positions[k]));
    m.property(impl_->vertex_radiosity, v) = {0, 0, 0};
  });
  return {first};
}

PatchId PatchMesh::add_face(VertexId a, VertexId b, VertexId c, VertexId& first) {
  TriMesh& m = impl_->mesh;
  auto face = m.add_face(Impl::vh(a), Impl::vh(b), Impl::vh(c));
  first = a;
  if (!face.is_valid()) {
    // Complex edge or vertex for the half-edge structure: keep the patch
    // with its own copies of the corners.
    const VertexId a2 = add_vertex(position(a)), b2 = add_vertex(position(b)),
                   c2 = add_vertex(position(c));
    face = m.add_face(Impl::vh(a2), Impl::vh(b2), Impl::vh(c2));
    first = a2;
  }
  return {static_cast<std::uint32_t>(face.idx())};
}

void PatchMesh::set_patch_properties(PatchId p, VertexId first, const PatchAttributes& attributes,
                                     std::uint8_t discontinuities) {
  TriMesh& m = impl_->mesh;
  const TriMesh::FaceHandle face = Impl::fh(p);
  // In corners() order, which OpenMesh may start at another corner.
  const auto order = corners(p);
  const int shift = order[0] == first ? 0 : (order[1] == first ? 1 : 2);
  const std::uint8_t bits = discontinuities & 7;
  m.property(impl_->discontinuities, face) =
      static_cast<std::uint8_t>(((bits >> ((3 - shift) % 3)) | (bits << shift)) & 7);
  const auto t = triangle(p);
  const Vec3 n = cross(t[1] - t[0], t[2] - t[0]);
  m.property(impl_->surface, face) = attributes.surface;
  m.property(impl_->reflectance, face) = rgb_to_om(attributes.reflectance);
  m.property(impl_->emission, face) = rgb_to_om(attributes.emission);
  m.property(impl_->radiosity, face) = rgb_to_om(attributes.emission);
  m.property(impl_->area, face) = 0.5 * length(n);
  m.property(impl_->normal, face) = to_om(normalize(n));
}

PatchId PatchMesh::add_patch(VertexId a, VertexId b, VertexId c, const PatchAttributes& attributes,
                             std::uint8_t discontinuities) {
  VertexId first;
  const PatchId p = add_face(a, b, c, first);
  set_patch_properties(p, first, attributes, discontinuities);
  impl_->max_surface = std::max(impl_->max_surface, attributes.surface);
  impl_->any_patch = true;
  return p;
}

PatchId PatchMesh::add_patches(std::span<const std::array<VertexId, 3>> corners,
                               std::span<const PatchAttributes> attributes,
                               std::span<const std::uint8_t> discontinuities) {
  // OpenMesh's connectivity on one thread, in order; each patch's
  // properties then in parallel (every face's by one task): on one
  // thread they were a third of the office3.mgf output's serial build.
  const auto first_patch = static_cast<std::uint32_t>(patch_count());
  std::vector<VertexId> first(corners.size());
  for (std::size_t k = 0; k < corners.size(); ++k)
    add_face(corners[k][0], corners[k][1], corners[k][2], first[k]);
  parallel::for_each_index(corners.size(), 1024, [&](std::size_t k) {
    set_patch_properties({first_patch + static_cast<std::uint32_t>(k)}, first[k], attributes[k],
                         discontinuities[k]);
  });
  for (const PatchAttributes& a : attributes)
    impl_->max_surface = std::max(impl_->max_surface, a.surface);
  impl_->any_patch = impl_->any_patch || !corners.empty();
  return {first_patch};
}

void PatchMesh::reserve(std::size_t vertices, std::size_t patches) {
  // Each patch has three edges, each shared by at most two patches; the
  // outline's by one: at most 3 patches / 2 plus the outline, within
  // vertices + patches (Euler's formula) for any disc-like surface.
  impl_->mesh.reserve(vertices, vertices + patches, patches);
}

std::size_t PatchMesh::patch_count() const {
  return impl_->mesh.n_faces();
}
std::size_t PatchMesh::memory_bytes() const {
  const TriMesh& m = impl_->mesh;
  // OpenMesh's array kernel: a vertex holds its point and a half-edge, a
  // half-edge its face, vertex, next and previous (TriMesh), an edge two
  // half-edges, a face one; then the properties added in Impl.
  const std::size_t vertex = sizeof(OpenMesh::Vec3d) + 4 + sizeof(OpenMesh::Vec3d);
  const std::size_t edge = 2 * 16;
  const std::size_t face = 4 + sizeof(std::uint32_t) + 4 * sizeof(OpenMesh::Vec3d) +
                           sizeof(double) + sizeof(std::uint8_t);
  return m.n_vertices() * vertex + m.n_edges() * edge + m.n_faces() * face;
}
std::size_t PatchMesh::vertex_count() const {
  return impl_->mesh.n_vertices();
}
std::size_t PatchMesh::surface_count() const {
  return impl_->any_patch ? impl_->max_surface + 1 : 0;
}

std::array<VertexId, 3> PatchMesh::corners(PatchId patch) const {
  std::array<VertexId, 3> out{};
  int k = 0;
  for (auto v : impl_->mesh.fv_range(Impl::fh(patch)))
    out[k++] = {static_cast<std::uint32_t>(v.idx())};
  return out;
}
Vec3 PatchMesh::position(VertexId vertex) const {
  return from_om(impl_->mesh.point(Impl::vh(vertex)));
}
std::array<Vec3, 3> PatchMesh::triangle(PatchId patch) const {
  const auto c = corners(patch);
  return {position(c[0]), position(c[1]), position(c[2])};
}
Vec3 PatchMesh::normal(PatchId p) const {
  return from_om(impl_->mesh.property(impl_->normal, Impl::fh(p)));
}
double PatchMesh::area(PatchId p) const {
  return impl_->mesh.property(impl_->area, Impl::fh(p));
}
Vec3 PatchMesh::centroid(PatchId p) const {
  const auto t = triangle(p);
  return (t[0] + t[1] + t[2]) / 3.0;
}
std::uint32_t PatchMesh::surface(PatchId p) const {
  return impl_->mesh.property(impl_->surface, Impl::fh(p));
}
Rgb PatchMesh::reflectance(PatchId p) const {
  return rgb_from_om(impl_->mesh.property(impl_->reflectance, Impl::fh(p)));
}
Rgb PatchMesh::emission(PatchId p) const {
  return rgb_from_om(impl_->mesh.property(impl_->emission, Impl::fh(p)));
}
Rgb PatchMesh::radiosity(PatchId p) const {
  return rgb_from_om(impl_->mesh.property(impl_->radiosity, Impl::fh(p)));
}
void PatchMesh::set_radiosity(PatchId p, Rgb value) {
  impl_->mesh.property(impl_->radiosity, Impl::fh(p)) = rgb_to_om(value);
}
Rgb PatchMesh::vertex_radiosity(VertexId v) const {
  return rgb_from_om(impl_->mesh.property(impl_->vertex_radiosity, Impl::vh(v)));
}
void PatchMesh::set_vertex_radiosity(VertexId v, Rgb value) {
  impl_->mesh.property(impl_->vertex_radiosity, Impl::vh(v)) = rgb_to_om(value);
}

std::uint8_t PatchMesh::discontinuities(PatchId p) const {
  return impl_->mesh.property(impl_->discontinuities, Impl::fh(p));
}

std::vector<PatchId> PatchMesh::patches_around(VertexId vertex) const {
  std::vector<PatchId> out;
  for (auto f : impl_->mesh.vf_range(Impl::vh(vertex)))
    out.push_back({static_cast<std::uint32_t>(f.idx())});
  return out;
}

std::size_t PatchMesh::boundary_edge_count() const {
  std::size_t count = 0;
  for (auto e : impl_->mesh.edges())
    if (impl_->mesh.is_boundary(e)) ++count;
  return count;
}

PatchMesh split_at_discontinuities(const PatchMesh& in) {
  return split_at_discontinuities(PatchSoup::from(in)).to_patch_mesh();
}

}  // namespace rad::mesh
