#include "mesh/gltf/loader.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <set>

#include "mesh/display.h"
#include "mesh/gltf/accessors.h"
#include "mesh/input_error.h"

namespace rad::mesh {

namespace {

using gltf::element_name;

// Extensions whose absence from this reader would change the scene. A file
// that requires any other (Draco or meshopt compression, ...) is refused.
const std::set<std::string> kSupportedRequired = {"KHR_materials_emissive_strength",
                                                  "KHR_mesh_quantization", "KHR_materials_unlit",
                                                  "KHR_texture_transform"};

std::string first_line(const std::string& text) {
  std::string line = text.substr(0, text.find('\n'));
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return line;
}

// tinygltf's own test opens the file, which blocks on a FIFO.
bool regular_file_exists(const std::string& path, void*) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error);
}

// tinygltf reads external buffers and images through these callbacks: only
// regular files, so that a uri naming a FIFO or /dev/zero cannot hang the
// load or fill memory. No exception may cross back into tinygltf.
bool read_regular_file(std::vector<unsigned char>* out, std::string* err, const std::string& path,
                       void*) {
  if (!regular_file_exists(path, nullptr)) {
    if (err) *err += "'" + path + "' is not a regular file\n";
    return false;
  }
  std::ifstream in(path, std::ios::binary);
  out->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  if (in.bad() && err) *err += "cannot read '" + path + "'\n";
  return !in.bad();
}

// Images that tinygltf's decoder cannot read are left empty (a warning
// later), rather than failing the whole scene over a texture.
bool tolerant_image_loader(tinygltf::Image* image, int index, std::string* /*err*/,
                           std::string* warn, int width, int height, const unsigned char* bytes,
                           int size, void* user) {
  std::string decode_error;
  if (!tinygltf::LoadImageData(image, index, &decode_error, warn, width, height, bytes, size, user))
    image->image.clear();
  return true;
}

class GltfReader {
 public:
  GltfReader(std::string path, const tinygltf::Model& model, Scene& scene)
      : path_(std::move(path)), model_(model), scene_(scene), accessors_(model, path_) {}

  void read() {
    for (const std::string& extension : model_.extensionsRequired)
      if (!kSupportedRequired.count(extension))
        fail("extensionsRequired", "needs " + extension + ", which this reader does not support");
    for (const auto& [node, transform] : placed_nodes()) add_mesh(node, transform);
    for (const std::string& warning : warnings_) scene_.warnings.push_back(path_ + ": " + warning);
    if (scene_.polygons.empty()) fail("scene", "has no triangles");
  }

 private:
  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    accessors_.fail(where, what);
  }

  // Triangles of a primitive's index list by its mode (glTF 2.0 §3.7.2.1:
  // strip triangle i is {v_i, v_i+1+i%2, v_i+2-i%2}, fan triangle i is
  // {v_i+1, v_i+2, v_0}); points and lines make none.
  std::vector<std::array<std::uint32_t, 3>> triangles(int mode, const std::vector<std::uint32_t>& v,
                                                      const std::string& where) {
    std::vector<std::array<std::uint32_t, 3>> out;
    const std::size_t n = v.size();
    if (mode == -1 || mode == TINYGLTF_MODE_TRIANGLES) {
      for (std::size_t i = 0; i + 2 < n; i += 3) out.push_back({v[i], v[i + 1], v[i + 2]});
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (std::size_t i = 0; i + 2 < n; ++i)
        out.push_back({v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]});
    } else if (mode == TINYGLTF_MODE_TRIANGLE_FAN) {
      for (std::size_t i = 0; i + 2 < n; ++i) out.push_back({v[i + 1], v[i + 2], v[0]});
    } else if (mode >= TINYGLTF_MODE_POINTS && mode <= TINYGLTF_MODE_LINE_STRIP) {
      warnings_.insert("points and lines ignored (they have no area to light)");
    } else {
      fail(where, "mode " + std::to_string(mode) + " is not a glTF primitive mode");
    }
    return out;
  }

  // The meshes' nodes with their global transforms, from the default scene
  // (or the first; without scenes, every root node). Walked with a stack:
  // a node met twice (a cycle, or a second parent) is an error, which also
  // bounds the work by the node count.
  std::vector<std::pair<int, Affine>> placed_nodes() const {
    std::vector<int> roots;
    if (!model_.scenes.empty()) {
      const std::size_t s =
          model_.defaultScene >= 0 ? static_cast<std::size_t>(model_.defaultScene) : 0;
      if (s >= model_.scenes.size()) fail("scene", "names a scene the file does not have");
      roots = model_.scenes[s].nodes;
    } else {
      std::vector<char> child(model_.nodes.size(), 0);
      for (const tinygltf::Node& node : model_.nodes)
        for (int c : node.children)
          if (c >= 0 && static_cast<std::size_t>(c) < child.size())
            child[static_cast<std::size_t>(c)] = 1;
      for (std::size_t i = 0; i < child.size(); ++i)
        if (!child[i]) roots.push_back(static_cast<int>(i));
    }
    std::vector<std::pair<int, Affine>> placed, stack;
    for (auto it = roots.rbegin(); it != roots.rend(); ++it) stack.push_back({*it, Affine{}});
    std::vector<char> seen(model_.nodes.size(), 0);
    while (!stack.empty()) {
      const auto [index, parent] = stack.back();
      stack.pop_back();
      if (index < 0 || static_cast<std::size_t>(index) >= model_.nodes.size())
        fail("nodes[" + std::to_string(index) + "]", "does not exist");
      const std::size_t i = static_cast<std::size_t>(index);
      if (seen[i])
        fail(element_name("nodes", i), "appears twice in the node tree (a cycle or two parents)");
      seen[i] = 1;
      const tinygltf::Node& node = model_.nodes[i];
      const Affine global = parent * gltf::local_transform(node, i, accessors_);
      if (node.mesh >= 0) placed.push_back({index, global});
      for (auto c = node.children.rbegin(); c != node.children.rend(); ++c)
        stack.push_back({*c, global});
    }
    return placed;
  }

  void add_mesh(int node_index, const Affine& transform) {
    const tinygltf::Node& node = model_.nodes[static_cast<std::size_t>(node_index)];
    const std::string where = element_name("meshes", static_cast<std::size_t>(node.mesh));
    if (static_cast<std::size_t>(node.mesh) >= model_.meshes.size()) fail(where, "does not exist");
    const tinygltf::Mesh& mesh = model_.meshes[static_cast<std::size_t>(node.mesh)];
    const std::string name = !node.name.empty() ? node.name
                             : !mesh.name.empty()
                                 ? mesh.name
                                 : element_name("nodes", static_cast<std::size_t>(node_index));
    // A mirroring transform turns counter-clockwise into clockwise (§3.7.2.1).
    const bool mirrored = transform.determinant() < 0;
    for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
      const tinygltf::Primitive& primitive = mesh.primitives[p];
      const std::string here = where + ".primitives[" + std::to_string(p) + "]";
      const auto position = primitive.attributes.find("POSITION");
      if (position == primitive.attributes.end()) fail(here, "has no POSITION attribute");
      const std::vector<Vec3> points = accessors_.positions(position->second, transform);
      const auto list =
          triangles(primitive.mode, accessors_.indices(primitive.indices, points.size()), here);
      const auto [front, back] = material(primitive.material);
      const std::string group =
          mesh.primitives.size() > 1 ? name + "." + scene_.materials[front].name : name;
      for (const auto& t : list) {
        if (scene_.polygons.size() + (back ? 2 : 1) > kMaxScenePolygons)
          fail(here, "the scene has more than " + std::to_string(kMaxScenePolygons) + " triangles");
        Polygon polygon{.vertices = {points[t[0]], points[t[1]], points[t[2]]},
                        .material = front,
                        .group = group};
        if (mirrored) std::reverse(polygon.vertices.begin(), polygon.vertices.end());
        scene_.polygons.push_back(polygon);
        if (back) add_back_copy(scene_, std::move(polygon), *back, back_copies_);
      }
    }
  }

 public:
  const std::vector<std::size_t>& back_copies() const { return back_copies_; }

 private:
  // The mean linear colour of a texture's image (texels are sRGB), or
  // nothing where it has no decoded image.
  std::optional<Rgb> texture_mean(int texture) {
    if (texture < 0) return std::nullopt;
    if (static_cast<std::size_t>(texture) >= model_.textures.size())
      fail(element_name("textures", static_cast<std::size_t>(texture)), "does not exist");
    const int source = model_.textures[static_cast<std::size_t>(texture)].source;
    if (source < 0 || static_cast<std::size_t>(source) >= model_.images.size() ||
        model_.images[static_cast<std::size_t>(source)].image.empty()) {
      warnings_.insert("a texture could not be read; its factor alone is used");
      return std::nullopt;
    }
    const tinygltf::Image& image = model_.images[static_cast<std::size_t>(source)];
    const std::size_t bytes = image.bits == 16 ? 2 : 1,
                      channels = static_cast<std::size_t>(image.component);
    const std::size_t texels = image.image.size() / std::max<std::size_t>(bytes * channels, 1);
    Rgb sum{};
    for (std::size_t t = 0; t < texels; ++t)
      for (int k = 0; k < 3; ++k) {
        const std::size_t c =
            std::min<std::size_t>(static_cast<std::size_t>(k), channels >= 3 ? 2 : 0);
        const unsigned char* p = image.image.data() + (t * channels + c) * bytes;
        const double v = bytes == 2 ? (p[0] | (p[1] << 8)) / 65535.0 : p[0] / 255.0;
        sum[k] += srgb_decode(v);  // texels are sRGB-encoded
      }
    return texels ? sum * (1.0 / static_cast<double>(texels)) : sum;
  }

  static Rgb rgb_of(const std::vector<double>& v, Rgb fallback) {
    return v.size() >= 3 ? Rgb{{v[0], v[1], v[2]}} : fallback;
  }
  static std::optional<Rgb> extras_rgb(const tinygltf::Value& extras, const char* key) {
    if (!extras.Has("radiosity") || !extras.Get("radiosity").Has(key)) return std::nullopt;
    const tinygltf::Value& v = extras.Get("radiosity").Get(key);
    if (!v.IsArray() || v.ArrayLen() != 3) return std::nullopt;
    Rgb out;
    for (int k = 0; k < 3; ++k) out[k] = v.Get(k).IsNumber() ? v.Get(k).GetNumberAsDouble() : NAN;
    return out;
  }

  Material convert(std::size_t index) {
    const tinygltf::Material& m = model_.materials[index];
    const auto& pbr = m.pbrMetallicRoughness;
    Material out{.name = m.name.empty() ? element_name("materials", index) : m.name,
                 .source_file = path_};
    out.reflectance = rgb_of(pbr.baseColorFactor, {{1, 1, 1}});
    if (const auto mean = texture_mean(pbr.baseColorTexture.index)) {
      for (int k = 0; k < 3; ++k) out.reflectance[k] *= (*mean)[k];
      warnings_.insert("base colour textures are taken at their mean colour");
    }
    out.emission = rgb_of(m.emissiveFactor, {});
    if (const auto it = m.extensions.find("KHR_materials_emissive_strength");
        it != m.extensions.end() && it->second.Has("emissiveStrength"))
      out.emission = out.emission * it->second.Get("emissiveStrength").GetNumberAsDouble();
    if (const auto mean = texture_mean(m.emissiveTexture.index)) {
      for (int k = 0; k < 3; ++k) out.emission[k] *= (*mean)[k];
      warnings_.insert("emissive textures are taken at their mean colour");
    }
    if (pbr.metallicFactor > 0 || m.extensions.count("KHR_materials_transmission"))
      warnings_.insert("metallic and transmission parts ignored (diffuse solver)");
    out.reflectance = extras_rgb(m.extras, "reflectance").value_or(out.reflectance);
    out.emission = extras_rgb(m.extras, "emission").value_or(out.emission);
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(out.reflectance[k]) || !std::isfinite(out.emission[k]))
        fail(element_name("materials", index),
             "'" + out.name + "': a colour is not a finite number");
    return out;
  }

  // Scene material ids for a primitive's front and, where double-sided, its
  // back (the same material without emission, where it emits).
  std::pair<std::uint32_t, std::optional<std::uint32_t>> material(int index) {
    if (index < 0) {
      if (!default_material_) {
        warnings_.insert("primitives without a material are grey (reflectance 0.5)");
        default_material_ = static_cast<std::uint32_t>(scene_.materials.size());
        scene_.materials.push_back({"default", {{0.5, 0.5, 0.5}}, {{0, 0, 0}}, path_, 0});
      }
      return {*default_material_, std::nullopt};
    }
    const std::size_t i = static_cast<std::size_t>(index);
    if (i >= model_.materials.size()) fail(element_name("materials", i), "does not exist");
    if (const auto known = materials_.find(i); known != materials_.end()) return known->second;
    Material front = convert(i);
    const std::uint32_t front_id = static_cast<std::uint32_t>(scene_.materials.size());
    std::optional<std::uint32_t> back;
    if (model_.materials[i].doubleSided) back = front_id;
    scene_.materials.push_back(front);
    if (back && front.emission.max() > 0) {
      Material dark = front;
      dark.name += " (back)";
      dark.emission = {};
      back = static_cast<std::uint32_t>(scene_.materials.size());
      scene_.materials.push_back(dark);
    }
    return materials_[i] = {front_id, back};
  }

  std::string path_;
  const tinygltf::Model& model_;
  Scene& scene_;
  gltf::AccessorReader accessors_;
  std::set<std::string> warnings_;
  std::map<std::size_t, std::pair<std::uint32_t, std::optional<std::uint32_t>>> materials_;
  std::optional<std::uint32_t> default_material_;
  std::vector<std::size_t> back_copies_;
};

std::string read_bytes(const std::string& path) {
  std::string bytes = read_input_file(path);
  if (bytes.empty()) throw InputError(path, "file is empty");
  if (bytes.size() > 0x7fffffffu) throw InputError(path, "is larger than 2 GB");
  return bytes;
}

}  // namespace

Scene load_gltf(const std::string& path) {
  const std::string bytes = read_bytes(path);
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  tinygltf::TinyGLTF loader;
  loader.SetFsCallbacks({&regular_file_exists, &tinygltf::ExpandFilePath, &read_regular_file,
                         &tinygltf::WriteWholeFile, nullptr});
  loader.SetImageLoader(&tolerant_image_loader, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  const auto length = static_cast<unsigned int>(bytes.size());
  const bool ok =
      bytes.compare(0, 4, "glTF") == 0
          ? loader.LoadBinaryFromMemory(&model, &err, &warn, data, length, base_dir)
          : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), length, base_dir);
  if (!ok) throw InputError(path, "invalid glTF: " + first_line(err.empty() ? warn : err));
  Scene scene;
  scene.source = path;
  GltfReader reader(path, model, scene);
  reader.read();
  shift_back_copies(scene, reader.back_copies());
  return scene;
}

}  // namespace rad::mesh
