#include "mesh/obj_loader.h"

#include <gtest/gtest.h>

#include "mesh/input_error.h"
#include "mesh/scene.h"
#include "support/test_scenes.h"

namespace rad::mesh {
namespace {

const char* kMtl =
    "newmtl white\nKd 0.7 0.7 0.7\nKe 0 0 0\n"
    "newmtl lamp\nKd 0.5 0.5 0.5\nKe 10 10 10\n";

std::string quad_obj(const std::string& extra = "") {
  return "mtllib room.mtl\n"
         "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
         "usemtl white\nf 1 2 3 4\n" +
         extra;
}

// Expects load_scene to throw an InputError whose message contains `text`
// and names the file and line.
void expect_error(const std::string& path, const std::string& text, int line = -1) {
  try {
    load_scene(path);
    FAIL() << "no error for " << path;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(e.file()), std::string::npos);
    if (line >= 0) {
      EXPECT_EQ(e.line(), line) << e.what();
    }
  }
}

TEST(ObjLoader, ReadsTheCornellBoxObj) {
  const Scene s = load_scene(std::string(RADIOSITY_SOURCE_DIR) + "/scenes/cornell.obj");
  EXPECT_EQ(s.polygons.size(), 16u);
  EXPECT_EQ(s.materials.size(), 4u);
  for (const Polygon& p : s.polygons) EXPECT_EQ(p.vertices.size(), 4u);
  const Polygon& light = s.polygons.back();
  EXPECT_EQ(light.group, "light");
  EXPECT_DOUBLE_EQ(s.materials[light.material].emission[0], 17.0);
  EXPECT_DOUBLE_EQ(s.materials[s.polygons[3].material].reflectance[0], 0.63);
}

TEST(ObjLoader, KeepsPolygonsOfAnyVertexCount) {
  test::TempDir dir;
  dir.write("room.mtl", kMtl);
  dir.write("room.obj",
            "mtllib room.mtl\nv 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nv 0 0 1\nv 1 0 "
            "1\nv 0 1 1\n"
            "usemtl lamp\nf 1 2 3 4 5 6\nf 7 8 9\n");
  const Scene s = load_scene(dir.file("room.obj"));
  ASSERT_EQ(s.polygons.size(), 2u);
  EXPECT_EQ(s.polygons[0].vertices.size(), 6u);
  EXPECT_NEAR(polygon_area(s.polygons[0].vertices), 3.0, 1e-12);
}

TEST(ObjLoader, MissingMtlIsAWarningWithDefaultGrey) {
  test::TempDir dir;
  dir.write("room.obj", quad_obj());
  const Scene s = load_scene(dir.file("room.obj"));
  ASSERT_FALSE(s.warnings.empty());
  bool named = false;
  for (const std::string& w : s.warnings) named = named || w.find("room.mtl") != std::string::npos;
  EXPECT_TRUE(named);
  EXPECT_DOUBLE_EQ(s.materials[s.polygons[0].material].reflectance[0], 0.5);
  EXPECT_DOUBLE_EQ(s.materials[s.polygons[0].material].emission.max(), 0.0);
}

TEST(ObjLoader, DegeneratePolygonsAreDroppedWithAWarning) {
  test::TempDir dir;
  dir.write("room.mtl", kMtl);
  dir.write("room.obj", quad_obj("v 5 5 5\nf 1 2 5\nf 1 1 2\n"));
  const Scene s = load_scene(dir.file("room.obj"));
  EXPECT_EQ(s.polygons.size(), 2u);  // the quad and the proper triangle
  bool warned = false;
  for (const std::string& w : s.warnings)
    warned = warned || w.find("degenerate") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(ObjLoader, BadInputsAreErrorsNamingFileAndLine) {
  test::TempDir dir;
  dir.write("room.mtl", kMtl);
  dir.write("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n");
  expect_error(dir.file("nan.obj"), "not finite", 3);
  dir.write("inf.obj", "v 0 0 0\nv 1 0 0\nv 1 1e400 0\nf 1 2 3\n");
  expect_error(dir.file("inf.obj"), "not finite", 3);
  dir.write("huge.obj", "v 0 0 0\nv 1 0 0\nv 1 1e13 0\nf 1 2 3\n");
  expect_error(dir.file("huge.obj"), "exceeds", 3);
  dir.write("index.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 2 7\n");
  expect_error(dir.file("index.obj"), "vertex 7", 5);
  dir.write("empty.obj", "");
  expect_error(dir.file("empty.obj"), "empty");
  expect_error(dir.file("missing.obj"), "cannot open");
  dir.write("nofaces.obj", "v 0 0 0\nv 1 0 0\n");
  expect_error(dir.file("nofaces.obj"), "no faces");
  dir.write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
  expect_error(dir.file("flat.obj"), "no polygon with an area");
  dir.write("scene.xyz", "hello");
  expect_error(dir.file("scene.xyz"), "unknown scene format");
}

// A reflectance at or up to 1e-3 above 1 is a classic scene's rounding
// (office1's 1.000005): clamped to 0.999, with one warning naming the
// material and where it is defined. Beyond that, or below 0, an error.
TEST(ObjLoader, ReflectanceARoundingAboveOneIsClampedWithAWarning) {
  test::TempDir dir;
  for (const char* kd : {"1.0", "1.0005"}) {
    dir.write("room.mtl", std::string("newmtl white\nKe 0 0 0\nKd 0.7 ") + kd + " " + kd + "\n");
    dir.write("room.obj", quad_obj());
    const Scene s = load_scene(dir.file("room.obj"));
    EXPECT_FLOAT_EQ(s.materials[0].reflectance[0], 0.7f);
    EXPECT_EQ(s.materials[0].reflectance[1], 0.999);
    EXPECT_EQ(s.materials[0].reflectance[2], 0.999);
    int warnings = 0;
    for (const std::string& w : s.warnings)
      if (w.find("clamped") != std::string::npos) {
        ++warnings;
        EXPECT_NE(w.find("room.mtl:3"), std::string::npos) << w;
        EXPECT_NE(w.find("'white'"), std::string::npos) << w;
      }
    EXPECT_EQ(warnings, 1) << kd;
  }
}

TEST(ObjLoader, ReflectanceOverOneIsRefusedWithMtlLine) {
  test::TempDir dir;
  dir.write("room.mtl", "newmtl white\nKe 0 0 0\nKd 0.7 1.01 0.7\n");
  dir.write("room.obj", quad_obj());
  try {
    load_scene(dir.file("room.obj"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(e.file().find("room.mtl"), std::string::npos) << e.what();
    EXPECT_EQ(e.line(), 3) << e.what();
    EXPECT_NE(std::string(e.what()).find("reflectance"), std::string::npos);
  }
  dir.write("room.mtl", "newmtl white\nKd 0.7 -0.1 0.7\n");
  EXPECT_THROW(load_scene(dir.file("room.obj")), InputError);
  dir.write("room.mtl", "newmtl white\nKd 0.7 0.7 0.7\nKe -1 0 0\n");
  EXPECT_THROW(load_scene(dir.file("room.obj")), InputError);
}

TEST(ObjLoader, SceneWithoutEmittersWarns) {
  test::TempDir dir;
  dir.write("room.mtl", kMtl);
  dir.write("room.obj", quad_obj());
  const Scene s = load_scene(dir.file("room.obj"));
  bool warned = false;
  for (const std::string& w : s.warnings)
    warned = warned || w.find("no emitter") != std::string::npos;
  EXPECT_TRUE(warned);
}

}  // namespace
}  // namespace rad::mesh
