#include "support/gltf_builder.h"

namespace rad::test {

namespace {
std::string base64(const std::string& bytes) {
  static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    std::uint32_t v = static_cast<std::uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<std::uint8_t>(bytes[i + 1]) << 8;
    if (i + 2 < bytes.size()) v |= static_cast<std::uint8_t>(bytes[i + 2]);
    out += digits[(v >> 18) & 63];
    out += digits[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? digits[(v >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? digits[v & 63] : '=';
  }
  return out;
}
}  // namespace

std::string data_uri(const std::string& mime, const std::string& bytes) {
  return "data:" + mime + ";base64," + base64(bytes);
}

GltfBuilder::GltfBuilder() {
  doc_ = {{"asset", {{"version", "2.0"}}},
          {"scene", 0},
          {"scenes", nlohmann::json::array({{{"nodes", nlohmann::json::array()}}})},
          {"nodes", nlohmann::json::array()},
          {"meshes", nlohmann::json::array()},
          {"materials", nlohmann::json::array()},
          {"accessors", nlohmann::json::array()},
          {"bufferViews", nlohmann::json::array()}};
}

int GltfBuilder::view(const std::string& bytes) {
  while (bin_.size() % 4) bin_ += '\0';
  doc_["bufferViews"].push_back(
      {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes.size()}});
  bin_ += bytes;
  return static_cast<int>(doc_["bufferViews"].size() - 1);
}

int GltfBuilder::accessor(int view, int component_type, std::size_t count, const std::string& type,
                          bool normalized) {
  nlohmann::json a = {
      {"bufferView", view}, {"componentType", component_type}, {"count", count}, {"type", type}};
  if (normalized) a["normalized"] = true;
  doc_["accessors"].push_back(a);
  return static_cast<int>(doc_["accessors"].size() - 1);
}

int GltfBuilder::positions(const std::vector<float>& xyz) {
  const int index = accessor(view(bytes_of(xyz)), 5126, xyz.size() / 3, "VEC3");
  std::vector<float> lo(3, 1e30f), hi(3, -1e30f);
  for (std::size_t i = 0; i < xyz.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], xyz[i]);
    hi[i % 3] = std::max(hi[i % 3], xyz[i]);
  }
  doc_["accessors"][static_cast<std::size_t>(index)]["min"] = lo;
  doc_["accessors"][static_cast<std::size_t>(index)]["max"] = hi;
  return index;
}

int GltfBuilder::indices(const std::vector<std::uint32_t>& values, int component_type) {
  std::string bytes;
  if (component_type == 5121) {
    bytes = bytes_of(std::vector<std::uint8_t>(values.begin(), values.end()));
  } else if (component_type == 5123) {
    bytes = bytes_of(std::vector<std::uint16_t>(values.begin(), values.end()));
  } else {
    bytes = bytes_of(values);
  }
  return accessor(view(bytes), component_type, values.size(), "SCALAR");
}

int GltfBuilder::material(const nlohmann::json& material) {
  doc_["materials"].push_back(material);
  return static_cast<int>(doc_["materials"].size() - 1);
}

int GltfBuilder::mesh(int positions, int indices, int material, int mode) {
  nlohmann::json primitive = {{"attributes", {{"POSITION", positions}}}, {"mode", mode}};
  if (indices >= 0) primitive["indices"] = indices;
  if (material >= 0) primitive["material"] = material;
  doc_["meshes"].push_back({{"primitives", nlohmann::json::array({primitive})}});
  return static_cast<int>(doc_["meshes"].size() - 1);
}

int GltfBuilder::node(nlohmann::json node, bool root) {
  doc_["nodes"].push_back(std::move(node));
  const int index = static_cast<int>(doc_["nodes"].size() - 1);
  if (root) doc_["scenes"][0]["nodes"].push_back(index);
  return index;
}

std::string GltfBuilder::text(const std::string& external) const {
  nlohmann::json doc = doc_;
  doc["buffers"] = nlohmann::json::array(
      {{{"byteLength", bin_.size()},
        {"uri", external.empty() ? data_uri("application/octet-stream", bin_) : external}}});
  return doc.dump();
}

}  // namespace rad::test
