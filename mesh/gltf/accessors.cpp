#include "mesh/gltf/accessors.h"

#include <algorithm>
#include <array>
#include <cstring>

#include "mesh/input_error.h"

namespace rad::mesh::gltf {

namespace {

double component(const unsigned char* p, int type, bool normalized) {
  auto load = [p](auto value) {
    std::memcpy(&value, p, sizeof value);
    return value;
  };
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      return load(float{});
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const double v = load(std::int8_t{});
      return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
      const double v = load(std::uint8_t{});
      return normalized ? v / 255.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      const double v = load(std::int16_t{});
      return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      const double v = load(std::uint16_t{});
      return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      return load(std::uint32_t{});
    default:
      return 0;
  }
}

}  // namespace

std::string element_name(const char* array, std::size_t index) {
  return std::string(array) + "[" + std::to_string(index) + "]";
}

double Elements::at(std::size_t element, int k) const {
  if (!data) return 0;
  const int size = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(component_type));
  return component(data + element * stride + static_cast<std::size_t>(k * size), component_type,
                   normalized);
}

void AccessorReader::fail(const std::string& where, const std::string& what) const {
  throw InputError(path_, where + ": " + what);
}

// The accessor's elements, checked against its buffer view and buffer
// (sizes in std::size_t with no product that can overflow).
Elements AccessorReader::elements(int index, int type,
                                  std::initializer_list<int> component_types) const {
  const std::string where = element_name("accessors", static_cast<std::size_t>(index));
  if (index < 0 || static_cast<std::size_t>(index) >= model_.accessors.size())
    fail(where, "does not exist (the file has " + std::to_string(model_.accessors.size()) + ")");
  const tinygltf::Accessor& a = model_.accessors[static_cast<std::size_t>(index)];
  if (a.sparse.isSparse) fail(where, "sparse accessors are not supported");
  if (a.type != type) fail(where, "has the wrong type for its use");
  if (std::find(component_types.begin(), component_types.end(), a.componentType) ==
      component_types.end())
    fail(where, "componentType " + std::to_string(a.componentType) + " is not allowed here");
  Elements e{.count = a.count, .component_type = a.componentType, .normalized = a.normalized};
  if (a.bufferView < 0) return e;
  const std::string view_where =
      element_name("bufferViews", static_cast<std::size_t>(a.bufferView));
  if (static_cast<std::size_t>(a.bufferView) >= model_.bufferViews.size())
    fail(where, view_where + " does not exist");
  const tinygltf::BufferView& view = model_.bufferViews[static_cast<std::size_t>(a.bufferView)];
  if (view.buffer < 0 || static_cast<std::size_t>(view.buffer) >= model_.buffers.size())
    fail(view_where, "its buffer does not exist");
  const std::vector<unsigned char>& data =
      model_.buffers[static_cast<std::size_t>(view.buffer)].data;
  if (view.byteOffset > data.size() || view.byteLength > data.size() - view.byteOffset)
    fail(view_where,
         "reaches past the end of its buffer (" + std::to_string(data.size()) + " bytes)");
  const std::size_t element =
      static_cast<std::size_t>(
          tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(a.componentType))) *
      static_cast<std::size_t>(tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(type)));
  e.stride = view.byteStride ? view.byteStride : element;
  if (e.stride < element) fail(view_where, "byteStride is smaller than one element");
  const std::size_t length = view.byteLength;
  if (a.count > 0 && (a.byteOffset > length || element > length - a.byteOffset ||
                      (a.count - 1) > (length - a.byteOffset - element) / e.stride))
    fail(where, std::to_string(a.count) + " elements reach past the end of " + view_where);
  e.data = data.data() + view.byteOffset + a.byteOffset;
  return e;
}

std::vector<Vec3> AccessorReader::positions(int index, const Affine& transform) const {
  const Elements e = elements(index, TINYGLTF_TYPE_VEC3,
                              {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT});
  std::vector<Vec3> out(e.count);
  for (std::size_t i = 0; i < e.count; ++i) {
    const Vec3 local{e.at(i, 0), e.at(i, 1), e.at(i, 2)};
    if (!is_finite(local))
      fail(element_name("accessors", static_cast<std::size_t>(index)),
           "position " + std::to_string(i) + " is not finite");
    out[i] = transform.apply(local);
    if (!representable_coordinate(out[i].x) || !representable_coordinate(out[i].y) ||
        !representable_coordinate(out[i].z))
      fail(element_name("accessors", static_cast<std::size_t>(index)),
           "position " + std::to_string(i) + " exceeds 1e12 in magnitude once placed");
  }
  return out;
}

// Vertex indices of the primitive (0, 1, 2, ... where it has none),
// each checked against the vertex count.
std::vector<std::uint32_t> AccessorReader::indices(int index, std::size_t vertex_count) const {
  std::vector<std::uint32_t> out;
  if (index < 0) {
    out.resize(vertex_count);
    for (std::size_t i = 0; i < vertex_count; ++i) out[i] = static_cast<std::uint32_t>(i);
    return out;
  }
  const Elements e =
      elements(index, TINYGLTF_TYPE_SCALAR,
               {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT});
  out.resize(e.count);
  for (std::size_t i = 0; i < e.count; ++i) {
    const double v = e.at(i, 0);
    if (v >= static_cast<double>(vertex_count))
      fail(element_name("accessors", static_cast<std::size_t>(index)),
           "index " + std::to_string(i) + " is " + std::to_string(static_cast<std::uint64_t>(v)) +
               ", but the primitive has " + std::to_string(vertex_count) + " vertices");
    out[i] = static_cast<std::uint32_t>(v);
  }
  return out;
}

Affine local_transform(const tinygltf::Node& node, std::size_t index,
                       const AccessorReader& reader) {
  auto fail = [&](const std::string& what) { reader.fail(element_name("nodes", index), what); };
  Affine out;
  if (!node.matrix.empty()) {
    if (node.matrix.size() != 16) fail("matrix needs 16 numbers");
    out = Affine::column_major(node.matrix);
  } else {
    if (!node.translation.empty() && node.translation.size() != 3)
      fail("translation needs 3 numbers");
    if (!node.rotation.empty() && node.rotation.size() != 4) fail("rotation needs 4 numbers");
    if (!node.scale.empty() && node.scale.size() != 3) fail("scale needs 3 numbers");
    const auto& t = node.translation;
    const auto& r = node.rotation;
    const auto& s = node.scale;
    const std::array<double, 4> q = r.empty() ? std::array<double, 4>{0, 0, 0, 1}
                                              : std::array<double, 4>{r[0], r[1], r[2], r[3]};
    if (!(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] > 0))
      fail("rotation is not a unit quaternion");
    out = Affine::trs(t.empty() ? Vec3{} : Vec3{t[0], t[1], t[2]}, q,
                      s.empty() ? Vec3{1, 1, 1} : Vec3{s[0], s[1], s[2]});
  }
  if (!out.finite()) fail("transform is not finite");
  return out;
}

}  // namespace rad::mesh::gltf
