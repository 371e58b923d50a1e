// Reading glTF accessors safely: every accessor is checked against its
// buffer view and buffer, and every value for range, before it is read.
// Internal to mesh/: tinygltf stays out of the public headers.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

#include "mesh/affine.h"
#include "mesh/geometry.h"

namespace rad::mesh::gltf {

// "accessors[3]", the name of an element of a top-level array in messages.
std::string element_name(const char* array, std::size_t index);

// The elements of an accessor, as checked by AccessorReader::elements.
struct Elements {
  const unsigned char* data = nullptr;  // null: all zero (an accessor without a buffer view)
  std::size_t count = 0, stride = 0;
  int component_type = 0;
  bool normalized = false;
  // Component k of element i, as a double (normalised integers scaled to [0, 1] or [-1, 1]).
  double at(std::size_t element, int k) const;
};

class AccessorReader {
 public:
  AccessorReader(const tinygltf::Model& model, std::string path)
      : model_(model), path_(std::move(path)) {}

  // Throws InputError(path, "where: what").
  [[noreturn]] void fail(const std::string& where, const std::string& what) const;

  // The accessor's elements: it exists, is not sparse, has the type and
  // one of the component types asked for, and lies within its view and
  // the view within its buffer (sizes in std::size_t, no product that can
  // overflow).
  Elements elements(int index, int type, std::initializer_list<int> component_types) const;
  // POSITION: float, or KHR_mesh_quantization's (normalised) integers;
  // placed by `transform`, each finite and within 1e12.
  std::vector<Vec3> positions(int index, const Affine& transform) const;
  // Vertex indices (0, 1, 2, ... where `index` < 0, a primitive without
  // indices), each below the vertex count.
  std::vector<std::uint32_t> indices(int index, std::size_t vertex_count) const;

 private:
  const tinygltf::Model& model_;
  std::string path_;
};

// A node's own transform: its matrix, or its translation, rotation and
// scale (glTF 2.0 §3.5.3), checked for size and finiteness; errors name
// nodes[index].
Affine local_transform(const tinygltf::Node& node, std::size_t index, const AccessorReader& reader);

}  // namespace rad::mesh::gltf
