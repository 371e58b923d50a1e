#include "mesh/gltf/writer.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <map>

#include "mesh/atomic_file.h"
#include "mesh/input_error.h"

namespace rad::mesh {

namespace {

tinygltf::Value number_array(const Rgb& c) {
  return tinygltf::Value(
      tinygltf::Value::Array{tinygltf::Value(c[0]), tinygltf::Value(c[1]), tinygltf::Value(c[2])});
}

// Appends float or uint32 elements as a buffer view and an accessor over
// it; returns the accessor's index. Every element is 4-byte, so each view
// starts 4-byte aligned as glTF requires (§3.6.2.4).
class BufferBuilder {
 public:
  explicit BufferBuilder(tinygltf::Model& model) : model_(model) { model_.buffers.emplace_back(); }

  int add(const void* data, std::size_t count, int type, int component_type, int target,
          std::vector<double> min = {}, std::vector<double> max = {}) {
    std::vector<unsigned char>& bytes = model_.buffers[0].data;
    const std::size_t size = count *
                             static_cast<std::size_t>(tinygltf::GetNumComponentsInType(
                                 static_cast<std::uint32_t>(type))) *
                             4;
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = bytes.size();
    view.byteLength = size;
    view.target = target;
    bytes.resize(bytes.size() + size);
    std::memcpy(bytes.data() + view.byteOffset, data, size);
    model_.bufferViews.push_back(view);
    tinygltf::Accessor accessor;
    accessor.bufferView = static_cast<int>(model_.bufferViews.size() - 1);
    accessor.byteOffset = 0;
    accessor.componentType = component_type;
    accessor.count = count;
    accessor.type = type;
    accessor.minValues = std::move(min);
    accessor.maxValues = std::move(max);
    model_.accessors.push_back(accessor);
    return static_cast<int>(model_.accessors.size() - 1);
  }
  int add_vec3(const std::vector<float>& v, bool bounds = false) {
    std::vector<double> lo, hi;
    if (bounds && !v.empty()) {
      lo.assign(3, INFINITY);
      hi.assign(3, -INFINITY);
      for (std::size_t i = 0; i < v.size(); ++i) {
        lo[i % 3] = std::min<double>(lo[i % 3], v[i]);
        hi[i % 3] = std::max<double>(hi[i % 3], v[i]);
      }
    }
    return add(v.data(), v.size() / 3, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT,
               TINYGLTF_TARGET_ARRAY_BUFFER, lo, hi);
  }

 private:
  tinygltf::Model& model_;
};

// The unlit material of a surface's reflectance and emission (one per
// distinct pair), with them in extras.
int material_for(tinygltf::Model& model, std::map<std::array<double, 6>, int>& known, Rgb rho,
                 Rgb emission, const std::string& name) {
  const std::array<double, 6> key{rho[0], rho[1], rho[2], emission[0], emission[1], emission[2]};
  if (const auto it = known.find(key); it != known.end()) return it->second;
  tinygltf::Material m;
  m.name = name;
  m.pbrMetallicRoughness.baseColorFactor = {1, 1, 1, 1};
  m.pbrMetallicRoughness.metallicFactor = 0;
  m.pbrMetallicRoughness.roughnessFactor = 1;
  m.extensions["KHR_materials_unlit"] = tinygltf::Value(tinygltf::Value::Object{});
  m.extras = tinygltf::Value(tinygltf::Value::Object{
      {"radiosity",
       tinygltf::Value(tinygltf::Value::Object{{"reflectance", number_array(rho)},
                                               {"emission", number_array(emission)}})}});
  model.materials.push_back(m);
  return known[key] = static_cast<int>(model.materials.size() - 1);
}

// One surface's vertices (its own copies), attributes and triangles.
void add_surface(tinygltf::Model& model, BufferBuilder& buffers,
                 std::map<std::array<double, 6>, int>& materials, const PatchMesh& mesh,
                 std::uint32_t surface, const std::vector<std::uint32_t>& patches,
                 double exposure) {
  std::map<std::uint32_t, std::uint32_t> local;
  std::vector<float> positions, normals, colours, radiosity;
  std::vector<std::uint32_t> indices;
  std::vector<Vec3> normal_sums;
  for (std::uint32_t f : patches) {
    const Vec3 n = mesh.normal({f}) * mesh.area({f});
    for (const VertexId v : mesh.corners({f})) {
      auto [it, added] = local.emplace(v.index, static_cast<std::uint32_t>(local.size()));
      if (added) {
        const Vec3 p = mesh.position(v);
        const Rgb b = mesh.vertex_radiosity(v);
        for (int k = 0; k < 3; ++k) {
          positions.push_back(static_cast<float>(p[k]));
          colours.push_back(static_cast<float>(std::clamp(b[k] * exposure, 0.0, 1.0)));
          radiosity.push_back(static_cast<float>(b[k]));
        }
        normal_sums.push_back({});
      }
      normal_sums[it->second] += n;
      indices.push_back(it->second);
    }
  }
  for (const Vec3& n : normal_sums) {
    const Vec3 unit = normalize(n);
    for (int k = 0; k < 3; ++k) normals.push_back(static_cast<float>(unit[k]));
  }
  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  primitive.attributes["POSITION"] = buffers.add_vec3(positions, true);
  primitive.attributes["NORMAL"] = buffers.add_vec3(normals);
  primitive.attributes["COLOR_0"] = buffers.add_vec3(colours);
  primitive.attributes["_RADIOSITY"] = buffers.add_vec3(radiosity);
  primitive.indices =
      buffers.add(indices.data(), indices.size(), TINYGLTF_TYPE_SCALAR,
                  TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  const std::string name =
      surface < mesh.surface_names.size() ? mesh.surface_names[surface] : std::to_string(surface);
  const PatchId first{patches.front()};
  primitive.material =
      material_for(model, materials, mesh.reflectance(first), mesh.emission(first), name);
  tinygltf::Mesh gltf_mesh;
  gltf_mesh.name = name;
  gltf_mesh.primitives.push_back(primitive);
  model.meshes.push_back(gltf_mesh);
  tinygltf::Node node;
  node.name = name;
  node.mesh = static_cast<int>(model.meshes.size() - 1);
  model.nodes.push_back(node);
  model.scenes[0].nodes.push_back(static_cast<int>(model.nodes.size() - 1));
}

}  // namespace

void write_gltf(const PatchMesh& mesh, const std::string& path, const ExportOptions& options) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "radiosity engine";
  model.asset.extras = tinygltf::Value(tinygltf::Value::Object{
      {"exposure", tinygltf::Value(options.exposure)},
      {"_RADIOSITY", tinygltf::Value(std::string("linear smooth radiosity, scene units"))}});
  model.extensionsUsed = {"KHR_materials_unlit"};
  model.scenes.emplace_back();
  model.defaultScene = 0;
  std::vector<std::vector<std::uint32_t>> by_surface(mesh.surface_count());
  for (std::uint32_t f = 0; f < mesh.patch_count(); ++f) {
    const std::uint32_t s = mesh.surface({f});
    if (s >= by_surface.size()) by_surface.resize(s + 1);
    by_surface[s].push_back(f);
  }
  BufferBuilder buffers(model);
  std::map<std::array<double, 6>, int> materials;
  for (std::uint32_t s = 0; s < by_surface.size(); ++s)
    if (!by_surface[s].empty())
      add_surface(model, buffers, materials, mesh, s, by_surface[s], options.exposure);
  AtomicFile file(path);
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, file.stream(), /*prettyPrint=*/false,
                                     /*writeBinary=*/lowercase_extension(path) == ".glb"))
    throw InputError(path, "cannot write the glTF file");
  file.commit();
}

}  // namespace rad::mesh
