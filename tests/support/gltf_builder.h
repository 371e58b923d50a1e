// glTF 2.0 documents built in code for tests: one binary buffer (embedded
// as a data: URI, or written beside the file), views, accessors, meshes,
// nodes. The JSON stays editable, so a test can break one field.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace rad::test {

class GltfBuilder {
 public:
  GltfBuilder();

  // A buffer view over `bytes`, appended 4-byte aligned; returns its index.
  int view(const std::string& bytes);
  int accessor(int view, int component_type, std::size_t count, const std::string& type,
               bool normalized = false);
  int positions(const std::vector<float>& xyz);
  // Indices as unsigned bytes (5121), shorts (5123) or ints (5125).
  int indices(const std::vector<std::uint32_t>& values, int component_type = 5125);
  int material(const nlohmann::json& material);
  // A mesh of one primitive; returns the mesh index.
  int mesh(int positions, int indices, int material, int mode = 4);
  // A node (its JSON: "mesh", "children", "matrix", ...); a root is listed in the scene.
  int node(nlohmann::json node, bool root = true);

  nlohmann::json& json() { return doc_; }
  const std::string& bin() const { return bin_; }
  // The document with the buffer as a data: URI, or naming `external`
  // (which the caller writes with bin()).
  std::string text(const std::string& external = "") const;

 private:
  nlohmann::json doc_;
  std::string bin_;
};

// "data:MIME;base64,..." of the bytes.
std::string data_uri(const std::string& mime, const std::string& bytes);

// Little-endian bytes of each value.
template <class T>
std::string bytes_of(const std::vector<T>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

}  // namespace rad::test
