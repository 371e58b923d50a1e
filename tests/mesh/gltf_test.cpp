// glTF 2.0 in and out: what Blender writes, node transforms, primitive
// modes and component types, materials, every malformed-input case, and the
// writer's output read back with tinygltf against the validator's rules.
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>

#include "mesh/gltf/loader.h"
#include "mesh/gltf/writer.h"
#include "mesh/input_error.h"
#include "mesh/mesher.h"
#include "mesh/scene.h"
#include "support/gltf_builder.h"
#include "support/test_scenes.h"

namespace rad::mesh {
namespace {

using nlohmann::json;
using test::GltfBuilder;

// A unit square in z = 0 facing +z (two triangles), grey, lamp optional.
GltfBuilder square(const json& material = {
                       {"pbrMetallicRoughness",
                        {{"baseColorFactor", {0.5, 0.5, 0.5, 1}}, {"metallicFactor", 0}}}}) {
  GltfBuilder b;
  const int p = b.positions({0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0});
  const int i = b.indices({0, 1, 2, 0, 2, 3});
  b.node({{"mesh", b.mesh(p, i, b.material(material))}});
  return b;
}

Scene load_text(const test::TempDir& dir, const std::string& text, const std::string& bin = "") {
  dir.write("s.gltf", text);
  if (!bin.empty()) dir.write("s.bin", bin);
  return load_scene(dir.file("s.gltf"));
}

double area_of(const Scene& s) {
  double a = 0;
  for (const Polygon& p : s.polygons) a += polygon_area(p.vertices);
  return a;
}

TEST(GltfLoader, ReadsBlendersExportOfTheCornellBox) {
  // scenes/cornell_blender.glb: Blender 3.4.1, File > Import > OBJ of
  // scenes/cornell.obj, File > Export > glTF 2.0 (.glb), all defaults. Blender
  // turns the scene Z-up (the node's rotation turns it back), triangulates,
  // marks every material double-sided and writes Ke = 17 12 4 as an
  // emissiveFactor of at most 1 times KHR_materials_emissive_strength 17.
  const std::string dir = std::string(RADIOSITY_SOURCE_DIR) + "/scenes/";
  const Scene gltf = load_scene(dir + "cornell_blender.glb");
  const Scene obj = load_scene(dir + "cornell.obj");
  std::map<std::string, Material> by_name;
  for (const Material& m : gltf.materials) by_name[m.name] = m;
  ASSERT_TRUE(by_name.count("white") && by_name.count("light") && by_name.count("light (back)"));
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(by_name["white"].reflectance[k], (Rgb{{0.725, 0.71, 0.68}}[k]), 1e-6);
    EXPECT_NEAR(by_name["light"].emission[k], (Rgb{{17, 12, 4}}[k]), 1e-5);
    EXPECT_EQ(by_name["light (back)"].emission[k], 0.0);  // the lamp lights the room only
  }
  // Every triangle twice (double-sided), the same area and place as the OBJ.
  EXPECT_EQ(gltf.polygons.size(), 2 * 2 * obj.polygons.size());
  // (The non-planar red wall's two triangles have 3 mm^2 more than its quad's
  // projected area.)
  EXPECT_NEAR(area_of(gltf), 2 * area_of(obj), 1e-5 * area_of(obj));
  for (int k = 0; k < 3; ++k) {
    // Within float rounding and the back copies' shift (2e-6 of the diagonal).
    EXPECT_NEAR(gltf.bounds().lo[k], obj.bounds().lo[k], 3e-3);
    EXPECT_NEAR(gltf.bounds().hi[k], obj.bounds().hi[k], 3e-3);
  }
}

TEST(GltfLoader, NodeTransformsNestAndAMirrorKeepsTheFront) {
  test::TempDir dir;
  GltfBuilder b = square();
  // The square's node becomes a child of one translated by (10, 0, 0),
  // itself turned 90 degrees about z and scaled 2.
  b.json()["nodes"][0]["rotation"] = {0, 0, std::sin(std::numbers::pi / 4),
                                      std::cos(std::numbers::pi / 4)};
  b.json()["nodes"][0]["scale"] = {2, 2, 2};
  b.json()["scenes"][0]["nodes"] = json::array();
  b.node({{"translation", {10, 0, 0}}, {"children", {0}}});
  json& child = b.json()["nodes"][0];
  Scene s = load_text(dir, b.text());
  ASSERT_EQ(s.polygons.size(), 2u);
  // (1, 0, 0) -> scaled (2, 0, 0) -> turned (0, 2, 0) -> moved (10, 2, 0).
  EXPECT_NEAR(s.polygons[0].vertices[1].x, 10, 1e-12);
  EXPECT_NEAR(s.polygons[0].vertices[1].y, 2, 1e-12);
  EXPECT_NEAR(area_of(s), 4, 1e-12);
  EXPECT_GT(newell_vector(s.polygons[0].vertices).z, 0);

  // The same as a column-major matrix, and mirrored in x: the triangles
  // come out clockwise, and the loader turns them back to face +z.
  child.erase("rotation");
  child.erase("scale");
  child["matrix"] = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 5, 0, 0, 1};
  s = load_text(dir, b.text());
  EXPECT_NEAR(s.bounds().lo.x, 14, 1e-12);
  EXPECT_NEAR(s.bounds().hi.x, 15, 1e-12);
  for (const Polygon& p : s.polygons) EXPECT_GT(newell_vector(p.vertices).z, 0);
}

TEST(GltfLoader, StripsFansAndEveryComponentTypeMakeTheSameSquare) {
  test::TempDir dir;
  for (const int type : {5121, 5123, 5125}) {
    GltfBuilder b;
    const int p = b.positions({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0});
    const int strip = b.mesh(p, b.indices({0, 1, 2, 3}, type), -1, 5);
    b.node({{"mesh", strip}});
    const Scene s = load_text(dir, b.text());
    ASSERT_EQ(s.polygons.size(), 2u) << type;
    EXPECT_NEAR(area_of(s), 1, 1e-12);
    for (const Polygon& q : s.polygons) EXPECT_GT(newell_vector(q.vertices).z, 0);
  }
  // A fan around (0, 0) without indices; positions quantised to normalised
  // unsigned shorts (KHR_mesh_quantization), scaled back by the node.
  GltfBuilder b;
  const std::vector<std::uint16_t> q = {0, 0, 0, 65535, 0, 0, 65535, 65535, 0, 0, 65535, 0};
  const int p = b.accessor(b.view(test::bytes_of(q)), 5123, 4, "VEC3", true);
  b.node({{"mesh", b.mesh(p, -1, -1, 6)}, {"scale", {3, 3, 3}}});
  b.json()["extensionsRequired"] = {"KHR_mesh_quantization"};
  b.json()["extensionsUsed"] = {"KHR_mesh_quantization"};
  const Scene s = load_text(dir, b.text());
  EXPECT_EQ(s.polygons.size(), 2u);
  EXPECT_NEAR(area_of(s), 9, 1e-9);
  for (const Polygon& poly : s.polygons) EXPECT_GT(newell_vector(poly.vertices).z, 0);
}

TEST(GltfLoader, MaterialsTakeBaseColourEmissiveStrengthAndDoubleSidedness) {
  test::TempDir dir;
  const GltfBuilder b =
      square({{"name", "panel"},
              {"doubleSided", true},
              {"pbrMetallicRoughness", {{"baseColorFactor", {0.2, 0.4, 0.6, 1}}}},
              {"emissiveFactor", {1, 0.5, 0.25}},
              {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 8}}}}}});
  const Scene s = load_text(dir, b.text());
  ASSERT_EQ(s.polygons.size(), 4u);  // each triangle and its reversed copy
  const Material& front = s.materials[s.polygons[0].material];
  const Material& back = s.materials[s.polygons[1].material];
  EXPECT_EQ(front.name, "panel");
  for (int k = 0; k < 3; ++k) {
    EXPECT_DOUBLE_EQ(front.reflectance[k], (Rgb{{0.2, 0.4, 0.6}}[k]));
    EXPECT_DOUBLE_EQ(front.emission[k], (Rgb{{8, 4, 2}}[k]));
    EXPECT_DOUBLE_EQ(back.reflectance[k], front.reflectance[k]);
    EXPECT_EQ(back.emission[k], 0.0);
  }
  EXPECT_LT(newell_vector(s.polygons[1].vertices).z, 0);
  // The default metallicFactor is 1: the diffuse solver says it ignores it.
  bool warned = false;
  for (const std::string& w : s.warnings) warned |= w.find("metallic") != std::string::npos;
  EXPECT_TRUE(warned);
}

// A 24-bit BMP of one row of texels (stb, tinygltf's decoder, reads BMP
// data URIs as it does PNG).
std::string bmp_row(const std::vector<std::array<std::uint8_t, 3>>& texels) {
  const std::uint32_t row = (3 * static_cast<std::uint32_t>(texels.size()) + 3) / 4 * 4;
  std::string b = "BM";
  auto u32 = [&](std::uint32_t v) { b += test::bytes_of(std::vector<std::uint32_t>{v}); };
  auto u16 = [&](std::uint16_t v) { b += test::bytes_of(std::vector<std::uint16_t>{v}); };
  u32(54 + row), u32(0), u32(54), u32(40), u32(static_cast<std::uint32_t>(texels.size())), u32(1);
  u16(1), u16(24), u32(0), u32(row), u32(2835), u32(2835), u32(0), u32(0);
  for (const auto& t : texels)
    b += {static_cast<char>(t[2]), static_cast<char>(t[1]), static_cast<char>(t[0])};
  b.resize(54 + row, '\0');
  return b;
}

TEST(GltfLoader, ABaseColourTextureCountsAtItsMeanLinearColour) {
  test::TempDir dir;
  GltfBuilder b = square({{"pbrMetallicRoughness",
                           {{"baseColorFactor", {0.8, 0.8, 0.8, 1}},
                            {"metallicFactor", 0},
                            {"baseColorTexture", {{"index", 0}}}}}});
  // A white texel and an sRGB 188 one (linear 0.50289, IEC 61966-2-1).
  b.json()["images"] = {
      {{"uri", test::data_uri("image/bmp", bmp_row({{255, 255, 255}, {188, 188, 188}}))}}};
  b.json()["textures"] = {{{"source", 0}}};
  const Scene s = load_text(dir, b.text());
  const double linear_188 = std::pow((188 / 255.0 + 0.055) / 1.055, 2.4);
  EXPECT_NEAR(s.materials[s.polygons[0].material].reflectance[1], 0.8 * (1 + linear_188) / 2, 1e-9);
  bool warned = false;
  for (const std::string& w : s.warnings) warned |= w.find("mean colour") != std::string::npos;
  EXPECT_TRUE(warned);
}

// Expects the file to be refused with an InputError naming it and `text`.
void expect_refused(const test::TempDir& dir, const std::string& text, const std::string& bin,
                    const std::string& expected) {
  try {
    load_text(dir, text, bin);
    ADD_FAILURE() << "accepted; expected '" << expected << "'";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("s.gltf"), std::string::npos) << e.what();
  }
}

TEST(GltfLoader, RefusesEveryKindOfMalformedFile) {
  test::TempDir dir;
  auto edited = [](auto edit) {
    GltfBuilder b = square();
    edit(b.json());
    return b.text();
  };
  expect_refused(dir, "{\"asset\": {\"version\": \"2.0\"", "", "invalid glTF");
  expect_refused(dir, square().text("missing.bin"), "", "invalid glTF");
  const GltfBuilder short_one = square();
  expect_refused(dir, short_one.text("s.bin"), short_one.bin().substr(0, 20), "invalid glTF");
  expect_refused(dir, edited([](json& j) { j["accessors"][0]["count"] = 5; }), "",
                 "accessors[0]: 5 elements reach past the end of bufferViews[0]");
  expect_refused(dir, edited([](json& j) { j["bufferViews"][1]["byteOffset"] = 1000; }), "",
                 "bufferViews[1]: reaches past the end of its buffer");
  expect_refused(dir, edited([](json& j) { j["meshes"][0]["primitives"][0]["indices"] = 7; }), "",
                 "invalid glTF");  // tinygltf's own check
  GltfBuilder big_index;
  const int p = big_index.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
  big_index.node({{"mesh", big_index.mesh(p, big_index.indices({0, 1, 3}), -1)}});
  expect_refused(dir, big_index.text(), "", "index 2 is 3, but the primitive has 3 vertices");
  GltfBuilder nan;
  const int q = nan.positions({0, 0, 0, 1, 0, 0, 0, std::nanf(""), 0});
  nan.node({{"mesh", nan.mesh(q, -1, -1)}});
  expect_refused(dir, nan.text(), "", "accessors[0]: position 2 is not finite");
  expect_refused(dir, edited([](json& j) {
                   j["materials"][0]["name"] = "snow";
                   j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {1.2, 1, 1, 1};
                 }),
                 "", "material 'snow'");
  expect_refused(dir,
                 edited([](json& j) { j["extensionsRequired"] = {"KHR_draco_mesh_compression"}; }),
                 "", "extensionsRequired: needs KHR_draco_mesh_compression");
  expect_refused(dir, edited([](json& j) { j["nodes"][0]["children"] = {0}; }), "",
                 "nodes[0]: appears twice in the node tree");
  expect_refused(dir, edited([](json& j) { j["accessors"][0]["type"] = "VEC2"; }), "",
                 "accessors[0]: has the wrong type");
  expect_refused(dir, edited([](json& j) {
                   j["nodes"][0]["matrix"] = {1, 0, 0};
                 }),
                 "", "nodes[0]: matrix needs 16 numbers");
}

// A solved mesh to write: the perpendicular squares with made-up radiosity.
PatchMesh solved_squares() {
  PatchMesh mesh = mesh_scene(test::perpendicular_squares(), {.max_edge = 0.3});
  for (std::uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    const Vec3 p = mesh.position({v});
    mesh.set_vertex_radiosity({v}, Rgb{{p.x, 2 * p.y, 0.1 + p.z}});
  }
  return mesh;
}

tinygltf::Model read_back(const std::string& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  const bool binary = path.ends_with(".glb");
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                         : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  EXPECT_TRUE(ok) << err;
  return model;
}

std::vector<float> floats(const tinygltf::Model& m, int accessor) {
  const auto& a = m.accessors[static_cast<std::size_t>(accessor)];
  const auto& v = m.bufferViews[static_cast<std::size_t>(a.bufferView)];
  std::vector<float> out(a.count * 3);
  std::memcpy(out.data(), m.buffers[0].data.data() + v.byteOffset + a.byteOffset, out.size() * 4);
  return out;
}

TEST(GltfWriter, WritesWhatTheValidatorChecksAndViewersShow) {
  test::TempDir dir;
  const PatchMesh mesh = solved_squares();
  for (const std::string name : {"out.glb", "out.gltf"}) {
    write_gltf(mesh, dir.file(name), {.exposure = 0.8});
    const tinygltf::Model m = read_back(dir.file(name));
    ASSERT_EQ(m.nodes.size(), mesh.surface_count()) << name;
    EXPECT_EQ(m.nodes[0].name, mesh.surface_names[0]);
    EXPECT_DOUBLE_EQ(m.asset.extras.Get("exposure").GetNumberAsDouble(), 0.8);
    ASSERT_EQ(m.buffers.size(), 1u);
    for (const auto& view : m.bufferViews) {
      EXPECT_EQ(view.byteOffset % 4, 0u);  // alignment (glTF 2.0 §3.6.2.4)
      EXPECT_LE(view.byteOffset + view.byteLength, m.buffers[0].data.size());
    }
    std::size_t vertices = 0, triangles = 0;
    for (const auto& gltf_mesh : m.meshes) {
      const auto& primitive = gltf_mesh.primitives.at(0);
      const auto& material = m.materials[static_cast<std::size_t>(primitive.material)];
      EXPECT_TRUE(material.extensions.count("KHR_materials_unlit"));
      const int position = primitive.attributes.at("POSITION");
      const auto& a = m.accessors[static_cast<std::size_t>(position)];
      const std::vector<float> p = floats(m, position);
      const std::vector<float> colour = floats(m, primitive.attributes.at("COLOR_0"));
      const std::vector<float> b = floats(m, primitive.attributes.at("_RADIOSITY"));
      ASSERT_EQ(a.minValues.size(), 3u);
      for (std::size_t i = 0; i < p.size(); ++i) {
        EXPECT_GE(p[i], a.minValues[i % 3]);
        EXPECT_LE(p[i], a.maxValues[i % 3]);
        EXPECT_FLOAT_EQ(colour[i], std::clamp(0.8f * b[i], 0.0f, 1.0f));
      }
      for (int k = 0; k < 3; ++k) {  // min and max are attained, not just bounds
        float lo = 1e30f, hi = -1e30f;
        for (std::size_t i = static_cast<std::size_t>(k); i < p.size(); i += 3) {
          lo = std::min(lo, p[i]);
          hi = std::max(hi, p[i]);
        }
        EXPECT_EQ(lo, a.minValues[static_cast<std::size_t>(k)]);
        EXPECT_EQ(hi, a.maxValues[static_cast<std::size_t>(k)]);
      }
      // The linear radiosity is the vertex's, at its position.
      for (std::size_t v = 0; v < a.count; ++v) {
        EXPECT_FLOAT_EQ(b[3 * v], p[3 * v]);
        EXPECT_FLOAT_EQ(b[3 * v + 1], 2 * p[3 * v + 1]);
      }
      vertices += a.count;
      triangles += m.accessors[static_cast<std::size_t>(primitive.indices)].count / 3;
    }
    EXPECT_EQ(triangles, mesh.patch_count());
    EXPECT_GE(vertices, mesh.vertex_count());  // shared edges split per surface
  }
  // GLB: the header's length is the file's, and both chunks are padded to 4.
  std::ifstream in(dir.file("out.glb"), std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  const std::string glb = s.str();
  std::uint32_t header[5];
  std::memcpy(header, glb.data(), sizeof header);
  EXPECT_EQ(header[2], glb.size());
  EXPECT_EQ(header[3] % 4, 0u);
  EXPECT_EQ(glb.size() % 4, 0u);
}

TEST(GltfWriter, WritesAtomicallyAndReadsBackAsTheSameScene) {
  test::TempDir dir;
  const PatchMesh mesh =
      mesh_scene(test::closed_cube(2, {{0.5, 0.6, 0.7}}, {{1, 0, 0}}), {.max_edge = 1.0});
  write_gltf(mesh, dir.file("cube.glb"), {});
  EXPECT_EQ(dir.entries(), 1u);  // no temporary left
  const Scene s = load_scene(dir.file("cube.glb"));
  EXPECT_EQ(s.polygons.size(), mesh.patch_count());
  EXPECT_NEAR(area_of(s), 24, 1e-5);
  for (const Polygon& p : s.polygons) {
    const Material& m = s.materials[p.material];
    EXPECT_DOUBLE_EQ(m.reflectance[1], 0.6);  // from the material's extras
    EXPECT_DOUBLE_EQ(m.emission[0], 1.0);
  }
  EXPECT_THROW(write_gltf(mesh, dir.file("missing/cube.glb"), {}), InputError);
}

}  // namespace
}  // namespace rad::mesh
