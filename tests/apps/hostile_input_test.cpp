// Hostile input, as an outside tester would try it: every bad file or
// option gets one line "radiosity: error: ...", exit code 2, no output file
// left behind and no input overwritten; never a signal, a hang or a runaway
// allocation. One case per class of issue 16's findings (a minimal
// reproducer each), run through the command line a user runs.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <functional>
#include <sstream>

#include "support/gltf_builder.h"
#include "support/test_scenes.h"

namespace rad {
namespace {

using test::run_cli;

constexpr const char* kTriangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
// A lit triangle: one face emitting, one facing it.
constexpr const char* kLitScene =
    "mtllib lit.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 1 1\nv 1 0 1\n"
    "usemtl lamp\nf 1 2 3\nusemtl wall\nf 4 5 6\n";
constexpr const char* kLitMtl = "newmtl lamp\nKd 0 0 0\nKe 1 1 1\nnewmtl wall\nKd 0.5 0.5 0.5\n";

struct Hostile {
  std::string name;
  std::vector<std::pair<std::string, std::string>> files;  // written into the folder first
  std::string args;                                        // "{}" stands for the folder
  std::string expected;                                    // in the error line
};

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string with_folder(std::string args, const std::string& folder) {
  for (std::size_t at; (at = args.find("{}")) != std::string::npos;) args.replace(at, 2, folder);
  return args;
}

void expect_refused(const Hostile& c) {
  test::TempDir dir;
  for (const auto& [name, text] : c.files) dir.write(name, text);
  const std::size_t before = dir.entries();
  const auto start = std::chrono::steady_clock::now();
  const auto r = run_cli(with_folder(c.args, dir.path()));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(r.exit_code, 2) << c.name << ": " << r.output;
  EXPECT_EQ(r.output.rfind("radiosity: error: ", 0), 0u) << c.name << ": " << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.name << ": " << r.output;
  EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.name << ": " << r.output;
  EXPECT_EQ(dir.entries(), before) << c.name << ": an output file was left";
  for (const auto& [name, text] : c.files)
    EXPECT_EQ(read_all(dir.file(name)), text) << c.name << ": " << name << " was overwritten";
  // Refused up front: no case may mesh, solve or read for long first.
  EXPECT_LT(seconds, 20.0) << c.name;
}

TEST(HostileInput, ObjAndMtlValuesAreCheckedForRange) {
  const std::string obj = std::string("mtllib m.mtl\nusemtl a\n") + kTriangle;
  for (const Hostile& c : std::vector<Hostile>{
           {"Kd nan",
            {{"s.obj", obj}, {"m.mtl", "newmtl a\nKd nan 0 0\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "m.mtl:2"},
           {"Kd abc",
            {{"s.obj", obj}, {"m.mtl", "newmtl a\nKd abc 0 0\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "m.mtl:2"},
           {"Ke inf",
            {{"s.obj", obj}, {"m.mtl", "newmtl a\nKe inf 1 1\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "m.mtl:2"},
           {"Ke 1e39",
            {{"s.obj", obj}, {"m.mtl", "newmtl a\nKe 1e39 1 1\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "overflow"},
           {"far vertex",
            {{"s.obj", "v 0 0 0\nv 1e13 0 0\nv 0 1 0\nf 1 2 3\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "s.obj:2"},
           // A sliver (height 1 over a length of 1e12) is dropped with a
           // warning; alone in its scene nothing is left to mesh.
           {"sliver",
            {{"s.obj", "v 0 0 0\nv 1e12 0 0\nv 0 1 0\nf 1 2 3\n"}},
            "solve {}/s.obj -o {}/o.ply",
            "no polygon with an area"},
           {"folder as MTL",
            {{"s.obj", "mtllib d\n" + std::string(kTriangle)}, {"d/x", ""}},
            "solve {}/s.obj -o {}/o.ply",
            "not a regular file"},
       })
    expect_refused(c);
}

TEST(HostileInput, MgfNestingArraysAndValuesAreBounded) {
  const std::string lamp = "m lamp =\n ed 10\nv a =\n p 0 0 0\nv b =\n p 1 0 0\nv c =\n p 0 1 0\n";
  std::string deep = lamp;
  for (int i = 0; i < 100; ++i) deep += "xf -t 0 0 0\n";
  deep += "f a b c\n";
  for (const Hostile& c : std::vector<Hostile>{
           {"arrays",
            {{"s.mgf", lamp + "xf -a 10000 -a 10000\nf a b c\nxf\n"}},
            "solve {}/s.mgf -o {}/o.ply",
            "s.mgf:9"},
           {"nesting", {{"s.mgf", deep}}, "solve {}/s.mgf -o {}/o.ply", "nested"},
           {"sides 0", {{"s.mgf", "m w =\n sides 0\n"}}, "solve {}/s.mgf -o {}/o.ply", "s.mgf:2"},
           {"cct -5", {{"s.mgf", "m w =\n c\n cct -5\n"}}, "solve {}/s.mgf -o {}/o.ply", "s.mgf:3"},
           {"far point",
            {{"s.mgf", "v a =\n p 1e13 0 0\n"}},
            "solve {}/s.mgf -o {}/o.ply",
            "s.mgf:2"},
           {"scale 0",
            {{"s.mgf", lamp + "xf -s 0\nf a b c\nxf\n"}},
            "solve {}/s.mgf -o {}/o.ply",
            "s.mgf:9"},
           {"include cycle", {{"s.mgf", "i s.mgf\n"}}, "solve {}/s.mgf -o {}/o.ply", "nested"},
       })
    expect_refused(c);
}

TEST(HostileInput, PlyHeaderCountsAndIndicesAreCheckedAgainstTheFile) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n";
  auto huge = [](const char* count) {
    return std::string("ply\nformat binary_little_endian 1.0\nelement vertex ") + count +
           "\nproperty float x\nend_header\n";
  };
  for (const Hostile& c : std::vector<Hostile>{
           {"1e9 vertices",
            {{"s.ply", huge("1000000000")}},
            "render {}/s.ply -o {}/o.png",
            "claims"},
           {"2^62 vertices",
            {{"s.ply", huge("4611686018427387904")}},
            "render {}/s.ply -o {}/o.png",
            "s.ply"},
           {"index out of range",
            {{"s.ply", head + "3 0 1 9\n"}},
            "render {}/s.ply -o {}/o.png",
            "face 0"},
           {"repeated index",
            {{"s.ply", head + "3 0 1 1\n"}},
            "render {}/s.ply -o {}/o.png",
            "repeats a vertex"},
           {"nan index", {{"s.ply", head + "3 0 1 nan\n"}}, "render {}/s.ply -o {}/o.png", "s.ply"},
           {"fractional index",
            {{"s.ply", head + "3 0 1 1.5\n"}},
            "render {}/s.ply -o {}/o.png",
            "s.ply"},
           {"output is the input",
            {{"p.csv", "0 0 0\n"}, {"s.obj", kTriangle}},
            "reference {}/s.obj --points {}/p.csv -o {}/p.csv",
            "input"},
       })
    expect_refused(c);
}

TEST(HostileInput, OptionsAreCheckedBeforeAnythingIsRead) {
  const std::vector<std::pair<std::string, std::string>> scene = {{"s.obj", kLitScene},
                                                                  {"lit.mtl", kLitMtl}};
  const std::string solve = "solve {}/s.obj -o {}/o.ply ";
  for (const Hostile& c : std::vector<Hostile>{
           {"camera nan", scene, solve + "--image {}/o.png --camera nan 0 0 0 0 1 0 1 0 40",
            "--camera"},
           {"eye at target", scene, solve + "--image {}/o.png --camera 0 0 0 0 0 0 0 1 0 40",
            "--camera"},
           {"fov 180", scene, solve + "--image {}/o.png --camera 0 0 5 0 0 0 0 1 0 180",
            "--camera"},
           {"exposure inf", scene, solve + "--image {}/o.png --exposure inf", "--exposure"},
           {"threads", scene, solve + "--threads 2147483647", "--threads"},
           {"max-edge nan", scene, solve + "--max-edge nan", "--max-edge"},
           {"max-edge tiny", scene, solve + "--max-edge 1e-300", "--max-edge"},
           {"tolerance inf", scene, solve + "--tolerance inf", "--tolerance"},
           {"empty output", scene, "solve {}/s.obj -o \"\"", "-o"},
           {"same output twice", scene, solve + "--off {}/o.ply", "o.ply"},
           // Every output is checked before the first one is written.
           {"report folder missing", scene,
            solve + "--off {}/o.off --image {}/o.png --report {}/nodir/r.json", "nodir"},
           {"samples", scene,
            "reference {}/s.obj --points {}/p.txt -o {}/r.csv --samples 2147483647", "--samples"},
           {"points folder",
            {{"s.obj", kLitScene}, {"lit.mtl", kLitMtl}, {"p/x", ""}},
            "reference {}/s.obj --points {}/p -o {}/r.csv",
            "is a folder"},
           // A device would be read forever; a newline in a name must not
           // split the error line (it is escaped).
           {"device as scene", {}, "solve /dev/zero -o {}/o.ply", "/dev/zero"},
           {"device as PLY", {}, "render /dev/zero -o {}/o.png", "/dev/zero"},
           {"newline in a name", {}, "solve \"$(printf '{}/a\\nb.obj')\" -o {}/o.ply", "a\\nb.obj"},
       })
    expect_refused(c);
}

// What is dropped with a warning still solves, to finite values, quickly:
// half a million copies of one two-sided face (grouping them was quadratic) and a sliver
// beside a real triangle.
TEST(HostileInput, DuplicatesAndSliversAreDroppedWithOneWarningEach) {
  test::TempDir dir;
  dir.write("many.mgf",
            "m lamp =\n ed 10\nv a =\n p 0 0 0\nv b =\n p 1 0 0\nv c =\n p 0 1 0\nf a b c\n"
            "xf -a 500\nxf -a 1000\nf a b c\nxf\nxf\n");
  const auto start = std::chrono::steady_clock::now();
  const auto many = run_cli("solve " + dir.file("many.mgf") + " -o " + dir.file("m.ply"));
  EXPECT_EQ(many.exit_code, 0) << many.output;
  EXPECT_NE(many.output.find("1000000 polygons duplicating an earlier one"), std::string::npos)
      << many.output;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 30);

  dir.write("thin.obj", std::string(kLitScene) + "v 0 0 0.5\nv 1 0 0.5\nv 0.5 1e-9 0.5\nf 7 8 9\n");
  dir.write("lit.mtl", kLitMtl);
  const auto thin = run_cli("solve " + dir.file("thin.obj") + " -o " + dir.file("t.ply"));
  EXPECT_EQ(thin.exit_code, 0) << thin.output;
  EXPECT_NE(thin.output.find("thin.obj:15: 1 polygon too thin"), std::string::npos) << thin.output;
  const std::string ply = read_all(dir.file("t.ply"));
  EXPECT_EQ(ply.find("nan"), std::string::npos);
  EXPECT_EQ(ply.find("inf"), std::string::npos);
}

// A FIFO given as a scene would block the reader until something writes
// to it: refused before it is opened.
TEST(HostileInput, AFifoIsRefusedWithoutBlocking) {
  test::TempDir dir;
  ASSERT_EQ(mkfifo(dir.file("s.obj").c_str(), 0600), 0);
  // (A reader that blocked would hang here until CTest's timeout.)
  const auto r = run_cli("solve " + dir.file("s.obj") + " -o " + dir.file("o.ply"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(r.output.rfind("radiosity: error: ", 0), 0u) << r.output;
  EXPECT_NE(r.output.find("s.obj"), std::string::npos) << r.output;
  EXPECT_EQ(dir.entries(), 1u);
}

// glTF: a lit square (a lamp material), broken one field at a time.
std::string broken_gltf(const std::function<void(nlohmann::json&)>& edit) {
  test::GltfBuilder b;
  const int p = b.positions({0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0});
  const int lamp = b.material({{"name", "lamp"},
                               {"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.5, 0.5, 1}}}},
                               {"emissiveFactor", {1, 1, 1}}});
  b.node({{"mesh", b.mesh(p, b.indices({0, 1, 2, 0, 2, 3}), lamp)}});
  edit(b.json());
  return b.text();
}

TEST(HostileInput, GltfSizesIndicesValuesAndExtensionsAreChecked) {
  using nlohmann::json;
  auto c = [](std::string name, std::function<void(json&)> edit, std::string expected) {
    return Hostile{name, {{"s.gltf", broken_gltf(edit)}}, "solve {}/s.gltf -o {}/o.glb", expected};
  };
  for (const Hostile& h : std::vector<Hostile>{
           {"not JSON",
            {{"s.gltf", "{\"asset\": ["}},
            "solve {}/s.gltf -o {}/o.glb",
            "s.gltf: invalid glTF"},
           {"GLB cut short",
            {{"s.glb", std::string("glTF\x02\0\0\0\xff\0\0\0", 12)}},
            "solve {}/s.glb -o {}/o.ply",
            "s.glb: invalid glTF"},
           c(
               "accessor past its view", [](json& j) { j["accessors"][0]["count"] = 1000000; },
               "accessors[0]: 1000000 elements reach past the end"),
           c(
               "view past its buffer", [](json& j) { j["bufferViews"][0]["byteLength"] = 1 << 30; },
               "bufferViews[0]: reaches past the end of its buffer"),
           c(
               "index out of range", [](json& j) { j["accessors"][0]["count"] = 2; },
               "but the primitive has 2 vertices"),
           c(
               "reflectance 1.5",
               [](json& j) {
                 j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {1.5, 0, 0, 1};
               },
               "material 'lamp'"),
           c(
               "emission NaN",
               [](json& j) {
                 j["materials"][0]["emissiveFactor"] = {1, 1, 1};
                 j["materials"][0]["extensions"] = {
                     {"KHR_materials_emissive_strength", {{"emissiveStrength", -1}}}};
               },
               "material 'lamp'"),
           c(
               "required extension",
               [](json& j) { j["extensionsRequired"] = {"EXT_meshopt_compression"}; },
               "needs EXT_meshopt_compression"),
           c(
               "node cycle",
               [](json& j) {
                 j["nodes"].push_back({{"children", {0}}});
                 j["nodes"][0]["children"] = {1};
               },
               "appears twice in the node tree"),
           c(
               "huge translation",
               [](json& j) {
                 j["nodes"][0]["translation"] = {1e300, 0, 0};
               },
               "exceeds 1e12"),
       })
    expect_refused(h);
}

// A buffer's uri naming a FIFO would block tinygltf's reader: refused.
TEST(HostileInput, AGltfBufferNamingAFifoIsRefusedWithoutBlocking) {
  test::TempDir dir;
  ASSERT_EQ(mkfifo(dir.file("b.bin").c_str(), 0600), 0);
  test::GltfBuilder b;
  b.node({{"mesh", b.mesh(b.positions({0, 0, 0, 1, 0, 0, 0, 1, 0}), -1, -1)}});
  dir.write("s.gltf", b.text("b.bin"));
  const auto r = run_cli("solve " + dir.file("s.gltf") + " -o " + dir.file("o.glb"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("b.bin"), std::string::npos) << r.output;
  EXPECT_EQ(dir.entries(), 2u);
}

}  // namespace
}  // namespace rad
