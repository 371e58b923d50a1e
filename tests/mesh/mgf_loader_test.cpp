#include "mesh/mgf_loader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "mesh/input_error.h"
#include "support/test_scenes.h"

namespace rad::mesh {
namespace {

double total_area(const Scene& s) {
  double a = 0;
  for (const Polygon& p : s.polygons) a += polygon_area(p.vertices);
  return a;
}

const char* kSquare =
    "m white =\n  c\n  rd 0.5\n  sides 1\n"
    "v a =\n  p 0 0 0\nv b =\n  p 1 0 0\nv c =\n  p 1 1 0\nv d =\n  p 0 1 0\n"
    "f a b c d\n";

TEST(Mgf, FacesMaterialsAndOneSidedness) {
  test::TempDir dir;
  dir.write(
      "s.mgf",
      std::string(kSquare) +
          "m lamp =\n  c\n    cxy 0.4 0.4\n  ed 10\n  rd 0.2\n"
          "v e =\n  p 0 0 1\nv f =\n  p 0 1 1\nv g =\n  p 1 1 1\nv h =\n  p 1 0 1\nf e f g h\n");
  const Scene s = load_scene(dir.file("s.mgf"));
  // One-sided square, two-sided lamp (default sides 2: a reversed copy).
  ASSERT_EQ(s.polygons.size(), 3u);
  EXPECT_NEAR(total_area(s), 3.0, 1e-9);
  const Material& white = s.materials[s.polygons[0].material];
  EXPECT_NEAR(white.reflectance[0], 0.5, 1e-9);
  EXPECT_NEAR(white.reflectance.luminance(), 0.5, 1e-9);
  const Material& lamp = s.materials[s.polygons[1].material];
  EXPECT_NEAR(lamp.emission.luminance(), 10, 1e-6);
  EXPECT_GT(lamp.emission[0], lamp.emission[2]);  // x = y = 0.4 is warm
  EXPECT_LT(dot(normalize(newell_vector(s.polygons[1].vertices)),
                normalize(newell_vector(s.polygons[2].vertices))),
            -0.999);
}

TEST(Mgf, TransformsArraysAndIncludes) {
  test::TempDir dir;
  dir.write("square.mgf", kSquare);
  // Included twice: moved by 5 in x, and as an array of 3 copies 2 apart in y.
  dir.write("s.mgf", "i square.mgf -t 5 0 0\ni square.mgf -a 3 -t 0 2 0\nxf -s 2\n" +
                         std::string(kSquare) + "xf\n");
  const Scene s = load_scene(dir.file("s.mgf"));
  ASSERT_EQ(s.polygons.size(), 5u);
  EXPECT_NEAR(s.polygons[0].vertices[0].x, 5.0, 1e-12);
  EXPECT_NEAR(s.polygons[3].vertices[2].y, 5.0, 1e-12);           // third copy: 1 + 2 * 2
  EXPECT_NEAR(polygon_area(s.polygons[4].vertices), 4.0, 1e-12);  // scaled by 2
}

TEST(Mgf, CurvedPrimitivesAreTessellated) {
  test::TempDir dir;
  dir.write("s.mgf",
            "m w =\n  rd 0.5\n  sides 1\nv c =\n  p 0 0 0\n  n 0 0 1\nv t =\n  p 0 0 2\n"
            "sph c 1\ncyl c 1 t\nring c 0 1\ncone c 1 t 0.5\n");
  const Scene s = load_scene(dir.file("s.mgf"));
  double sphere = 0, cylinder = 0;
  // The first 8 x 16 polygons are the sphere, then 16 for the cylinder.
  for (std::size_t k = 0; k < 128; ++k) sphere += polygon_area(s.polygons[k].vertices);
  for (std::size_t k = 128; k < 144; ++k) cylinder += polygon_area(s.polygons[k].vertices);
  EXPECT_NEAR(sphere, 4 * M_PI, 0.05 * 4 * M_PI);  // polygonal: a few % under
  EXPECT_NEAR(cylinder, 4 * M_PI, 0.03 * 4 * M_PI);
  // Outward normals on the sphere: away from the centre.
  const auto& p = s.polygons[40].vertices;
  Vec3 centroid{};
  for (Vec3 v : p) centroid += v / static_cast<double>(p.size());
  EXPECT_GT(dot(newell_vector(p), centroid), 0);
}

// Each primitive as the MGF 2.0 specification writes its arguments, its
// area against the closed form (16 segments: the polygons fall short by
// a few percent) and its faces' orientation, outward or, with the
// negative radii or length the specification allows, inward.
struct Primitive {
  const char* entity;  // the line, after the vertices c (0 0 0, normal +z) and t (0 0 2)
  double area;
  double tolerance;
  // The outward direction at a point of the surface (before the sign).
  Vec3 (*outward)(Vec3 point);
  bool inward;
};

class MgfPrimitive : public ::testing::TestWithParam<Primitive> {};

TEST_P(MgfPrimitive, AreaAndOrientation) {
  const Primitive& p = GetParam();
  test::TempDir dir;
  dir.write("s.mgf", std::string("m w =\n  rd 0.5\n  sides 1\nv c =\n  p 0 0 0\n  n 0 0 1\n") +
                         "v t =\n  p 0 0 2\nv a =\n  p 0 0 0\nv b =\n  p 0 1 0\nv d =\n  "
                         "p 1 1 0\nv e =\n  p 1 0 0\n" +
                         p.entity + "\n");
  const Scene s = load_scene(dir.file("s.mgf"));
  EXPECT_NEAR(total_area(s), p.area, p.tolerance * p.area) << p.entity;
  for (const Polygon& polygon : s.polygons) {
    Vec3 centroid{};
    for (Vec3 v : polygon.vertices) centroid += v / static_cast<double>(polygon.vertices.size());
    const double facing = dot(newell_vector(polygon.vertices), p.outward(centroid));
    EXPECT_TRUE(p.inward ? facing < 0 : facing > 0) << p.entity;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Spec, MgfPrimitive,
    ::testing::Values(Primitive{"sph c 1", 4 * M_PI, 0.05, [](Vec3 x) { return x; }, false},
                      Primitive{"sph c -1", 4 * M_PI, 0.05, [](Vec3 x) { return x; }, true},
                      // cyl v1 rad v2: the side only, 2 pi r h.
                      Primitive{"cyl c 1 t", 2 * M_PI * 2, 0.03,
                                [](Vec3 x) {
                                  return Vec3{x.x, x.y, 0};
                                },
                                false},
                      Primitive{"cyl c -1 t", 2 * M_PI * 2, 0.03,
                                [](Vec3 x) {
                                  return Vec3{x.x, x.y, 0};
                                },
                                true},
                      // cone v1 rad1 v2 rad2: pi (r1 + r2) times the slant height.
                      Primitive{"cone c 1 t 0.5", M_PI * 1.5 * std::sqrt(4 + 0.25), 0.03,
                                [](Vec3 x) {
                                  return Vec3{x.x, x.y, 0.25};
                                },
                                false},
                      Primitive{"cone c -1 t -0.5", M_PI * 1.5 * std::sqrt(4 + 0.25), 0.03,
                                [](Vec3 x) {
                                  return Vec3{x.x, x.y, 0.25};
                                },
                                true},
                      // ring vc rmin rmax: pi (rmax^2 - rmin^2), facing vc's normal.
                      Primitive{"ring c 0.5 1", M_PI * 0.75, 0.03,
                                [](Vec3) {
                                  return Vec3{0, 0, 1};
                                },
                                false},
                      // torus vc rmin rmax: tube radius (rmax - rmin) / 2 = 0.15 around
                      // radius 1.25 (corridor.mgf's torus c 1.1 1.4): 4 pi^2 R r.
                      Primitive{"torus c 1.1 1.4", 4 * M_PI* M_PI * 1.25 * 0.15, 0.05,
                                [](Vec3 x) {
                                  const double rho = std::hypot(x.x, x.y);
                                  return Vec3{x.x - 1.25 * x.x / rho, x.y - 1.25 * x.y / rho, x.z};
                                },
                                false},
                      Primitive{"torus c -1.1 -1.4", 4 * M_PI* M_PI * 1.25 * 0.15, 0.05,
                                [](Vec3 x) {
                                  const double rho = std::hypot(x.x, x.y);
                                  return Vec3{x.x - 1.25 * x.x / rho, x.y - 1.25 * x.y / rho, x.z};
                                },
                                true},
                      // prism v1 .. vN length: a closed box; the face a b d e looks down
                      // (-z) and is extruded up (against its normal) for a positive
                      // length, so every face points out; a negative length, down and in.
                      Primitive{"prism a b d e 1", 6, 1e-9,
                                [](Vec3 x) {
                                  return x - Vec3{0.5, 0.5, 0.5};
                                },
                                false},
                      Primitive{"prism a b d e -1", 6, 1e-9,
                                [](Vec3 x) {
                                  return x - Vec3{0.5, 0.5, -0.5};
                                },
                                true}));

TEST(Mgf, TorusRadiiOfBothSignsAreAnError) {
  test::TempDir dir;
  dir.write("s.mgf", "m w =\n  rd 0.5\nv c =\n  p 0 0 0\n  n 0 0 1\ntorus c -1 2\n");
  try {
    load_scene(dir.file("s.mgf"));
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":6"), std::string::npos) << e.what();
  }
}

TEST(Mgf, ErrorsNameFileAndLine) {
  test::TempDir dir;
  dir.write("v.mgf", "v a =\n  p 0 0 0\nf a b c\n");
  try {
    load_scene(dir.file("v.mgf"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 3) << e.what();
    EXPECT_NE(std::string(e.what()).find("'b'"), std::string::npos);
  }
  dir.write("n.mgf", "v a =\n  p 0 zero 0\n");
  EXPECT_THROW(load_scene(dir.file("n.mgf")), InputError);
  dir.write("i.mgf", "i missing.mgf\n");
  EXPECT_THROW(load_scene(dir.file("i.mgf")), InputError);
  dir.write("r.mgf",
            "m w =\n  rd 1.2\n" + std::string(kSquare).substr(std::string(kSquare).find("v a")));
  EXPECT_THROW(load_scene(dir.file("r.mgf")), InputError);
  dir.write("x.mgf", "xf\n");
  EXPECT_THROW(load_scene(dir.file("x.mgf")), InputError);
}

// The RenderPark scenes in ../shared, when they are there.
TEST(Mgf, ReadsTheClassicScenes) {
  const std::string root = std::string(RADIOSITY_SOURCE_DIR) + "/../shared/scenes/mgf/";
  if (!std::filesystem::exists(root + "cube.mgf")) GTEST_SKIP() << "no ../shared/scenes/mgf here";
  // graz.mgf declares a material with rd 1.0000 (line 802), 1.00034 in its
  // colour: a rounding, clamped to 0.999 with a warning naming the line.
  const Scene graz = load_scene(root + "office1/graz.mgf");
  bool warned = false;
  for (const std::string& w : graz.warnings)
    warned = warned || (w.find("graz.mgf:802") != std::string::npos &&
                        w.find("clamped") != std::string::npos);
  EXPECT_TRUE(warned);
  for (const char* name : {"cube.mgf", "corridor.mgf", "office2/office2.mgf", "salon/classroom.mgf",
                           "hospital/hosp.mgf"}) {
    const Scene s = load_scene(root + name);
    EXPECT_GT(s.polygons.size(), 10u) << name;
    bool emits = false;
    for (const Polygon& p : s.polygons) emits = emits || s.materials[p.material].emission.max() > 0;
    EXPECT_TRUE(emits) << name;
  }
}

}  // namespace
}  // namespace rad::mesh
